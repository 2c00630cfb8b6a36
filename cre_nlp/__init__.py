"""cre_nlp: finite-element model updating from modal tests by the error in
constitutive relation (Ladeveze, Nedjar & Reynier, AIAA J. 32(7), 1994),
with the correction written as one joint CasADi/IPOPT NLP.

    from cre_nlp import Frame2D, simulate_test, update, diagnose
"""
from cre_nlp.pipeline.diagnose import diagnose
from cre_nlp.errors import CreError, InputError, SolverError
from cre_nlp.model.frame2d import Element, Frame2D
from cre_nlp.io.models import load_model
from cre_nlp.io.testfiles import load_test
from cre_nlp.model.parametric import ParametricModel
from cre_nlp.pipeline.settings import Staged
from cre_nlp.pipeline.update import update
from cre_nlp.data.testdata import TestData
from cre_nlp.data.simulate import simulate_test

__version__ = "0.1.0"
__all__ = ["CreError", "Element", "Frame2D", "InputError", "ParametricModel", "SolverError", "Staged", "TestData",
           "diagnose", "load_model", "load_test", "simulate_test", "update"]
