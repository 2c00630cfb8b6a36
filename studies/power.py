"""Detection power of ``diagnose``'s noise test on the cantilever, against the optimal test.

For each hidden-effect kind on the paper's cantilever (7 sensors, 5 modes) --
element 3's bending stiffness lowered ("stiffness down"; or element 8's
raised, "stiffness up"), a point mass missing at node 11, a flexible support
(the clamp's rotation at node 0 on a spring) and a flexible joint (element 7
tied to node 6 by a rotational spring), the places of
``cre_nlp.lab.structures.EFFECTS`` -- and a range of sizes, ``--seeds`` tests are
simulated with noise as a test produces it (0.5 % on frequencies, 3 % shapes,
``simulate_test`` noise model "channel", the std stated as generated) and
diagnosed with the defaults (level 1 %).  Every size uses the same seeds
(common random numbers).  A run is *detected* when the verdict is anything but
"adequate", *found* when the hidden cause is accepted with its kind and place.

Size, growing with the effect: the stiffness change of the element in %
(factor 1 - size, or 1 + size), the mass in kg, a spring's flexibility 1/k in
urad/(N m) (its stiffness k in N m/rad is given next to it; rigid is 0).

The optimal test for one known alternative: s(size) is the whitened residual
of the exact (nominal) model against the noise-free modes of the structure
with the effect (``decide.likelihood.residual``, each shape's scale profiled), in
the std the noisy test states (0.5 % of each frequency, 3 % of each mode's
largest noise-free component).  The data's residual is then s plus standard
normal noise in the residual's space, and the most powerful level-alpha test
of "no effect" against this alternative (Neyman-Pearson, one-sided, the
shape scales profiled) rejects when s.r / |s| > z_(1-alpha): its power is
1 - Phi(z_(1-alpha) - |s|), alpha = 0.01.  theta50_opt, where |s| =
z_(1-alpha), is found by root finding on the exact |s(size)|; the grid holds
the sizes where this power is 10, 30, 50, 70, 90 and 99 %, and 1.5, 2, 2.5 and
3 times theta50_opt (a multiple within 10 % of a grid size is left out).  Our
theta50 is where the detection rates, made non-decreasing in size, reach 50 %
(linear in log size between grid sizes), with a 95 % bootstrap interval over
seeds; a probit fit in log size (maximum likelihood over all runs) is given
next to it.  The goal is theta50 <= 1.5 theta50_opt.  The table also
gives the power of an ideal chi2 test of the residual at diagnose's share of
the level (0.005; noncentral chi-square, |s|^2, one degree of freedom per
frequency and per shape component less one per mode).

    OPENBLAS_NUM_THREADS=1 python studies/power.py --seeds 30 --workers 1 --out studies/results/power.csv

Rows are appended to ``--out`` as runs finish; a rerun skips the runs already
there (resume).  The tables are printed (Markdown) at the end.  A run near
diagnose's own threshold makes all 199 noise draws (20-60 s); the others 2-7 s.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import time
import warnings

import numpy as np
import resumable

FIELDS = ["kind", "point", "seed", "size", "verdict", "detected", "found", "model_p", "lr_p", "chi2", "lr",
          "lr_threshold", "draws", "seconds", "accepted"]
NOISE = (0.005, 0.03)
ALPHA = 0.01
POWERS = (0.10, 0.30, 0.50, 0.70, 0.90, 0.99)
MULTIPLES = (1.5, 2.0, 2.5, 3.0)
#: kind: (size -> Effect, bracket of sizes for the root finding, unit shown, shown per unit of size)
KINDS = {
    "stiffness down": (lambda t: {"factors": ((3, "I", 1.0 - t),)}, (1e-5, 0.95), "% EI lost", 100.0),
    "stiffness up": (lambda t: {"factors": ((8, "I", 1.0 + t),)}, (1e-5, 20.0), "% EI gained", 100.0),
    "missing mass": (lambda t: {"masses": ((11, t),)}, (1e-7, 1.0), "kg", 1.0),
    "flexible support": (lambda t: {"support_springs": ((0, "rz", 1.0 / t),)}, (1e-10, 1e-2),
                         "urad/(N m)", 1e6),
    "flexible joint": (lambda t: {"hinges": ((6, 7, 1.0 / t),)}, (1e-10, 1e-2), "urad/(N m)", 1e6),
}
DEFAULT_KINDS = ("stiffness down", "missing mass", "flexible support", "flexible joint")


def effect(kind, size):
    from cre_nlp.lab import Effect

    return Effect(kind, "cantilever", **KINDS[kind][0](size))


def stated_test(real, noise=NOISE):
    """The noise-free modes of ``real`` at the cantilever's sensors, with the std a noisy
    test of it states (``simulate_test`` noise model "channel")."""
    from cre_nlp.data import TestData, simulate_test
    from cre_nlp.lab import STRUCTURES

    _, sensors, n_modes = STRUCTURES["cantilever"]
    t = simulate_test(real, list(sensors), n_modes)
    return TestData(t.sensors, t.freq, t.shapes, freq_std=noise[0] * t.freq,
                    shape_std=noise[1] * np.abs(t.shapes).max(axis=0)[None, :] * np.ones_like(t.shapes),
                    source="noise-free test")


def shift(kind, size, noise=NOISE):
    """s(size): the whitened residual of the nominal cantilever against the noise-free
    modes with the effect, in the stated std (``decide.likelihood.residual``)."""
    from cre_nlp.decide import residual, weights
    from cre_nlp.lab import cantilever

    pm = cantilever().parametric()
    t = stated_test(effect(kind, size).real(cantilever()), noise)
    return residual(pm, np.zeros(pm.n_params), t, weights(t))


def optimal_power(s_norm, alpha=ALPHA):
    """Power of the most powerful level-``alpha`` test of a known mean shift |s| = ``s_norm``."""
    from scipy import stats

    return float(stats.norm.sf(stats.norm.isf(alpha) - s_norm))


def size_at(kind, s_norm, noise=NOISE):
    """The size at which |s(size)| = ``s_norm`` (root in log size)."""
    from scipy.optimize import brentq

    lo, hi = KINDS[kind][1]

    def f(x):
        return float(np.linalg.norm(shift(kind, math.exp(x), noise))) - s_norm

    return math.exp(brentq(f, math.log(lo), math.log(hi), xtol=1e-6))


def grid(kind, powers=POWERS, multiples=MULTIPLES, alpha=ALPHA):
    """[(point label, size)]: the sizes of optimal power ``powers``, then ``multiples`` of theta50_opt."""
    from scipy import stats

    z = stats.norm.isf(alpha)
    out = [(f"opt {100 * p:g}%", size_at(kind, z + stats.norm.ppf(p))) for p in powers]
    t50 = size_at(kind, z)
    for m in multiples:
        if all(abs(m * t50 / t - 1.0) > 0.1 for _, t in out):
            out.append((f"{m:g}x", m * t50))
    return out


def _one(kind, point, seed, size, level, noise):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("CRE_NLP_WORKERS", "1")
    warnings.simplefilter("ignore")
    from cre_nlp import diagnose
    from cre_nlp.lab import simulated

    t0 = time.perf_counter()
    eff = effect(kind, float(size))
    model, test = simulated(eff, noise=noise, seed=seed, noise_model="channel")
    dg = diagnose(model, test, level=level)
    nf, acc = dg.noise_floor, dg.findings()
    (ex,) = eff.expected()
    return {"kind": kind, "point": point, "seed": seed, "size": f"{float(size):.6g}", "verdict": dg.verdict,
            "detected": int(dg.verdict != "adequate"), "found": int(any(ex.matches(h) for h in acc)),
            "model_p": f"{dg.p_model:.4g}", "lr_p": f"{nf.p_lr(nf.data[1]):.4g}", "chi2": f"{nf.data[0]:.4g}",
            "lr": f"{nf.data[1]:.4g}", "lr_threshold": f"{nf.lr_threshold:.4g}", "draws": len(nf.eps_draws),
            "seconds": f"{time.perf_counter() - t0:.2f}", "accepted": "; ".join(h["text"] for h in acc)}


def probit_theta50(sizes, hits):
    """The 50 % point of P(hit) = Phi(a + b log size), fitted by maximum likelihood; nan when
    the runs do not bracket it (all or none detected)."""
    from scipy import optimize, stats

    x, y = np.log(np.asarray(sizes, float)), np.asarray(hits, float)
    if y.min() == y.max():
        return float("nan")
    xm, xs = x.mean(), x.std() or 1.0
    u = (x - xm) / xs

    def nll(c):
        p = np.clip(stats.norm.cdf(c[0] + c[1] * u), 1e-12, 1 - 1e-12)
        return -float(np.sum(y * np.log(p) + (1 - y) * np.log(1 - p)))

    c = optimize.minimize(nll, [0.0, 2.0], method="Nelder-Mead", options={"xatol": 1e-8, "fatol": 1e-10}).x
    if not c[1] > 0:
        return float("nan")
    return float(math.exp(xm - xs * c[0] / c[1]))


def interpolated_theta50(sizes, hits):
    """The 50 % point of the detection rates per size, made non-decreasing in size (pooled
    adjacent violators, weighted by the runs) and interpolated linearly in log size; nan when
    no size reaches 50 % or the smallest does."""
    sizes, hits = np.asarray(sizes, float), np.asarray(hits, float)
    xs = np.unique(sizes)
    blocks = [[float(hits[sizes == x].sum()), float(np.sum(sizes == x)), 1] for x in xs]  # hits, runs, sizes
    k = 0
    while k < len(blocks) - 1:
        if blocks[k][0] / blocks[k][1] > blocks[k + 1][0] / blocks[k + 1][1]:
            blocks[k] = [a + b for a, b in zip(blocks[k], blocks.pop(k + 1))]
            k = max(k - 1, 0)
        else:
            k += 1
    rate = np.concatenate([[h / n] * m for h, n, m in blocks])
    up = np.flatnonzero(rate >= 0.5)
    if not up.size or up[0] == 0:
        return float("nan")
    i = up[0]
    lx = np.log(xs[i - 1]) + (0.5 - rate[i - 1]) / (rate[i] - rate[i - 1]) * np.log(xs[i] / xs[i - 1])
    return float(math.exp(lx))


def theta50(rows, estimate=interpolated_theta50, n_boot=1000, seed=0):
    """(our theta50 by ``estimate``, its 95 % bootstrap interval over seeds -- every size of a
    seed drawn together, the sizes sharing the seeds) from the kind's ``rows``."""
    by_seed = {}
    for r in rows:
        by_seed.setdefault(r["seed"], []).append((float(r["size"]), int(r["detected"])))
    seeds = sorted(by_seed)

    def fit(pick):
        runs = [x for s in pick for x in by_seed[s]]
        return estimate([a for a, _ in runs], [b for _, b in runs])

    rng = np.random.default_rng(seed)
    boot = np.array([fit(rng.choice(seeds, len(seeds))) for _ in range(n_boot)])
    boot = boot[np.isfinite(boot)]
    lo, hi = np.percentile(boot, [2.5, 97.5]) if boot.size > 0.9 * n_boot else (float("nan"), float("nan"))
    return fit(seeds), float(lo), float(hi)


def chi2_power(s_norm, dof, alpha=0.5 * ALPHA):
    """Power of a chi2 test at ``alpha`` of a residual of ``dof`` degrees of freedom shifted by |s|."""
    from scipy import stats

    return float(stats.ncx2.sf(stats.chi2.isf(alpha, dof), dof, s_norm ** 2))


def table(path, goal=1.5, alpha=ALPHA):
    from scipy import stats

    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for kind in [k for k in KINDS if any(r["kind"] == k for r in rows)]:
        _, _, unit, scale = KINDS[kind]
        spring = kind.startswith("flexible")
        rs = [r for r in rows if r["kind"] == kind]
        pts = {}
        for r in rs:
            pts.setdefault((float(r["size"]), r["point"]), []).append(r)
        s0 = shift(kind, 1e-9 if spring else 1e-6)  # the residual's length: its degrees of freedom
        dof = s0.size - 5
        out += [f"### {kind} (size: {unit})", "",
                f"| point | size {unit} |" + (" k N m/rad |" if spring else "") +
                f" abs(s) | optimal power | ideal chi2 power ({dof} dof, {0.5 * alpha:g}) | detected | found |"
                " median draws | median time s |",
                "|---|---|" + ("---|" if spring else "") + "---|---|---|---|---|---|---|"]
        for (size, point), g in sorted(pts.items()):
            n = len(g)
            s = float(np.linalg.norm(shift(kind, size)))
            det, fnd = sum(int(r["detected"]) for r in g), sum(int(r["found"]) for r in g)
            out.append(f"| {point} | {size * scale:.4g} |" + (f" {1 / size:.4g} |" if spring else "") +
                       f" {s:.3g} | {100 * optimal_power(s, alpha):.0f} % | {100 * chi2_power(s, dof):.0f} % | "
                       f"{det}/{n} ({100 * det / n:.0f} %) | {fnd}/{n} ({100 * fnd / n:.0f} %) | "
                       f"{np.median([int(r['draws']) for r in g]):.0f} | "
                       f"{np.median([float(r['seconds']) for r in g]):.1f} |")
        t_opt = size_at(kind, stats.norm.isf(alpha))
        t_half = size_at(kind, stats.norm.isf(0.5 * alpha))
        est, lo, hi = theta50(rs)
        fit = theta50(rs, probit_theta50, n_boot=200)
        ratio = est / t_opt
        verdict = "met" if ratio <= goal else ("not met" if math.isfinite(ratio) else "not bracketed")
        out += ["", (f"theta50_opt = {t_opt * scale:.4g} {unit} (alpha {alpha:g}; at {0.5 * alpha:g}: "
                     f"{t_half * scale:.4g}); ours = {est * scale:.4g} {unit} (interpolated; 95 % bootstrap "
                     f"over seeds {lo * scale:.4g}-{hi * scale:.4g}); ratio {ratio:.2f} ({lo / t_opt:.2f}-"
                     f"{hi / t_opt:.2f}); goal <= {goal:g}: {verdict}.  Probit fit in log size: "
                     f"{fit[0] * scale:.4g} ({fit[1] * scale:.4g}-{fit[2] * scale:.4g}), ratio {fit[0] / t_opt:.2f}"),
                ""]
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--level", type=float, default=0.01)
    ap.add_argument("--kinds", nargs="+", choices=sorted(KINDS), default=list(DEFAULT_KINDS))
    ap.add_argument("--powers", nargs="+", type=float, default=list(POWERS),
                    help="grid sizes by the optimal test's power")
    ap.add_argument("--multiples", nargs="+", type=float, default=list(MULTIPLES),
                    help="grid sizes as multiples of theta50_opt")
    ap.add_argument("--out", default="power.csv")
    args = ap.parse_args(argv)
    grids = {k: grid(k, args.powers, args.multiples) for k in args.kinds}
    jobs = [(k, point, seed, f"{size:.6g}") for seed in range(args.seeds) for k in args.kinds
            for point, size in grids[k]]
    resumable.run(jobs, _one, args.out, FIELDS, ("kind", "point", "seed"), args.workers, (args.level, NOISE))
    print(table(args.out))


if __name__ == "__main__":
    main()
