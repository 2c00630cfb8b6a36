"""Test planning before the test: what a sensor set can detect, its blind spots, a better set.

``plan(model, n_modes, noise, sensors=..., candidates=...)`` returns a ``Plan``: for the
target modes, what the sensors see (observability, auto-MAC, the mode groups that cannot
be told apart, each with the extra sensor that best separates it), for every hypothesis
``diagnose`` would test the smallest change its noise test detects at the level and power
(``HypothesisRow``, one per hypothesis and sensor set, in an ``Assessment``), the blind
spots and twins, and with candidate DOFs a set of sensors placed to shrink the worst
detectable change.

The modules, in the order ``plan`` uses them: ``jacobian`` (the target modes' sensitivities
at every candidate DOF), ``whitened`` (the std as a test states it; ``Noise``), ``power`` (the
noise test's thresholds and its power), ``ritz`` (hypotheses at finite changes), ``detect``
(the detectable changes, the twins), ``sight`` (auto-MAC, observability), ``placement``,
``result``, ``planner``.
"""
from cre_nlp._lazy import lazy_face

__getattr__, __dir__, __all__ = lazy_face(__name__, {
    "cre_nlp.planning.planner": ("plan",),
    "cre_nlp.planning.result": ("Assessment", "HypothesisRow", "Plan"),
    "cre_nlp.planning.whitened": ("Noise",),
})
