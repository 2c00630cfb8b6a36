"""What was measured: the test's modes, how they pair with a model's, and simulated tests.

    from cre_nlp.data import PAPER_NOISE, simulate_test

``cre_nlp.data.testdata``
    ``TestData`` (frequencies, shapes at the sensors, stated stds, segments),
    ``mac``, ``pair_modes`` (``PairingWarning``) and ``check_modes``, the
    test's check of its own modes.
``cre_nlp.data.simulate``
    the "measurements" of a simulated real structure: ``simulate_test`` (its
    modes with noise: ``PAPER_NOISE``, ``MODERATE_NOISE``), ``simulate_ambient``
    (ambient records, and ``exact_modes``, what their identification should
    find) and ``simulate_frf`` (FRFs).

The names are loaded when first asked for, from the module that defines them:
the test data are read by most of the package, and a face importing its modules
would make each of those importers import the simulations (and, through them,
the identification) as well, imports that the modules themselves do not make.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from cre_nlp.data.simulate import (MODERATE_NOISE, PAPER_NOISE, exact_modes, simulate_ambient, simulate_frf,
                                       simulate_test)
    from cre_nlp.data.testdata import PairingWarning, TestData, check_modes, mac, pair_modes

_TESTDATA = ("PairingWarning", "TestData", "check_modes", "mac", "pair_modes")
_SIMULATE = ("MODERATE_NOISE", "PAPER_NOISE", "exact_modes", "simulate_ambient", "simulate_frf", "simulate_test")
__all__ = ["MODERATE_NOISE", "PAPER_NOISE", "PairingWarning", "TestData", "check_modes", "exact_modes", "mac",
           "pair_modes", "simulate_ambient", "simulate_frf", "simulate_test"]


def __getattr__(name: str):
    """The public name ``name`` from the module that defines it."""
    if name in _TESTDATA:
        from cre_nlp.data import testdata as module
    elif name in _SIMULATE:
        from cre_nlp.data import simulate as module
    else:
        raise AttributeError(f"module 'cre_nlp.data' has no attribute {name!r}")
    return getattr(module, name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
