"""The mode shapes of the report: each test mode measured beside the initial and the updated
model's paired mode, scaled to the measured one by least squares.

``mode_shape_dict(result)`` gives the shapes for ``report.json`` (``"mode_shapes"``): at the
sensors, and for frames the nodal translations of the same modes (scaled alike);
``plot_mode_shapes(d, frame_or_view_or_None, path)`` draws them -- a plane frame's deformed
shape in its plane, a space frame's in three views (plan and two elevations), a matrix model's
per sensor.
"""
from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from cre_nlp.report.plotting import C_INITIAL, C_MEASURED, C_UPDATED, _plt, _save

#: the views of a space frame: (title, horizontal axis, vertical axis) as coordinate indices
SPACE_VIEWS = (("plan (x, y)", 0, 1), ("elevation (x, z)", 0, 2), ("elevation (y, z)", 1, 2))
#: the largest drawn displacement, as a share of the structure's span
AMPLITUDE = 0.15


def ls_scale(measured: np.ndarray, model: np.ndarray) -> np.ndarray:
    """Per mode (column), the factor a that makes ``a * model`` closest to ``measured`` in least squares."""
    den = np.sum(model * model, axis=0)
    return np.where(den > 0, np.sum(model * measured, axis=0) / np.where(den > 0, den, 1.0), 0.0)


def _nodal(frame: Any, labels: tuple, phi: np.ndarray) -> dict:
    """{translation dof: (n_nodes, n_modes) list} of the mode shapes ``phi`` (rows: ``labels``),
    0 where a DOF is fixed."""
    index = {tuple(lab): i for i, lab in enumerate(labels)}
    out = {}
    for dof in frame.translations:
        rows = np.zeros((len(frame.nodes), phi.shape[1]))
        for k, n in enumerate(frame.nodes):
            i = index.get((n, dof))
            if i is not None:
                rows[k] = phi[i]
        out[dof] = rows.tolist()
    return out


def mode_shape_dict(result: Any) -> dict:
    """The shapes of the report (an ``UpdateResult``): ``sensors`` [[node, dof]], ``measured``,
    ``initial`` and ``updated`` at the sensors ((n_sensors, n_modes) lists; the models' paired
    modes, ``initial_fe_modes`` / ``updated_fe_modes``, times their least-squares ``scale``), and
    for frames ``nodal``: ``nodes`` (ids), ``dofs`` (translations) and per model {dof:
    (n_nodes, n_modes)} of the same scaled modes."""
    test = result.test
    idx0 = result.final.sensor_idx if result.initial_sensor_idx is None else result.initial_sensor_idx
    fe0, fe1 = np.asarray(result.initial_pairing.fe), np.asarray(result.updated_pairing.fe)
    phi0, phi1 = result.initial_modes.phi[:, fe0], result.updated_modes.phi[:, fe1]
    a0 = ls_scale(test.shapes, phi0[idx0])
    a1 = ls_scale(test.shapes, phi1[result.final.sensor_idx])
    out = {"modes": list(range(1, test.n_modes + 1)), "sensors": [[n, dof] for n, dof in test.sensors],
           "initial_fe_modes": (fe0 + 1).tolist(), "updated_fe_modes": (fe1 + 1).tolist(),
           "measured": np.asarray(test.shapes, float).tolist(),
           "initial": (phi0[idx0] * a0).tolist(), "updated": (phi1[result.final.sensor_idx] * a1).tolist(),
           "scale": {"initial": a0.tolist(), "updated": a1.tolist()}}
    frame = getattr(result.model, "frame", None)
    if frame is not None:
        lab0 = result.working(()).model.dof_labels
        lab1 = result.working(result.active).model.dof_labels
        out["nodal"] = {"nodes": list(frame.nodes), "dofs": list(frame.translations),
                        "initial": _nodal(frame, lab0, phi0 * a0), "updated": _nodal(frame, lab1, phi1 * a1)}
    return out


# --------------------------------------------------------------------------
# drawing
# --------------------------------------------------------------------------
def _space_frame(view: Any) -> Any:
    """The frame with 3D nodes behind ``view`` (a frame, or ``figures.oblique_view``'s stand-in), or None."""
    frame = getattr(view, "frame", view)
    first = next(iter(frame.nodes.values()), ())
    return frame if len(first) == 3 else None


def plot_mode_shapes(d: dict, frame: Any, path: str | os.PathLike) -> dict | None:
    """Each test mode measured (black) vs the initial (orange, dashed) and the updated model's
    (blue) paired mode scaled to it by least squares: a frame's deformed shape (a space frame's
    in plan and two elevations), or per sensor for a matrix model (``frame`` None).

    Returns the data plotted: ``modes``, ``sensors``, ``measured`` / ``initial`` / ``updated``
    ((n_sensors, n_modes) at the sensors), for frames ``nodes`` and ``nodal`` ({model: {dof:
    (n_nodes, n_modes)}}) and ``views``, the ``mac`` of each pair, and the ``caption``; None
    without ``d["mode_shapes"]``."""
    ms = d.get("mode_shapes")
    if not ms or not ms["modes"]:
        return None
    plt = _plt()
    mac = d.get("mac", {})
    out = {k: ms[k] for k in ("modes", "sensors", "measured", "initial", "updated")}
    out["mac"] = {w: list(mac.get(w, [])) for w in ("initial", "updated")}
    if frame is None or "nodal" not in ms:
        fig = _sensor_bars(plt, ms, out["mac"])
        out["views"] = ["sensors"]
        out["caption"] = ("Mode shapes at the sensors: bars measured, lines the initial (orange) and updated "
                          "(blue) model's paired modes scaled to the measured by least squares. Look for the "
                          "sensors where the initial model departs from the bars and the updated one does not.")
    else:
        space = _space_frame(frame)
        geo = space if space is not None else frame
        views = SPACE_VIEWS if space is not None else (("in plane (x, y)", 0, 1),)
        fig = _deformed(plt, geo, ms, views, out["mac"])
        out.update(nodes=ms["nodal"]["nodes"], nodal={w: ms["nodal"][w] for w in ("initial", "updated")},
                   views=[v[0] for v in views])
        out["caption"] = ("Mode shapes: the structure (grey) deformed by the initial (orange, dashed) and the "
                          "updated model's (blue) paired modes, scaled to the measured by least squares; the "
                          "measured components are the black sticks at the sensors. Look for the modes where "
                          "the sticks follow the blue shape but not the orange one.")
    _save(plt, fig, path)
    return out


def _grid(plt, n_panels, n_cols, w, h):
    rows = math.ceil(n_panels / n_cols)
    fig, axes = plt.subplots(rows, n_cols, figsize=(w * n_cols, h * rows), squeeze=False)
    for ax in axes.flat[n_panels:]:
        ax.set_visible(False)
    return fig, list(axes.flat)


def _mode_title(ms, i, mac):
    parts = [f"test mode {ms['modes'][i]}"]
    for w, key in (("initial", "initial_fe_modes"), ("updated", "updated_fe_modes")):
        m = f", MAC {mac[w][i]:.3f}" if i < len(mac[w]) else ""
        parts.append(f"{w}: FE {ms[key][i]}{m}")
    return "\n".join([parts[0], "; ".join(parts[1:])])


def _sensor_bars(plt, ms, mac):
    """A matrix model's modes per sensor: measured bars, the models' lines."""
    meas, init, upd = (np.asarray(ms[k], float) for k in ("measured", "initial", "updated"))
    n_s, n_m = meas.shape
    fig, axes = _grid(plt, n_m, 1 if n_s > 24 else 2, min(max(6.0, 0.22 * n_s + 3), 16.0), 2.6)
    x = np.arange(n_s)
    labels = [f"{n}:{dof}" for n, dof in ms["sensors"]]
    for i in range(n_m):
        ax = axes[i]
        ax.bar(x, meas[:, i], 0.7, color="#cccccc", edgecolor=C_MEASURED, lw=0.5, label="measured")
        ax.plot(x, init[:, i], "o--", color=C_INITIAL, ms=3, lw=1.0, label="initial model")
        ax.plot(x, upd[:, i], "s-", color=C_UPDATED, ms=3, lw=1.0, label="updated model")
        ax.axhline(0.0, color="black", lw=0.5)
        step = max(1, math.ceil(n_s / 40))
        ax.set_xticks(x[::step])
        ax.set_xticklabels(labels[::step], rotation=90, fontsize=6)
        ax.set_ylabel("component")
        ax.set_title(_mode_title(ms, i, mac), fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    return fig


def _deformed(plt, frame, ms, views, mac):
    """The deformed frame per mode and view, the measured components as sticks at the sensors."""
    from matplotlib.collections import LineCollection

    nodes = ms["nodal"]["nodes"]
    dofs = ms["nodal"]["dofs"]
    xyz = np.array([frame.nodes[n] for n in nodes], float)
    pos = {n: k for k, n in enumerate(nodes)}
    span = max(float(np.ptp(xyz, axis=0).max()), 1e-12)
    conn = np.array([[pos[e.nodes[0]], pos[e.nodes[1]]] for e in frame.elements], int)
    disp = {w: np.stack([np.asarray(ms["nodal"][w][dof], float) for dof in dofs], axis=1)  # (nodes, dims, modes)
            for w in ("initial", "updated")}
    meas = np.asarray(ms["measured"], float)
    n_m = meas.shape[1]
    n_cols = len(views) if len(views) > 1 else min(n_m, 3)
    fig, axes = _grid(plt, n_m * len(views), n_cols, 4.2 if len(views) > 1 else 4.6, 3.4)
    for i in range(n_m):
        big = max(np.abs(disp["updated"][:, :, i]).max(), np.abs(meas[:, i]).max(), 1e-300)
        s = AMPLITUDE * span / big
        for v, (name, h, vv) in enumerate(views):
            ax = axes[i * len(views) + v] if len(views) > 1 else axes[i]
            ax.add_collection(LineCollection(xyz[conn][:, :, [h, vv]], colors="#bbbbbb", lw=1.0))
            for w, style in (("initial", {"color": C_INITIAL, "ls": "--", "lw": 1.3}),
                             ("updated", {"color": C_UPDATED, "ls": "-", "lw": 1.6})):
                moved = xyz[:, [h, vv]] + s * disp[w][:, [h, vv], i]
                ax.add_collection(LineCollection(moved[conn], **style))
            for k, (n, dof) in enumerate(ms["sensors"]):
                if dof not in dofs or n not in pos or dofs.index(dof) not in (h, vv):
                    continue
                p0 = xyz[pos[n], [h, vv]]
                p1 = p0.copy()
                p1[0 if dofs.index(dof) == h else 1] += s * meas[k, i]
                ax.plot(*zip(p0, p1), color=C_MEASURED, lw=2.0, solid_capstyle="round")
                ax.plot(*p1, "o", color=C_MEASURED, ms=3.5)
            ax.set_aspect("equal", adjustable="datalim")
            ax.autoscale_view()
            ax.margins(0.08)
            ax.tick_params(labelsize=7)
            ax.set_title((_mode_title(ms, i, mac) + "\n" if v == 0 else "\n\n") + name, fontsize=8)
    from matplotlib.lines import Line2D

    axes[0].legend(handles=[Line2D([], [], color="#bbbbbb", lw=1, label="undeformed"),
                            Line2D([], [], color=C_INITIAL, ls="--", label="initial model"),
                            Line2D([], [], color=C_UPDATED, label="updated model"),
                            Line2D([], [], color=C_MEASURED, lw=2, marker="o", ms=3, label="measured")],
                   fontsize=6, loc="best")
    return fig
