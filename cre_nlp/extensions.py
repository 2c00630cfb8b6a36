"""Model-form hypotheses: terms the user's model does not have.

A hypothesis that the model's own parameters cannot express is a model-form
error.  Three kinds of extension are declared here as ordinary parameters of
the affine form K(p) = K0 + sum p_j dK_j, M(p) = M0 + sum p_j dM_j, so they go
into the same localization, screening and joint CasADi NLP as the element
parameters:

* point mass at a node (``("mass", node)``): dM = m_ref I on ux, uy; its
  nominal value is 0 kg, value = m_ref p (m_ref = 5 % of the structure's mass);
* support spring (``("spring", node, dof)``): the support's DOF is released and
  held by a spring of stiffness ``RIGID`` times the DOF's own diagonal
  stiffness -- rigid to within ~1e-7 in frequency -- whose factor may drop
  by up to nine decades (softening only);
* hinge spring (``("hinge", node, element)``): the element's end rotation at an
  internal node becomes its own DOF, joined to the node by a rotational spring,
  nominally as stiff as above (a flexible joint).

Candidates are generated automatically (every free node, every supported DOF,
every joint); the localizer's map and the screening narrow them.
"""
from __future__ import annotations

import numpy as np

from .errors import InputError
from .hypotheses import (
    ELEMENT,
    HINGE_SPRING,
    KINDS,
    POINT_MASS,
    SUPPORT_SPRING,
    FrameEdits,
    kind,
)

#: "rigid" = this many times the DOF's own diagonal stiffness (frequencies within
#: ~5e-8 of the rigid model on the cantilever; 1e8 already hits round-off)
RIGID = 1e6


def _diag_stiffness(frame):
    """Diagonal stiffness of every (node, dof) from the elements alone, supports released."""
    free = frame.with_supports({})
    index, _ = free.dof_map()
    ka, kb, _ = free.element_parts()
    edofs = free.element_dofs(index)
    d = np.zeros(len(index))
    diag = np.einsum("eii->ei", ka + kb)
    np.add.at(d, edofs.reshape(-1), diag.reshape(-1))
    return {lab: d[i] for lab, i in index.items()}


def extend(frame, kinds=KINDS, element_types=("I", "A"), nodes=None, rigid=RIGID):
    """The model with every model-form candidate in place, and the candidate keys.

    Returns ``(extended_frame, candidates)``: supported DOFs are released and
    held by stiff springs, internal joints get stiff hinge springs; the
    extended model's modes equal the original's to ~1e-7.  ``kinds``: which
    hypotheses to generate; ``nodes``: restrict point masses, supports and
    joints to these nodes (default all).
    """
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise InputError(f"{frame.source}: unknown hypothesis kind {unknown[0]!r}; choose from {', '.join(KINDS)}")
    sel = set(frame.nodes) if nodes is None else set(nodes)
    missing = sel - set(frame.nodes)
    if missing:
        raise InputError(f"{frame.source}: hypotheses at unknown node {min(missing)}")
    chosen = {kind(k) for k in kinds}
    cands = []
    if ELEMENT in chosen:
        cands += [(e.id, t) for e in frame.elements for t in element_types]
    ext = frame
    kd = _diag_stiffness(frame)
    if SUPPORT_SPRING in chosen:
        supports = {n: tuple(d) for n, d in frame.supports.items()}
        springs = []
        for nid, dofs in frame.supports.items():
            if nid not in sel:
                continue
            keep = []
            for d in dofs:
                if kd.get((nid, d), 0.0) > 0:
                    springs.append((nid, d, rigid * kd[(nid, d)]))
                    cands.append((SUPPORT_SPRING.tag, nid, d))
                else:
                    keep.append(d)
            supports[nid] = tuple(keep)
        ext = ext.with_supports({n: d for n, d in supports.items() if d}).with_springs(springs)
    if HINGE_SPRING in chosen:
        hinges = []
        by_node = {}
        for e in frame.elements:
            for nd in e.nodes:
                by_node.setdefault(nd, []).append(e)
        existing = {(n, e) for n, e, _ in frame.hinges}
        for nid, els in by_node.items():
            if nid not in sel or len(els) < 2 or "rz" in frame.supports.get(nid, ()):
                continue
            # every element's connection but the first (which keeps the node's rotation
            # stiff): one candidate at a two-element joint
            for e in els[1:]:
                if (nid, e.id) in existing:
                    continue
                _, kb, _ = frame_parts_of(frame, e)
                end = 2 if e.nodes[0] == nid else 5
                hinges.append((nid, e.id, rigid * float(kb[end, end])))
                cands.append((HINGE_SPRING.tag, nid, e.id))
        ext = ext.with_hinges(hinges)
    if POINT_MASS in chosen:
        for nid in frame.nodes:
            if nid in sel and not {"ux", "uy"} <= set(frame.supports.get(nid, ())):
                cands.append((POINT_MASS.tag, nid))
    return ext, cands


def frame_parts_of(frame, element):
    """(k_axial, k_bending, m) of one element, global axes."""
    from .fe import frame_element_parts

    (x1, y1), (x2, y2) = frame.nodes[element.nodes[0]], frame.nodes[element.nodes[1]]
    L = float(np.hypot(x2 - x1, y2 - y1))
    return frame_element_parts(element.E, element.A, element.I, element.rho, L, (x2 - x1) / L, (y2 - y1) / L,
                               mass=frame.mass, rotary=frame.rotary_inertia)


def hypothesis_model(frame, kinds=KINDS, element_types=("I", "A"), nodes=None):
    """ParametricModel of the extended frame with every candidate of ``kinds``."""
    ext, cands = extend(frame, kinds, element_types, nodes)
    return ext.parametric(cands)


def apply(frame, pm, p, keep=None):
    """The user's frame with the update's values written in (what ``save_model`` writes).

    ``pm``, ``p``: the (extended) parametric model and its parameters;
    ``keep``: parameter indices to carry over (default: every nonzero one).
    Element factors multiply E, A, I or rho; point masses add; a support
    spring replaces its rigid support; a hinge spring makes the joint
    flexible.  Extensions left at their nominal stay rigid (the original model).
    """
    keep = [int(j) for j in np.flatnonzero(p)] if keep is None else [int(j) for j in keep]
    ed = FrameEdits()
    for j in keep:
        par = pm.parameters[j]
        par.hyp.write(par, par.value(p[j]), ed)
    out = frame.with_factors(ed.factors) if ed.factors else frame
    if ed.masses:
        out = out.with_point_masses(ed.masses)
    if ed.release:
        sup = {n: tuple(d for d in dofs if d not in ed.release.get(n, ())) for n, dofs in out.supports.items()}
        out = out.with_supports({n: d for n, d in sup.items() if d}).with_springs(ed.springs)
    if ed.hinges:
        out = out.with_hinges(ed.hinges)
    return out
