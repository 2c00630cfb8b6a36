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

``Extension`` (built once by ``extension``) holds the user's model, the
extended one, its parametric model with the candidates and ``apply``, which
writes an update's values into the user's frame.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.hypotheses.kinds import (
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


def extend(frame, kinds=KINDS, element_types=None, nodes=None, rigid=RIGID):
    """The model with every model-form candidate in place, and the candidate keys.

    ``frame``: a ``Frame2D`` or a ``Frame3D``.  Returns ``(extended_frame,
    candidates)``: supported DOFs are released and held by stiff springs,
    internal joints get stiff hinge springs (a space frame's about each of
    the global axes rx, ry, rz); the extended model's modes equal the
    original's to ~1e-7.  ``kinds``: which hypotheses to generate;
    ``element_types``: the element parameter types (default I and A, or A,
    Iy, Iz, J for a space frame); ``nodes``: restrict point masses, supports
    and joints to these nodes (default all).
    """
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise InputError(f"{frame.source}: unknown hypothesis kind {unknown[0]!r}; choose from {', '.join(KINDS)}")
    sel = set(frame.nodes) if nodes is None else set(nodes)
    missing = sel - set(frame.nodes)
    if missing:
        raise InputError(f"{frame.source}: hypotheses at unknown node {min(missing)}")
    if element_types is None:
        element_types = DEFAULT_ELEMENT_TYPES[frame.dim]
    chosen = {kind(k) for k in kinds}
    cands = []
    if ELEMENT in chosen:
        cands += [(e.id, t) for e in frame.elements for t in element_types]
    ext = frame
    if SUPPORT_SPRING in chosen:
        kd = frame.diagonal_stiffness()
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
        ext, keys = _with_joint_candidates(frame, ext, sel, rigid)
        cands += keys
    if POINT_MASS in chosen:
        for nid in frame.nodes:
            if nid in sel and not set(frame.translations) <= set(frame.supports.get(nid, ())):
                cands.append((POINT_MASS.tag, nid))
    return ext, cands


#: element parameter types of the hypotheses, by the frame's dimension
DEFAULT_ELEMENT_TYPES = {2: ("I", "A"), 3: ("A", "Iy", "Iz", "J")}


def _with_joint_candidates(frame, ext, sel, rigid):
    """``ext`` with a stiff hinge spring at every joint connection but the first element's
    (which keeps the node's rotation stiff: one candidate at a two-element joint), about each
    rotation axis the node has free; and their keys.  A plane frame's key is ``("hinge",
    node, element)``, a space frame's ``("hinge", node, element, dof)``."""
    by_node = {}
    for e in frame.elements:
        for nd in e.nodes:
            by_node.setdefault(nd, []).append(e)
    space = frame.dim == 3
    existing = {tuple(h[:3]) if space else tuple(h[:2]) for h in frame.hinges}
    hinges, keys = [], []
    for nid, els in by_node.items():
        if nid not in sel or len(els) < 2:
            continue
        for dof in frame.rotations:
            if dof in frame.supports.get(nid, ()):
                continue
            for e in els[1:]:
                key = (nid, e.id, dof) if space else (nid, e.id)
                if key in existing:
                    continue
                k = rigid * float(frame.hinge_stiffness(nid, e.id, dof))
                if not k > 0:
                    continue
                hinges.append((*key, k))
                keys.append((HINGE_SPRING.tag, *key))
    return ext.with_hinges(hinges), keys


def hypothesis_model(frame, kinds=KINDS, element_types=None, nodes=None):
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


@dataclass(frozen=True)
class Extension:
    """The user's model with its hypotheses in place (``extension``).

    ``model``: the user's model (a frame, or FE matrices as a ParametricModel); ``extended``:
    the extended frame (None for matrices); ``pm``: the ParametricModel of the extension whose
    parameters are the candidates ``candidates``."""

    model: object
    extended: object
    pm: object
    candidates: tuple

    @property
    def is_frame(self) -> bool:
        """Whether the user's model is a frame (its corrections can be written into it)."""
        return bool(self.model.is_frame)

    def nominal(self):
        """The ParametricModel of the user's model itself (no candidate)."""
        return self.model.parametric() if self.is_frame else self.model

    def apply(self, p, keep=None):
        """The user's frame with the values ``p`` of ``pm``'s parameters ``keep`` written in
        (``apply``); None for FE matrices (their corrections stay in the parametric model)."""
        return apply(self.model, self.pm, p, keep) if self.is_frame else None


def extension(model, kinds=KINDS, element_types=None) -> Extension:
    """The ``Extension`` of ``model`` with the hypotheses of ``kinds``: a frame's by ``extend``
    (``element_types``: its element parameter types), FE matrices' by
    ``hypotheses.matrix.matrix_hypotheses`` (substructure factors, point masses and springs to
    ground at mapped nodes)."""
    if model.is_frame:
        ext, cands = extend(model, kinds=kinds, element_types=element_types)
        return Extension(model, ext, ext.parametric(cands), tuple(cands))
    from cre_nlp.hypotheses.matrix import matrix_hypotheses

    ext_pm, cands = matrix_hypotheses(model, kinds=kinds)
    keep_keys = set(cands)
    pm = replace(ext_pm, parameters=tuple(par for par in ext_pm.parameters if par.key in keep_keys), _cache={})
    return Extension(model, None, pm, tuple(cands))
