"""The report of an identification (``cre-nlp identify --report DIR``): the
stabilization diagram with the picked poles, the picked modes' auto-MAC, and a
table of frequency, damping, MPC and their stds (Markdown and JSON)."""
from __future__ import annotations

import os
import tempfile
from typing import Any

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.io.outputs import atomic_write_json, atomic_write_text
from cre_nlp.report.figures import _plt, _save
from cre_nlp.report.html import identification_page

#: the figures: (name, function, caption)
FIGURES = (("stabilization", "plot_stabilization",
            ("Every pole by frequency and model order: a mode is a column of stable poles (filled); "
             "the picked poles are ringed, one per mode.")),
           ("auto_mac", "plot_auto_mac",
            ("MAC of the picked modes with each other: the off-diagonal cells should be pale, "
             "or two picked modes are the same mode.")))


def auto_mac(shapes):
    """(n_modes, n_modes) MAC matrix of the columns of ``shapes``."""
    s = np.asarray(shapes, float)
    g = s.T @ s
    d = np.diag(g)
    return g ** 2 / np.outer(d, d)


def plot_stabilization(ident, path):
    """Stabilization diagram: every pole (frequency x model order), stable ones
    filled, the picked poles ringed.  Returns the plotted data."""
    plt = _plt()
    st = ident.stabilization
    orders = np.asarray(st["orders"])
    Fn, Lab = np.asarray(st["freq"]), np.asarray(st["stable"])
    fig, ax = plt.subplots(figsize=(8, 4.5))
    oo = np.broadcast_to(orders, Fn.shape)
    ok = np.isfinite(Fn)
    unstable, stable = ok & (Lab != 1), ok & (Lab == 1)
    ax.plot(Fn[unstable], oo[unstable], "x", ms=3, color="#bbbbbb", label="pole")
    ax.plot(Fn[stable], oo[stable], "o", ms=3, color="#4c72b0", label="stable pole")
    picked = np.array(st["picked"], float).reshape(-1, 2)
    ax.plot(picked[:, 1], picked[:, 0], "o", ms=10, mfc="none", mec="#c44e52", mew=1.5, label="picked")
    for i, f in enumerate(ident.freq):
        ax.axvline(f, color="#c44e52", lw=0.6, alpha=0.5)
        ax.annotate(f"{i + 1}", (f, orders.max()), textcoords="offset points", xytext=(2, 4), fontsize=8,
                    color="#c44e52")
    lo, hi = st["band"]
    ax.set_xlim(lo, hi)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("model order")
    ax.set_title("Stabilization diagram (SSI-cov)")
    ax.legend(loc="lower right", fontsize=8)
    _save(plt, fig, path)
    return {"stable": int(stable.sum()), "poles": int(ok.sum()), "picked": picked.tolist()}


def plot_auto_mac(ident, path):
    """The picked modes' auto-MAC matrix.  Returns it."""
    plt = _plt()
    A = auto_mac(ident.shapes)
    n = len(A)
    fig, ax = plt.subplots(figsize=(1.2 + 0.6 * n, 1.0 + 0.6 * n))
    im = ax.imshow(A, vmin=0, vmax=1, cmap="Blues")
    for i in range(n):
        for j in range(n):
            ax.text(j, i, f"{A[i, j]:.2f}", ha="center", va="center", fontsize=8,
                    color="white" if A[i, j] > 0.6 else "black")
    ax.set_xticks(range(n), [str(i + 1) for i in range(n)])
    ax.set_yticks(range(n), [str(i + 1) for i in range(n)])
    ax.set_xlabel("mode")
    ax.set_ylabel("mode")
    ax.set_title("Auto-MAC of the picked modes")
    fig.colorbar(im, ax=ax, fraction=0.046)
    _save(plt, fig, path)
    return A.tolist()


def how(ident: Any) -> str:
    """How the identification ran, in one sentence (its method and settings)."""
    s = ident.settings
    if "fs_hz" in s:  # time records, SSI
        return (f"{ident.method}; {len(ident.channels)} channels, {s['n_samples']} samples at {s['fs_hz']:g} Hz "
                f"({s['n_samples'] / s['fs_hz']:.0f} s); {s['block_rows']} block rows, model orders "
                f"{s['orders'][0]}..{s['orders'][1]} (step {s['order_step']}); band {s['band_hz'][0]:g}-"
                f"{s['band_hz'][1]:g} Hz; {ident.seconds:.1f} s.")
    return (f"{ident.method}; {len(ident.channels)} FRFs ({s['quantity']}), {s['frequency_lines']} frequency "
            f"lines in {s['band_hz'][0]:g}-{s['band_hz'][1]:g} Hz; model orders {s['orders'][0]}.."
            f"{s['orders'][1]}; {ident.seconds:.1f} s.")


def markdown(ident: Any, figures: dict) -> str:
    """The text of ``report.md``; ``figures`` maps figure names to PNG file names."""
    lines = [f"# Identification: {ident.source}", "", how(ident), "",
             "| mode | frequency [Hz] | std [Hz] | damping [%] | std [%] | MPC | shape std (median / max) |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for i in range(ident.n_modes):
        sd = ident.shape_std[:, i]
        lines.append(f"| {i + 1} | {ident.freq[i]:.5g} | {ident.freq_std[i]:.3g} | {100 * ident.damping[i]:.3f} | "
                     f"{100 * ident.damping_std[i]:.3f} | {ident.mpc[i]:.4f} | {np.median(sd):.3g} / {sd.max():.3g} |")
    lines += ["", ("Shapes are real (the closest real vector to each complex shape), scaled to a largest "
                   "component of +1; the shape std is in that scale."), "",
              "How each std was obtained:", "",
              f"- frequency: {ident.std_method['frequency']}",
              f"- shape: {ident.std_method['shape']}",
              f"- damping: {ident.std_method['damping']}",
              *([f"- segments in which each mode was found: {ident.std_method['segments_found']}"]
                if "segments_found" in ident.std_method else []), ""]
    for title, name in (("Stabilization diagram", "stabilization"), ("Auto-MAC", "auto_mac")):
        lines += [f"## {title}", "", f"![{title}]({figures[name]})", ""]
    return "\n".join(lines)


def write_identification_report(ident: Any, directory: str | os.PathLike) -> dict:
    """Write ``report.html``, ``report.md``, ``identification.json``, ``stabilization.png`` and
    ``auto_mac.png`` into ``directory``.  Returns {name: path}."""
    _plt()
    directory = os.fspath(directory)
    try:
        os.makedirs(directory, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{directory}: cannot create the report directory: {exc.strerror}") from None
    figures = {name: f"{name}.png" for name, _, _ in FIGURES}
    data = ident.to_dict()
    svgs = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, fn_name, caption in FIGURES:
            fn = globals()[fn_name]
            data[name] = fn(ident, os.path.join(directory, figures[name]))
            fn(ident, os.path.join(tmp, f"{name}.svg"))
            with open(os.path.join(tmp, f"{name}.svg"), encoding="utf-8") as fh:
                svgs.append((name, fh.read(), caption))
    out = {"json": os.path.join(directory, "identification.json"), "markdown": os.path.join(directory, "report.md"),
           "html": os.path.join(directory, "report.html")}
    atomic_write_json(out["json"], data, "the identification report")
    atomic_write_text(out["markdown"], markdown(ident, figures), "the report")
    atomic_write_text(out["html"], identification_page(data, how(ident), svgs), "the HTML report")
    out.update({k: os.path.join(directory, v) for k, v in figures.items()})
    return out
