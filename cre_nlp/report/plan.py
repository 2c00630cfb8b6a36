"""The report of a test plan (``cre-nlp plan --report DIR``): report.html, report.md, report.json
and the figures (PNG for the Markdown, SVG in the page).

* ``plot_plan_structure(d, frame, path)``: the frame (a space frame in the oblique view),
  each element coloured by the smallest detectable change of its factors (log scale: dark is
  seen well), the planned and the proposed sensors marked;
* ``plot_plan_mac(d, path)``: the auto-MAC of the target modes at the planned and the
  proposed sensors.

Each returns the data it drew with a ``"caption"``, or None when it does not apply.
"""
from __future__ import annotations

import html
import json
import math
import os
from typing import Any

import numpy as np

from cre_nlp.io.outputs import atomic_write_json, atomic_write_text
from cre_nlp.report.figures import _draw_supports, _finish_structure, _structure_figure, oblique_view
from cre_nlp.report.html import document, figure_html
from cre_nlp.report.plotting import _plt, _save

C_PLANNED, C_PROPOSED = "#e377c2", "#2ca02c"


def _sets(d):
    return [(k, d[k]) for k in ("planned", "proposed") if d.get(k)]


def element_changes(a: dict) -> dict:
    """{element id: the smallest detectable factor change of its hypotheses} of an assessment dict."""
    out = {}
    for h in a["hypotheses"]:
        if h.get("kind") == "element" and h.get("detectable_change") is not None:
            e = h["element"]
            out[e] = min(out.get(e, math.inf), h["detectable_change"])
    return out


def plot_plan_structure(d: dict, frame: Any, path: str) -> dict | None:
    """See the module; None for FE matrices (no geometry)."""
    if frame is None or not getattr(frame, "is_frame", False):
        return None
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm
    from matplotlib.lines import Line2D
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    plt = _plt()
    sets = _sets(d)
    view = oblique_view(frame) if getattr(frame, "dim", 2) == 3 else frame
    ch = element_changes(sets[-1][1])
    els = list(view.elements)
    seg = np.array([[view.nodes[e.nodes[0]], view.nodes[e.nodes[1]]] for e in els], float)
    val = np.array([ch.get(e.id, np.nan) for e in els])
    fig, ax, box = _structure_figure(plt, view)
    good = val[np.isfinite(val)]
    lo, hi = (float(good.min()), float(good.max())) if good.size else (0.01, 1.0)
    lc = LineCollection(seg, array=np.where(np.isfinite(val), val, hi), cmap="viridis",
                        norm=LogNorm(vmin=lo, vmax=max(hi, lo * 1.01)), linewidths=5, zorder=2)
    ax.add_collection(lc)
    cb = fig.colorbar(lc, cax=make_axes_locatable(ax).append_axes("right", size="2.5%", pad=0.12))
    cb.set_label(f"smallest detectable factor change\n({sets[-1][0]} sensors; 0.1 = 10 %)")
    handles = [Line2D([], [], color="grey", lw=5, label="element: its factors' smallest detectable change")]
    _draw_supports(ax, view, handles)
    span = box["span"]
    drawn = {}
    for k, (name, a) in enumerate(sets):
        color, mk, off = (C_PLANNED, "v", 0.03) if name == "planned" else (C_PROPOSED, "^", -0.03)
        pts = [(n, dof) for n, dof in a["sensors"] if n in view.nodes]
        xy = np.array([view.nodes[n] for n, _ in pts], float).reshape(-1, 2)
        if len(xy):
            ax.plot(xy[:, 0], xy[:, 1] + off * span, mk, ms=8, color=color, mec="black", mew=0.6, zorder=5)
        handles.append(Line2D([], [], ls="none", marker=mk, ms=8, color=color, mec="black",
                              label=f"{name} sensor ({len(a['sensors'])}, any direction)"))
        drawn[name] = [list(p) for p in pts]
    worst = sorted(ch.items(), key=lambda t: -t[1])[:3]
    for eid, v in worst:
        k = next(i for i, e in enumerate(els) if e.id == eid)
        ax.annotate(f"el. {eid}: {v:.2g}", seg[k].mean(axis=0), xytext=(0, 14), textcoords="offset points",
                    ha="center", fontsize=8, color="#d62728")
    _finish_structure(ax, view, box, f"{d['model']}\nwhat the {sets[-1][0]} sensors can detect "
                                     f"(level {d['level']:g}, power {d['power']:g})", handles)
    _save(plt, fig, path, crop=True)
    return {"element_changes": {int(k): float(v) for k, v in ch.items()}, "sensors": drawn,
            "hardest": [int(e) for e, _ in worst],
            "caption": "Each element coloured by the smallest change of its factors the test would detect "
                       "(dark: small changes are seen; bright: blind); the planned and proposed sensors marked. "
                       "The three hardest elements are labelled."}


def plot_plan_mac(d: dict, path: str) -> dict:
    """See the module."""
    plt = _plt()
    sets = _sets(d)
    fig, axes = plt.subplots(1, len(sets), figsize=(4.6 * len(sets), 4.0), squeeze=False)
    out = {}
    for ax, (name, a) in zip(axes[0], sets):
        mac = np.array(a["auto_mac"], float)
        ax.imshow(mac, vmin=0, vmax=1, cmap="viridis")
        n = mac.shape[0]
        for i in range(n):
            for j in range(n):
                ax.text(j, i, f"{mac[i, j]:.2f}", ha="center", va="center", fontsize=7,
                        color="white" if mac[i, j] < 0.6 else "black")
        ax.set_xticks(range(n), [str(i + 1) for i in range(n)])
        ax.set_yticks(range(n), [str(i + 1) for i in range(n)])
        ax.set_xlabel("target mode")
        ax.set_ylabel("target mode")
        off = mac - np.diag(np.diag(mac))
        ax.set_title(f"{name} sensors ({len(a['sensors'])}): largest {off.max() if n > 1 else 0:.2f}", fontsize=10)
        out[name] = mac.tolist()
    _save(plt, fig, path)
    return {"auto_mac": out, "caption": "The auto-MAC of the target modes at the sensors: off-diagonal values "
                                        "above 0.9 are modes the test cannot tell apart by their shapes."}


def markdown(pl, figures: dict) -> str:
    L = [f"# Test plan: {pl.model_name}", "", "```", pl.summary(), "```", ""]
    for name, fig in figures.items():
        if fig is not None:
            L += [f"![{name}]({name}.png)", "", fig["caption"], ""]
    L.append("The plan's numbers are in report.json (each hypothesis with its kind, place and detectable_change).")
    return "\n".join(L) + "\n"


def write_plan_report(pl, model, directory: str | os.PathLike) -> dict:
    """Write report.html, report.md, report.json and the figures of ``pl`` (a ``Plan``) into
    ``directory``; returns the figures' data."""
    os.makedirs(directory, exist_ok=True)
    d = pl.to_dict()
    frame = model if getattr(model, "is_frame", False) else None
    figs, svgs = {}, {}
    for name, draw in (("plan_structure", lambda p: plot_plan_structure(d, frame, p)),
                       ("plan_mac", lambda p: plot_plan_mac(d, p))):
        figs[name] = draw(os.path.join(directory, f"{name}.png"))
        if figs[name] is not None:
            svg = os.path.join(directory, f"{name}.svg")
            draw(svg)
            with open(svg, encoding="utf-8") as fh:
                svgs[name] = fh.read()
            os.remove(svg)  # inline in report.html
    atomic_write_json(os.path.join(directory, "report.json"), d, "the plan (JSON)")
    atomic_write_text(os.path.join(directory, "report.md"), markdown(pl, figs), "the report")
    body = [f"<h1>Test plan: {html.escape(pl.model_name)}</h1>", f"<pre>{html.escape(pl.summary())}</pre>"]
    body += [figure_html(n, s, figs[n]["caption"]) for n, s in svgs.items()]
    body.append(f"<details><summary>report.json</summary><pre>{html.escape(json.dumps(d, indent=1)[:200000])}"
                f"</pre></details>")
    atomic_write_text(os.path.join(directory, "report.html"), document(f"Test plan: {pl.model_name}", body,
                                                                       len(svgs)), "the report")
    return figs
