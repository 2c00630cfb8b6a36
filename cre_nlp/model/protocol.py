"""The Model protocol: what the pipeline needs of a model, whatever built it.

A plane frame (``Frame2D``), a space frame (``Frame3D``) -- both ``FrameBase``
(``cre_nlp.model.frame``) -- and FE matrices from another code (``ParametricModel``)
are all models.  Each gives its affine parametric form

    K(p) = K0 + sum_j p_j dK_j,     M(p) = M0 + sum_j p_j dM_j

through ``parametric(parameters=None)``, and says through the class attribute
``is_frame`` whether it is a frame: nodes, supports and joints known, so that
supports, hinges and point masses at nodes can be hypothesised
(``cre_nlp.hypotheses.frame``) and drawn (``cre_nlp.report``), or matrices only
(their hypotheses are ``cre_nlp.hypotheses.matrix``'s).

Code that must tell a frame from matrices reads ``model.is_frame``, never
whether the model has some method.  A ``ParametricModel`` is its own parametric
form: its ``parametric()`` returns itself (its parameters are fixed by the
matrices given, so ``parameters`` must be None).  A frame's ``parametric`` takes
the candidate parameter keys (element, group and extension keys,
``FrameBase.parametric``) and builds a new ``ParametricModel`` each call; the
frame itself never stores results.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Protocol, runtime_checkable

if TYPE_CHECKING:
    from cre_nlp.model.parametric import ParametricModel


@runtime_checkable
class Model(Protocol):
    """A model the pipeline can update: ``parametric()`` and ``is_frame``.

    ``is_frame``: True for a frame (``Frame2D``, ``Frame3D``), False for FE matrices
    (``ParametricModel``).  ``parametric(parameters=None)``: the affine form K(p), M(p) on
    the free DOFs with the given candidate parameters (None: the model's default)."""

    is_frame: ClassVar[bool]

    def parametric(self, parameters=None) -> ParametricModel:
        """K(p) = K0 + sum p_j dK_j and M(p) likewise, on the free DOFs."""
