"""Decisions: claims at a stated level (stage 4 of the pipeline).

* ``draws``: the null draws (the model's own modes with the stated noise), the
  draws around the data, and the one parallel map behind every Monte Carlo loop;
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

Decision code never imports selection internals (``cre_nlp.select``): the two
meet in ``cre_nlp.pipeline``.
"""
