"""From simulated vibration records to a diagnosis: ``cre-nlp identify`` then ``cre-nlp diagnose``.

What it does, per structure, hidden effect and seed
1. The "real" structure (our own benchmark structures, below) is simulated
   under ambient loading (``cre_nlp.data.simulate.simulate_ambient``): independent
   white-noise forces, held over each sample, at every translational DOF with
   mass; classical modal damping from 1 % (mode 1) to 2 % (the highest mode
   below 0.45 fs); exact zero-order-hold modal superposition, stationary from
   the first sample; accelerations at the sensors, plus independent Gaussian
   channel noise of 3 % of each channel's rms (a sensor's noise floor, not the
   per-component noise the CRE's weighting assumes).  About 2,000 periods of
   mode 1.  The records are written to a file (NumPy ``.npz`` or UFF 58), as
   a user would bring them.
2. ``cre-nlp identify RECORDS --sensors SENSORS.json --model MODEL.json
   --n-modes N --out TEST.json`` (SSI-cov through pyOMA2; stds from the
   scatter over 16 record segments and over model orders), timed.
3. The identified modes against the exact modes of the simulated structure:
   frequency error, MAC, and the errors in units of the stated std
   (frequency z; shape: rms of the component errors / their std, after the
   least-squares scale).
4. ``cre-nlp diagnose MODEL.json TEST.json``: verdict and findings; with
   ``--independent`` also without the test file's record parts (its noise then
   drawn independently per component, as for a test without them).

Structures
- ``cantilever``: the paper's cantilever (Ladeveze et al. 1994, Fig. 1; 15
  elements, 7 uy sensors), 5 modes, 400 Hz, 800 s (f1 = 2.52 Hz); hidden:
  I of element 8 x 2 (``I8x2``) or none (``exact``).
- ``cantilever-frf``: the same cantilever's FRFs of an impact test (UFF 58,
  function type 4): excitation at the tip (node 15 uy), 1 % damping,
  0-200 Hz at 0.05 Hz, complex noise of 2 % of each channel's rms; the 4
  modes in 10-160 Hz, identified by LSCF + LSFD (sdypy-EMA), stds by a
  parametric bootstrap of the fit residual and the largest change over 4
  other analysis bands (the fit's form error, which the bootstrap cannot see).
- ``portal``: the steel portal frame of ``cases/portal_frame.py`` (14
  sensors), 6 modes, band 0-360 Hz, 1000 Hz, 100 s (f1 = 20.1 Hz); hidden:
  the beam-to-column joint at node 6 semi-rigid, k = 5 EI / L_beam
  (``joint``) or none (``exact``).

Run from the repository root:
    python studies/identify_records.py [--seeds 0 1 2 ...] [--fixtures]
``--fixtures`` also writes seed 0's identified test files (and those of
``EXTRA_FIXTURES``) to tests/data/identified/ (the suite's fixtures).  Writes
studies/results/identify_records.csv and prints a table.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import io as _io
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cre_nlp import Frame2D, cli
from cre_nlp.data import exact_modes, simulate_ambient
from cre_nlp.identify import mac
from cre_nlp.io import save_model, write_records
from cre_nlp.lab import PORTAL, PORTAL_MODES, PORTAL_SENSORS, portal

NOISE = 0.03  # channel noise, fraction of each channel's rms
FIXTURES = ROOT / "tests" / "data" / "identified"
#: test files kept as fixtures beside seed 0's: the exact portal of seed 1, whose
#: identification errors are correlated enough to fool a noise test that draws them
#: independently (tests/test_identify.py)
EXTRA_FIXTURES = {("portal", "exact", 1)}


def cantilever():
    return Frame2D.beam(length=1.80, n_elements=15, E=2e11, A=1e-4, I=8.33e-10, rho=7800, clamp=0,
                        name="cantilever (Ladeveze et al. 1994, Fig. 1)")


EI_PORTAL = PORTAL["E"] * PORTAL["I"]
K_JOINT = 5 * EI_PORTAL / PORTAL["span"]  # N m/rad

#: name -> (model, {variant: real structure, truth}, sensors, n_modes, fs, duration, band, records format)
CASES = {
    "cantilever": {"model": cantilever, "sensors": [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)], "n_modes": 5,
                   "fs": 400.0, "duration": 800.0, "band": None, "fmt": "npz",
                   "variants": {"exact": (lambda m: m, None),
                                "I8x2": (lambda m: m.with_factors({(8, "I"): 2.0}),
                                         {"kind": "element", "element": 8, "type": "I", "value": 2.0})}},
    "cantilever-frf": {"model": cantilever, "sensors": [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)],
                       "n_modes": 4, "frf": {"reference": (15, "uy"), "df": 0.05, "f_max": 200.0, "noise": 0.02},
                       "band": (10.0, 160.0), "fmt": "uff",
                       "variants": {"exact": (lambda m: m, None),
                                    "I8x2": (lambda m: m.with_factors({(8, "I"): 2.0}),
                                             {"kind": "element", "element": 8, "type": "I", "value": 2.0})}},
    "portal": {"model": portal, "sensors": list(PORTAL_SENSORS), "n_modes": PORTAL_MODES, "fs": 1000.0,
               "duration": 100.0, "band": (0.0, 360.0), "fmt": "uff",
               "variants": {"exact": (lambda m: m, None),
                            "joint": (lambda m: m.with_hinges([(6, 7, K_JOINT)]),
                                      {"kind": "hinge_spring", "node": 6, "element": 7, "value": K_JOINT})}},
}


def _cli(argv):
    """Run ``cre-nlp ARGV`` in this process; (exit status, stdout, stderr)."""
    out, err = _io.StringIO(), _io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = cli.main([str(a) for a in argv])
    return status, out.getvalue(), err.getvalue()


def _found(finding, truth):
    """Does the accepted ``finding`` (a diagnose JSON finding) name the hidden effect ``truth``?"""
    if finding["kind"] != truth["kind"]:
        return False
    keys = [k for k in ("element", "type", "node") if k in truth]
    return all(finding.get(k) == truth[k] for k in keys)


def _diagnosis(model_path, test_path, out, truth):
    """``cre-nlp diagnose MODEL TEST``: the row's verdict, findings, right, value and time."""
    t0 = time.perf_counter()
    status, _, err = _cli(["diagnose", model_path, test_path, "--json", out, "--quiet"])
    dg = json.loads(out.read_text()) if status == 0 else {"verdict": f"error: {err.strip()}", "findings": []}
    findings = dg["findings"]
    row = {"verdict": dg["verdict"], "diagnose_s": time.perf_counter() - t0,
           "findings": "; ".join(f"{f['kind']} {({k: f[k] for k in ('element', 'type', 'node') if k in f})} "
                                 f"{f['value']:.4g}" for f in findings)}
    if truth is None:
        row["right"] = dg["verdict"] == "adequate"
        row["value"] = row["value_err_pct"] = row["value_std"] = None
    else:
        hit = [f for f in findings if _found(f, truth)]
        row["right"] = len(findings) == 1 and bool(hit)
        row["value"] = hit[0]["value"] if hit else None
        row["value_std"] = hit[0]["std"] if hit else None
        row["value_err_pct"] = 100 * (hit[0]["value"] / truth["value"] - 1) if hit else None
    return row


def run_one(case, variant, seed, work, fixtures=False, independent=False):
    c = CASES[case]
    model = c["model"]()
    make_real, truth = c["variants"][variant]
    real = make_real(model)
    sensors = c["sensors"]
    n = c["n_modes"]
    if "frf" in c:  # an impact test's FRFs: 1 % damping, complex noise of 2 % of each channel's rms
        from cre_nlp.data import simulate_frf

        fr = c["frf"]
        rec = simulate_frf(real, sensors, fr["reference"], np.arange(0.0, fr["f_max"], fr["df"]), damping=0.01,
                           noise=fr["noise"], seed=seed)
    else:
        fs = c["fs"]
        f_all, _ = exact_modes(real, sensors, min(12, len(sensors) * 2))
        n_sim = int(np.sum(f_all < 0.45 * fs))
        damping = np.linspace(0.01, 0.02, n_sim)
        rec = simulate_ambient(real, sensors, c["duration"], fs, damping=damping, noise=NOISE, seed=seed)
    tag = f"{case}_{variant}_{seed}"
    rec_path = work / f"{tag}.{c['fmt']}"
    write_records(rec_path, rec)
    sens_path, model_path, test_path = work / f"{tag}_sensors.json", work / f"{case}.json", work / f"{tag}.json"
    sens_path.write_text(json.dumps({"sensors": [{"channel": i + 1, "node": nd, "dof": d}
                                                 for i, (nd, d) in enumerate(sensors)]}))
    save_model(model_path, model)
    argv = ["identify", rec_path, "--sensors", sens_path, "--model", model_path, "--n-modes", n,
            "--out", test_path, "--quiet"]
    if c["band"]:
        argv += ["--band", *c["band"]]
    t0 = time.perf_counter()
    status, _, err = _cli(argv)
    t_id = time.perf_counter() - t0
    if status != 0:
        return {"case": case, "variant": variant, "seed": seed, "error": err.strip()}
    test = json.loads(test_path.read_text())
    f_all, phi_all = exact_modes(real, sensors, n + 2)
    df, macs, zf, zs, zall = [], [], [], [], []
    for m in test["modes"]:
        i = int(np.argmin(abs(f_all - m["frequency"])))  # the exact mode (an FRF band may skip mode 1)
        e, s = np.array(m["shape"]), np.array(m["shape_std"])
        ph = phi_all[:, i] * (phi_all[:, i] @ e) / (phi_all[:, i] @ phi_all[:, i])
        df.append(m["frequency"] / f_all[i] - 1)
        macs.append(mac(e, ph))
        zf.append((m["frequency"] - f_all[i]) / m["frequency_std"])
        zs.append(float(np.sqrt(np.mean(((e - ph) / s) ** 2))))
        zall.extend(((e - ph) / s).tolist())
    dg = _diagnosis(model_path, test_path, work / f"{tag}_diagnosis.json", truth)
    row = {"case": case, "variant": variant, "seed": seed, "n_modes": n,
           "max_freq_err_pct": 100 * max(abs(v) for v in df), "min_mac": min(macs),
           "max_abs_freq_z": max(abs(v) for v in zf), "max_shape_z_rms": max(zs),
           "identify_s": t_id,
           "freq_z": " ".join(f"{v:.3f}" for v in zf), "shape_z2_sum": float(np.sum(np.square(zall))),
           "shape_z_n": len(zall), "shape_z_tail": int(np.sum(np.abs(zall) > 2.576)), **dg}
    if independent and "segments" in test:  # the same test, its noise drawn independently per component
        flat = work / f"{tag}_independent.json"
        flat.write_text(json.dumps({k: v for k, v in test.items() if k != "segments"}))
        ind = _diagnosis(model_path, flat, work / f"{tag}_independent_diagnosis.json", truth)
        row.update({f"independent_{k}": ind[k] for k in ("verdict", "findings", "right")})
    if fixtures and (seed == 0 or (case, variant, seed) in EXTRA_FIXTURES):
        FIXTURES.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(test_path, FIXTURES / (f"{case}_{variant}.json" if seed == 0 else
                                               f"{case}_{variant}_seed{seed}.json"))
    return row


FIELDS = ["case", "variant", "seed", "n_modes", "max_freq_err_pct", "min_mac", "max_abs_freq_z", "max_shape_z_rms",
          "verdict", "findings", "right", "value", "value_std", "value_err_pct", "identify_s", "diagnose_s",
          "freq_z", "shape_z2_sum", "shape_z_n", "shape_z_tail", "independent_verdict", "independent_findings",
          "independent_right", "error"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--cases", nargs="+", default=list(CASES))
    ap.add_argument("--fixtures", action="store_true", help="write seed 0's test files to tests/data/identified")
    ap.add_argument("--out", default=str(ROOT / "studies" / "results" / "identify_records.csv"))
    ap.add_argument("--independent", action="store_true",
                    help="also diagnose each test file without its record parts (noise drawn independently)")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.cases:
            for variant in CASES[case]["variants"]:
                for seed in args.seeds:
                    row = run_one(case, variant, seed, Path(tmp), args.fixtures, args.independent)
                    rows.append(row)
                    if "error" in row:
                        print(f"{case:10s} {variant:6s} seed {seed}: {row['error']}", flush=True)
                        continue
                    print(f"{case:10s} {variant:6s} seed {seed}: freq err {row['max_freq_err_pct']:.3f} %, "
                          f"MAC >= {row['min_mac']:.5f}, |z_f| <= {row['max_abs_freq_z']:.2f}, shape z rms <= "
                          f"{row['max_shape_z_rms']:.2f}; identify {row['identify_s']:.1f} s; {row['verdict']}"
                          f"{': ' + row['findings'] if row['findings'] else ''} -> "
                          f"{'right' if row['right'] else 'WRONG'} (diagnose {row['diagnose_s']:.1f} s)"
                          + (f"; noise drawn independently: {row['independent_verdict']} -> "
                             f"{'right' if row['independent_right'] else 'WRONG'}"
                             if "independent_verdict" in row else ""), flush=True)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    print("\nsummary")
    for case in args.cases:
        for variant in CASES[case]["variants"]:
            rs = [r for r in rows if r["case"] == case and r["variant"] == variant and "error" not in r]
            if not rs:
                continue
            t = [r["identify_s"] for r in rs]
            zf = np.array([float(v) for r in rs for v in r["freq_z"].split()])
            zs2, zsn, zst = (sum(r[k] for r in rs) for k in ("shape_z2_sum", "shape_z_n", "shape_z_tail"))
            vals = [r["value"] for r in rs if r["value"] is not None]
            print(f"  {case:14s} {variant:6s}: right {sum(r['right'] for r in rs)}/{len(rs)}; max freq err "
                  f"{max(r['max_freq_err_pct'] for r in rs):.3f} %; min MAC {min(r['min_mac'] for r in rs):.5f}; "
                  f"z rms freq {np.sqrt(np.mean(zf ** 2)):.2f} ({np.sum(np.abs(zf) > 2.576)}/{len(zf)} beyond "
                  f"2.58), shape {np.sqrt(zs2 / zsn):.2f} ({zst}/{zsn}); identify median {np.median(t):.1f} s "
                  f"(max {max(t):.1f} s)" + (f"; values {min(vals):.4g} .. {max(vals):.4g}" if vals else "")
                  + (f"; noise drawn independently: right {sum(bool(r['independent_right']) for r in rs)}/"
                     f"{sum('independent_right' in r for r in rs)}" if any('independent_right' in r for r in rs)
                     else ""))
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
