"""Held-out benchmark of the decision layer: ``diagnose`` on random structures, sensors, noise and effects.

The cases (``heldout_cases.py``: plane and space frames, trusses, FE matrices;
random sensors and 3-8 modes; channel, multiplicative, optimistic or
record-identified noise; none, one or two hidden effects of every kind at
0.5-5 x the planner's detectable change) come in two sets of fixed seeds:
*development*, to look at while the rules change, and *held-out*, run once
the rules are frozen and never to tune on.  Each case is diagnosed with the
defaults (``cre_nlp.diagnose(model, test)``).  A row records the case (set,
index, seed, structure, DOFs, sensors, modes, noise, each effect's kind,
place, true value and multiple of its detectable change), the verdict, the
findings, per effect whether it was *found* (accepted with the right kind and
place) and whether it is *in the set* (found, or named among the
alternatives an accepted finding cannot be told from, ``Hypothesis.alternatives``),
the *wrong* findings (matching no hidden effect) and the *false* ones (wrong,
and no hidden effect among their alternatives either), the chi2 of the user's
model and of the corrected one in the std the test states, computed here
whatever std ``diagnose`` ends up using (``stated_chi2``, p against
chi-square), the library's own p of the model's chi2 (``Diagnosis.p_model``)
and the factor it applied to the stated std (``noise_scale_used``), and the
seconds.  A test ``diagnose`` refuses (``InputError``:
modes alike at the sensors, ...) is a row with the verdict "refused: ..."; any
other exception a row "crash: ..." naming where it was raised.

    OPENBLAS_NUM_THREADS=1 python studies/heldout.py --set development --cases 200 --workers 2 \\
        --out studies/results/heldout_development.csv
    OPENBLAS_NUM_THREADS=1 python studies/heldout.py --set held-out --run-held-out --cases 200 --workers 2 \\
        --out studies/results/heldout_held_out.csv
    python studies/heldout.py --table
    python studies/heldout.py --describe development 7

Rows are appended as runs finish; a rerun skips the cases already there
(resume).  ``--table`` prints both sets side by side with the targets: on the
exact models, findings at most at the noise test's level (1 %; the binomial
95 % range of the count at that rate is shown); effects of at least 2 x their
detectable change in the set in >= 90 % of runs; no run judged "adequate" while
the user's model's chi2 in the stated std has p < 0.01.  Also per structure,
noise and effect kind, and the verdicts.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
import traceback
import warnings
from pathlib import Path

import heldout_cases as hc
import resumable

RESULTS = Path(__file__).resolve().parent / "results"
OUT = {"development": RESULTS / "heldout_development.csv", "held-out": RESULTS / "heldout_held_out.csv"}
FIELDS = ["set", "index", "seed", "structure", "base", "dofs", "n_sensors", "n_modes", "test_modes", "noise",
          "noise_freq", "noise_shape", "optimism", "n_effects", "effects", "kinds", "multiples", "effect_found",
          "effect_in_set", "values_found", "verdict", "findings", "n_findings", "wrong", "false", "alternatives",
          "chi2_before", "dof", "p_before", "chi2_after", "p_after", "p_model", "noise_scale_used", "case_seconds",
          "diagnose_seconds", "seconds", "error"]
#: the targets of ``--table``
LEVEL = 0.01
STRONG = 2.0
FOUND_TARGET = 0.9
ALIASES = {"substructure": ("substructure", "element")}  # a matrix model's substructure factor is reported as an element's


def matches(effect, h) -> bool:
    """Does the finding or alternative ``h`` (a dict of ``Diagnosis.findings()``) name ``effect``'s
    kind and place?"""
    if h.get("kind") not in ALIASES.get(effect["kind"], (effect["kind"],)):
        return False
    return all(h.get(k) == v for k, v in effect["place"].items())


def _effect_text(e):
    if "dropped" in e:
        return f"{e['kind']}: dropped ({e['dropped']})"
    unit = "x" if e["unit"] == "factor" else f" {e['unit']}"
    return f"{e['label']} {e['direction']}: {e['value']:.4g}{unit} ({e['multiple']:.2f} x detectable {e['detectable']:.3g})"


def _where(exc):
    """file:line of the innermost frame of the package that raised ``exc``."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if "cre_nlp" in f.filename
              or "formulations" in f.filename]
    f = (frames or traceback.extract_tb(exc.__traceback__))[-1]
    parts = Path(f.filename).parts
    start = max((i for i, p in enumerate(parts) if p in ("cre_nlp", "formulations", "studies")), default=len(parts) - 1)
    return f"{'/'.join(parts[start:])}:{f.lineno}"


def stated_chi2(model, test):
    """(chi2, degrees of freedom, p) of ``model``'s own modes against ``test`` in the std the test
    states, whatever ``diagnose`` does with it: the frequency residuals over their std and each
    mode's shape residual over its std (the model's shape scaled to the measured one by weighted
    least squares), the modes paired on frequency and shape (``pair_modes``), p against
    chi-square.  Record parts (``TestData.segments``) are not used: their correlations left out."""
    import numpy as np
    from scipy import special

    from cre_nlp.data import exact_modes, pair_modes

    pm = model.parametric()
    n_mass = int(np.count_nonzero(abs(pm.M0).sum(axis=0)))
    f, phi = exact_modes(model, test.sensors, min(test.n_modes + 4, n_mass))
    fe = pair_modes(test.shapes, phi, warn=False, test_freq=test.freq, fe_freq=f, freq_std=test.freq_std).fe
    fs = np.maximum(test.freq_std, 1e-6 * test.freq)
    ss = np.maximum(test.shape_std, 1e-6 * np.abs(test.shapes).max(axis=0)[None, :])
    chi2 = float(np.sum(((f[fe] - test.freq) / fs) ** 2))
    for i, j in enumerate(fe):
        w, m, t = 1.0 / ss[:, i] ** 2, phi[:, j], test.shapes[:, i]
        chi2 += float(np.sum(w * (t - np.sum(w * m * t) / np.sum(w * m * m) * m) ** 2))
    dof = test.n_modes * len(test.sensors)
    return chi2, dof, float(special.chdtrc(dof, chi2))


def _chi2(model, test, dg):
    """The stated-std chi2 before (the user's model) and after (the corrected model) and the
    library's own p of the model's chi2 (at the std it used)."""
    before, dof, p_before = stated_chi2(model, test)
    after, p_after = before, p_before
    if dg.accepted and dg.updated_model is not None:
        try:
            from scipy import special

            after = stated_chi2(dg.updated_model, test)[0]
            p_after = float(special.chdtrc(dof - len(dg.accepted), after))
        except Exception:  # noqa: BLE001 -- an updated model that cannot be compared: no value
            after = p_after = math.nan
    return {"chi2_before": f"{before:.6g}", "dof": dof, "p_before": f"{p_before:.4g}", "chi2_after": f"{after:.6g}",
            "p_after": f"{p_after:.4g}", "p_model": f"{dg.p_model:.4g}",
            "noise_scale_used": f"{getattr(dg, 'noise_scale_used', 1.0):.4g}"}


def _row(desc):
    effs = hc.effects_of(desc)
    nz = desc["noise"]
    st = desc["structure"]
    return {"set": desc["set"], "index": desc["index"], "seed": desc["seed"], "structure": desc["kind"],
            "base": st.get("base_structure", {}).get("type", ""), "dofs": desc["dofs"],
            "n_sensors": len(desc["sensors"]), "n_modes": desc["n_modes"], "noise": nz["kind"],
            "noise_freq": f"{nz['freq']:.4g}", "noise_shape": f"{nz['shape']:.4g}",
            "optimism": f"{nz['optimism']:.3g}" if nz["kind"] == "optimistic" else "",
            "n_effects": len(effs), "effects": "; ".join(_effect_text(e) for e in desc["effects"]),
            "kinds": ";".join(e["kind"] for e in effs), "multiples": ";".join(f"{e['multiple']:.3f}" for e in effs),
            "case_seconds": f"{desc['seconds']:.2f}"}


def _one(set_name, index):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("CRE_NLP_WORKERS", "1")
    warnings.simplefilter("ignore")
    from cre_nlp import InputError, diagnose

    t0 = time.perf_counter()
    desc = hc.describe(hc.case_seed(set_name, index), set_name, index)
    row = _row(desc)
    stage = "build"
    try:
        model, test = hc.build(desc)
        row["test_modes"] = test.n_modes
        stage = "diagnose"
        t1 = time.perf_counter()
        dg = diagnose(model, test)
        row["diagnose_seconds"] = f"{time.perf_counter() - t1:.2f}"
    except InputError as exc:
        row.update(verdict=f"refused ({stage}): {str(exc)[:200]}", error=str(exc)[:400])
        row["seconds"] = f"{time.perf_counter() - t0:.2f}"
        return row
    except Exception as exc:  # noqa: BLE001 -- a crash is a result of the benchmark: recorded, not raised
        row.update(verdict=f"crash ({stage}): {type(exc).__name__}", error=f"{type(exc).__name__} at {_where(exc)}: "
                   f"{str(exc)[:300]}")
        row["seconds"] = f"{time.perf_counter() - t0:.2f}"
        return row
    effs = hc.effects_of(desc)
    acc = dg.findings()
    named = acc + [a for h in acc for a in h["alternatives"]]
    found = [[h for h in acc if matches(e, h)] for e in effs]
    wrong = [h for h in acc if not any(matches(e, h) for e in effs)]
    false = [h for h in wrong if not any(matches(e, a) for e in effs for a in h["alternatives"])]
    row.update({"effect_found": ";".join(str(int(bool(f))) for f in found),
                "effect_in_set": ";".join(str(int(any(matches(e, h) for h in named))) for e in effs),
                "values_found": ";".join(f"{f[0]['value']:.4g}" if f else "" for f in found),
                "verdict": dg.verdict, "findings": "; ".join(h["text"] for h in acc), "n_findings": len(acc),
                "wrong": len(wrong), "false": len(false), "alternatives": sum(len(h["alternatives"]) for h in acc),
                **_chi2(model, test, dg), "seconds": f"{time.perf_counter() - t0:.2f}"})
    return row


# ------------------------------------------------------------------ the table
def _read(path):
    if not Path(path).exists():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _ran(r):
    return not r["verdict"].startswith(("refused", "crash"))


def _floats(text):
    return [float(v) for v in text.split(";")] if text else []


def _binomial_range(n, p=LEVEL):
    """The central 95 % range of a Binomial(n, p) count."""
    from scipy import stats

    lo, hi = stats.binom.interval(0.95, n, p)
    return int(lo), int(hi)


def _metrics(rows, kind=None):
    """(nulls cell, >= 2x in-the-set cell, adequate-at-p<0.01 cell, refused / crashed cell)."""
    ran = [r for r in rows if _ran(r)]
    nulls = [r for r in ran if int(r["n_effects"]) == 0]
    if nulls and kind is None:
        k = sum(int(r["n_findings"]) > 0 for r in nulls)
        lo, hi = _binomial_range(len(nulls))
        na = sum(r["verdict"] != "adequate" for r in nulls)
        null_cell = f"{k}/{len(nulls)} ({100 * k / len(nulls):.1f} %; 1 %: {lo}-{hi}); not adequate {na}"
    else:
        null_cell = "-"
    hits = n = strict = 0
    for r in ran:
        for kd, m, f, s in zip(r["kinds"].split(";") if r["kinds"] else [], _floats(r["multiples"]),
                               _floats(r["effect_found"]), _floats(r["effect_in_set"])):
            if m >= STRONG and (kind is None or kd == kind):
                n, hits, strict = n + 1, hits + int(s), strict + int(f)
    strong = f"{hits}/{n} ({100 * hits / n:.0f} %; found {100 * strict / n:.0f} %)" if n else "-"
    bad = sum(r["verdict"] == "adequate" and r["p_before"] not in ("", "nan") and float(r["p_before"]) < LEVEL
              for r in ran)
    # the same at the std the verdict used (the stated one scaled, when diagnose scaled it): its p_model
    bad_used = sum(r["verdict"] == "adequate" and r["p_model"] not in ("", "nan") and float(r["p_model"]) < LEVEL
                   for r in ran)
    refused = sum(r["verdict"].startswith("refused") for r in rows)
    crashed = sum(r["verdict"].startswith("crash") for r in rows)
    return null_cell, strong, f"{bad} / {bad_used}" if kind is None and ran else "-", f"{refused} / {crashed}"


def table(paths):
    """Markdown: both sets side by side, overall and per structure, noise and effect kind."""
    sets = {name: _read(p) for name, p in paths.items()}
    names = list(sets)
    groups = [("all", lambda r: True, None)]
    for field, label in (("structure", "structure"), ("noise", "noise")):
        values = sorted({r[field] for rs in sets.values() for r in rs})
        groups += [(f"{label}: {v}", (lambda r, f=field, v=v: r[f] == v), None) for v in values]
    kinds = sorted({k for rs in sets.values() for r in rs for k in (r["kinds"].split(";") if r["kinds"] else [])})
    groups += [(f"effect: {k}", (lambda r, k=k: k in r["kinds"].split(";")), k) for k in kinds]
    cols = ["runs", f"exact model: runs with findings (target <= {100 * LEVEL:g} %)",
            f"effects >= {STRONG:g} x detectable in the set (target >= {100 * FOUND_TARGET:.0f} %)",
            f"adequate with chi2 p < {LEVEL:g}, stated std / std used (target 0)", "refused / crashed"]
    head = "| group | " + " | ".join(f"{c}: {n}" for c in cols for n in names) + " |"
    out = [head, "|---|" + "---|" * (len(cols) * len(names))]
    for label, keep, kind in groups:
        cells = {n: (str(len([r for r in sets[n] if keep(r)])), *_metrics([r for r in sets[n] if keep(r)], kind))
                 for n in names}
        out.append(f"| {label} | " + " | ".join(cells[n][c] for c in range(len(cols)) for n in names) + " |")
    verdicts = sorted({r["verdict"].split(":")[0] for rs in sets.values() for r in rs})
    out += ["", "| verdict | " + " | ".join(f"{n}: exact / with effects" for n in names) + " |",
            "|---|" + "---|" * len(names)]
    for v in verdicts:
        cells = []
        for n in names:
            rs = [r for r in sets[n] if r["verdict"].split(":")[0] == v]
            cells.append(f"{sum(int(r['n_effects']) == 0 for r in rs)} / {sum(int(r['n_effects']) > 0 for r in rs)}")
        out.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", choices=list(hc.SETS), default="development")
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--first", type=int, default=0, help="the first case index")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default=None, help="the CSV (default studies/results/heldout_<set>.csv)")
    ap.add_argument("--run-held-out", action="store_true", help="the held-out set runs only with this flag")
    ap.add_argument("--table", action="store_true", help="print the table of both sets and stop")
    ap.add_argument("--development-csv", default=str(OUT["development"]), help="--table: the development rows")
    ap.add_argument("--held-out-csv", default=str(OUT["held-out"]), help="--table: the held-out rows")
    ap.add_argument("--describe", nargs=2, metavar=("SET", "INDEX"), help="print a case's description (JSON)")
    a = ap.parse_args(argv)
    if a.describe:
        name, i = a.describe
        print(json.dumps(hc.describe(hc.case_seed(name, int(i)), name, int(i)), indent=1))
        return
    if a.table:
        print(table({"development": a.development_csv, "held-out": a.held_out_csv}))
        return
    if a.set == "held-out" and not a.run_held_out:
        sys.exit("the held-out set is run once, with the rules frozen: add --run-held-out")
    out = a.out or str(OUT[a.set])
    jobs = [(a.set, i) for i in range(a.first, a.first + a.cases)]
    resumable.run(jobs, _one, out, FIELDS, ("set", "index"), a.workers)
    print(table({a.set: out}))


if __name__ == "__main__":
    main()
