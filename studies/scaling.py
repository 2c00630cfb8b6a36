"""Scaling study: time of one updating stage vs model size, per formulation, against eigsh.

    cre-nlp study studies/scaling.py --executor process      # a fresh process per run: exact peak memory
    cre-nlp study studies/scaling.py --executor process --where dofs=100,1000,10000

Models: the plane steel building frames of ``benchmarks/bench_core.py``
(multi-bay, multi-storey, every member meshed in 8 elements, 20 above 5e4
DOFs, clamped base), from 10^2 to 2x10^5 DOFs; the "real" structure has the
base column's I halved; 40 translational sensors (fewer on the smallest
frames); 10 exact modes; r = 0.1; candidates I and A of every element.

One stage = localization + selection + correction, timed in the run, with
the reference ``eigsh`` (shift-invert, sigma = 0, the 10 modes, its own
factorization) timed in the same run:

* ``cre_reduced``: its own reduced-basis localization, reduced Woodbury
  screening of the pre-ranked candidates, and the reduced joint NLP on the
  pick (one basis pass: ``refresh=1``).
* ``cre_joint``, ``cre_eliminated``, ``eigensensitivity``: the full-field
  localization of ``cre_nlp.localize.error_map`` (dense / direct / deflated PCG by
  size), the full-field selection (``select.greedy.score_candidates``) up to
  SELECT_LIMIT DOFs, and their correction of the pick (above SELECT_LIMIT:
  of the true parameter from p = 0, and the selection is not timed: the
  full-field screening factorizes one 2n x 2n KKT matrix per mode).

Budget: a formulation is run only up to its cap in ``CAPS`` (stated in the
summary table as "skipped: above budget"); the caps come from measured
growth on this machine (2 shared cores, load average 6-7 while measured) so that
no run exceeds about BUDGET seconds: cre_joint took 24 s at 1e3 DOFs and
297 s at 1e4 with 10 modes, growing faster than n (the orthogonality
constraints couple all modes in the KKT factorization;
benchmarks/bench_joint.py times it at 2e4 DOFs with 5 modes),
cre_eliminated 670 s at 1e5 DOFs (one deflated-PCG localization per function
evaluation).
Columns: ``stage_seconds``, ``eigsh_seconds``, ``ratio`` (= stage/eigsh),
``loc_seconds``, ``select_seconds``, ``correct_seconds``, ``assembly_seconds``
(model and parametric form, not in the stage), ``peak_rss_mb``,
``hit`` (pick is the changed parameter), ``param_error``, ``basis_size``,
``map_rel_diff`` (cre_reduced: max |eps(s) reduced - eps(s) full-field| /
max eps(s), the full-field map computed after the timing).
"""
from __future__ import annotations

import os
import sys
import time
import warnings

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from cre_nlp.lab import Study

DOFS = [100, 1000, 10000, 50000, 100000, 200000]
FORMULATIONS = ["cre_reduced", "cre_joint", "cre_eliminated", "eigensensitivity"]
N_MODES = 10
SELECT_LIMIT = 1000
BUDGET = 900.0
#: largest size run per formulation (see the module doc)
CAPS = {"cre_reduced": 200000, "cre_joint": 10000, "cre_eliminated": 100000, "eigensensitivity": 200000}


def frame_case(dofs):
    from benchmarks.bench_core import (
        building_frame,
        frame_for_dofs,
        frame_sensors,
        measured_modes,
    )

    t0 = time.perf_counter()
    nb, ns, nsub = frame_for_dofs(dofs)
    if dofs < 1000:
        nb, ns, nsub = 1, 2, max(1, round(dofs / 3 / 6))
    frame, info = building_frame(nb, ns, nsub)
    pm = frame.parametric()
    pm.triplets("K"), pm.triplets("M")
    from cre_nlp.localize import owner_slices

    owner_slices(pm, "K"), owner_slices(pm, "M")
    assembly = time.perf_counter() - t0
    real = frame.with_factors({(info["base_column"], "I"): 0.5}).parametric(parameters=[])
    sensors = frame_sensors(info, nb, ns, 40)
    if len(sensors) < 12:  # small frames: more sensors along the columns
        sensors = list(dict.fromkeys(sensors + [(n, d) for n in sorted(frame.nodes)
                                                 if n not in frame.supports for d in ("ux", "uy")]))[:40]
    test = measured_modes(real, sensors, N_MODES)
    return pm, test, (info["base_column"], "I"), 0.5, assembly


def time_eigsh(pm):
    import scipy.sparse.linalg as spla

    t0 = time.perf_counter()
    spla.eigsh(pm.K0, k=N_MODES, M=pm.M0, sigma=0, which="LM")
    return time.perf_counter() - t0


def run(dofs, formulation, seed=0):
    from cre_nlp import Staged
    from cre_nlp.localize import localize
    from cre_nlp.select import score_candidates, score_in_basis
    from formulations import get

    if dofs > CAPS[formulation]:
        return {"status": f"skipped: above budget (cap {CAPS[formulation]} DOFs for {formulation})"}
    pm, test, true_key, true_factor, assembly = frame_case(dofs)
    j_true = pm.param_index(true_key)
    t_eig = time_eigsh(pm)
    pm.forget()  # the stage factorizes K itself, as eigsh did
    settings = Staged(r=0.1, max_per_stage=1)
    bounds = pm.factor_bounds(settings.bounds)
    p = np.zeros(pm.n_params)
    idx = pm.sensor_index(test.sensors)
    form = get(formulation, refresh=1) if formulation == "cre_reduced" else get(formulation)
    out = {"n_dofs": int(pm.n_dofs), "eigsh_seconds": t_eig, "assembly_seconds": assembly,
           "n_params": pm.n_params, "sensors": len(idx)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        if formulation == "cre_reduced":
            L = localize(pm, test, r=0.1, p=p, sensor_idx=idx, basis=form.basis)
            b = form.basis.last
            out.update({"basis_size": b.size, "basis_seconds": b.seconds,
                        "basis_modes_seconds": b.info["seconds_modes"], "basis_static_seconds": b.info["seconds_static"]})
        else:
            L = localize(pm, test, r=0.1, p=p, sensor_idx=idx)
        t1 = time.perf_counter()
        if formulation == "cre_reduced":
            scores = score_in_basis(form.basis, pm, test, L, p, [], settings)
        elif pm.n_dofs <= SELECT_LIMIT:
            scores = score_candidates(pm, test, L, p, (), {}, settings)
        else:
            scores = None
        t2 = time.perf_counter()
        if scores:
            j, p0 = scores[0].index, scores[0].factor_alone - 1.0
        else:
            j, p0 = j_true, 0.0
        pstart = p.copy()
        pstart[j] = p0
        c = form.correct(pm, test, [j], pstart, 0.1, bounds[[j]], L=L)
        t3 = time.perf_counter()
    stage = t3 - t0
    if formulation == "cre_reduced":  # after the timing: the full-field map, for the agreement of the maps
        Lf = localize(pm, test, r=0.1, p=p, sensor_idx=idx)
        out["map_rel_diff"] = float(np.max(np.abs(L.zone_eps - Lf.zone_eps)) / Lf.zone_eps.max())
        out["full_loc_seconds"] = Lf.seconds
    out.update({"loc_seconds": t1 - t0, "select_seconds": (t2 - t1) if scores is not None else float("nan"),
                "correct_seconds": t3 - t2, "stage_seconds": stage, "ratio": stage / t_eig,
                "selection": "timed" if scores is not None else "skipped (true parameter corrected from p = 0)",
                "hit": bool(j == j_true), "factor": float(1 + c.p_active[0]),
                "param_error": float(abs(1 + c.p_active[0] - true_factor) / true_factor) if j == j_true else float("nan"),
                "iterations": c.stats.iterations, "status": c.stats.status, "top_zone_is_changed":
                bool(L.zone_names[int(L.ranking()[0])] == true_key[0])})
    return out


def summary(rows, out_dir):
    lines = ["## Stage time / eigsh time per size", "",
             "| DOFs | " + " | ".join(FORMULATIONS) + " | eigsh s (median) |", "|---|" + "---|" * (len(FORMULATIONS) + 1)]
    for d in DOFS:
        cells, eig = [], []
        for f in FORMULATIONS:
            rs = [r for r in rows if int(r["dofs"]) == d and r["formulation"] == f]
            if not rs:
                cells.append("-")
                continue
            r = rs[0]
            st = str(r.get("status", ""))
            if st.startswith("skipped"):
                cells.append("skipped: above budget")
            elif st.startswith("error"):
                cells.append("error")
            else:
                cells.append(f"{float(r['ratio']):.2f} ({float(r['stage_seconds']):.2f} s, {float(r['peak_rss_mb']):.0f} MB)")
                eig.append(float(r["eigsh_seconds"]))
        lines.append(f"| {d} | " + " | ".join(cells) + f" | {np.median(eig):.3f} |" if eig else
                     f"| {d} | " + " | ".join(cells) + " | - |")
    lines += ["", "Cells: stage / eigsh ratio (stage seconds, peak resident memory of the run). Caps: "
              + ", ".join(f"{f} <= {c} DOFs" for f, c in CAPS.items())
              + f". Full-field selection timed up to {SELECT_LIMIT} DOFs."]
    return "\n".join(lines)


study = Study(name="scaling", grid={"dofs": DOFS, "formulation": FORMULATIONS, "seed": [0]}, run=run,
              summary=summary, description=__doc__.split("\n\n")[0])


if __name__ == "__main__":
    from cre_nlp.lab import execute

    execute(study, os.path.join("study-results", "scaling"), executor="process")
