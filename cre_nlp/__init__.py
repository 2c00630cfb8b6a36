"""cre_nlp: finite-element model updating from modal tests by the error in
constitutive relation (Ladeveze, Nedjar & Reynier, AIAA J. 32(7), 1994),
with the correction written as one joint CasADi/IPOPT NLP.

    from cre_nlp import Frame2D, simulate_test, update, diagnose
"""
from .diagnose import diagnose
from .errors import CreError, InputError, SolverError
from .fe import Element, Frame2D
from .io import load_model, load_test
from .parametric import ParametricModel
from .strategy import Staged, update
from .testdata import TestData, simulate_test

__version__ = "0.1.0"
__all__ = ["CreError", "Element", "Frame2D", "InputError", "ParametricModel", "SolverError", "Staged", "TestData",
           "diagnose", "load_model", "load_test", "simulate_test", "update"]
