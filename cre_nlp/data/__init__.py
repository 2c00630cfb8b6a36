"""What was measured: the test's modes, how they pair with a model's, and simulated tests.

    from cre_nlp.data import PAPER_NOISE, simulate_test

``cre_nlp.data.testdata``
    ``TestData`` (frequencies, shapes at the sensors, stated stds, segments),
    ``has_std`` (does the test state a std), ``mac``, ``pair_modes``
    (``PairingWarning``) and ``check_modes``, the test's check of its own modes.
``cre_nlp.data.simulate``
    the "measurements" of a simulated real structure: ``simulate_test`` (its
    modes with noise: ``PAPER_NOISE``, ``MODERATE_NOISE``), ``simulate_ambient``
    (ambient records, and ``exact_modes``, what their identification should
    find) and ``simulate_frf`` (FRFs).
``cre_nlp.data.draws``
    noisy copies of a test: ``null_draws`` (the model's own modes with the
    stated noise, what exact data would be) and ``resampled`` (draws around
    the measured data).

The names are loaded when first asked for, from the module that defines them:
the test data are read by most of the package, and a face importing its modules
would make each of those importers import the simulations (and, through them,
the identification) as well, imports that the modules themselves do not make.
"""

from cre_nlp._lazy import lazy_face

__getattr__, __dir__, __all__ = lazy_face(__name__, {
    "cre_nlp.data.testdata": ("PairingWarning", "TestData", "check_modes", "has_std", "mac", "pair_modes",),
    "cre_nlp.data.simulate": ("MODERATE_NOISE", "PAPER_NOISE", "exact_modes", "simulate_ambient", "simulate_frf", "simulate_test",),
    "cre_nlp.data.draws": ("null_draws", "resampled",),
})
