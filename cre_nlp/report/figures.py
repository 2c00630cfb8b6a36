"""Markdown report with matplotlib figures: ``write_report(result, directory)``.

The report is self-contained: ``report.md`` references PNGs in the same
directory, and ``report.json`` is ``result.to_dict()`` plus the full MAC
matrices (``"mac_matrix": {"initial": [[...]], "updated": [[...]]}``, test
modes x FE modes).  Every number in the Markdown and in the figures comes
from that dictionary; the structure drawing also uses the Frame2D geometry
(``result.model.frame``) and the test's sensor list.

Each figure has its own function taking the report dictionary (and the frame
when needed) and a PNG path; it returns the data it plotted, so that tests
check the figures against the JSON without looking at pixels:

* ``plot_error_map(d, stage_index, path)``: eps^q(s) per zone of one stage
  (the paper's Figs. 3-7), the stage's selected zones highlighted;
* ``plot_structure(d, frame, path, sensors=())``: the frame coloured by its
  stage-1 error share, corrected elements, supports and sensors marked;
* ``plot_frequencies(d, path)``: measured / initial / updated frequencies and
  the frequency error per mode;
* ``plot_mac(d, path)``: MAC matrices before / after as annotated heat maps;
* ``plot_residuals(d, path)``, ``plot_noise_test(d, path)`` (``report.noise_figures``): the
  per-mode residuals in the stated std, and the noise test's draws against the data;
* ``plot_mode_shapes(d, frame_or_view_or_None, path)`` (``report.shapes``): measured, initial
  and updated mode shapes.

Every function returns the data it plotted with a ``"caption"`` (what to look for), or None
when the figure does not apply; the path's extension chooses the format (``.png``, ``.svg``).

matplotlib is optional (``pip install matplotlib``); without it
``write_report`` raises ``InputError``.
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from types import SimpleNamespace
from typing import Any

import numpy as np

from cre_nlp.hypotheses.kinds import ELEMENT, kind
from cre_nlp.report.markdown import (
    param_label,
    ranked_zones,
    stage_shares,
)
from cre_nlp.report.marks import draw_findings, finding_items, finding_text
from cre_nlp.report.noise_figures import plot_noise_test, plot_residuals
from cre_nlp.report.plotting import C_BAND, C_INITIAL, C_MEASURED, C_SELECTED, C_UPDATED, C_ZONE, _plt, _save
from cre_nlp.report.shapes import plot_mode_shapes

__all__ = ["final_corrections", "oblique_view", "param_zone", "plot_error_map", "plot_frequencies", "plot_mac",
           "plot_mode_shapes", "plot_noise_test", "plot_residuals", "plot_structure"]


def param_zone(item: dict, zones: dict) -> str | None:
    """The error-map zone (a key of element_errors) of a parameter dict, or None."""
    if "element" not in item and "name" not in item:
        return None
    name = str(item["element"]) if "element" in item else str(item["name"])
    if name in zones:
        return name
    if name.endswith(":mass") and name[:-5] in zones:
        return name[:-5]
    return None


def _fmt_title(number, stage):
    return (f"Stage {number}: $r$ = {stage['r']:g}, "
            f"$\\varepsilon^q$ = {stage['global_error']:.4g}")


def final_corrections(d: dict) -> dict:
    """{element id: [(type, factor), ...]} of the findings (final factors > 1% off)."""
    out = {}
    for f in d.get("findings", []):
        if kind(f.get("kind", ELEMENT.name)) is ELEMENT and "element" in f and "type" in f:
            out.setdefault(f["element"], []).append((f["type"], float(f.get("factor", f.get("value")))))
    return out


# --------------------------------------------------------------------------
# figure 1: error map per stage
# --------------------------------------------------------------------------
def plot_error_map(d: dict, stage_index: int, path: str) -> dict:
    """Bar chart of eps^q(s) per zone for ``d["stages"][stage_index]``.

    Returns the plotted data: ``zones`` (x labels, the keys of
    element_errors in order), ``values`` (bar heights = element_errors),
    ``shares`` (eps^q(s)^2/(eps^q)^2), ``highlight`` (zones of the stage's
    selected parameters), ``earlier`` (zones corrected in earlier stages),
    ``worst`` and ``title``.
    """
    plt = _plt()
    st = d["stages"][stage_index]
    number = stage_index + 1
    zones = list(st["element_errors"])
    values = [float(st["element_errors"][z]) for z in zones]
    shares = stage_shares(st)
    highlight = []
    for s in st["selected"]:
        z = param_zone(s, st["element_errors"])
        if z is not None and z not in highlight:
            highlight.append(z)
    earlier = []
    if stage_index > 0:
        for c in d["stages"][stage_index - 1]["corrections"]:
            z = param_zone(c, st["element_errors"])
            if z is not None and z not in earlier and z not in highlight:
                earlier.append(z)
    worst = ranked_zones(st)[0] if zones else None
    title = _fmt_title(number, st)
    if not st["selected"]:
        title += " (nothing selected)"

    n = len(zones)
    fig, ax = plt.subplots(figsize=(min(max(6.0, 0.38 * n + 2.5), 16.0), 4.2))
    x = np.arange(n)
    colors = [C_SELECTED if z in highlight else C_ZONE for z in zones]
    bars = ax.bar(x, values, color=colors, edgecolor="black", linewidth=0.4)
    for k, z in enumerate(zones):
        if z in earlier:
            bars[k].set_hatch("//")
            bars[k].set_facecolor("#a6bddb")
    step = 1 if n <= 40 else math.ceil(n / 40)
    ticks = sorted(set(range(0, n, step)) | {zones.index(z) for z in highlight})
    ax.set_xticks(ticks)
    ax.set_xticklabels([zones[k] for k in ticks], rotation=0 if n <= 25 else 90, fontsize=8)
    ax.set_xlim(-0.7, n - 0.3)
    ax.set_xlabel("element / zone id")
    ax.set_ylabel(r"local error $\varepsilon^q(s)$ (dimensionless)")
    ax.set_title(title)
    vmax = max(values) if values else 1.0
    ax.set_ylim(0, 1.18 * vmax if vmax > 0 else 1.0)
    # share labels over the biggest bars (all of them for small maps)
    label_idx = range(n) if n <= 20 else [zones.index(z) for z in ranked_zones(st)[:8]]
    for k in label_idx:
        ax.annotate(f"{100 * shares[zones[k]]:.1f}%", (x[k], values[k]), xytext=(0, 2),
                    textcoords="offset points", ha="center", va="bottom", fontsize=6.5, rotation=90)
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=C_ZONE, edgecolor="black", label="zone")]
    if highlight:
        handles.append(Patch(facecolor=C_SELECTED, edgecolor="black",
                             label="selected: " + ", ".join(param_label(s) for s in st["selected"])))
    if earlier:
        handles.append(Patch(facecolor="#a6bddb", hatch="//", edgecolor="black", label="corrected earlier"))
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9,
              title="labels: share of $(\\varepsilon^q)^2$", title_fontsize=7)
    ax.grid(axis="y", alpha=0.3)
    _save(plt, fig, path)
    return {"stage": number, "zones": zones, "values": values, "shares": [shares[z] for z in zones],
            "highlight": highlight, "earlier": earlier, "worst": worst, "title": title}


# --------------------------------------------------------------------------
# figure 2: the structure
# --------------------------------------------------------------------------
#: the oblique view of a space frame in ``plot_structure``: (x, y, z) -> (x + a y, z + b y)
OBLIQUE = (0.5, 0.35)


def oblique_view(frame: Any) -> SimpleNamespace:
    """A space frame drawn in an oblique view: a stand-in with 2D ``nodes`` (x + 0.5 y,
    z + 0.35 y), its ``elements`` and ``supports``, for ``plot_structure``; ``frame`` the space
    frame itself (``plot_mode_shapes`` draws it in three views)."""
    a, b = OBLIQUE
    nodes = {n: (x + a * y, z + b * y) for n, (x, y, z) in frame.nodes.items()}
    return SimpleNamespace(nodes=nodes, elements=frame.elements, supports=frame.supports,
                           axes=(f"x + {a:g} y (m)", f"z + {b:g} y (m)"), frame=frame)


def plot_structure(d: dict, frame: Any, path: str, sensors: Iterable[tuple] = ()) -> dict:
    """The frame drawn (a space frame in ``oblique_view``), elements coloured by their
    stage-1 error share (%), and the findings at their places with their value +- std.

    Corrected elements (``d["findings"]``, final factors) are drawn thicker and labelled
    with their factors; the accepted hypotheses (``d["hypotheses"]`` of a diagnosis, else the
    update's findings) are drawn where they act (``marks.draw_findings``: a ring at a flexible
    joint, a square at a point mass, a zig-zag at a spring); supports and ``sensors`` ((node,
    dof) pairs) are marked.  Returns ``shares`` {element id: share in %}, ``corrected``
    {element id: label}, ``findings`` [{kind, element / node / dof, x, y, text}], ``supports``
    {node: dofs}, ``sensors`` [(node, dof)], ``worst`` (element id of the largest share) and
    the ``caption``.
    """
    plt = _plt()
    st = d["stages"][0]
    share = stage_shares(st)
    els = list(frame.elements)
    seg = np.array([[frame.nodes[e.nodes[0]], frame.nodes[e.nodes[1]]] for e in els], float)
    pct = np.array([100 * share.get(str(e.id), 0.0) for e in els])
    in_map = {e.id: str(e.id) in share for e in els}
    corr = final_corrections(d)
    texts = {}
    for it in finding_items(d):
        if it["kind"] == ELEMENT.name and "element" in it:
            texts.setdefault(it["element"], []).append(finding_text(it))
    labels = {eid: f"el. {eid}: " + ", ".join(texts.get(eid) or [f"{t} x{fac:.2f}" for t, fac in items])
              for eid, items in corr.items()}
    fig, ax, box = _structure_figure(plt, frame)
    _draw_elements(plt, fig, ax, frame, seg, pct, corr)
    _label_elements(ax, els, seg, in_map, corr, labels)
    handles = _element_legend(corr)
    supports = _draw_supports(ax, frame, handles)
    sens = _draw_sensors(ax, frame, sensors, box["span"], handles)
    found = draw_findings(ax, frame, d, box["span"], handles)
    for f in found:
        if f["kind"] == ELEMENT.name and f.get("element") in labels:
            f["text"] = labels[f["element"]]
    worst = els[int(np.argmax(pct))].id if len(els) else None
    title = (f"{d['model']}\nstage-1 error share per element ($r$ = {st['r']:g}, "
             f"$\\varepsilon^q$ = {st['global_error']:.4g}); findings in red with their value $\\pm$ std")
    _finish_structure(ax, frame, box, title, handles)
    _save(plt, fig, path, crop=True)  # crop: the legend is outside the axes
    return {"shares": {e.id: float(p) for e, p in zip(els, pct)}, "corrected": labels,
            "factors": corr, "findings": found, "supports": supports, "sensors": sens, "worst": worst,
            "caption": ("The structure coloured by each element's share of the CRE error before the update; "
                        "the findings are drawn in red where they act, with their value and std. Look for "
                        "the finding at the bright (high-error) part of the structure.")}


def _structure_figure(plt, frame):
    """(fig, ax, box): a figure 10 in wide, as tall as the drawing needs, and the
    drawing's box (``span``, ``lo``, ``hi``, ``width``, ``height``, figure height ``fh``)."""
    xy = np.array(list(frame.nodes.values()), float)
    span = max(np.ptp(xy[:, 0]), np.ptp(xy[:, 1]), 1e-12)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = 0.12 * span
    height = max(hi[1] - lo[1] + 2 * pad, 0.35 * span)
    width = hi[0] - lo[0] + 2 * pad
    fw = 10.0
    fh = min(max(1.9 + (fw - 2.2) * height / max(width, 1e-12), 3.2), 9.0)  # axes + title and labels
    fig, ax = plt.subplots(figsize=(fw, fh))
    return fig, ax, {"span": span, "lo": lo, "hi": hi, "width": width, "height": height, "fh": fh}


def _draw_elements(plt, fig, ax, frame, seg, pct, corr):
    """The elements coloured by their share ``pct`` (colour bar beside), corrected ones
    thick with a black outline, and the nodes."""
    from matplotlib.collections import LineCollection
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    els = list(frame.elements)
    cmap = plt.get_cmap("viridis")
    vmax = max(float(pct.max()) if len(pct) else 1.0, 1e-12)
    lw = np.array([9.0 if e.id in corr else 4.0 for e in els])
    for k, e in enumerate(els):  # black outline under corrected elements
        if e.id in corr:
            ax.plot(seg[k, :, 0], seg[k, :, 1], color="black", lw=13, solid_capstyle="butt", zorder=1)
    lc = LineCollection(seg, array=pct, cmap=cmap, linewidths=lw, zorder=2, capstyle="butt")
    lc.set_clim(0.0, vmax)
    ax.add_collection(lc)
    cax = make_axes_locatable(ax).append_axes("right", size="2.5%", pad=0.12)  # as tall as the drawing
    cb = fig.colorbar(lc, cax=cax)
    cb.set_label("stage-1 error share\n" r"$\varepsilon^q(s)^2/(\varepsilon^q)^2$ (%)")
    xy = np.array(list(frame.nodes.values()), float)
    ax.plot(xy[:, 0], xy[:, 1], "o", color="black", ms=3, zorder=3)


def _label_elements(ax, els, seg, in_map, corr, labels):
    """Element ids beside the elements (all up to 60 elements, else the corrected
    ones), grey outside the error map; the corrected ones' factors in boxes."""
    label_ids = len(els) <= 60
    d_el = seg[:, 1] - seg[:, 0]
    normal = np.column_stack([-d_el[:, 1], d_el[:, 0]]) / np.linalg.norm(d_el, axis=1)[:, None]  # left of the element
    for k, e in enumerate(els):
        mid = seg[k].mean(axis=0)
        if label_ids or e.id in corr:
            ax.annotate(str(e.id), mid, xytext=tuple(-12 * normal[k]), textcoords="offset points", ha="center",
                        va="center", fontsize=7 if e.id not in corr else 8,
                        fontweight="bold" if e.id in corr else "normal",
                        color="black" if in_map[e.id] else "grey")
    for j, (eid, text) in enumerate(labels.items()):
        k = next(i for i, e in enumerate(els) if e.id == eid)
        mid = seg[k].mean(axis=0)
        ax.annotate(text, mid, xytext=tuple((34 + 14 * (j % 3)) * normal[k]), textcoords="offset points",
                    ha="center", va="center",
                    fontsize=9, fontweight="bold", color=C_SELECTED,
                    bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": C_SELECTED, "lw": 0.8},
                    arrowprops={"arrowstyle": "->", "color": C_SELECTED, "lw": 1.0}, zorder=6)


def _element_legend(corr):
    """The legend's entries of the elements (and of the corrected ones)."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color="grey", lw=4, label="element (id beside it)")]
    if corr:
        handles.append(Line2D([], [], color="black", lw=6, label="corrected (final factor)"))
    return handles


def _draw_supports(ax, frame, handles):
    """The supports marked (clamped, pinned, or their DOFs), their legend entries
    appended to ``handles``; returns {node: dofs}."""
    from matplotlib.lines import Line2D

    supports = {n: tuple(dofs) for n, dofs in frame.supports.items() if dofs}
    kinds = {}
    for n, dofs in supports.items():
        x0, y0 = frame.nodes[n]
        full = set(dofs) >= {"ux", "uy", "rz"}
        mk, name = ("s", "support: clamped") if full else (("^", "support: pinned") if {"ux", "uy"} <= set(dofs)
                                                          else ("o", "support: " + "+".join(dofs)))
        ax.plot(x0, y0, mk, ms=13, mfc="none" if mk == "o" else "#777777", mec="black", mew=1.5, zorder=4)
        kinds[name] = mk
    for name, mk in kinds.items():
        handles.append(Line2D([], [], ls="none", marker=mk, ms=10, mfc="#777777", mec="black", label=name))
    return supports


def _draw_sensors(ax, frame, sensors, span, handles):
    """The sensors marked beside their nodes, one legend entry per measured DOF
    appended to ``handles``; returns the (node, dof) pairs."""
    from matplotlib.lines import Line2D

    sensor_marks = {"uy": ("v", (0.0, 1.0)), "ux": (">", (-1.0, 0.0)), "rz": ("*", (0.0, 1.0))}
    sens = [(n, dof) for n, dof in sensors]
    for n, dof in sens:
        if n not in frame.nodes:
            continue
        mk, (ox, oy) = sensor_marks.get(dof, ("D", (0.0, 1.0)))
        x0, y0 = frame.nodes[n]
        ax.plot(x0 + ox * 0.025 * span, y0 + oy * 0.025 * span, mk, ms=8, color="#e377c2", mec="black",
                mew=0.6, zorder=5)
    for dof in dict.fromkeys(dof for _, dof in sens):
        mk = sensor_marks.get(dof, ("D", None))[0]
        handles.append(Line2D([], [], ls="none", marker=mk, ms=8, color="#e377c2", mec="black",
                              label=f"sensor ({dof})"))
    return sens


def _finish_structure(ax, frame, box, title, handles):
    """Equal axes on the drawing's box, the axis labels, the title, and the legend below."""
    ax.set_aspect("equal", adjustable="box")
    cx, cy = (box["lo"] + box["hi"]) / 2
    ax.set_xlim(cx - box["width"] / 2, cx + box["width"] / 2)
    ax.set_ylim(cy - box["height"] / 2, cy + box["height"] / 2)
    xlabel, ylabel = getattr(frame, "axes", ("x (m)", "y (m)"))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=11)
    ax_h = max(box["fh"] - 1.9, 0.8)  # axes height (in), roughly: the legend goes 0.65 in below it
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.65 / ax_h), fontsize=8,
              ncol=min(len(handles), 4), frameon=False)  # below the drawing: never hides it
    ax.grid(alpha=0.2)


# --------------------------------------------------------------------------
# figure 3: frequencies
# --------------------------------------------------------------------------
def frequency_std_pct(d: dict) -> list | None:
    """Per test mode, the frequency std in % of the measured frequency: stated (or the noise
    test's assumed, ``d["frequency_std_pct"]``), else a diagnosis' assumed relative noise, else None."""
    fs = d.get("frequency_std_pct")
    if fs is not None:
        return [None if v is None else float(v) for v in fs]
    rel = (d.get("noise") or {}).get("frequency")
    if rel:
        return [100.0 * float(rel)] * len(d["frequencies"]["measured"])
    return None


def _std_bands(ax, x, std):
    """The +-1 and +-2 std bands (grey) of the frequency std per mode, behind the bars."""
    s = np.array([np.nan if v is None else v for v in std], float)
    edges = np.concatenate([[x[0] - 0.5], (x[:-1] + x[1:]) / 2, [x[-1] + 0.5]]) if len(x) else []
    for k in range(len(x)):
        if not math.isfinite(s[k]):
            continue
        for m, alpha in ((2, 0.25), (1, 0.45)):
            ax.fill_between([edges[k], edges[k + 1]], -m * s[k], m * s[k], color=C_BAND, alpha=alpha, lw=0,
                            zorder=0, label=f"$\\pm${m} std" if k == 0 else None)


def plot_frequencies(d: dict, path: str) -> dict:
    """Measured / initial / updated frequencies (Hz) and the error (%) per mode, the latter
    with the +-1 and +-2 std bands of the stated (or assumed) frequency std (``frequency_std_pct``).

    Returns ``modes``, ``measured``, ``initial``, ``updated``, ``error_initial``,
    ``error_updated`` (%), ``std_pct`` (per mode, or None), ``bands`` ({"1": [(low, high)],
    "2": [...]} in %, per mode) and the ``caption``."""
    plt = _plt()
    fr, er = d["frequencies"], d["frequency_errors_pct"]
    meas, init, upd = (list(map(float, fr[k])) for k in ("measured", "initial", "updated"))
    e_i, e_u = list(map(float, er["initial"])), list(map(float, er["updated"]))
    n = len(meas)
    modes = list(range(1, n + 1))
    x = np.arange(n)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(min(max(9.0, 1.3 * n + 4), 16.0), 4.2))
    w = 0.27
    a1.bar(x - w, meas, w, label="measured", color=C_MEASURED)
    a1.bar(x, init, w, label="initial model", color=C_INITIAL)
    a1.bar(x + w, upd, w, label="updated model", color=C_UPDATED)
    pos = [v for v in meas + init + upd if v > 0]
    if pos and max(pos) / min(pos) > 20:
        a1.set_yscale("log")
    a1.set_xticks(x)
    a1.set_xticklabels([str(m) for m in modes])
    a1.set_xlabel("test mode")
    a1.set_ylabel("frequency (Hz)")
    a1.set_title("Frequencies: measured, initial, updated")
    a1.legend(fontsize=8)
    a1.grid(axis="y", alpha=0.3, which="both")
    w2 = 0.38
    b1 = a2.bar(x - w2 / 2, e_i, w2, label="initial model", color=C_INITIAL)
    b2 = a2.bar(x + w2 / 2, e_u, w2, label="updated model", color=C_UPDATED)
    for bars, vals in ((b1, e_i), (b2, e_u)):
        for b, v in zip(bars, vals):
            a2.annotate(f"{v:.2f}", (b.get_x() + b.get_width() / 2, v), xytext=(0, 2 if v >= 0 else -2),
                        textcoords="offset points", ha="center", va="bottom" if v >= 0 else "top", fontsize=7)
    a2.axhline(0.0, color="black", lw=0.8)
    std = frequency_std_pct(d)
    bands = None
    if std is not None:
        _std_bands(a2, x, std)
        bands = {str(m): [None if v is None else (-m * v, m * v) for v in std] for m in (1, 2)}
    lim = max([abs(v) for v in e_i + e_u] + [2 * v for v in (std or []) if v is not None] + [1e-3])
    a2.set_ylim(-1.25 * lim, 1.25 * lim)
    a2.set_xticks(x)
    a2.set_xticklabels([str(m) for m in modes])
    a2.set_xlabel("test mode")
    a2.set_ylabel("frequency error (FE - test)/test (%)")
    a2.set_title("Frequency error before / after updating" + ("" if std is None else ", grey: the noise"))
    a2.legend(fontsize=8)
    a2.grid(axis="y", alpha=0.3)
    _save(plt, fig, path)
    caption = ("Frequencies per test mode (left) and their error in % (right), before (orange) and after (blue) "
               "the update" + (". No frequency std stated: no noise bands." if std is None else
                               "; grey: +-1 and +-2 std of the stated (or assumed) frequency noise. Look for the "
                               "blue bars inside the grey bands: the updated model is then as close as the noise."))
    return {"modes": modes, "measured": meas, "initial": init, "updated": upd,
            "error_initial": e_i, "error_updated": e_u, "std_pct": std, "bands": bands, "caption": caption}


# --------------------------------------------------------------------------
# figure 4: MAC matrices
# --------------------------------------------------------------------------
def plot_mac(d: dict, path: str) -> dict:
    """MAC heat maps (test modes x FE modes) of the initial and updated models;
    the paired cells are outlined.  Returns the matrices and pairings plotted."""
    plt = _plt()
    from matplotlib.patches import Rectangle

    mats = {w: np.asarray(d["mac_matrix"][w], float) for w in ("initial", "updated")}
    pairs = {"initial": d["pairing"]["initial_fe_modes"], "updated": d["pairing"]["updated_fe_modes"]}
    nt, nf = mats["initial"].shape
    fig, axes = plt.subplots(1, 2, figsize=(min(max(9.0, 0.9 * nf + 2.5), 18.0), min(max(3.6, 0.55 * nt + 2), 10.0)))
    im = None
    for ax, which in zip(axes, ("initial", "updated")):
        m = mats[which]
        im = ax.imshow(m, vmin=0.0, vmax=1.0, cmap="Blues", aspect="auto")
        if m.size <= 600:
            for i in range(m.shape[0]):
                for j in range(m.shape[1]):
                    ax.text(j, i, f"{m[i, j]:.2f}", ha="center", va="center", fontsize=7,
                            color="white" if m[i, j] > 0.6 else "black")
        for i, fe in enumerate(pairs[which]):
            ax.add_patch(Rectangle((fe - 1 - 0.5, i - 0.5), 1, 1, fill=False, ec=C_SELECTED, lw=1.6))
        ax.set_xticks(range(m.shape[1]))
        ax.set_xticklabels([str(j + 1) for j in range(m.shape[1])], fontsize=8)
        ax.set_yticks(range(m.shape[0]))
        ax.set_yticklabels([str(i + 1) for i in range(m.shape[0])], fontsize=8)
        ax.set_xlabel("FE mode")
        ax.set_ylabel("test mode")
        ax.set_title(f"MAC, {which} model (paired cells outlined)")
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    cax = make_axes_locatable(axes[1]).append_axes("right", size="3%", pad=0.1)
    fig.colorbar(im, cax=cax, label="MAC (-)")
    _save(plt, fig, path)
    return {"initial": mats["initial"].tolist(), "updated": mats["updated"].tolist(), "pairing": pairs,
            "caption": ("MAC of every test mode (rows) with every model mode (columns), before (left) and after "
                        "(right) the update; the paired cells are outlined in red. Look for a dark diagonal on "
                        "the right: each test mode then pairs with one model mode at a MAC near 1.")}
