"""Moving and tying the nominal of spring extensions of a parametric model.

A spring to ground or a hinge spring hypothesised at a rigid nominal (its
factor bounded above by 1) spans decades: ``rebased`` moves a parameter's
nominal to a value found (the model's K(p), M(p) unchanged, p_j back to 0), and
``tied`` makes the springs still rigid exactly rigid (a support spring's DOF
fixed again, a hinge's element-end rotation tied to the node's), which keeps the
joint NLP well conditioned.  ``ParametricModel.rebased``, ``.rigid_extensions``,
``.tie_map`` and ``.tied`` call these.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp


def rebased(pm, p, indices) -> tuple:
    """Move the nominal of parameters ``indices`` to their values in ``p``.

    Returns (model, p') with the same K(p), M(p): K0 gains p_j dK_j, the
    parameter's dK_j, scale and bounds are multiplied by its factor 1 + p_j,
    and p'_j = 0.  Used for springs, whose stiffness spans decades."""
    p = pm._p(p).copy()
    indices = [int(j) for j in indices if p[j] != 0.0]
    if not indices:
        return pm, p
    w = np.zeros(pm.n_params)
    w[indices] = p[indices]
    K0 = (pm.K0 + pm._weighted("K", w)).tocsc()
    M0 = (pm.M0 + pm._weighted("M", w)).tocsc()
    params = list(pm.parameters)
    for j in indices:
        params[j] = params[j].rebased(p[j])
        p[j] = 0.0
    new = replace(pm, K0=K0, M0=M0, parameters=tuple(params), _cache={})
    return new, p


def rigid_extensions(pm, exclude=()) -> list:
    """Indices of spring extensions still at their rigid nominal (not rebased), not in ``exclude``."""
    ex = {int(j) for j in exclude}
    return [j for j, par in enumerate(pm.parameters)
            if j not in ex and par.hyp.is_spring
            and par.bounds is not None and par.bounds[1] <= 1.0]


def tie_map(pm, rigid) -> tuple:
    """(mapping, keep_dofs) of tying the spring extensions ``rigid`` (see ``tied``):
    ``mapping[i]`` is the tied model's DOF of this model's DOF i (-1: removed)."""
    n = pm.n_dofs
    target = np.arange(n)  # DOF -> DOF it is merged into (-1: removed)
    for j in rigid:
        par = pm.parameters[j]
        par.hyp.tie(par, target)
    # resolve chains (b -> a where a is itself merged or removed)
    for _ in range(n):
        nxt = np.where(target >= 0, target[np.maximum(target, 0)], -1)
        if np.array_equal(nxt, target):
            break
        target = nxt
    keep_dofs = np.flatnonzero(target == np.arange(n))
    new_index = np.full(n, -1, dtype=np.int64)
    new_index[keep_dofs] = np.arange(len(keep_dofs))
    return np.where(target >= 0, new_index[np.maximum(target, 0)], -1), keep_dofs


def tied(pm, rigid) -> tuple:
    """This model with the rigid spring extensions ``rigid`` made exactly rigid.

    A support spring's DOF is removed (fixed again); a hinge's element-end
    rotation is tied to the node's rotation.  The stiff nominal springs
    then vanish from K (their energy is zero on the tied DOFs), which keeps
    the joint NLP well conditioned.  Returns ``(model, keep_params,
    keep_dofs)``: the new model's parameter j is this model's
    ``keep_params[j]``; its DOF i was DOF ``keep_dofs[i]`` here
    (``tie_map`` gives the whole DOF map).
    """
    rigid = sorted({int(j) for j in rigid})
    if not rigid:
        return pm, np.arange(pm.n_params), np.arange(pm.n_dofs)
    n = pm.n_dofs
    mapping, keep_dofs = tie_map(pm, rigid)
    m = len(keep_dofs)
    rows = np.flatnonzero(mapping >= 0)
    T = sp.csc_matrix((np.ones(len(rows)), (rows, mapping[rows])), shape=(n, m))

    drop = set(rigid)
    params = []
    for j, par in enumerate(pm.parameters):
        if j in drop:
            continue
        if par.dofs is not None:
            params.append(replace(par, dofs=mapping[par.dofs]))
        else:
            params.append(replace(par, dK_sparse=None if par.dK_sparse is None else (T.T @ par.dK_sparse @ T).tocsc(),
                                  dM_sparse=None if par.dM_sparse is None else (T.T @ par.dM_sparse @ T).tocsc()))
    # remove the rigid springs' own stiffness before tying (their energy is zero once tied)
    w = np.zeros(pm.n_params)
    w[rigid] = 1.0
    K0 = (T.T @ (pm.K0 - pm._weighted("K", w)) @ T).tocsc()
    M0 = (T.T @ pm.M0 @ T).tocsc()
    K0.eliminate_zeros()
    zones = pm.zones.remapped(mapping)
    labels = tuple(pm.dof_labels[i] for i in keep_dofs)
    coords = None if pm.dof_coords is None else pm.dof_coords[keep_dofs]
    keep_params = np.array([j for j in range(pm.n_params) if j not in drop], dtype=np.int64)
    new = replace(pm, K0=K0, M0=M0, parameters=tuple(params), zones=zones, dof_labels=labels,
                  dof_coords=coords, frame=None, _cache={})
    return new, keep_params, keep_dofs
