"""cre_nlp: finite-element model updating from modal tests by the error in
constitutive relation (Ladeveze, Nedjar & Reynier, AIAA J. 32(7), 1994),
with the correction written as one joint CasADi/IPOPT NLP."""
from .errors import CreError, InputError, SolverError
from .fe import Element, Frame2D
from .parametric import ParametricModel

__version__ = "0.1.0"
__all__ = ["CreError", "Element", "Frame2D", "InputError", "ParametricModel", "SolverError"]
