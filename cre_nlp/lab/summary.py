"""``OUT/summary.md`` of a study: what ran, a table of the metrics per group, the
standard plots the grid's axes call for, and the study's own part."""
from __future__ import annotations

import json
import math
import os
from typing import Any

from cre_nlp.errors import InputError
from cre_nlp.lab.rows import error_text, last_per_key, plain, run_key, write_atomically


def _num(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x


def _median(vals):
    xs = sorted(x for x in map(_num, vals) if math.isfinite(x))
    if not xs:
        return float("nan")
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def _cell(x, digits=3):
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, (int,)) and not isinstance(x, bool):
        return str(x)
    if abs(x) >= 1e4 or (abs(x) < 1e-3 and x != 0):
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


METRICS = [("hit", "hit rate", "mean"), ("hit_fraction", "hit fraction (mean)", "mean"),
           ("param_error", "param. error (median)", "median"),
           ("freq_error_pct", "freq. error % (median)", "median"),
           ("heldout_error_pct", "held-out freq. error % (median)", "median"),
           ("wall_seconds", "wall s (median)", "median"), ("iterations", "iterations (median)", "median"),
           ("peak_rss_mb", "peak MB (max)", "max")]


def group_table(rows: list[dict], by: list[str], metrics: list[tuple] = METRICS) -> str:
    """Markdown table of the metrics per group of ``by`` axes."""
    groups = {}
    for r in rows:
        groups.setdefault(tuple(plain(r.get(a)) if not isinstance(r.get(a), list) else json.dumps(r.get(a))
                                for a in by), []).append(r)
    present = [(k, lab, how) for k, lab, how in metrics if any(k in r for r in rows)]
    head = "| " + " | ".join(list(by) + ["runs", "errors"] + [lab for _, lab, _ in present]) + " |"
    lines = [head, "|" + "---|" * (len(by) + 2 + len(present))]
    for g, rs in groups.items():
        vals = []
        for k, _, how in present:
            xs = [r.get(k) for r in rs if k in r and r.get(k) not in (None, "")]
            if how == "mean":
                nums = [float(bool(x) if isinstance(x, bool) else _num(x)) for x in xs]
                nums = [x for x in nums if math.isfinite(x)]
                vals.append(sum(nums) / len(nums) if nums else float("nan"))
            elif how == "max":
                nums = [x for x in map(_num, xs) if math.isfinite(x)]
                vals.append(max(nums) if nums else float("nan"))
            else:
                vals.append(_median(xs))
        n_err = sum(str(r.get("status", "")).startswith("error") for r in rs)
        lines.append("| " + " | ".join([str(x) for x in g] + [str(len(rs)), str(n_err)] + [_cell(v) for v in vals]) + " |")
    return "\n".join(lines)


def _pyplot():
    """matplotlib's pyplot on the Agg back-end (ImportError without matplotlib: ``_plots`` says so)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save_png(plt, fig, path):
    """Write the figure to ``path`` whole or not at all, close it; returns ``path``."""
    fig.tight_layout()
    try:
        write_atomically(path, lambda fh: fig.savefig(fh, format="png", dpi=110), binary=True)
    finally:
        plt.close(fig)
    return path


def plot_hit_rate(rows: list[dict], path: str, x: str = "noise", series: str = "formulation", panel: str = "case",
                  y: str = "hit") -> str | None:
    """Hit rate vs noise per formulation (one panel per case).  Returns the path or None."""
    plt = _pyplot()
    rows = [r for r in rows if y in r and x in r]
    if not rows:
        return None
    panels = sorted({str(r.get(panel, "")) for r in rows})  # an axis the grid lacks: one panel
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.4), squeeze=False)
    names = sorted({str(r.get(series, "")) for r in rows})
    span = (max(_num(r[x]) for r in rows) - min(_num(r[x]) for r in rows)) or 1.0
    styles = ["-", "--", "-.", ":"]
    for ax, pn in zip(axes[0], panels):
        for k, s in enumerate(names):
            pts = {}
            for r in rows:
                if str(r.get(panel, "")) == pn and str(r.get(series, "")) == s:
                    pts.setdefault(_num(r[x]), []).append(float(bool(r[y])) if isinstance(r[y], bool) else _num(r[y]))
            xs = sorted(pts)
            dx = 0.012 * span * (k - (len(names) - 1) / 2)  # a small offset: coinciding series stay visible
            ax.plot([v + dx for v in xs], [sum(pts[v]) / len(pts[v]) for v in xs], marker="o", ms=4,
                    ls=styles[k % len(styles)], label=s or y)
        ax.set_title(pn)
        ax.set_xlabel(x)
        ax.set_ylabel(f"{y} rate")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    return _save_png(plt, fig, path)


def plot_time_vs_dofs(rows: list[dict], path: str, x: str = "dofs", y: str = "wall_seconds",
                      series: str = "formulation", ref: str = "eigsh_seconds") -> str | None:
    """Time vs DOF per formulation, log-log, with the eigsh reference line."""
    plt = _pyplot()
    rows = [r for r in rows if x in r and math.isfinite(_num(r.get(y))) and math.isfinite(_num(r.get(x)))
            and not str(r.get("status", "")).startswith(("error", "skipped"))]
    if not rows:
        return None
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for s in sorted({str(r.get(series, "")) for r in rows}):  # an axis the grid lacks: one series
        pts = {}
        for r in rows:
            if str(r.get(series, "")) == s:
                pts.setdefault(_num(r[x]), []).append(_num(r[y]))
        xs = sorted(pts)
        ax.loglog(xs, [_median(pts[v]) for v in xs], marker="o", label=s or y)
    refs = {}
    for r in rows:
        if math.isfinite(_num(r.get(ref))):
            refs.setdefault(_num(r[x]), []).append(_num(r[ref]))
    if refs:
        xs = sorted(refs)
        ax.loglog(xs, [_median(refs[v]) for v in xs], "k--", label="eigsh (10 modes)")
    ax.set_xlabel("DOFs")
    ax.set_ylabel("seconds")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save_png(plt, fig, path)


def write_summary(study: Any, rows: list[dict], out_dir: str) -> str:
    """``summary.md`` of ``study`` (a Study): what ran, a table per group, the plots, and the study's own part.
    Rows are counted once per run key (the last row of a key is the one shown).  If
    the study's own ``summary`` fails, the file is written without that part and an
    InputError names the failure."""
    rows = last_per_key(rows)
    axes = list(study.grid)
    by = [a for a in axes if a not in ("seed",)]
    keys = {run_key(p) for p in study.points()}
    n_in = sum(r.get("key") in keys for r in rows)
    other = len(rows) - n_in
    parts = [f"# Study `{study.name}`", "", study.description.strip(), "",
             f"{n_in} of {len(keys)} runs of this grid finished"
             + (f", plus {other} rows from other restrictions of the grid" if other else "")
             + f" ({sum(str(r.get('status', '')).startswith('error') for r in rows)} errors). "
             f"Table: `results.csv` (one row per run).", ""]
    failure = None
    if rows:
        parts += ["## Per group (medians over seeds)", "", group_table(rows, by), ""] + _plots(rows, axes, out_dir)
        if study.summary is not None:
            try:
                parts += [study.summary(rows, out_dir) or "", ""]
            except Exception as exc:  # noqa: BLE001 - the standard part is still written
                failure = f"study {study.name}: its summary(rows, out_dir) failed: {error_text(exc)}"
                if isinstance(exc, KeyError) and exc.args and exc.args[0] not in axes:
                    failure += f"; {exc.args[0]!r} is not an axis of the grid (axes: {', '.join(axes)})"
                parts += [f"(The study's own summary failed: {failure}.)", ""]
    path = write_atomically(os.path.join(out_dir, "summary.md"),
                             lambda fh: fh.write("\n".join(parts).rstrip() + "\n"))
    if failure is not None:
        raise InputError(f"{failure}; {path} has the standard part only")
    return path


def _plots(rows, axes, out_dir):
    """The standard plots the grid's axes call for, as Markdown lines."""
    parts = []
    try:
        if ("noise" in axes and any("hit" in r for r in rows)
                and plot_hit_rate(rows, os.path.join(out_dir, "hit_rate_vs_noise.png"))):
            parts += ["![hit rate vs noise](hit_rate_vs_noise.png)", ""]
        if "dofs" in axes:
            x = "n_dofs" if any("n_dofs" in r for r in rows) else "dofs"
            y = "stage_seconds" if any("stage_seconds" in r for r in rows) else "wall_seconds"
            if plot_time_vs_dofs(rows, os.path.join(out_dir, "time_vs_dofs.png"), x=x, y=y):
                parts += ["![time vs DOFs](time_vs_dofs.png)", ""]
    except ImportError:
        parts += ["(plots need matplotlib)", ""]
    return parts


