"""Reference frequencies for the 3D frame element, from a peer code and from theory.

What it computes
- The frame of ``cases/frame3d.json`` (2 storeys, 2 x 2 unequal bays, fixed
  bases, every member meshed into 3-4 elements), read here with plain ``json``
  and built twice in OpenSeesPy: lumped and consistent mass.  The first 20
  natural frequencies (Hz) of each are written out; the 3D element is checked
  against the first 12 (``tests/test_fe3d_reference.py``, 1e-6 relative).
- Analytic frequencies of a clamped-free steel member with a rectangular
  section (Iy != Iz): Euler-Bernoulli bending in both planes
  (f_n = (beta_n L)^2 / (2 pi L^2) sqrt(E I / (rho A)), beta_n L = 1.875104,
  4.694091, 7.854757), torsion f_n = (2n - 1) / (4 L) sqrt(G J / (rho Ip)) and
  axial f_n = (2n - 1) / (4 L) sqrt(E / rho).

The OpenSees model, so that the comparison is like for like
- Element ``elasticBeamColumn`` (class ElasticBeam3d, Euler-Bernoulli, no
  shear deformation), ``geomTransf('Linear', tag, *orientation)``: local
  x = (X2 - X1) / L, local y = normalize(vecxz x local x), local z = x times y;
  Iz acts in the local x-y plane, Iy in the local x-z plane, torsion G J / L.
  The script checks the axes OpenSees reports (``eleResponse(e, 'yaxis')``).
- ``-mass rho*A`` is the mass per unit length.  Without ``-cMass`` the element
  mass (ElasticBeam3d::getMass, SRC/element/elasticBeamColumn/ElasticBeam3d.cpp
  of OpenSees/OpenSees) is lumped: rho A L / 2 on the three translations of
  each end and nothing on the three rotations (no rotary or torsional
  inertia).  Ours: ``mass="lumped", rotary_inertia=False``.
- With ``-cMass`` it is consistent, in local axes (m = rho A L):
  axial m/6 [[2, 1], [1, 2]]; torsion m (J/A)/6 [[2, 1], [1, 2]], i.e. rho J
  in place of rho Ip (hence Ip = J in every section of the case file);
  bending in each plane the cubic-Hermite matrix m/420 [156, 22L, 54, -13L;
  22L, 4L^2, 13L, -3L^2; ...] with the signs of that plane; no rotary inertia
  of the cross-section in bending (no rho I terms).  Ours:
  ``mass="consistent"`` with torsional mass rho Ip.
- The script assembles one skewed element's mass matrix in OpenSees
  (``integrator('GimmeMCK')``, ``printA``), turns it to local axes and
  compares it with these formulas; the largest difference is written out.
- Each mode is named by the floor motion that carries most of the floors'
  kinetic energy (``floor_shares``): x, y, torsion (rotation about the
  vertical axis) or other (local member modes).
- Eigen solver ``eigen('-fullGenLapack', n)`` (LAPACK dggev on the full K and
  M): it copes with the singular lumped M, whose massless DOFs give infinite
  eigenvalues that it sorts last.  As a check the same K and M, taken from
  OpenSees with GimmeMCK, are solved with scipy (massless DOFs condensed out
  statically for the lumped case) and the largest relative difference is
  written out.

Run from the repository root:  python studies/fe3d_reference.py
(OpenSeesPy is not a dependency of cre_nlp: ``apt-get install -y libblas3``
and ``pip install openseespy`` on the machine that computes the references.)
Writes studies/results/fe3d_reference.json.
"""
import contextlib
import importlib.metadata
import json
import math
import os
import pathlib
import sys
import tempfile

import numpy as np
import scipy.linalg

ROOT = pathlib.Path(__file__).resolve().parents[1]
CASE = "cases/frame3d.json"
OUT = "studies/results/fe3d_reference.json"
N_MODES, N_CHECKED, TOLERANCE = 20, 12, 1e-6
DOFS = ("ux", "uy", "uz", "rx", "ry", "rz")
BETA_L = (1.875104, 4.694091, 7.854757)  # clamped-free Euler-Bernoulli beam

# The clamped-free member: along a skewed direction, rectangle b_y x b_z
CANTILEVER = {
    "length": 2.0, "n_elements": 40,
    "direction": [0.6, 0.0, 0.8], "orientation": [0.0, 1.0, 0.0],
    "b_y": 0.03, "b_z": 0.05,  # section sides along local y and local z
    "E": 2.1e11, "G": 8.1e10, "rho": 7850.0,
}


# --------------------------------------------------------------------------
# Cantilever: section and analytic frequencies
# --------------------------------------------------------------------------
def rectangle(b_y, b_z):
    """A, Iy, Iz, J, Ip of a solid rectangle; J by the series formula
    J = a b^3 (1/3 - 0.21 (b/a) (1 - (b/a)^4 / 12)), a >= b the sides."""
    a, b = max(b_y, b_z), min(b_y, b_z)
    A = b_y * b_z
    Iy = b_y * b_z**3 / 12  # about local y: bending in the local x-z plane
    Iz = b_z * b_y**3 / 12  # about local z: bending in the local x-y plane
    J = a * b**3 * (1 / 3 - 0.21 * (b / a) * (1 - (b / a) ** 4 / 12))
    return {"A": A, "Iy": Iy, "Iz": Iz, "J": J, "Ip": Iy + Iz}


def cantilever_analytic(c, s):
    """Clamped-free frequencies (Hz): bending in both local planes, torsion, axial."""
    L, E, G, rho = c["length"], c["E"], c["G"], c["rho"]

    def bending(I):
        return [bl**2 / (2 * math.pi * L**2) * math.sqrt(E * I / (rho * s["A"])) for bl in BETA_L]

    def quarter_wave(speed):
        return [(2 * n - 1) / (4 * L) * speed for n in (1, 2)]

    return {
        "bending_xy": bending(s["Iz"]),  # displacement along local y, uses Iz
        "bending_xz": bending(s["Iy"]),  # displacement along local z, uses Iy
        "torsion": quarter_wave(math.sqrt(G * s["J"] / (rho * s["Ip"]))),
        "axial": quarter_wave(math.sqrt(E / rho)),
    }


# --------------------------------------------------------------------------
# Mode classification (also used by tests/test_fe3d_reference.py)
# --------------------------------------------------------------------------
def floor_shares(xyz, mass, U, floors):
    """Share of each mode's floor kinetic energy in rigid in-plane floor motion.

    ``xyz`` (n_nodes, 3) coordinates, ``mass`` (n_nodes,) translational nodal
    mass, ``U`` (n_nodes, 3, n_modes) nodal translations, ``floors`` the floor
    heights z.  On each floor the nodes' (ux, uy) are fitted, mass weighted,
    by a rigid motion: translations tx, ty and a rotation theta about the
    vertical axis through the floor's mass centre.  Returns a dict of arrays
    (n_modes,): ``x``, ``y``, ``torsion`` (sum m tx^2, sum m ty^2 and
    sum m r^2 theta^2 over the floors) over sum m |u|^2 of the floor nodes,
    and ``other`` the rest (vertical and non-rigid motion of the floors).
    """
    shares = {k: np.zeros(U.shape[2]) for k in ("x", "y", "torsion")}
    total = np.zeros(U.shape[2])
    for z in floors:
        on = np.abs(xyz[:, 2] - z) < 1e-9
        m, p, u = mass[on], xyz[on, :2], U[on]
        c = m @ p / m.sum()
        dx, dy = p[:, 0] - c[0], p[:, 1] - c[1]
        tx, ty = m @ u[:, 0] / m.sum(), m @ u[:, 1] / m.sum()
        r2 = m @ (dx**2 + dy**2)
        theta = ((m * -dy) @ u[:, 0] + (m * dx) @ u[:, 1]) / r2
        shares["x"] += m.sum() * tx**2
        shares["y"] += m.sum() * ty**2
        shares["torsion"] += r2 * theta**2
        total += np.einsum("n,nkm->m", m, u**2)
    shares = {k: v / total for k, v in shares.items()}
    shares["other"] = 1 - shares["x"] - shares["y"] - shares["torsion"]
    return shares


def floor_heights(case):
    """Heights z of the floors: those of the horizontal elements."""
    z = {n["id"]: n["z"] for n in case["nodes"]}
    return sorted({float(z[e["nodes"][0]]) for e in case["elements"] if z[e["nodes"][0]] == z[e["nodes"][1]]})


def mode_labels(shares):
    """The dominant share of each mode: 'x', 'y', 'torsion' or 'other'."""
    keys = ("x", "y", "torsion", "other")
    return [keys[i] for i in np.argmax(np.vstack([shares[k] for k in keys]), axis=0)]


def lumped_nodal_mass(case):
    """rho A L / 2 per element end, summed at the nodes (kg), from the case file."""
    xyz = {n["id"]: np.array([n["x"], n["y"], n["z"]], float) for n in case["nodes"]}
    mass = dict.fromkeys(xyz, 0.0)
    for e in case["elements"]:
        i, j = e["nodes"]
        rhoA = case["materials"][e["material"]]["rho"] * case["sections"][e["section"]]["A"]
        half = rhoA * np.linalg.norm(xyz[j] - xyz[i]) / 2
        mass[i] += half
        mass[j] += half
    return mass


# --------------------------------------------------------------------------
# OpenSees models
# --------------------------------------------------------------------------
def build_frame(ops, case, consistent):
    """The case file in OpenSees: one geomTransf per element (its vecxz)."""
    ops.wipe()
    ops.model("basic", "-ndm", 3, "-ndf", 6)
    for n in case["nodes"]:
        ops.node(n["id"], n["x"], n["y"], n["z"])
    for s in case["supports"]:
        ops.fix(s["node"], *[int(d in s["dofs"]) for d in DOFS])
    for e in case["elements"]:
        mat, sec = case["materials"][e["material"]], case["sections"][e["section"]]
        ops.geomTransf("Linear", e["id"], *e["orientation"])
        ops.element("elasticBeamColumn", e["id"], *e["nodes"], sec["A"], mat["E"], mat["G"],
                    sec["J"], sec["Iy"], sec["Iz"], e["id"], "-mass", mat["rho"] * sec["A"],
                    *(["-cMass"] if consistent else []))


def build_cantilever(ops, c, s, consistent=True):
    """The clamped-free member in OpenSees, nodes 0..n along ``direction``."""
    ops.wipe()
    ops.model("basic", "-ndm", 3, "-ndf", 6)
    d = np.asarray(c["direction"], float) / np.linalg.norm(c["direction"])
    n = c["n_elements"]
    for i in range(n + 1):
        ops.node(i, *(c["length"] * i / n * d))
    ops.fix(0, 1, 1, 1, 1, 1, 1)
    ops.geomTransf("Linear", 1, *c["orientation"])
    for k in range(1, n + 1):
        ops.element("elasticBeamColumn", k, k - 1, k, s["A"], c["E"], c["G"], s["J"], s["Iy"], s["Iz"], 1,
                    "-mass", c["rho"] * s["A"], *(["-cMass"] if consistent else []))


def eigen_hz(ops, n_modes):
    """The lowest n_modes frequencies (Hz) from eigen('-fullGenLapack')."""
    lam = np.array(ops.eigen("-fullGenLapack", n_modes))
    if not (np.all(np.isfinite(lam)) and np.all(lam > 0) and np.all(lam < 1e300)):
        raise RuntimeError(f"OpenSees eigen returned non-positive or infinite eigenvalues: {lam}")
    return np.sqrt(lam) / (2 * np.pi)


def mode_translations(ops, node_ids, n_modes):
    """(n_nodes, 3, n_modes) nodal translations of the last eigen solution."""
    return np.array([[ops.nodeEigenvector(n, m + 1)[:3] for m in range(n_modes)] for n in node_ids]).transpose(0, 2, 1)


def assembled_matrices(ops, supported=True):
    """K and M of the free DOFs as OpenSees assembles them (GimmeMCK + printA).

    ``analyze`` then solves with the assembled matrix; with the singular
    lumped M (or K of an unsupported element) that solve fails by design:
    only the matrix is wanted.  OpenSees's messages are kept quiet here and
    shown only if K of a ``supported`` model fails.
    """
    mats = []
    for m, k in ((0.0, 1.0), (1.0, 0.0)):
        ops.wipeAnalysis()
        ops.system("FullGeneral")
        ops.numberer("Plain")
        ops.constraints("Plain")
        ops.algorithm("Linear")
        ops.integrator("GimmeMCK", m, 0.0, k)
        ops.analysis("Transient")
        with quiet_stderr() as log:
            status = ops.analyze(1, 0.0)
        if k and supported and status != 0:
            raise RuntimeError("OpenSees could not assemble and factor K:\n" + "".join(log))
        A = np.array(ops.printA("-ret"))
        n = math.isqrt(A.size)
        mats.append(A.reshape(n, n))
    ops.wipeAnalysis()
    return mats


@contextlib.contextmanager
def quiet_stderr():
    """Keep what the C++ library writes to stderr; yields a list that holds
    the text once the block has run."""
    sys.stderr.flush()
    saved, text = os.dup(2), []
    with tempfile.TemporaryFile("w+") as log:
        os.dup2(log.fileno(), 2)
        try:
            yield text
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            log.seek(0)
            text.append(log.read())


def scipy_hz(K, M, n_modes):
    """Symmetric check of the same K, M; massless DOFs condensed out statically."""
    K, M = (K + K.T) / 2, (M + M.T) / 2
    massless = np.all(np.abs(M) <= 1e-12 * np.abs(M).max(), axis=1)
    if massless.any():
        a, b = ~massless, massless
        K = K[np.ix_(a, a)] - K[np.ix_(a, b)] @ np.linalg.solve(K[np.ix_(b, b)], K[np.ix_(b, a)])
        M = M[np.ix_(a, a)]
    lam = scipy.linalg.eigh(K, M, eigvals_only=True, subset_by_index=[0, n_modes - 1])
    return np.sqrt(lam) / (2 * np.pi)


def element_mass_check(ops):
    """Largest |OpenSees - formula| / (rho A L) over one skewed element's local
    mass matrix, lumped and consistent (the formulas of the docstring)."""
    L_vec, A, J, rhoA = np.array([1.0, 2.0, 0.5]), 0.01, 3e-6, 78.5
    L = float(np.linalg.norm(L_vec))
    m = rhoA * L
    expected = {"lumped": np.diag([m / 2] * 3 + [0.0] * 3 + [m / 2] * 3 + [0.0] * 3)}
    c = np.zeros((12, 12))
    c[np.ix_([0, 6], [0, 6])] = m / 6 * np.array([[2, 1], [1, 2]])
    c[np.ix_([3, 9], [3, 9])] = m * J / A / 6 * np.array([[2, 1], [1, 2]])
    herm = m / 420 * np.array([[156, 22 * L, 54, -13 * L], [22 * L, 4 * L**2, 13 * L, -3 * L**2],
                               [54, 13 * L, 156, -22 * L], [-13 * L, -3 * L**2, -22 * L, 4 * L**2]])
    c[np.ix_([1, 5, 7, 11], [1, 5, 7, 11])] = herm            # x-y plane: v, rz
    flip = np.diag([1, -1, 1, -1])
    c[np.ix_([2, 4, 8, 10], [2, 4, 8, 10])] = flip @ herm @ flip  # x-z plane: w, -ry
    expected["consistent"] = c
    out = {}
    for name, flag in (("lumped", []), ("consistent", ["-cMass"])):
        ops.wipe()
        ops.model("basic", "-ndm", 3, "-ndf", 6)
        ops.node(1, 0.0, 0.0, 0.0)
        ops.node(2, *L_vec)
        ops.geomTransf("Linear", 1, 0.0, 0.0, 1.0)
        ops.element("elasticBeamColumn", 1, 1, 2, A, 2e11, 8e10, J, 2e-5, 1e-5, 1, "-mass", rhoA, *flag)
        R = np.array([ops.eleResponse(1, a) for a in ("xaxis", "yaxis", "zaxis")])
        x = L_vec / L
        y = np.cross([0.0, 0.0, 1.0], x)
        y /= np.linalg.norm(y)
        if np.abs(R - np.array([x, y, np.cross(x, y)])).max() > 1e-12:
            raise RuntimeError(f"OpenSees local axes {R} differ from the convention of the docstring")
        _, M = assembled_matrices(ops, supported=False)
        T = np.kron(np.eye(4), R)
        out[name] = float(np.abs(T @ M @ T.T - expected[name]).max() / m)
    return out


def cantilever_opensees_check(ops, c, s, analytic):
    """OpenSees on the skewed cantilever (consistent mass), modes identified by
    their dominant motion in local axes.  OpenSees's torsional mass is rho J, so
    its torsion is compared with (2n-1)/(4L) sqrt(G/rho)."""
    build_cantilever(ops, c, s)
    n_try = 16
    f = eigen_hz(ops, n_try)
    d = np.asarray(c["direction"], float) / np.linalg.norm(c["direction"])
    y = np.cross(c["orientation"], d)
    y /= np.linalg.norm(y)
    axes = np.array([d, y, np.cross(d, y)])
    found = {k: [] for k in analytic}
    for mode in range(n_try):
        v = np.array([ops.nodeEigenvector(i, mode + 1) for i in range(1, c["n_elements"] + 1)])
        t, r = v[:, :3] @ axes.T, v[:, 3:] @ axes.T
        # translation along local x, y, z; rotation about local x (scaled by the section radius)
        size = [np.linalg.norm(t[:, 0]), np.linalg.norm(t[:, 1]), np.linalg.norm(t[:, 2]),
                np.linalg.norm(r[:, 0]) * math.sqrt(s["Ip"] / s["A"])]
        kind = ("axial", "bending_xy", "bending_xz", "torsion")[int(np.argmax(size))]
        found[kind].append(float(f[mode]))
    expected = dict(analytic)
    expected["torsion"] = [(2 * n - 1) / (4 * c["length"]) * math.sqrt(c["G"] / c["rho"]) for n in (1, 2)]
    return {k: float(max(abs(a / b - 1) for a, b in zip(found[k], expected[k]))) for k in expected}


# --------------------------------------------------------------------------
# The study
# --------------------------------------------------------------------------
def frame_references(ops, case):
    ids = [n["id"] for n in case["nodes"]]
    xyz = np.array([[n["x"], n["y"], n["z"]] for n in case["nodes"]])
    fixed = {s["node"] for s in case["supports"]}
    free = [i for i, n in enumerate(ids) if n not in fixed]
    nodal = lumped_nodal_mass(case)
    mass = np.array([nodal[n] for n in ids])
    floors = floor_heights(case)
    out = {}
    for name, consistent in (("lumped", False), ("consistent", True)):
        build_frame(ops, case, consistent)
        f = eigen_hz(ops, N_MODES)
        U = mode_translations(ops, ids, N_MODES)
        sh = floor_shares(xyz[free], mass[free], U[free], floors)
        K, M = assembled_matrices(ops)
        f_scipy = scipy_hz(K, M, N_MODES)
        out[name] = {
            "mass": name,
            "opensees_options": "-mass rho*A" + (" -cMass" if consistent else ""),
            "n_free_dofs": int(K.shape[0]),
            "freq_hz": [float(v) for v in f],
            "mode_type": mode_labels(sh),
            "shares": {k: [round(float(v), 4) for v in sh[k]] for k in ("x", "y", "torsion", "other")},
            "scipy_max_rel_diff": float(np.max(np.abs(f_scipy / f - 1))),
        }
    return out, floors


def main():
    try:
        import openseespy.opensees as ops
    except (ImportError, OSError):  # not installed, or its shared library finds no BLAS
        print("openseespy is not available: apt-get install -y libblas3 && pip install openseespy")
        sys.exit(2)
    case = json.loads((ROOT / CASE).read_text())
    c = CANTILEVER
    s = rectangle(c["b_y"], c["b_z"])
    analytic = cantilever_analytic(c, s)
    mass_check = element_mass_check(ops)
    frame, floors = frame_references(ops, case)
    os_check = cantilever_opensees_check(ops, c, s, analytic)
    ops.wipe()
    result = {
        "what": "Natural frequencies (Hz) of cases/frame3d.json from OpenSeesPy, lumped and consistent mass, "
                "and analytic frequencies of a clamped-free member; written by studies/fe3d_reference.py",
        "opensees": {
            "package": "openseespy", "package_version": importlib.metadata.version("openseespy"),
            "opensees_version": ops.version(), "element": "elasticBeamColumn (ElasticBeam3d)",
            "transformation": "geomTransf Linear with each element's orientation as vecxz",
            "eigen_solver": "eigen -fullGenLapack",
            "lumped_mass": "rho A L / 2 on the translations of each end, rotations massless",
            "consistent_mass": "-cMass: axial and cubic-Hermite bending (no rotary inertia), torsion with rho J",
            "element_mass_check_max_rel_diff": mass_check,
        },
        "frame": {"file": CASE, "name": case["name"], "n_nodes": len(case["nodes"]),
                  "n_elements": len(case["elements"]), "floors_z": [float(z) for z in floors],
                  "n_modes": N_MODES, "n_modes_checked": N_CHECKED, "tolerance_rel": TOLERANCE,
                  "mode_type_note": "dominant share of the floors' kinetic energy (floor_shares): rigid floor "
                                    "translation x or y, rotation about the vertical axis (torsion), or other "
                                    "(vertical and non-rigid floor motion: local modes of the members)",
                  **frame},
        "cantilever": {
            "support": "all six DOFs fixed at the first node, the other end free",
            **c, "section": s,
            "ip_note": "Ip = Iy + Iz (polar moment: torsional mass rho Ip per unit length); "
                       "J by the rectangle series formula",
            "freq_hz": analytic,
            "keys": "bending_xy: displacement along local y (Iz); bending_xz: along local z (Iy); "
                    "torsion: rotation about local x; axial: along local x",
            "opensees_check_max_rel_diff": os_check,
            "opensees_check_note": "OpenSees, same member and mesh, consistent mass; its torsional mass is rho J, "
                                   "so its torsion is compared with (2n-1)/(4L) sqrt(G/rho)",
        },
    }
    path = ROOT / OUT
    path.write_text(json.dumps(result, indent=1) + "\n")
    print_report(result)
    print(f"written {OUT}")


def print_report(r):
    fr = r["frame"]
    print(f"OpenSeesPy {r['opensees']['package_version']} (OpenSees {r['opensees']['opensees_version']}), {fr['file']}")
    print(f"{fr['n_nodes']} nodes, {fr['n_elements']} elements; element mass check (max rel diff): "
          + ", ".join(f"{k} {v:.1e}" for k, v in r["opensees"]["element_mass_check_max_rel_diff"].items()))
    print(f"{'mode':>4} {'lumped Hz':>14} {'type':>8} {'consistent Hz':>14} {'type':>8}")
    lu, co = fr["lumped"], fr["consistent"]
    for m in range(fr["n_modes"]):
        mark = "" if m < fr["n_modes_checked"] else "  (not checked)"
        print(f"{m + 1:>4} {lu['freq_hz'][m]:>14.8f} {lu['mode_type'][m]:>8} "
              f"{co['freq_hz'][m]:>14.8f} {co['mode_type'][m]:>8}{mark}")
    print(f"scipy on OpenSees's K, M: max rel diff lumped {lu['scipy_max_rel_diff']:.1e}, "
          f"consistent {co['scipy_max_rel_diff']:.1e}")
    c = r["cantilever"]
    print(f"Cantilever L = {c['length']} m, {c['b_y']} x {c['b_z']} m, analytic frequencies (Hz):")
    for k, v in c["freq_hz"].items():
        print(f"  {k:<11} " + "  ".join(f"{x:12.6f}" for x in v)
              + f"   (OpenSees, 40 el., consistent: max rel diff {c['opensees_check_max_rel_diff'][k]:.1e})")


if __name__ == "__main__":
    main()
