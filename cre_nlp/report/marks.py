"""The findings drawn on the structure (``figures.plot_structure``): every accepted hypothesis
at its place with its value and std -- a flexible joint as a ring at the node on the element's
end, a point mass as a filled square at the node, a support or ground spring as a zig-zag at
the node, a changed element labelled with its factor (``figures``' element labels)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from cre_nlp.report.plotting import C_SELECTED

FACTOR_KINDS = ("element", "group", "substructure")
SPRING_KINDS = ("support_spring", "ground_spring")


def _std(h: dict) -> float | None:
    """The std of a finding: from resampling, else Laplace (Fisher), else the Cramer-Rao bound."""
    for k in ("std", "std_fisher", "crb"):
        v = h.get(k)
        if v is not None and math.isfinite(v):
            return float(v)
    return None


def finding_items(d: dict) -> list:
    """The findings of the report: the accepted hypotheses of a diagnosis (``d["hypotheses"]``),
    else the update's ``findings``; each {kind, location keys, value, std, unit}."""
    src = [h for h in d["hypotheses"] if h.get("accepted")] if "hypotheses" in d else d.get("findings", [])
    out = []
    for h in src:
        value = h.get("value") if h.get("kind", "element") not in FACTOR_KINDS else h.get("factor", h.get("value"))
        if value is None:
            continue
        item = {k: h[k] for k in ("element", "type", "node", "dof", "name") if k in h}
        item.update(kind=h.get("kind", "element"), value=float(value), std=_std(h), unit=h.get("unit", "x"))
        out.append(item)
    return out


def finding_text(item: dict) -> str:
    """A finding's value and std in words (the JSON's numbers): "I x2.00 +- 0.012" for a factor,
    "9.68e+06 N m/rad +- 1.4e+04 N m/rad" for a spring or a mass."""
    sd = "" if item["std"] is None else f" \u00b1 {item['std']:.2g}"
    if item["kind"] in FACTOR_KINDS:
        return f"{item.get('type', '')} x{item['value']:.2f}{sd}".strip()
    return f"{item['value']:.3g} {item['unit']}{sd}" + (f" {item['unit']}" if sd else "")


def _where(item: dict) -> str:
    if item["kind"] == "hinge_spring":
        return f"joint at node {item['node']} (el. {item['element']}" + (f", {item['dof']}" if "dof" in item else "") + ")"
    if item["kind"] == "point_mass":
        return f"mass at node {item['node']}"
    if item["kind"] in SPRING_KINDS:
        return f"{item['kind'].split('_')[0]} spring at node {item['node']} ({item.get('dof', '')})"
    return f"el. {item['element']}" if "element" in item else str(item.get("name", item["kind"]))


def _zigzag(x0, y0, size, angle):
    """A zig-zag spring of length ``size`` from (x0, y0) in direction ``angle``."""
    t = np.linspace(0.0, 1.0, 11)
    wig = np.zeros_like(t)
    wig[2:-2:2], wig[3:-2:2] = 0.18, -0.18
    c, s = math.cos(angle), math.sin(angle)
    return x0 + size * (t * c - wig * s), y0 + size * (t * s + wig * c)


def draw_findings(ax: Any, frame: Any, d: dict, span: float, handles: list) -> list:
    """The findings drawn at their places, in the project's finding colour, with their value and
    std in a box; their legend entries appended to ``handles``.  Returns [{kind, element / node
    / dof, x, y, text}] with (x, y) the node (an element's midpoint) in the drawing's coordinates."""
    from matplotlib.lines import Line2D

    out, seen = [], set()
    elements = {e.id: e for e in frame.elements}
    xy = np.array(list(frame.nodes.values()), float)
    centre = (xy.min(axis=0) + xy.max(axis=0)) / 2
    for j, item in enumerate(finding_items(d)):
        k = item["kind"]
        text = f"{_where(item)}: {finding_text(item)}"
        loc = {key: item[key] for key in ("element", "node", "dof") if key in item}
        if "node" in item and item["node"] in frame.nodes:
            x, y = map(float, frame.nodes[item["node"]])
        elif "element" in item and item["element"] in elements:
            e = elements[item["element"]]
            x, y = (float(v) for v in np.mean([frame.nodes[e.nodes[0]], frame.nodes[e.nodes[1]]], axis=0))
        else:
            out.append({"kind": k, **loc, "x": None, "y": None, "text": text})
            continue
        mx, my = x, y
        if k == "hinge_spring" and item.get("element") in elements:
            e = elements[item["element"]]
            other = frame.nodes[e.nodes[1] if e.nodes[0] == item["node"] else e.nodes[0]]
            dx, dy = other[0] - x, other[1] - y
            n = math.hypot(dx, dy) or 1.0
            mx, my = x + 0.035 * span * dx / n, y + 0.035 * span * dy / n  # on the element's end
            ax.plot(mx, my, "o", ms=14, mfc="white", mec=C_SELECTED, mew=2.5, zorder=7)
        elif k == "point_mass":
            ax.plot(x, y, "s", ms=13, color=C_SELECTED, mec="black", mew=0.8, zorder=7)
        elif k in SPRING_KINDS:
            ang = {"ux": math.pi, "uy": -math.pi / 2}.get(item.get("dof"), -math.pi / 2)
            ax.plot(*_zigzag(x, y, 0.09 * span, ang), color=C_SELECTED, lw=2.0, zorder=7)
        if k not in FACTOR_KINDS:  # an element's factor is labelled on the element (figures)
            right, top = x > centre[0], y > centre[1]  # the box towards the drawing's middle
            ax.annotate(text, (mx, my), xytext=((-40 if right else 40), (-1 if top else 1) * (28 + 16 * (j % 3))),
                        textcoords="offset points", fontsize=9, fontweight="bold", color=C_SELECTED,
                        ha="right" if right else "left", va="top" if top else "bottom",
                        bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": C_SELECTED, "lw": 0.8},
                        arrowprops={"arrowstyle": "->", "color": C_SELECTED, "lw": 1.0}, zorder=8)
        if k not in seen and k not in FACTOR_KINDS:
            seen.add(k)
            mk = {"hinge_spring": ("o", "white"), "point_mass": ("s", C_SELECTED)}.get(k)
            name = {"hinge_spring": "finding: flexible joint", "point_mass": "finding: point mass"}.get(
                k, "finding: spring")
            handles.append(Line2D([], [], ls="none", marker=mk[0], ms=9, mfc=mk[1], mec=C_SELECTED, mew=2,
                                  label=name) if mk else Line2D([], [], color=C_SELECTED, lw=2, label=name))
        out.append({"kind": k, **loc, "x": x, "y": y, "text": text})
    return out
