"""The one interface of the selection stage: a ``Selector`` gives a stage's ``Picks``.

A selector decides which parameters a stage of the staged update frees
(stage 2 of localize -> select -> correct -> decide): from the stage's
localization ``L`` at p (the working model's error map and KKT systems), the
parameters already free ``active`` and the spring nominals ``refs``, it
returns the parameters new in the stage and where the correction starts.
``greedy.GreedySelector`` frees the candidates one at a time by the CRE each
removes alone; ``sparse.SparseSelector`` fits all candidates jointly with an
L1 penalty.  ``cre_nlp.select.selector(name)`` gives either by its name.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Picks:
    """What a selector picked for one stage.

    ``proceed``: the stage corrects something; ``stop``: why not, when the
    selector says so itself (None: the caller words it, e.g. from the noise test).
    """

    scores: tuple  # scored candidates, best first (greedy; empty for sparse)
    picked: tuple  # scoring.Selection records of the parameters new in this stage
    support: tuple  # parameters free in the stage's correction (user's numbering)
    p_start: np.ndarray  # the correction's start (user's numbering)
    refs: dict = field(default_factory=dict)  # spring nominals of the working model
    near_solution: bool = False  # the start is already a refit (sparse): start IPOPT's barrier small
    proceed: bool = True
    stop: str | None = None


@runtime_checkable
class Selector(Protocol):
    """Chooses the parameters a stage frees.  ``loc``: the stage's localizer (its model
    ``pm``, ``test``, ``settings``, and ``working``, ``localize`` and ``score`` of a working
    model); ``need``: the least share of the CRE a pick must remove; ``eps_tol``: the
    stage's target eps; ``gate`` / ``fit``: the noise test of a candidate and its
    maximum-likelihood fit (rule "level"), or None; ``say``: progress lines."""

    name: str

    def pick(self, loc, L, p: np.ndarray, active: tuple, refs: dict, *, need: float, eps_tol: float,
             gate: Callable | None = None, fit: Callable | None = None,
             say: Callable[[str], None] | None = None) -> Picks:
        ...
