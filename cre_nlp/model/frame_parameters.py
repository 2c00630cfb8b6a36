"""The parameters of a frame's parametric model: elements, groups of elements, model extensions.

``FrameBase.parametric`` (``cre_nlp.model.frame``) assembles the elements' blocks
and hands them here: an element parameter ``(id, type)`` scales its element's
block of that type, a group parameter ``("group", name, type)`` the sum of its
members', and an extension parameter a point mass at a node (``("mass", node)``)
or a spring or hinge the model has (``("spring", node, dof)``, ``("hinge", node,
element[, dof])``).  Plane and space frames alike.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from cre_nlp.errors import InputError
from cre_nlp.hypotheses.kinds import (
    EXTENSIONS,
    GROUP,
    GROUP_TAG,
    HINGE_SPRING,
    POINT_MASS,
    SUPPORT_SPRING,
)

#: factor bounds of a spring parameter relative to its stiffness in the model (softening only)
SPRING_FACTOR_BOUNDS = (1e-9, 1.0)


def frame_parameters(frame, parameters, index: dict, edofs: np.ndarray, springs_by_key: dict, n: int, dk: dict,
                     dm: dict) -> list:
    """The ``Parameter`` of every key of ``parameters`` of ``frame`` (plane or space):
    element ``(id, type)``, group ``("group", name, type)`` or extension keys.  ``dk``,
    ``dm``: per type, the stacked element blocks (n_el, k, k) it scales in K and M, or None;
    ``edofs`` the elements' DOFs, ``n`` the model's."""
    from cre_nlp.model.parametric import Parameter

    eid_pos = {e.id: k for k, e in enumerate(frame.elements)}
    adjacent = {}
    for e in frame.elements:
        for nd in e.nodes:
            adjacent.setdefault(nd, e.id)
    size = edofs.shape[1]
    zero = np.zeros((size, size))
    zero.flags.writeable = False  # shared by the parameters that leave K or M alone
    words = frame.parameter_words
    types = set(frame.element_types)
    params, seen = [], set()
    m_ref = None  # the point masses' reference mass (computed once)
    for item in parameters:
        item = tuple(item)
        if item in seen:
            raise InputError(f"{frame.source}: parameter {item!r} is listed twice")
        seen.add(item)
        if item and item[0] in frame.extension_kinds:
            if m_ref is None:
                m_ref = frame.mass_scale()
            params.append(extension_parameter(frame, item, index, springs_by_key, adjacent, m_ref))
            continue
        if item and item[0] == GROUP_TAG:
            members = frame._element_keys(item, eid_pos, "parameter")
            params.append(group_parameter(frame, item, members, eid_pos, edofs, dk, dm, n))
            continue
        if len(item) == 2 and item[1] in types and item[0] in eid_pos:  # the common case, checked fast
            eid, typ = item
        else:
            eid, typ = frame._check_parameter(item, eid_pos, "parameter")
        k = eid_pos[eid]
        params.append(Parameter(key=(eid, typ), zone=eid, dofs=edofs[k],
                                dK=zero if dk[typ] is None else dk[typ][k],
                                dM=zero if dm[typ] is None else dm[typ][k],
                                bounds=frame.bounds.get((eid, typ)), text=f"element {eid}: {words[typ]}"))
    return params


def group_parameter(frame, key: tuple, members: list, eid_pos: dict, edofs: np.ndarray, dk: dict, dm: dict, n: int):
    """The ``Parameter`` of group ``key = ("group", name, type)``: the sum of its members'
    element parts, as sparse matrices on the free DOFs (``members``: its (element, type) keys)."""
    from cre_nlp.model.parametric import Parameter, coo_from_blocks

    _, name, typ = key
    rows = np.array([eid_pos[eid] for eid, _ in members], dtype=np.int64)
    zero = sp.csc_matrix((n, n))
    dK = zero if dk[typ] is None else coo_from_blocks(edofs[rows], dk[typ][rows], n)
    dM = zero if dm[typ] is None else coo_from_blocks(edofs[rows], dm[typ][rows], n)
    return Parameter(key=key, zone=name, dK_sparse=dK.tocsc(), dM_sparse=dM.tocsc(), kind=GROUP.name,
                     element=tuple(frame.groups[name]), bounds=frame.bounds.get(key),
                     text=f"group {name} ({len(members)} elements): {frame.parameter_words[typ]}")


def extension_parameter(frame, key: tuple, index: dict, springs_by_key: dict, adjacent: dict, m_ref: float):
    """The ``Parameter`` of a model extension of ``frame`` (plane or space): ``("mass", node)``
    on the node's free translations (``m_ref`` kg per unit p), or a spring or hinge the model
    has (``springs_by_key``: key -> (DOFs, block)); a space frame's hinge key names its axis,
    ``("hinge", node, element, dof)``."""
    from cre_nlp.model.parametric import Parameter

    src = frame.source
    kind = EXTENSIONS.get(key[0])
    if kind is POINT_MASS:
        if len(key) != 2 or key[1] not in frame.nodes:
            raise InputError(f"{src}: parameter {key!r}: a point mass needs a known node, e.g. ('mass', 11)")
        nid = key[1]
        dofs = np.array([index[(nid, d)] for d in frame.translations if (nid, d) in index], dtype=np.int64)
        if not len(dofs):
            raise InputError(f"{src}: parameter {key!r}: every translation of node {nid} is fixed")
        return Parameter(key=key, zone=adjacent.get(nid), dofs=dofs, dK=np.zeros((len(dofs), len(dofs))),
                         dM=m_ref * np.eye(len(dofs)), bounds=(1.0, 21.0), kind=POINT_MASS.name, node=nid,
                         scale=m_ref, text=f"point mass at node {nid}")
    if kind is not None and kind.is_spring:
        if key not in springs_by_key:
            hinge = "hinge (node, element, dof)" if frame.dim == 3 else "hinge (node, element)"
            what = "spring (node, dof)" if kind is SUPPORT_SPRING else hinge
            raise InputError(f"{src}: parameter {key!r}: the model has no such {what}")
        dofs, blk = springs_by_key[key]
        nid = key[1]
        k0 = float(abs(blk[0, 0]))
        if kind is SUPPORT_SPRING:
            return Parameter(key=key, zone=adjacent.get(nid), dofs=dofs, dK=blk.copy(), dM=np.zeros_like(blk),
                             bounds=SPRING_FACTOR_BOUNDS, kind=SUPPORT_SPRING.name, node=nid, dof=key[2],
                             scale=k0, rebase=True, text=f"spring at node {nid} {key[2]}")
        eid, d = key[2], (key[3] if len(key) == 4 else "rz")
        about = f" ({d})" if len(key) == 4 else ""
        return Parameter(key=key, zone=eid, dofs=dofs, dK=blk.copy(), dM=np.zeros_like(blk),
                         bounds=SPRING_FACTOR_BOUNDS, kind=HINGE_SPRING.name, node=nid, dof=d,
                         element=eid, scale=k0, rebase=True, text=f"joint of element {eid} at node {nid}{about}")
    choices = ", ".join(frame.extension_kinds)
    raise InputError(f"{src}: unknown parameter kind {key[0]!r}; choose from {choices}")
