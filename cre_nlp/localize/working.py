"""The working model: what the data are compared with at a stage.

A model with spring extensions (``cre_nlp.hypotheses.frame``: released supports and
joints held by springs whose nominal is rigid) is badly conditioned if those
stiff springs are kept.  The working model of a stage therefore

* ties every spring extension that is not free in the stage exactly rigid
  (``ParametricModel.tied``: the DOF is fixed again, the joint's end rotation
  merged with the node's), and
* moves the nominal of every free spring to a reference factor ``refs[j]``
  (``ParametricModel.rebased``), so that its parameter is O(1) in the NLP:
  springs span decades.

The user's model ``pm`` and its parameter vector p never change; the working
model converts: ``w.p(p)`` gives its parameters, ``w.full(q, p)`` brings them
back.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Working:
    """``model``: the working ParametricModel; ``keep_p`` / ``keep_d``: its
    parameters / DOFs in ``pm``'s numbering; ``rigid``: the tied springs;
    ``ref``: per working parameter, the factor its nominal was moved to (1 if not)."""

    model: object
    keep_p: np.ndarray
    keep_d: np.ndarray
    rigid: tuple
    ref: np.ndarray

    def p(self, p):
        """The working model's parameters for ``pm``'s p."""
        return (1.0 + np.asarray(p, float)[self.keep_p]) / self.ref - 1.0

    def full(self, q, p):
        """``pm``'s parameters: ``p`` with the working model's ``q`` written in."""
        out = np.array(p, float, copy=True)
        out[self.keep_p] = (1.0 + np.asarray(q, float)) * self.ref - 1.0
        return out

    def index(self, j):
        """The working model's index of ``pm``'s parameter j."""
        return int(np.searchsorted(self.keep_p, j))

    def indices(self, js):
        return [self.index(j) for j in js]

    def bounds(self, default):
        """(n_working_params, 2) factor bounds of the working model's parameters."""
        return self.model.factor_bounds(default)

    @property
    def is_plain(self):
        return not self.rigid and not np.any(self.ref != 1.0)


def springs(pm):
    """Indices of the spring extensions of ``pm``."""
    return pm.memo("spring_extensions", lambda: tuple(j for j, par in enumerate(pm.parameters) if par.hyp.is_spring))


def working(pm, active=(), refs=None):
    """The working model with the springs in ``active`` free (nominal at ``refs[j]``,
    default 1) and every other spring tied rigid."""
    act = {int(j) for j in active}
    refs = {int(j): float(f) for j, f in (refs or {}).items() if int(j) in act and f != 1.0}
    rigid = tuple(j for j in springs(pm) if j not in act)
    key = ("working", rigid, tuple(sorted(refs.items())))

    def make():
        model, keep_p, keep_d = pm.tied(rigid)
        ref = np.ones(len(keep_p))
        if refs:
            pos = {int(j): k for k, j in enumerate(keep_p)}
            q = np.zeros(len(keep_p))
            for j, f in refs.items():
                q[pos[j]] = f - 1.0
            model, _ = model.rebased(q, [pos[j] for j in refs])
            for j, f in refs.items():
                ref[pos[j]] = f
        return Working(model, keep_p, keep_d, rigid, ref)

    return pm.memo(key, make)
