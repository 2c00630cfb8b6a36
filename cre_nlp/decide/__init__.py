"""Decisions: claims at a stated level (stage 4 of the pipeline).

* ``draws``: the noise tests' draws in growing batches (the draws themselves are
  ``cre_nlp.data.draws``, run on the cores by ``cre_nlp.parallel``);
* ``noise``: the Monte Carlo test's arithmetic (p-values, critical values,
  sequential stops, the share rules' thresholds);
* ``rules``: one ``NoiseTest`` per rule (``ShareRule``, ``LevelRule``), the
  ``noise_test`` factory that parses the user's rule, and the ``NoiseFloor``;
* ``likelihood``: the likelihood of the modal data in their stated std, the
  candidates' likelihood ratios and the maximum-likelihood refinement;
* ``gate``: the likelihood-ratio test of a stage's candidates;
* ``acceptance``: whether a stage's correction is kept, and whether the
  accepted set gains (``Fit``, ``judge``, ``no_gain``);
* ``verdict``: the diagnosis' verdict;
* ``resampling``: refits of the accepted set and their resampling std;
* ``uncertainty``: per-mode consistency, Cramer-Rao bounds, the estimates' std;
* ``posterior``: MCMC samples of the accepted parameters (emcee).

Decision code never imports selection internals (``cre_nlp.select``), and selection
imports no decision code: the two meet in ``cre_nlp.pipeline``.

The public names, loaded from their modules when first asked for: ``NoiseTest``,
``ShareRule``, ``LevelRule``, ``noise_test``, ``NoiseFloor``, ``check_level``, ``LEVEL``,
``p_value``, ``critical``, ``draws_for``, ``weights``, ``residual``, ``refine``,
``alternative_margin``, ``stds``, ``mode_consistency``, ``crb``, ``result_uncertainties``,
``with_scaled_std``, ``Posterior``.
"""

from cre_nlp._lazy import lazy_face

__getattr__, __dir__, __all__ = lazy_face(__name__, {
    "cre_nlp.decide.rules": ("LevelRule", "NoiseFloor", "NoiseTest", "ShareRule", "check_level", "noise_test",),
    "cre_nlp.decide.noise": ("LEVEL", "critical", "draws_for", "p_value",),
    "cre_nlp.decide.likelihood": ("alternative_margin", "refine", "residual", "weights",),
    "cre_nlp.decide.uncertainty": ("crb", "mode_consistency", "result_uncertainties", "stds", "with_scaled_std",),
    "cre_nlp.decide.posterior": ("Posterior",),
})
