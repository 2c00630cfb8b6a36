"""Formulations of the correction stage, one module each, one interface, one registry.

    from formulations import get, names
    names()                       # ('cre_joint', 'cre_reduced', 'cre_eliminated', 'eigensensitivity')
    f = get("cre_eliminated")     # a fresh Formulation object (keyword options go to its constructor)
    c = f.correct(pm, test, active, p, r, bounds, L=L)
    c.p_active, c.stats.iterations, c.stats.seconds, c.objective

Every formulation corrects the parameters ``active`` (indices into
``pm.parameters``) of a ``ParametricModel`` from a ``TestData``, starting at
the full parameter vector ``p`` (the others stay fixed there), within the
factor bounds ``bounds`` (``(len(active), 2)``, factors 1 + p).  ``L`` is the
stage's ``Localization`` at ``p`` (its K_r and normalised shapes); a
formulation that needs it computes it when not given.  It returns a
``Correction``.

* ``cre_joint``: the full-field joint NLP over (u_i, v_i, p) (CasADi/IPOPT).
* ``cre_reduced``: the same NLP with u_i = T a_i, v_i = T b_i in a reduced
  basis T (modes + static residual vectors), so its size does not grow with
  the model; the stages also localize and screen in that basis
  (``cre_nlp.localize.reduced``).
* ``cre_eliminated``: the paper's route, u and v eliminated in closed form
  (eq. 15) and p updated by a gradient method (adjoint gradient).
* ``eigensensitivity``: classical inverse eigensensitivity (frequencies and
  paired mode shapes, Tikhonov regularization, re-pairing each iteration).

``resolve`` is the one door: None (the default, ``cre_joint``), a name or a
formulation object gives the object that corrects every stage of
``cre_nlp.update(model, test, formulation=...)`` and every refit of
``cre_nlp.pipeline.diagnose``.  A formulation that localizes in its own basis sets
``own_localization = True`` and provides that basis as ``basis``, a
localization back-end (``cre_nlp.localize.reduced.ReducedBasis``): the stages'
``localize(..., basis=...)`` and ``cre_nlp.select.scoring.score_in_basis`` use it.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

#: the formulation used when none is named
DEFAULT = "cre_joint"

#: name -> module; each module defines ``Formulation`` (the class) and ``NAME``
REGISTRY = {
    "cre_joint": "formulations.cre_joint",
    "cre_reduced": "formulations.cre_reduced",
    "cre_eliminated": "formulations.cre_eliminated",
    "eigensensitivity": "formulations.eigensensitivity",
}


@dataclass(frozen=True)
class Stats:
    """What a correction cost and how it ended (IPOPT's names where it applies)."""

    status: str
    success: bool
    iterations: int
    seconds: float
    build_seconds: float = 0.0
    objective: float = float("nan")

    @property
    def hint(self):
        """What to check if the correction failed (``failure_hint``), or None."""
        return None if self.success else failure_hint(self.status)

    def to_dict(self):
        return {"status": self.status, "success": self.success, "iterations": self.iterations,
                "seconds": round(self.seconds, 4), "build_seconds": round(self.build_seconds, 4),
                "objective": self.objective}


#: what to check when a correction ends with one of these statuses (IPOPT's names)
HINTS = {
    "Invalid_Number_Detected": "non-finite values in the model or data: check the input's magnitudes",
    "Maximum_Iterations_Exceeded": ("too many modes for the data, or a poorly scaled model: try fewer modes or "
                                    "--ipopt max_iter=..."),
    "Maximum_CpuTime_Exceeded": "the solve ran out of time: try fewer modes or --ipopt max_cpu_time=...",
    "Restoration_Failed": "check the parameter bounds",
    "Infeasible_Problem_Detected": "check the parameter bounds",
    "Diverging_Iterates": "a poorly scaled model, or parameters running to their bounds: check the parameter bounds",
    "Not_Enough_Degrees_Of_Freedom": "more constraints than unknowns: try fewer modes",
}
#: the hint of a status not in HINTS (the other formulations' own statuses among them)
DEFAULT_HINT = "the correction did not converge: try fewer modes, other parameter bounds or --ipopt options"


def failure_hint(status):
    """What to check after a correction that ended with ``status``."""
    return HINTS.get(str(status), DEFAULT_HINT)


@dataclass(frozen=True)
class Correction:
    """Result of one correction: the active parameters' new values (p, factor - 1)."""

    p_active: np.ndarray
    stats: Stats
    objective: float
    equilibrium_residual: float = float("nan")
    orthogonality_residual: float = float("nan")
    info: dict = field(default_factory=dict)

    def within(self, bounds):
        """``p_active`` kept inside the factor ``bounds`` (n_active, 2) the correction was given:
        a solver's bound tolerance (IPOPT relaxes bounds by 1e-8) can leave a value a
        round-off outside, e.g. a point mass a hair below 0 kg."""
        b = np.asarray(bounds, float).reshape(-1, 2)
        return np.clip(np.asarray(self.p_active, float), b[:, 0] - 1.0, b[:, 1] - 1.0)


@runtime_checkable
class Formulation(Protocol):
    """The common interface.  ``L``: the stage's localization (its norm G, shapes
    and sensors; a formulation relocalizes at p for its start when L is at other
    parameters); ``scale``: the stage's E^2, the objective's scale (default
    L.objective); ``near_solution``: the start is already a refit of the stage
    (sparse selection), so the solver may start close to its optimum.
    With ``own_localization`` True, also ``basis``: the reduced-basis back-end of
    the stages' localization and scores (``cre_nlp.localize.reduced.ReducedBasis``)."""

    name: str
    own_localization: bool

    def correct(self, pm, test, active, p, r, bounds, *, L=None, ipopt_options=None, near_solution=False,
                scale=None):
        ...


class Base:
    """What every formulation shares: a name and no localization of its own."""

    name = "base"
    own_localization = False


def names():
    """Registered formulation names."""
    return tuple(REGISTRY)


def get(name, **options):
    """A new instance of the formulation registered as ``name``."""
    if name not in REGISTRY:
        from cre_nlp.errors import InputError

        raise InputError(f"unknown formulation {name!r}; choose from {', '.join(REGISTRY)}")
    return importlib.import_module(REGISTRY[name]).Formulation(**options)


def resolve(formulation=None):
    """The formulation object for None (``DEFAULT``), a registered name or an object."""
    if formulation is None:
        return get(DEFAULT)
    if isinstance(formulation, str):
        return get(formulation)
    if isinstance(formulation, Formulation):
        return formulation
    from cre_nlp.errors import InputError

    raise InputError(f"formulation must be None, a name ({', '.join(REGISTRY)}) or an object with "
                     f"name, own_localization and correct(), got {type(formulation).__name__}")


def stage_localization(pm, test, p, r, L=None, weighting="auto"):
    """The stage's localization at p (given, or computed full-field)."""
    if L is not None:
        return L
    from cre_nlp.localize.error_map import localize

    return localize(pm, test, r=r, p=p, weighting=weighting)


def with_values(p, active, values):
    out = np.array(p, float, copy=True)
    out[list(active)] = values
    return out
