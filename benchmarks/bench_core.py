"""Core timings: the cantilever's joint NLP, and localization on a large plane frame.

    python benchmarks/bench_core.py                 # cantilever + ~1e5-DOF frame
    python benchmarks/bench_core.py --dofs 200000   # larger frame
    python benchmarks/bench_core.py --quick         # fewer repetitions, small frame
    python benchmarks/bench_core.py --space --skip-cantilever --skip-check   # plane and space frames

1. Cantilever of Ladeveze, Nedjar & Reynier (1994), Fig. 1 (15 elements, I of
   element 8 doubled, noise-free, r = 0.1): time to build the joint CasADi
   NLP, IPOPT time and iterations, localization time.
2. A multi-storey, multi-bay steel frame (every member meshed in several
   elements, clamped at the base), one element's I changed in the "real"
   structure, translational sensors, 10 modes: scipy ``eigsh`` shift-invert
   (sigma = 0) for the 10 modes versus ``localize(..., method="pcg")`` end to
   end, their ratio in the same run, peak memory; model assembly timed
   separately; and a check against the direct KKT solve on a mid-size mesh.
3. With ``--space``: the same on a space frame (``Frame3D``) of the same
   size, its localize / eigsh ratio beside the plane frame's.

Medians over a few repetitions (the machine is shared).
"""
from __future__ import annotations

import argparse
import itertools
import math
import resource
import statistics
import sys
import time

import numpy as np
import scipy.sparse.linalg as spla

from cre_nlp.data import TestData, simulate_test
from cre_nlp.localize.error_map import localize, measurement_norm, normalise_shapes
from cre_nlp.localize.krylov import solve_pairs_pcg
from cre_nlp.model.frame2d import Element, Frame2D

# steel: HEB 300 columns, IPE 400 beams; bays 6 m, storeys 3.5 m
STEEL = {"E": 2.1e11, "rho": 7850.0}
COLUMN = {"A": 1.49e-2, "I": 2.517e-4}
BEAM = {"A": 8.45e-3, "I": 2.313e-4}


def peak_rss_mb():
    """Peak resident memory of this process so far (ru_maxrss is in kB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def median_time(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


# --------------------------------------------------------------------------
# %% Building frame
# --------------------------------------------------------------------------
def building_frame(n_bays, n_storeys, n_sub, bay=6.0, storey=3.5):
    """Plane frame: ``n_bays`` x ``n_storeys``, every member meshed in ``n_sub`` elements.

    Returns (frame, info) with info["joint"][(i, j)] the node at column line i,
    floor j, info["midspan"][(i, j)] the mid-span node of the beam of bay i,
    floor j, and info["base_column"] the element at the foot of column line 0.
    """
    nodes, joint, midspan = {}, {}, {}
    for j in range(n_storeys + 1):
        for i in range(n_bays + 1):
            joint[i, j] = len(nodes)
            nodes[joint[i, j]] = (i * bay, j * storey)
    elements = []

    def member(a, b, props):
        (xa, ya), (xb, yb) = nodes[a], nodes[b]
        chain = [a]
        for k in range(1, n_sub):
            t = k / n_sub
            nid = len(nodes)
            nodes[nid] = (xa + t * (xb - xa), ya + t * (yb - ya))
            chain.append(nid)
        chain.append(b)
        for u, v in itertools.pairwise(chain):
            elements.append(Element(len(elements) + 1, (u, v), STEEL["E"], props["A"], props["I"], STEEL["rho"]))
        return chain

    for j in range(n_storeys):
        for i in range(n_bays + 1):
            member(joint[i, j], joint[i, j + 1], COLUMN)
    for j in range(1, n_storeys + 1):
        for i in range(n_bays):
            chain = member(joint[i, j], joint[i + 1, j], BEAM)
            midspan[i, j] = chain[len(chain) // 2]
    supports = {joint[i, 0]: ("ux", "uy", "rz") for i in range(n_bays + 1)}
    frame = Frame2D(nodes=nodes, elements=tuple(elements), supports=supports, name="building")
    return frame, {"joint": joint, "midspan": midspan, "base_column": 1}


def frame_for_dofs(target, n_sub=None):
    """Bays, storeys and mesh giving about ``target`` free DOFs (3 per node)."""
    n_sub = n_sub or (20 if target >= 50000 else 8)
    # members ~ 2 * bays * storeys, nodes ~ members * n_sub
    members = target / (3.0 * n_sub)
    n_storeys = max(2, round(math.sqrt(members)))
    n_bays = max(1, round(members / (2 * n_storeys)))
    return n_bays, n_storeys, n_sub


def frame_sensors(info, n_bays, n_storeys, target=40):
    """ux on column line 0 at evenly spaced floors, uy at mid-span of some beams."""
    floors = sorted(set(np.linspace(1, n_storeys, min(n_storeys, target // 2)).round().astype(int)))
    sens = [(info["joint"][0, j], "ux") for j in floors]
    bays = sorted(set(np.linspace(0, n_bays - 1, min(n_bays, 4)).round().astype(int)))
    fl = sorted(set(np.linspace(1, n_storeys, max(1, (target - len(sens)) // len(bays))).round().astype(int)))
    sens += [(info["midspan"][i, j], "uy") for j in fl for i in bays]
    return sens


def measured_modes(pm, sensors, n_modes, noise=(0.0, 0.0), seed=0):
    """Simulated test, as ``simulate_test`` (same noise model), with the modes from eigsh
    shift-invert: ``ParametricModel.modes`` above its dense limit calls eigsh on K^-1 M in
    standard mode (a non-symmetric operator) and returned wrong modes when this was written."""
    lu = pm.factor_K()
    n = pm.n_dofs
    op = spla.LinearOperator((n, n), matvec=lu.solve, dtype=float)
    lam, phi = spla.eigsh(pm.K0, k=n_modes, M=pm.M0, sigma=0, which="LM", OPinv=op)
    order = np.argsort(lam)
    lam, phi = lam[order], phi[:, order]
    idx = pm.sensor_index(sensors)
    freq = np.sqrt(lam) / (2 * math.pi)
    shapes = phi[idx, :]
    rng = np.random.default_rng(seed)
    freq_std = shape_std = None
    if noise[0] > 0:
        freq = freq * (1 + noise[0] * rng.standard_normal(freq.shape))
        freq_std = noise[0] * np.abs(freq)
    if noise[1] > 0:
        shapes = shapes * (1 + noise[1] * rng.standard_normal(shapes.shape))
        shape_std = noise[1] * np.abs(shapes)
    return TestData(tuple(sensors), freq, shapes, freq_std, shape_std, source="simulated test")


# --------------------------------------------------------------------------
# %% 1. Cantilever: joint NLP
# --------------------------------------------------------------------------
def bench_cantilever(repeat):
    from formulations.cre_joint import JointNLP

    model = Frame2D.beam(length=1.8, n_elements=15, E=2e11, A=1e-4, I=8.33e-10, rho=7800, clamp=0)
    real = model.with_factors({(8, "I"): 2.0})
    test = simulate_test(real, [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)], 5)
    pm = model.parametric()
    t_loc, L = median_time(lambda: localize(pm, test, r=0.1), repeat)
    j = pm.param_index((8, "I"))
    builds, solves, its, pact = [], [], [], None
    for _ in range(repeat):
        nlp = JointNLP(pm, test, [j], np.zeros(pm.n_params), L.sensor_idx)
        s = nlp.solve(np.zeros(1), L.U, L.V, L.um, L.G, 0.1)
        builds.append(nlp.build_seconds)
        solves.append(s.stats.seconds)
        its.append(s.stats.iterations)
        pact = s.p_active
    print("== 1. Cantilever, 15 elements, I of element 8 doubled, noise-free, r = 0.1 "
          f"(median of {repeat})")
    print(f"  localization (auto)        {t_loc * 1e3:8.2f} ms   top zone: element "
          f"{L.zone_names[int(L.ranking()[0])]}")
    print(f"  joint NLP build             {statistics.median(builds) * 1e3:8.2f} ms")
    print(f"  IPOPT solve                 {statistics.median(solves) * 1e3:8.2f} ms   "
          f"iterations {statistics.median(its):.0f}   status {s.stats.status}")
    print(f"  p_active (element 8, I)     {pact[0]:+.6f}   (truth +1.0)")


# --------------------------------------------------------------------------
# %% 2. Large frame: eigsh vs localization
# --------------------------------------------------------------------------
def eigsh_vs_localize(pm, test, n_modes, repeat):
    """eigsh shift-invert (sigma = 0) for ``n_modes`` against ``localize(method="pcg")``,
    ``repeat`` times, each run factorizing K itself: medians and the ratio per run, printed;
    returns the last localization."""
    K, M = pm.K0, pm.M0
    rows = []
    for _ in range(repeat):
        pm.forget()
        t0, c0 = time.perf_counter(), time.process_time()
        spla.eigsh(K, k=n_modes, M=M, sigma=0, which="LM")
        t_eig, c_eig = time.perf_counter() - t0, time.process_time() - c0
        t0, c0 = time.perf_counter(), time.process_time()
        L = localize(pm, test, r=0.1, method="pcg")
        t_loc, c_loc = time.perf_counter() - t0, time.process_time() - c0
        rows.append((t_eig, t_loc, t_loc / t_eig, c_eig, c_loc, c_loc / c_eig))
    med = [statistics.median(r[k] for r in rows) for k in range(6)]
    print(f"  eigsh shift-invert, {n_modes} modes  {med[0]:8.2f} s wall  {med[3]:6.2f} s cpu  (median of {repeat})")
    print(f"  localize(method='pcg')      {med[1]:8.2f} s wall  {med[4]:6.2f} s cpu")
    print(f"  ratio localize / eigsh      {med[2]:8.2f} wall     {med[5]:6.2f} cpu   (per run, wall: "
          f"{', '.join(f'{r[2]:.2f}' for r in rows)})")
    return L


def bench_frame(dofs, repeat, n_modes=10, n_sensors=40, noise=(0.0, 0.0)):
    n_bays, n_storeys, n_sub = frame_for_dofs(dofs)
    t0 = time.perf_counter()
    frame, info = building_frame(n_bays, n_storeys, n_sub)
    t_frame = time.perf_counter() - t0
    t0 = time.perf_counter()
    pm = frame.parametric()
    t_param = time.perf_counter() - t0
    t0 = time.perf_counter()
    real_pm = frame.with_factors({(info["base_column"], "I"): 0.5}).parametric(parameters=[])
    t_real = time.perf_counter() - t0
    sensors = frame_sensors(info, n_bays, n_storeys, n_sensors)
    test = measured_modes(real_pm, sensors, n_modes, noise=noise)
    K, M, n = pm.K0, pm.M0, pm.n_dofs
    print(f"== 2. Plane frame {n_bays} bays x {n_storeys} storeys, {n_sub} elements per member: "
          f"{len(frame.elements)} elements, {n} DOFs, {len(sensors)} sensors, {n_modes} modes, "
          f"noise {noise}")
    print(f"  Frame2D construction        {t_frame:8.2f} s")
    print(f"  parametric() (I and A of every element: {pm.n_params} parameters) {t_param:.2f} s; "
          f"real structure, with_factors + parametric(parameters=[]) {t_real:.2f} s")
    L = eigsh_vs_localize(pm, test, n_modes, repeat)
    # breakdown of one localization
    pm.forget()
    t0 = time.perf_counter()
    lu = pm.factor_K()
    t_fac = time.perf_counter() - t0
    idx = pm.sensor_index(test.sensors)
    t0 = time.perf_counter()
    G = measurement_norm(lu, n, idx, test)
    t_guy = time.perf_counter() - t0
    um = normalise_shapes(test.shapes, G)
    inf = {}
    t0 = time.perf_counter()
    solve_pairs_pcg(K, M, test.lam, idx, G, um, 0.1 / 0.9, lu=lu, info=inf)
    t_pairs = time.perf_counter() - t0
    lanczos, cgs = inf["solves"]
    print(f"  breakdown (one run): factor K {t_fac:.2f} s, K_r ({len(idx)} solves) {t_guy:.2f} s, "
          f"pairs {t_pairs:.2f} s")
    print(f"    deflation {inf['seconds_deflation']:.2f} s: block Lanczos {len(lanczos)} block solves "
          f"({sum(lanczos)} columns), kept {inf['deflation_dim']} Ritz vectors, "
          f"Lam_m+1/max lam ~ {inf['reach'] / test.lam.max():.1f}")
    print(f"    CG {inf['seconds_cg']:.2f} s: {len(cgs)} block solves ({sum(cgs)} columns), "
          f"iterations per mode {inf['iterations'].tolist()}, preconditioner {inf['preconditioner']}")
    print(f"  final relative residuals ||b - A u||_S^-1/||b||_S^-1 (S the preconditioner) max "
          f"{inf['relative_residual'].max():.1e}")
    print(f"  top zone: element {L.zone_names[int(L.ranking()[0])]} (changed: {info['base_column']})")
    print(f"  peak memory (ru_maxrss)     {peak_rss_mb():8.0f} MB")
    return L


def space_for_dofs(target, split=20):
    """Bays (n, n - 1), storeys and mesh of a ``space_building`` with about ``target`` free DOFs."""
    from cre_nlp.lab.structures import space_building  # noqa: F401  (the frame these sizes are for)

    best = None
    for n in range(1, 30):
        for storeys in range(2, 60):
            bx, by = n, max(1, n - 1)
            joints = (bx + 1) * (by + 1) * storeys
            members = storeys * ((bx + 1) * (by + 1) + bx * (by + 1) + by * (bx + 1))
            dofs = 6 * (joints + members * (split - 1))
            if best is None or abs(dofs - target) < abs(best[0] - target):
                best = (dofs, (bx, by), storeys)
    return best[1], best[2], split


def bench_space(dofs, repeat, n_modes=10, noise=(0.0, 0.0)):
    """As ``bench_frame``, on a space frame (``cre_nlp.lab.structures.space_building``): one base
    column's I_y halved in the "real" structure, ux, uy, uz at the corners of evenly spaced
    floors, 10 modes; eigsh shift-invert vs localize(method="pcg"), their ratio in the same run."""
    from cre_nlp.lab.structures import space_building, space_joint

    bays, storeys, split = space_for_dofs(dofs)
    t0 = time.perf_counter()
    frame = space_building(bays, storeys, split)
    t_frame = time.perf_counter() - t0
    t0 = time.perf_counter()
    pm = frame.parametric()
    t_param = time.perf_counter() - t0
    real_pm = frame.with_factors({(1, "Iy"): 0.5}).parametric(parameters=[])
    corners = [(0, 0), (bays[0], 0), (0, bays[1]), (bays[0], bays[1])]
    floors = sorted(set(np.linspace(1, storeys, min(storeys, 4)).round().astype(int)))
    sensors = [(space_joint(bays, i, j, f), d) for f in floors for i, j in corners for d in ("ux", "uy", "uz")]
    test = measured_modes(real_pm, sensors, n_modes, noise=noise)
    n = pm.n_dofs
    print(f"== 4. Space frame {bays[0]} x {bays[1]} bays x {storeys} storeys, {split} elements per member: "
          f"{len(frame.elements)} elements, {n} DOFs, {len(sensors)} sensors, {n_modes} modes, noise {noise}")
    print(f"  Frame3D construction        {t_frame:8.2f} s; parametric() (A, Iy, Iz, J of every element: "
          f"{pm.n_params} parameters) {t_param:.2f} s")
    L = eigsh_vs_localize(pm, test, n_modes, repeat)
    print(f"  top zone: element {L.zone_names[int(L.ranking()[0])]} (changed: 1)")
    print(f"  peak memory (ru_maxrss)     {peak_rss_mb():8.0f} MB")
    return L


def bench_agreement(dofs=20000, n_modes=6, n_sensors=40):
    n_bays, n_storeys, n_sub = frame_for_dofs(dofs)
    frame, info = building_frame(n_bays, n_storeys, n_sub)
    pm = frame.parametric()
    real_pm = frame.with_factors({(info["base_column"], "I"): 0.5}).parametric(parameters=[])
    sensors = frame_sensors(info, n_bays, n_storeys, n_sensors)
    test = measured_modes(real_pm, sensors, n_modes, noise=(0.02, 0.1))
    t0 = time.perf_counter()
    Ld = localize(pm, test, r=0.1, method="direct")
    t_d = time.perf_counter() - t0
    t0 = time.perf_counter()
    Lp = localize(pm, test, r=0.1, method="pcg")
    t_p = time.perf_counter() - t0
    dz = np.max(np.abs(Lp.zone_eps - Ld.zone_eps)) / np.max(Ld.zone_eps)
    du = np.max(np.abs(Lp.U - Ld.U)) / np.max(np.abs(Ld.U))
    dw = np.max(np.abs((Lp.U - Lp.V) - (Ld.U - Ld.V))) / np.max(np.abs(Ld.U - Ld.V))
    print(f"== 3. pcg vs direct KKT, {pm.n_dofs} DOFs, {n_modes} modes, noise (0.02, 0.1): "
          f"direct {t_d:.2f} s, pcg {t_p:.2f} s")
    print(f"  max rel. difference: zone_eps {dz:.1e}, U {du:.1e}, W {dw:.1e}; "
          f"same ranking of the top 10 zones: {bool(np.all(Lp.ranking()[:10] == Ld.ranking()[:10]))}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dofs", type=int, default=100000, help="size of the large frame (default 1e5)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one repetition, 2e4-DOF frame")
    ap.add_argument("--skip-cantilever", action="store_true")
    ap.add_argument("--noise", action="store_true",
                    help="noisy test data (0.02, 0.1) on the large frame: K_r becomes the noise weighting")
    ap.add_argument("--skip-check", action="store_true", help="skip the pcg-vs-direct check")
    ap.add_argument("--space", action="store_true",
                    help="also a space frame of the same size (Frame3D), its ratio beside the plane frame's")
    ap.add_argument("--skip-plane", action="store_true", help="skip the plane frame (with --space)")
    ap.add_argument("--check-dofs", type=int, default=20000, help="size of the pcg-vs-direct check")
    ap.add_argument("--check-modes", type=int, default=6,
                    help="modes in the check (the direct KKT takes ~10 s per mode at 2e4 DOFs)")
    args = ap.parse_args(argv)
    if args.quick:
        args.repeat, args.dofs, args.check_dofs, args.check_modes = 1, 20000, 5000, 4
    import os

    import scipy

    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"{os.cpu_count()} cpus, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
          f"load average {os.getloadavg()[0]:.1f}")
    if not args.skip_cantilever:
        bench_cantilever(max(args.repeat, 3))
    noise = (0.02, 0.1) if args.noise else (0.0, 0.0)
    if not args.skip_plane:
        bench_frame(args.dofs, args.repeat, noise=noise)
    if args.space:
        bench_space(args.dofs, args.repeat, noise=noise)
    if not args.skip_check:
        bench_agreement(args.check_dofs, args.check_modes)


if __name__ == "__main__":
    main()
