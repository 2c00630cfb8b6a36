"""The Model protocol: what the pipeline needs of a model, whatever built it.

A plane frame (``Frame2D``), a space frame (``Frame3D``) and FE matrices from another code
(``ParametricModel``) are all models: each gives its affine parametric form K(p), M(p) and says
whether it is a frame (nodes, supports and joints known, so that supports, hinges and point
masses at nodes can be hypothesised and drawn) or matrices only.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Protocol, runtime_checkable

if TYPE_CHECKING:
    from cre_nlp.model.parametric import ParametricModel


@runtime_checkable
class Model(Protocol):
    """A model the pipeline can update: ``parametric()`` and ``is_frame``."""

    is_frame: ClassVar[bool]

    def parametric(self, parameters=None) -> ParametricModel:
        """K(p) = K0 + sum p_j dK_j and M(p) likewise, on the free DOFs."""
