"""Steel pedestrian bridge (Georgia Tech campus): FE model updating from a field modal test.

Data: SMU, the open-source MATLAB package for structural model updating
(GitHub ``ywang-structures/Structural-Model-Updating``, commit 474892b8),
example ``SteelPedestrianBridge``.  Cite: Y. Otsuki, P. Lander, X. Dong,
Y. Wang (2022), "Formulation and application of SMU - an open-source MATLAB
package for structural model updating", Advances in Structural Engineering
25(4):698-715; and Y. Wang, X. Dong, D. Li, Y. Otsuki, SMU: MATLAB Package for
Structural Model Updating, v1.2 (2019).

The data are GPL-3.0.  They are NOT part of this repository and nothing is
copied from them: they are read at run time from the repository's sibling
directory ``../shared/data/smu-ywang-structures/steel_pedestrian_bridge``, or
from the directory in the environment variable ``CRE_NLP_SMU_DATA``, or from
``load_footbridge(data_dir)``.

Model (``SteelPedestrianBridgeExp.mat``): SAP2000 export, 946 DOFs (6 per
node), diagonal lumped mass with 474 massless rotational DOFs; the stiffness
is the sum of 17 substructure "influence" matrices -- steel frame, truss
bracing, 11 concrete deck segments, 4 support springs (y1, y2, z1, z2).  As
in the source, K(p) = K0 + sum_j p_j K_j (factor 1 + p_j per substructure)
with the source's bounds: frame and truss x[0.9, 1.1], deck segments
x[0.8, 1.4], springs x[0.01, 11] (the source's alpha in [-1, 10], kept
strictly positive so that K stays positive definite).

Test (``ExpModeInfo_FEM.mat``): 5 identified modes, frequencies with their
std, shapes at 58 channels with their std (from 7-16 records per mode).  Test
modes 1 and 2 come in the opposite order to FE modes 1 and 2; the pairing by
MAC handles it (test 1 <-> FE 2, test 2 <-> FE 1).

DOF labels: ``DOF.txt`` lists only 46 SAP nodes (DOFs up to 274 of 946, 10 of
the 58 measured DOFs) and its columns are not in ux..rz order, so it cannot
label the model.  Every DOF is labelled ``(k, "dof")`` with k the source's
1-based DOF number (as in ``measDOFs``, ``DOF.txt`` and ``SapEntry.png``):
matrix row k - 1.

Run:  cre-nlp run cases/footbridge.py   (or python cases/footbridge.py)
"""
import contextlib
import ctypes
import math
import os
import pathlib
import time
import warnings

import numpy as np
import scipy.io as sio
import scipy.sparse as sp

from cre_nlp import strategy as _strategy_module
from cre_nlp.errors import InputError
from cre_nlp.parametric import ParametricModel
from cre_nlp.screening import Screener
from cre_nlp.strategy import Staged, update
from cre_nlp.testdata import PairingWarning, TestData, pair_modes

ENV_VAR = "CRE_NLP_SMU_DATA"
DEFAULT_DATA = (pathlib.Path(__file__).resolve().parents[1].parent / "shared" / "data"
                / "smu-ywang-structures" / "steel_pedestrian_bridge")
MODEL_FILE = "SteelPedestrianBridgeExp.mat"
TEST_FILE = "ExpModeInfo_FEM.mat"

#: the 17 substructures (the source's names without "K_") and the source's bounds, as factors
PARTS = ["Frame", "Truss"] + [f"Conc{i}" for i in range(1, 12)] + ["y1", "y2", "z1", "z2"]
BOUNDS = {"Frame": (0.9, 1.1), "Truss": (0.9, 1.1),
          **{f"Conc{i}": (0.8, 1.4) for i in range(1, 12)},
          **{s: (0.01, 11.0) for s in ("y1", "y2", "z1", "z2")}}


def find_data_dir(data_dir=None):
    """``data_dir``, else $CRE_NLP_SMU_DATA, else ../shared/data/.../steel_pedestrian_bridge."""
    d = pathlib.Path(data_dir or os.environ.get(ENV_VAR) or DEFAULT_DATA)
    for f in (MODEL_FILE, TEST_FILE):
        if not (d / f).is_file():
            raise InputError(f"footbridge data: {d / f} not found (set {ENV_VAR} to the SMU "
                             f"steel_pedestrian_bridge directory)")
    return d


def load_footbridge(data_dir=None):
    """(ParametricModel, TestData) of the footbridge, read from the SMU .mat files."""
    d = find_data_dir(data_dir)
    mat = sio.loadmat(d / MODEL_FILE)
    # the spring matrices are stored as uint8/uint16: cast everything to float
    parts = [(nm, sp.csc_matrix(np.asarray(mat["K_" + nm], dtype=float))) for nm in PARTS]
    K0 = sp.csc_matrix(np.asarray(mat["K_whole"], dtype=float))
    M0 = sp.csc_matrix(np.asarray(mat["M0"], dtype=float))
    n = K0.shape[0]
    # K0 must be the nominal sum of the parts: K(p) = K0 + sum p_j K_j
    gap = abs(K0 - sum((k for _, k in parts), sp.csc_matrix((n, n)))).max()
    if gap > 1e-9 * abs(K0).max():
        raise InputError(f"{MODEL_FILE}: K_whole differs from the sum of the 17 parts by {gap:.3g}")
    pm = ParametricModel.from_matrices(
        K0, M0, parts, dof_labels=[(k + 1, "dof") for k in range(n)],
        name="steel pedestrian bridge (SMU, SAP2000 model)", source=MODEL_FILE, bounds=BOUNDS)

    exp = sio.loadmat(d / TEST_FILE)
    meas = np.asarray(mat["measDOFs"]).ravel().astype(int)  # 1-based DOF numbers
    lam = np.asarray(exp["lambdaExp"], float).ravel()  # (rad/s)^2
    freq = np.sqrt(lam) / (2 * math.pi)
    freq_std = np.asarray(exp["std_lambdaExp"], float).ravel() / (8 * math.pi**2 * freq)  # d lam = 8 pi^2 f df
    test = TestData(sensors=[(int(k), "dof") for k in meas], freq=freq,
                    shapes=np.asarray(exp["psiExp_m"], float), freq_std=freq_std,
                    shape_std=np.asarray(exp["std_psiExp"], float), source=f"field modal test ({TEST_FILE})")
    return pm, test


def nominal_lines(pm, test, n_fe=10):
    """What the nominal model gets wrong: paired frequencies and MAC, as text lines."""
    idx = pm.sensor_index(test.sensors, test.source)
    modes = pm.modes(n_fe)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PairingWarning)
        pr = pair_modes(test.shapes, modes.phi[idx, :], warn=False)
    out = [(f"{pm.name}: {pm.n_dofs} DOFs ({int(np.sum(pm.M0.diagonal() == 0))} massless), "
            f"{pm.n_params} substructures; {test.n_modes} test modes at {len(test.sensors)} channels"),
           f"nominal FE frequencies (Hz): {', '.join(f'{f:.3f}' for f in modes.freq[:6])}, ..."]
    out += [f"pairing (nominal): {m}" for m in pr.messages]
    out.append(f"  {'test':>4} {'f test':>7} {'std':>6} {'FE':>3} {'f FE':>7} {'err %':>7} {'err/std':>7} {'MAC':>6}")
    for i in range(test.n_modes):
        f = modes.freq[pr.fe[i]]
        out.append(f"  {i + 1:>4} {test.freq[i]:>7.3f} {test.freq_std[i]:>6.3f} {pr.fe[i] + 1:>3} {f:>7.3f} "
                   f"{100 * (f - test.freq[i]) / test.freq[i]:>+7.2f} {(f - test.freq[i]) / test.freq_std[i]:>+7.1f} "
                   f"{pr.mac[i]:>6.3f}")
    return out


# %% The FE model and the measured modes
pm, test = load_footbridge()

# %% What the nominal model gets wrong (printed by run(); the report repeats it)
# Paired by MAC, the nominal model is 20% too stiff in test mode 1 (FE 2),
# 14% in test mode 4, 2.4% in mode 2, 2.5% too soft in mode 3 (27, 18, 5 and
# 5 standard deviations of the identified frequencies) and within its std in
# mode 5 (-1.0%).  Paired MAC 0.97, 0.99, 0.95, 0.97, 0.90.

# %% Update settings
# - r = 0.1.  r is the confidence in the measured shapes; the paper: "a
#   current value is 1/2.  For very noisy measures, low values should be
#   chosen", and it takes 0.1 for its noisy example.  These field shapes are
#   very noisy (stated std 6-16% of the shape norm for modes 1-4, 79% for mode
#   5) while the frequencies are good to 0.5-2%, so r = 0.1.  (The library's
#   default with shape std, 0.5, picks a vertical spring z1 x4.9 first instead
#   of the lateral spring y1; studies/footbridge_cv.py --r 0.5 compares both
#   on held-out modes.  We looked at the stage-1 screening for r = 0.1 ... 0.8
#   before fixing r: say so when quoting the result.)
# - weighting "auto": the shape residuals are weighted by 1/std^2 of each
#   channel (the std of the 58 channels differ by more than 5x).
# - noise floor (8 Monte Carlo draws of the stated std on the nominal model,
#   the library default): a substructure enters only if it removes more of the
#   CRE than the best one removes from noise alone (here ~19%), and >= 5%.
# - max_per_stage = 1: forward selection; 5 modes (4 in cross-validation)
#   cannot identify many of the 17 factors at once.
# - max_stages = 3: every stage costs a joint NLP of 9460 field unknowns
#   (10-40 s here, see the notes at the end); with all 5 modes the update
#   stops after one correction anyway (stage 2 is below the noise floor).
strategy = Staged(r=0.1, max_stages=3, max_per_stage=1)
# MUMPS ordering METIS (also the library default now; measured about 2x faster than QAMD here)
IPOPT_OPTIONS = {"mumps_pivot_order": 5}


# %% What comes out (measured, all 5 modes, 45 s)
# - CRE map (stage 1): Frame 50% of eps^2, Truss 15%, lateral spring y1 13%,
#   Conc1 4%, z2 3%; the map is the energy of u - v per substructure and
#   favours the big ones.  Freed alone, y1 removes 21.5% of the CRE (factor
#   0.38); the next (z1) 4%: y1 is selected (just above the noise floor, 19.4%).
# - Joint NLP: y1 x0.392; eps^q 0.473 -> 0.286.  Test mode 1 (lateral) now
#   pairs with FE mode 1: +20.0% -> +8.4%; mode 4 +14.4% -> +6.7%; mode 3
#   -2.5% -> -4.0% (worse); modes 2 and 5 unchanged; MAC 0.01-0.02 lower.
# - Stage 2: the best candidate (z1) removes 6.9% < the noise floor: stop.
# - Held out (studies/footbridge_cv.py): with 4 modes the noise floor is
#   higher (36-47%) and folds 1-4 change nothing; fold 5 finds y1 x0.32, which
#   does not act on mode 5.  No held-out gain: the y1 finding rests on the
#   in-sample modes 1 and 4.


def update_footbridge(model, data, strategy=strategy, progress=None):
    """``update`` with this case's solver settings and the speed workarounds below."""
    with speedups():
        return update(model, data, strategy=strategy, progress=progress, ipopt_options=IPOPT_OPTIONS)


def run(progress=None, data_dir=None, strategy=strategy):
    """Update the footbridge model from all 5 measured modes; returns the UpdateResult."""
    model, data = (pm, test) if data_dir is None else load_footbridge(data_dir)
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    with speedups():
        for line in nominal_lines(model, data):
            say(line)
    say(f"(nominal modes {time.perf_counter() - t0:.2f} s)")
    return update_footbridge(model, data, strategy=strategy, progress=progress)


# %% Speed workarounds still outside the library (see the README notes)
# With the library alone one update of this 946-DOF model takes about an hour:
# 1. screening.Screener forms a dense KKT inverse (2 x 946)^2 per mode and, per
#    candidate and mode, a non-symmetric eigen-decomposition of size
#    2 rank(dK_j) -- 1620 for the steel frame -- recomputed at each of the 5
#    refinement levels of best(): 290 s for the frame alone, 216-650 s per
#    screening (1-2 BLAS threads), 9 screenings per update (8 for the noise
#    floor).  FastScreener below gives the same numbers (to 1e-10) in 2-3 s.
# 2. (fixed in the library) localize.solve_pairs factorized the KKT with SuperLU
#    MMD_AT_PLUS_A: 0.8 s per mode here (fill 1.8e6); it now uses COLAMD: 0.12 s.
# 3. OpenBLAS threads: on this shared 2-core machine multi-threaded dense
#    LAPACK is 10-30x slower than single-threaded (Cholesky of K, 946: 1.6 s
#    vs 0.03 s; the dense generalized eigh of pm.modes: 8 s vs 0.3 s).
def _psd_factors(model):
    """Per parameter: (dofs, B) with dK_j = B B^T on its DOFs (stiffness parts are PSD)."""
    got = model._cache.get("footbridge_psd_factors")
    if got is None:
        tk = model.triplets("K")
        got = []
        for j in range(model.n_params):
            mk = tk.owner == j
            dofs = np.unique(np.concatenate([tk.rows[mk], tk.cols[mk]]))
            dk = np.zeros((len(dofs), len(dofs)))
            np.add.at(dk, (np.searchsorted(dofs, tk.rows[mk]), np.searchsorted(dofs, tk.cols[mk])), tk.vals[mk])
            s, u = np.linalg.eigh(0.5 * (dk + dk.T))
            top = max(float(s.max()), 0.0)
            if s.min() < -1e-9 * top:
                return None  # not PSD: the library's screener is used
            keep = s > 1e-12 * top
            got.append((dofs, u[:, keep] * np.sqrt(s[keep])))
        model._cache["footbridge_psd_factors"] = got
    return got


class FastScreener:
    """Drop-in for ``cre_nlp.screening.Screener`` (same ``best``) for stiffness-only,
    positive semi-definite parameters; exact up to round-off.

    Eliminating w from the localization KKT system gives, per mode,
    E^2 = um^T (C^-1 + F)^-1 um with C = c G, Z = K - lam M and
    F = Pi Z^-1 K Z^-1 Pi^T = Pi Z^-1 Pi^T + lam X^T M X, X = Z^-1 Pi^T.
    For p_j + d with dK_j = B B^T: N = B^T Z^-1 B = V diag(nu) V^T, and
    Z(d)^-1 = Z^-1 - Z^-1 B V diag(w) V^T B^T Z^-1, w = d / (1 + d nu), so
    with Bx = V^T B^T X and Y = M^1/2 Z^-1 B V (mass DOFs only)
        F(d) = Pi Z^-1 Pi^T - Bx^T diag(w) Bx + lam R^T R,  R = M^1/2 X - Y diag(w) Bx.
    One symmetric eigen-decomposition per candidate and mode (cached over the
    refinement levels of best()), then O(n_mass rank(B) n_sensors) per trial d.
    """

    best = Screener.best  # the library's 1-D search, unchanged

    def __init__(self, model, test, L, p, factors):
        self.pm, self.test, self.L = model, test, L
        self.p = np.asarray(p, float)
        c = L.r / (1 - L.r)
        K, M = model.K(self.p), model.M(self.p)
        Kd, Md = K.toarray(), M.toarray()
        idx = L.sensor_idx
        mdiag = np.diag(Md)
        if np.count_nonzero(Md - np.diag(mdiag)) or np.any(mdiag < 0):
            raise np.linalg.LinAlgError("FastScreener needs a diagonal mass matrix")
        self.mass = np.flatnonzero(mdiag)
        self.sqm = np.sqrt(mdiag[self.mass])
        self.um = L.um
        self.Cinv = np.linalg.inv(L.G) / c
        self.factors = factors
        self.Zinv, self.X0, self.H0, self.Xm = [], [], [], []
        for lam in test.lam:
            Zi = np.linalg.inv(Kd - lam * Md)
            Zi = _sym(Zi)
            X0 = Zi[:, idx]
            self.Zinv.append(Zi)
            self.X0.append(X0)
            self.H0.append(_sym(X0[idx]))
            self.Xm.append(self.sqm[:, None] * X0[self.mass])
        self.base = np.array([self._energy(i, self._F(i, np.zeros(1), None))[0] for i in range(test.n_modes)])
        self._dec = {}

    def _F(self, i, deltas, dec):
        """F(d) of mode i for every d in ``deltas``: (n_trials, m, m)."""
        lam = self.test.lam[i]
        if dec is None:
            R = self.Xm[i][None]
            F = self.H0[i][None] + lam * (R.transpose(0, 2, 1) @ R)
            return F
        nu, Bx, Y, YtY, XtY = dec
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            w = deltas[:, None] / (1.0 + deltas[:, None] * nu[None, :])  # (nd, rho)
        T = w[:, :, None] * Bx[None, :, :]  # diag(w) Bx, (nd, rho, m)
        Tt = T.transpose(0, 2, 1)
        if Y is None:  # low rank: R^T R = Xm^T Xm - 2 sym(Xm^T Y T) + T^T (Y^T Y) T
            XYT = XtY[None] @ T
            RtR = (self.Xm[i].T @ self.Xm[i])[None] - XYT - XYT.transpose(0, 2, 1) + Tt @ (YtY[None] @ T)
        else:
            R = self.Xm[i][None] - Y[None] @ T
            RtR = R.transpose(0, 2, 1) @ R
        F = self.H0[i][None] - Bx.T[None] @ T + lam * RtR
        return 0.5 * (F + F.transpose(0, 2, 1))

    def _energy(self, i, F):
        """um^T (C^-1 + F_k)^-1 um for a stack F (n_trials, m, m); inf where not finite/singular."""
        u = self.um[:, i]
        out = np.full(len(F), np.inf)
        ok = np.all(np.isfinite(F), axis=(1, 2))
        if ok.any():
            A = self.Cinv[None] + F[ok]
            try:
                out[ok] = np.einsum("m,km->k", u, np.linalg.solve(A, np.broadcast_to(u, (len(A), len(u)))[..., None])[..., 0])
            except np.linalg.LinAlgError:  # one singular trial: take them one by one
                vals = []
                for a in A:
                    try:
                        vals.append(float(u @ np.linalg.solve(a, u)))
                    except np.linalg.LinAlgError:
                        vals.append(np.inf)
                out[ok] = vals
        return out

    def _decomposition(self, j):
        dec = self._dec.get(j)
        if dec is None:
            dofs, B = self.factors[j]
            dec = []
            for i in range(self.test.n_modes):
                Zi = self.Zinv[i]
                nu, V = np.linalg.eigh(_sym(B.T @ Zi[np.ix_(dofs, dofs)] @ B))
                BV = B @ V
                Bx = BV.T @ self.X0[i][dofs]
                Y = self.sqm[:, None] * (Zi[np.ix_(self.mass, dofs)] @ BV)
                if len(nu) < len(self.mass) // 2:  # Gram form is cheaper per trial
                    dec.append((nu, Bx, None, Y.T @ Y, self.Xm[i].T @ Y))
                else:
                    dec.append((nu, Bx, Y, None, None))
            self._dec[j] = dec
        return dec

    def objective(self, j, deltas):
        """Sum over modes of E_i^2 with p_j changed by each of ``deltas``."""
        deltas = np.atleast_1d(np.asarray(deltas, float))
        total = np.zeros(len(deltas))
        for i, dec in enumerate(self._decomposition(j)):
            total += self._energy(i, self._F(i, deltas, dec))
        return total


def _sym(a):
    return 0.5 * (a + a.T)


def _screener(model, test, L, p):
    """What ``strategy.select_candidates`` constructs: FastScreener when it applies."""
    factors = None if model.triplets("M").vals.size else _psd_factors(model)
    if factors is not None:
        try:
            return FastScreener(model, test, L, p, factors)
        except np.linalg.LinAlgError:  # lam_i exactly an eigenvalue of the model: Z singular
            pass
    return Screener(model, test, L, p)


def _openblas_handles():
    """(set, get) thread functions of every OpenBLAS loaded in this process (Linux; else none)."""
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ln.split()[-1].startswith("/")})
    except OSError:
        return []
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for suffix in ("64_", "", "_64_"):
            for stem in ("scipy_openblas", "openblas"):
                try:
                    s, g = getattr(lib, f"{stem}_set_num_threads{suffix}"), getattr(lib, f"{stem}_get_num_threads{suffix}")
                except AttributeError:
                    continue
                out.append((s, g))
                break
            else:
                continue
            break
    return out


@contextlib.contextmanager
def speedups(blas_threads=1):
    """Within: FastScreener, OpenBLAS on ``blas_threads`` threads."""
    old = _strategy_module.Screener
    handles = _openblas_handles() if blas_threads else []
    before = [g() for _, g in handles]
    _strategy_module.Screener = _screener
    for s, _ in handles:
        s(blas_threads)
    try:
        yield
    finally:
        _strategy_module.Screener = old
        for (s, _), n in zip(handles, before):
            s(n)


if __name__ == "__main__":
    print(run(progress=print).summary())
