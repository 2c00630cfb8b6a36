"""The report's figures of the noise: the per-mode residuals in the stated std before and after
the update (``plot_residuals``) and the noise test's null draws against the data's statistics
(``plot_noise_test``).  Both read the JSON report only (``report.text.result_dict``:
``mode_consistency``, ``mode_consistency_initial``, ``noise_test``)."""
from __future__ import annotations

import math
import os

import numpy as np

from cre_nlp.report.plotting import C_BAND, C_INITIAL, C_MEASURED, C_SELECTED, C_UPDATED, _plt, _save


def _column(rows: list, key: str) -> list:
    return [None if r.get(key) is None else float(r[key]) for r in rows]


def _bars(ax, x, w, values, color, label):
    v = [np.nan if a is None else a for a in values]
    return ax.bar(x, v, w, color=color, label=label, edgecolor="black", linewidth=0.4)


def plot_residuals(d: dict, path: str | os.PathLike) -> dict | None:
    """Per test mode, the residuals of the initial and the updated model in the stated (or
    assumed) std: the frequency residual z = (FE - test) / std with the +-1 and +-2 std bands,
    and the shape residual sqrt(chi2 / dof) (1: as large as the stated noise) with its chi2 and
    dof.  Returns ``modes``, ``freq_z`` / ``shape_chi2`` / ``shape_ratio`` ({"initial",
    "updated"}), ``dof``, ``beyond`` and the ``caption``; None without residuals."""
    upd = d.get("mode_consistency") or []
    init = d.get("mode_consistency_initial") or []
    if not upd and not init:
        return None
    plt = _plt()
    rows = {"initial": init, "updated": upd}
    modes = [r["mode"] for r in (upd or init)]
    data = {"modes": modes,
            "freq_z": {w: _column(r, "freq_z") for w, r in rows.items()},
            "shape_chi2": {w: _column(r, "shape_chi2") for w, r in rows.items()},
            "shape_ratio": {w: _column(r, "shape_ratio") for w, r in rows.items()},
            "dof": [r["dof"] for r in (upd or init)],
            "beyond": {w: [bool(x["beyond"]) for x in r] for w, r in rows.items()}}
    n = len(modes)
    x = np.arange(n)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(min(max(9.0, 1.3 * n + 4), 16.0), 4.2))
    w = 0.38
    for ax in (a1,):
        ax.axhspan(-2, 2, color=C_BAND, alpha=0.25, lw=0, label="$\\pm$2 std")
        ax.axhspan(-1, 1, color=C_BAND, alpha=0.45, lw=0, label="$\\pm$1 std")
    for k, (which, color) in enumerate((("initial", C_INITIAL), ("updated", C_UPDATED))):
        if rows[which]:
            _bars(a1, x + (k - 0.5) * w, w, data["freq_z"][which], color, f"{which} model")
            bars = _bars(a2, x + (k - 0.5) * w, w, data["shape_ratio"][which], color, f"{which} model")
            for b, c, dof in zip(bars, data["shape_chi2"][which], data["dof"]):
                if c is not None and dof:
                    a2.annotate(f"{c:.3g}/{dof}", (b.get_x() + b.get_width() / 2, b.get_height()), xytext=(0, 2),
                                textcoords="offset points", ha="center", va="bottom", fontsize=6, rotation=90)
    zs = [abs(v) for vs in data["freq_z"].values() for v in vs if v is not None and math.isfinite(v)]
    if zs and max(zs) > 10:
        a1.set_yscale("symlog", linthresh=2.0)
    a1.axhline(0.0, color="black", lw=0.8)
    a2.axhline(1.0, color=C_MEASURED, lw=1.0, ls="--", label="as large as the stated noise")
    rs = [v for vs in data["shape_ratio"].values() for v in vs if v is not None and v > 0]
    if rs and max(rs) / max(min(rs), 1e-12) > 30:
        a2.set_yscale("log")
    for ax, title, ylabel in ((a1, "Frequency residual per mode", "(FE - test) / frequency std"),
                              (a2, "Shape residual per mode (labels: chi2/dof)", "sqrt(shape chi2 / dof)")):
        ax.set_xticks(x)
        ax.set_xticklabels([str(m) for m in modes])
        ax.set_xlabel("test mode")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.legend(fontsize=7)
        ax.grid(axis="y", alpha=0.3, which="both")
    _save(plt, fig, path)
    data["caption"] = ("Residuals of each test mode in the stated (or assumed) std, before (orange) and after "
                       "(blue) the update. Look for the blue bars inside the grey +-2 std band and the shape "
                       "residuals near 1: then the updated model explains the data to within the noise.")
    return data


def _strip(ax, draws, statistic, threshold, color, xlabel):
    """The null draws as dots (a histogram beyond 60 of them), the data's statistic as a red
    line and the test's threshold as a dashed one; a log axis when they span decades."""
    v = np.asarray([a for a in draws if a is not None], float)
    allv = [a for a in list(v) + [statistic, threshold] if a is not None and math.isfinite(a)]
    log = bool(allv) and min(allv) > 0 and max(allv) / min(allv) > 50
    if log:
        ax.set_xscale("log")
    if v.size > 60:
        bins = np.geomspace(v.min(), v.max(), 30) if log and v.min() > 0 else 30
        ax.hist(v, bins=bins, color=color, alpha=0.7, label=f"{v.size} null draws")
    else:
        jitter = np.random.default_rng(0).uniform(-0.3, 0.3, v.size)
        ax.plot(v, jitter, "o", color=color, ms=5, alpha=0.8, label=f"{v.size} null draws")
        ax.set_ylim(-1, 1)
        ax.set_yticks([])
    if threshold is not None and math.isfinite(threshold):
        ax.axvline(threshold, color=C_MEASURED, ls="--", lw=1.2, label=f"threshold {threshold:.3g}")
    if statistic is not None and math.isfinite(statistic):
        ax.axvline(statistic, color=C_SELECTED, lw=2.0, label=f"the data: {statistic:.4g}")
    ax.set_xlabel(xlabel)
    ax.legend(fontsize=7, loc="best")
    ax.grid(axis="x", alpha=0.3, which="both")


def _noise_panels(nt):
    """The panels of ``plot_noise_test``: (name, draws, statistic, threshold, p, x label)."""
    if nt["tests_data"]:
        chi2, lr = nt["data"]
        return [("model chi2", nt["chi2_draws"], chi2, nt.get("chi2_threshold"), nt.get("p_model"),
                 "the model's chi2 in the stated std"),
                ("best likelihood ratio", nt["lr_draws"], lr, nt.get("lr_threshold"), nt.get("p_lr"),
                 "the best candidates' likelihood ratio")]
    return [("eps^q", nt["eps_draws"], nt["data_eps"], nt["eps_threshold"], nt["p_eps"],
             "global CRE error $\\varepsilon^q$ of the nominal model"),
            ("share removed", nt["removal_draws"], nt["data_removal"], nt["removal"], nt["p_removal"],
             "share of the CRE the best single candidate removes")]


def plot_noise_test(d: dict, path: str | os.PathLike) -> dict | None:
    """The noise test's null draws (the stated noise on the nominal model) against the data's
    statistics: the model's chi2 and the best likelihood ratio under a test at a stated level,
    else eps^q and the best candidate's share of the CRE removed; p-values and the level in
    the titles.  Returns ``panels`` [{name, draws, statistic, threshold, p}], ``statistic``
    (the data's, as in ``d["noise_test"]``), ``level``, ``alpha`` and the ``caption``; None
    without a noise test."""
    nt = d.get("noise_test")
    if not nt or not nt.get("draws"):
        return None
    plt = _plt()
    panels = _noise_panels(nt)
    fig, axes = plt.subplots(1, len(panels), figsize=(11.0, 3.6))
    for ax, (name, draws, stat, thr, p, xlabel), color in zip(axes, panels, (C_INITIAL, C_UPDATED)):
        _strip(ax, draws, stat, thr, color, xlabel)
        lev = f"level {nt['alpha']:g}" if nt.get("alpha") is not None else f"rule {nt['rule']}"
        ax.set_title(f"{name}: p = {p:.3g} ({lev})" if p is not None else name, fontsize=10)
    head = (f"Noise test at level {nt['level']:g} (two tests at {nt['alpha']:g}): " if nt.get("level") is not None
            else f"Noise floor (rule {nt['rule']}): ")
    fig.suptitle(head + f"{nt['draws']} of at most {nt['planned']} draws of the noise on the nominal model",
                 fontsize=10)
    _save(plt, fig, path)
    statistic = list(nt["data"]) if nt["tests_data"] else [nt["data_eps"], nt["data_removal"]]
    return {"panels": [{"name": n, "draws": list(dr), "statistic": s, "threshold": t, "p": p}
                       for n, dr, s, t, p, _ in panels],
            "statistic": statistic, "level": nt.get("level"), "alpha": nt.get("alpha"),
            "caption": ("The noise test: each dot is one draw of the stated noise on the nominal model; the red "
                        "line is the data's statistic. Look for the red line beyond the dashed threshold: then "
                        "the data are not explained by noise alone (p in the titles).")}
