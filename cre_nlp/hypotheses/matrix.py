"""Model-form hypotheses of a matrix model: point masses and springs to ground.

A matrix model (``ParametricModel`` read from FE matrices, ``cre_nlp.io.matrices``)
has no elements or supports to extend; what ``diagnose`` can add to it are
terms at the nodes its DOF map names (rows ``(node, dof)``, dof in ``ux uy uz rx
ry rz``):

* a point mass at a node, dM = m_ref I on its ux, uy, uz rows, value m_ref p kg;
* a spring to ground on a DOF, dK = k_ref on its diagonal, value k_ref p.

``matrix_hypotheses`` adds them as parameters; the model's own substructure
factors are its "element" hypotheses.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.model.frame3d import DOF_NAMES_3D, TRANSLATIONS_3D
from cre_nlp.model.parametric import Parameter, ParametricModel

__all__ = ["GROUND_SPRING_BOUNDS", "GROUND_SPRING_FRACTION", "MATRIX_KINDS", "POINT_MASS_BOUNDS",
           "POINT_MASS_FRACTION", "matrix_hypotheses"]

#: point-mass hypotheses: reference mass m_ref = this fraction of the model's total mass,
#: value m_ref p kg with p in [0, 20] (factor bounds 1 ... 21)
POINT_MASS_FRACTION = 0.05
POINT_MASS_BOUNDS = (1.0, 21.0)
#: spring-to-ground hypotheses: k_ref = this fraction of the DOF's diagonal entry of K0,
#: value k_ref p with p in [0, 1000] (up to 10 x the diagonal entry)
GROUND_SPRING_FRACTION = 1e-2
GROUND_SPRING_BOUNDS = (1.0, 1.0 + 1e3)
#: the hypothesis kinds of a matrix model ("element": the model's own substructure factors)
MATRIX_KINDS = ("element", "point_mass", "ground_spring")


def matrix_hypotheses(pm: ParametricModel, kinds: tuple = MATRIX_KINDS, nodes: list | None = None) -> tuple:
    """``(extended_pm, candidate_keys)``: ``pm`` with the model-form hypotheses of a
    matrix model added as parameters, and the keys ``diagnose`` screens.

    ``kinds``: "element" (the model's own parameters, its substructure factors),
    "point_mass" (a point mass at a node: dM = m_ref I on its ux, uy, uz rows,
    m_ref = ``POINT_MASS_FRACTION`` of the model's total mass, the sum of M0's
    translational diagonal over the number of translation directions present)
    and "ground_spring" (a spring to ground on a DOF: dK = k_ref on its diagonal,
    k_ref = ``GROUND_SPRING_FRACTION`` of K0's entry there; nominal 0).  Only
    rows mapped to a node (dof in ux ... rz) get hypotheses: a ``"numbered"``
    model's candidates are its substructures only.  ``nodes``: restrict the
    hypotheses to these nodes.  A hypothesis's zone is the zone with the most
    stiffness on its DOFs' diagonal."""
    kinds = tuple(kinds)
    for k in kinds:
        if k not in MATRIX_KINDS:
            raise InputError(f"{pm.source}: unknown hypothesis kind {k!r} for a matrix model; "
                             f"choose from {', '.join(MATRIX_KINDS)}")
    n = pm.n_dofs
    rows_of = {}  # node -> {dof: row}
    for i, lab in enumerate(pm.dof_labels):
        if len(lab) == 2 and lab[1] in DOF_NAMES_3D:
            rows_of.setdefault(lab[0], {})[lab[1]] = i
    if nodes is not None:
        nodes = list(nodes)
        for nd in nodes:
            if nd not in rows_of:
                raise InputError(f"{pm.source}: node {nd!r} is not a node of the model's DOF map; "
                                 f"known: {_listed(sorted(rows_of, key=str))}")
        rows_of = {nd: rows_of[nd] for nd in nodes}

    # zone stiffness on every DOF's diagonal: (n_zones, n)
    zt = pm.zones.trip
    diag = zt.rows == zt.cols
    zdiag = np.zeros((len(pm.zones.names), n))
    np.add.at(zdiag, (zt.owner[diag], zt.rows[diag]), zt.vals[diag])

    def zone_at(rows):
        s = zdiag[:, rows].sum(axis=1) if len(pm.zones.names) else np.zeros(0)
        return pm.zones.names[int(np.argmax(s))] if len(s) and s.max() > 0 else None

    existing = {par.key for par in pm.parameters}
    new = []
    if "point_mass" in kinds:
        trans = [i for i, lab in enumerate(pm.dof_labels) if len(lab) == 2 and lab[1] in TRANSLATIONS_3D]
        n_dirs = len({pm.dof_labels[i][1] for i in trans})
        m_total = float(pm.M0.diagonal()[trans].sum()) / n_dirs if n_dirs else 0.0
        m_ref = POINT_MASS_FRACTION * m_total
        if m_ref > 0:
            for nd, dofs in rows_of.items():
                rows = [dofs[d] for d in TRANSLATIONS_3D if d in dofs]
                if not rows or ("mass", nd) in existing:
                    continue
                k = len(rows)
                new.append(Parameter(key=("mass", nd), kind="point_mass", zone=zone_at(list(dofs.values())),
                                     dofs=np.array(rows, dtype=np.int64), dK=np.zeros((k, k)),
                                     dM=m_ref * np.eye(k), bounds=POINT_MASS_BOUNDS, node=nd, scale=m_ref,
                                     text=f"point mass at node {nd}"))
    if "ground_spring" in kinds:
        kd = pm.K0.diagonal()
        for nd, dofs in rows_of.items():
            for d in DOF_NAMES_3D:
                i = dofs.get(d)
                if i is None or not kd[i] > 0 or ("ground", nd, d) in existing:
                    continue
                k_ref = GROUND_SPRING_FRACTION * float(kd[i])
                new.append(Parameter(key=("ground", nd, d), kind="ground_spring", zone=zone_at([i]),
                                     dofs=np.array([i], dtype=np.int64), dK=np.array([[k_ref]]),
                                     dM=np.zeros((1, 1)), bounds=GROUND_SPRING_BOUNDS, node=nd, dof=d,
                                     scale=k_ref, text=f"spring to ground at node {nd} {d}"))
    extended = replace(pm, parameters=tuple(pm.parameters) + tuple(new), _cache={})
    keys = ([par.key for par in pm.parameters] if "element" in kinds else []) + [par.key for par in new]
    return extended, keys


def _listed(names, limit=30):
    """Up to ``limit`` names, comma-separated, with the count of the rest."""
    names = [str(n) for n in names]
    if not names:
        return "(none)"
    return ", ".join(names[:limit]) + (f", ... ({len(names)} in all)" if len(names) > limit else "")
