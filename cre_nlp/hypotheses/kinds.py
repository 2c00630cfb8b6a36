"""The kinds of parameter and hypothesis, one small type each.

Every parameter j of K(p) = K0 + sum_j p_j dK_j, M(p) = M0 + sum_j p_j dM_j
is of one kind:

* ``ELEMENT``: factor 1 + p_j on an element's I, A, E or rho (key
  ``(element, type)``);
* ``GROUP``: factor 1 + p_j on one property type of a named group of
  elements (key ``("group", name, type)``);
* ``SUBSTRUCTURE``: factor 1 + p_j on a named stiffness or mass matrix
  (``ParametricModel.from_matrices``);
* ``POINT_MASS``: m = scale p_j kg at a node (nominal 0 kg; key ``("mass", node)``);
* ``SUPPORT_SPRING``: k = scale (1 + p_j) N/m or N m/rad holding a released
  support DOF (key ``("spring", node, dof)``);
* ``HINGE_SPRING``: k = scale (1 + p_j) N m/rad joining an element's end
  rotation to its node (key ``("hinge", node, element)``).

The last three are model extensions (``cre_nlp.hypotheses.frame``): terms the user's
model does not have.  A kind knows the parameter's physical value and unit,
its description in reports and words, and how it is written into a frame
model.  ``Parameter.kind`` holds the kind's ``name`` (the string of files and
JSON); ``kind(name)`` gives the kind, ``kind_of(par)`` a parameter's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from cre_nlp.errors import InputError

#: element property types an element factor may act on: plane frames, space frames
ELEMENT_TYPES = ("I", "A", "E", "rho")
ELEMENT_TYPES_3D = ("A", "Iy", "Iz", "J", "E", "rho")
#: tag of a group parameter's key ``("group", name, type)``
GROUP_TAG = "group"


@dataclass
class FrameEdits:
    """What an update writes into a frame model, gathered parameter by parameter.

    ``factors``: {(element, type): factor}; ``masses``: {node: kg};
    ``springs``: [(node, dof, k)]; ``hinges``: [(node, element, k)];
    ``release``: {node: dofs} supports released onto their springs.
    """

    factors: dict = field(default_factory=dict)
    masses: dict = field(default_factory=dict)
    springs: list = field(default_factory=list)
    hinges: list = field(default_factory=list)
    release: dict = field(default_factory=dict)


class Kind:
    """A kind of parameter (one instance per class: ``ELEMENT``, ``POINT_MASS``, ...)."""

    __slots__ = ()
    #: the string of files, JSON and ``Parameter.kind``
    name = None
    #: a factor 1 + p on the model's own matrices (element, substructure)
    is_factor = False
    #: a term the user's model does not have (point mass, springs)
    is_extension = False
    #: a spring: nominally rigid, may be tied rigid or rebased
    is_spring = False
    #: its values span decades (springs): an L1 weight on its factor means nothing
    spans_decades = False
    #: first item of an extension's key, e.g. ``("mass", 11)``
    tag = None

    def __new__(cls):
        if "_one" not in cls.__dict__:
            cls._one = super().__new__(cls)
        return cls._one

    def __repr__(self):
        return f"<kind {self.name}>"

    def unit(self, par):
        """Unit of ``value``: "x" (a factor), "kg", "N/m" or "N m/rad"."""
        return "x"

    def value(self, par, p):
        """The physical value at p: the factor 1 + p."""
        return 1.0 + float(p)

    def describe(self, par):
        """Kind and location as a dict, e.g. ``{"kind": "point_mass", "node": 11}``."""
        raise NotImplementedError

    def label(self, d):
        """Short name from a ``describe`` dict, e.g. "point mass at node 11"."""
        raise NotImplementedError

    def sentence(self, par, p, std=None):
        """The finding in words, e.g. "a mass of 0.120 kg is missing at node 11"."""
        unit = self.unit(par)
        unit = "" if unit == "x" else " " + unit
        pm_ = "" if std is None or not math.isfinite(std) else f" (std {std:.2g}{unit})"
        return self._words(par, self.value(par, p)) + pm_

    def _words(self, par, v):
        return f"{par.text} is {v:.3g} times the model's"

    def candidate_sentence(self, par, value):
        """A candidate at the physical ``value`` in words, e.g. "a mass of 0.12 kg
        missing at node 11" (a hypothesis diagnose does not accept)."""
        return par.text

    def write(self, par, value, edits):
        """Add ``par`` at ``value`` to ``edits`` (a ``FrameEdits``)."""
        raise InputError(f"cannot write parameter {par.key!r} of kind {self.name!r} into a frame model")

    def tie(self, par, target):
        """Make the spring ``par`` rigid in ``target`` (DOF -> DOF it is merged into, -1: removed)."""
        raise InputError(f"parameter {par.key!r} is not a spring extension")


class ElementFactor(Kind):
    """Factor 1 + p on an element's I, A, E or rho; key ``(element, type)``."""

    __slots__ = ()
    name = "element"
    is_factor = True

    def describe(self, par):
        return {"kind": self.name, "element": par.key[0], "type": par.key[1]}

    def label(self, d):
        return f"element {d['element']}: {d['type']}"

    def write(self, par, value, edits):
        edits.factors[par.key] = edits.factors.get(par.key, 1.0) * value


class SubstructureFactor(Kind):
    """Factor 1 + p on a named substructure matrix dK_j or dM_j; key ``(name,)``."""

    __slots__ = ()
    name = "substructure"
    is_factor = True

    def describe(self, par):
        return {"kind": self.name, "name": str(par.key[0]), "type": "factor"}

    def label(self, d):
        return f"substructure {d['name']}"


class GroupFactor(Kind):
    """Factor 1 + p on one property type of a named group of elements (deck, piers, ...);
    key ``("group", name, type)``, ``par.element`` the group's element ids."""

    __slots__ = ()
    name = "group"
    is_factor = True

    def describe(self, par):
        return {"kind": self.name, "group": str(par.key[1]), "type": par.key[2],
                "elements": [e.item() if hasattr(e, "item") else e for e in par.element]}

    def label(self, d):
        return f"group {d['group']}: {d['type']}"

    def write(self, par, value, edits):
        for eid in par.element:
            key = (eid, par.key[2])
            edits.factors[key] = edits.factors.get(key, 1.0) * value


class PointMass(Kind):
    """Point mass m = scale p kg at a node (nominal 0 kg); key ``("mass", node)``."""

    __slots__ = ()
    name = "point_mass"
    is_extension = True
    tag = "mass"

    def unit(self, par):
        return "kg"

    def value(self, par, p):
        return par.scale * float(p)

    def describe(self, par):
        return {"kind": self.name, "node": par.node}

    def label(self, d):
        return f"point mass at node {d['node']}"

    def _words(self, par, v):
        return f"a mass of {v:.3g} kg is missing at node {par.node}"

    def candidate_sentence(self, par, value):
        return f"a mass of {value:.3g} kg missing at node {par.node}"

    def write(self, par, value, edits):
        # an optimizer's bound tolerance (IPOPT relaxes bounds by 1e-8) can leave the nominal
        # 0 kg a round-off below zero: that is no mass, not an invalid one
        if 0.0 > value > -1e-6 * abs(par.scale):
            value = 0.0
        edits.masses[par.node] = edits.masses.get(par.node, 0.0) + value


class Spring(Kind):
    """Spring k = scale (1 + p), nominally rigid (scale = ``extensions.RIGID`` times
    the DOF's diagonal stiffness): N m/rad on a rotation, N/m on a translation."""

    __slots__ = ()
    is_extension = True
    is_spring = True
    spans_decades = True

    def unit(self, par):
        return _spring_unit(par.dof)

    def value(self, par, p):
        return par.scale * (1.0 + float(p))


class SupportSpring(Spring):
    """A support's DOF released onto a spring to ground; key ``("spring", node, dof)``."""

    __slots__ = ()
    name = "support_spring"
    tag = "spring"

    def describe(self, par):
        return {"kind": self.name, "node": par.node, "dof": par.dof}

    def label(self, d):
        return f"support spring at node {d['node']} {d['dof']}"

    def _words(self, par, v):
        what = "rotational" if _is_rotation(par.dof) else "translational"
        return (f"the support at node {par.node} is not rigid in {par.dof}: {what} stiffness "
                f"{v:.3g} {self.unit(par)}")

    def candidate_sentence(self, par, value):
        return f"the support at node {par.node} flexible in {par.dof}: stiffness {value:.3g} {self.unit(par)}"

    def write(self, par, value, edits):
        edits.release.setdefault(par.node, set()).add(par.dof)
        edits.springs.append((par.node, par.dof, value))

    def tie(self, par, target):
        """Rigid: the DOF is fixed again (removed)."""
        target[par.dofs[0]] = -1


class HingeSpring(Spring):
    """Rotational spring joining an element's end rotation to its node (a
    flexible joint); key ``("hinge", node, element)``."""

    __slots__ = ()
    name = "hinge_spring"
    tag = "hinge"

    def describe(self, par):
        return {"kind": self.name, "node": par.node, "dof": par.dof or "rz", "element": par.element}

    def label(self, d):
        about = "" if d.get("dof", "rz") == "rz" else f" about {d['dof']}"
        return f"joint of element {d['element']} at node {d['node']}{about}"

    def _words(self, par, v):
        return (f"the joint at node {par.node} is flexible (connection of element {par.element}"
                f"{_about(par)}): rotational stiffness {v:.3g} N m/rad")

    def candidate_sentence(self, par, value):
        return f"the joint at node {par.node} flexible (element {par.element}{_about(par)}): {value:.3g} N m/rad"

    def write(self, par, value, edits):
        if len(par.key) == 4:  # a 3D frame's joint: (node, element, dof, k)
            edits.hinges.append((par.node, par.element, par.dof, value))
        else:
            edits.hinges.append((par.node, par.element, value))

    def tie(self, par, target):
        """Rigid: the element-end rotation is merged into the node's rotation."""
        a, b = par.dofs
        target[b] = a


class GroundSpring(Kind):
    """A spring to ground the model does not have, on a DOF of a matrix model:
    k = scale p N/m or N m/rad (nominal 0, stiffening only); key ``("ground", node, dof)``."""

    __slots__ = ()
    name = "ground_spring"
    is_extension = True
    spans_decades = True
    tag = "ground"

    def unit(self, par):
        return _spring_unit(par.dof)

    def value(self, par, p):
        return par.scale * float(p)

    def describe(self, par):
        return {"kind": self.name, "node": par.node, "dof": par.dof}

    def label(self, d):
        return f"spring to ground at node {d['node']} {d['dof']}"

    def _words(self, par, v):
        return f"a spring to ground is missing at node {par.node} {par.dof}: stiffness {v:.3g} {self.unit(par)}"

    def candidate_sentence(self, par, value):
        return f"a spring to ground of {value:.3g} {self.unit(par)} missing at node {par.node} {par.dof}"


def _is_rotation(dof):
    """A rotation DOF: rz (plane frames), rx, ry, rz (space frames)."""
    return isinstance(dof, str) and dof[:2] in ("rx", "ry", "rz")


def _spring_unit(dof):
    return "N m/rad" if _is_rotation(dof) else "N/m"


def _about(par):
    """", about ry" for a space frame's joint (key (hinge, node, element, dof)), else ""."""
    return f", about {par.dof}" if len(par.key) == 4 else ""


ELEMENT = ElementFactor()
GROUP = GroupFactor()
SUBSTRUCTURE = SubstructureFactor()
POINT_MASS = PointMass()
SUPPORT_SPRING = SupportSpring()
HINGE_SPRING = HingeSpring()
GROUND_SPRING = GroundSpring()

#: every kind, by name
ALL = {k.name: k for k in (ELEMENT, GROUP, SUBSTRUCTURE, POINT_MASS, SUPPORT_SPRING, HINGE_SPRING, GROUND_SPRING)}
#: the model extensions of frames, by key tag ("mass", "spring", "hinge")
EXTENSIONS = {k.tag: k for k in (POINT_MASS, SUPPORT_SPRING, HINGE_SPRING)}
#: names of the hypothesis kinds ``diagnose`` generates (``extensions.extend``), in this order
KINDS = tuple(k.name for k in (ELEMENT, POINT_MASS, SUPPORT_SPRING, HINGE_SPRING))


def kind(name):
    """The kind called ``name`` ("element", "point_mass", ...); a kind is returned as is."""
    if isinstance(name, Kind):
        return name
    k = ALL.get(name) if isinstance(name, str) else None
    if k is None:
        raise InputError(f"unknown hypothesis kind {name!r}; choose from {', '.join(ALL)}")
    return k


def kind_of(par):
    """The kind of parameter ``par``: ``kind(par.kind)``; a factor is an element's
    if its key is ``(element, type)`` with type in I, A, E, rho, else a substructure's."""
    k = kind(par.kind)
    if k.is_factor and k is not GROUP:
        key = par.key
        return ELEMENT if len(key) == 2 and key[1] in ELEMENT_TYPES + ELEMENT_TYPES_3D else SUBSTRUCTURE
    return k
