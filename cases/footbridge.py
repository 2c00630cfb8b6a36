"""Steel pedestrian bridge, Georgia Tech campus: FE model updating from a field modal test.

Source of the data: SMU, the open-source MATLAB package for structural model
updating (GitHub ``ywang-structures/Structural-Model-Updating``, commit
474892b8), example ``SteelPedestrianBridge``.  Cite: Y. Otsuki, P. Lander,
X. Dong, Y. Wang (2022), "Formulation and application of SMU - an open-source
MATLAB package for structural model updating", Advances in Structural
Engineering 25(4):698-715; and Y. Wang, X. Dong, D. Li, Y. Otsuki, SMU: MATLAB
Package for Structural Model Updating, v1.2 (2019).

The data are GPL-3.0 licensed.  They are NOT part of this repository: they are
read at run time from ``../shared/data/smu-ywang-structures/steel_pedestrian_bridge``
(the repository's sibling ``shared`` directory), or from the directory named by
the environment variable ``CRE_NLP_SMU_DATA``, or from ``load_footbridge(data_dir)``.

Model: SAP2000 export, 946 DOFs (6 per node), diagonal lumped mass with 474
massless rotational DOFs, stiffness = sum of 17 substructure "influence"
matrices: steel frame, truss bracing, 11 concrete deck segments, 4 support
springs (y1, y2 lateral; z1, z2 vertical).  As in the source, K(p) = K0 +
sum_j p_j K_j with factor 1 + p_j per substructure, bounded like the source:
frame and truss x[0.9, 1.1], deck segments x[0.8, 1.4], springs x[0.01, 11]
(the source's -1..10, but strictly positive).

Test: 5 identified modes (frequencies with std, shapes at 58 channels with
std, from repeated records).  The test's modes 1 and 2 come in the opposite
order to the nominal FE modes 1 and 2; the pairing by MAC takes care of it.

DOF labels: ``DOF.txt`` lists only 46 of the SAP nodes (DOFs up to 274 of
946; 10 of the 58 measured DOFs), and its columns are not in the usual
ux..rz order, so it cannot label the model.  Every DOF is therefore labelled
``(k, "dof")`` with k the source's 1-based DOF number (as in ``measDOFs``,
``DOF.txt`` and ``SapEntry.png``); matrix row k-1.

Run:  cre-nlp run cases/footbridge.py   (or python cases/footbridge.py)
"""
import math
import os
import pathlib
import warnings

import numpy as np
import scipy.io as sio
import scipy.sparse as sp

from cre_nlp.errors import InputError
from cre_nlp.parametric import ParametricModel
from cre_nlp.strategy import Staged, update
from cre_nlp.testdata import PairingWarning, TestData, mac, pair_modes

ENV_VAR = "CRE_NLP_SMU_DATA"
DEFAULT_DATA = (pathlib.Path(__file__).resolve().parents[1].parent / "shared" / "data"
                / "smu-ywang-structures" / "steel_pedestrian_bridge")
MODEL_FILE = "SteelPedestrianBridgeExp.mat"
TEST_FILE = "ExpModeInfo_FEM.mat"

#: the 17 substructures, in the source's order, with the source's bounds on alpha
PARTS = (["K_Frame", "K_Truss"] + [f"K_Conc{i}" for i in range(1, 12)]
         + ["K_y1", "K_y2", "K_z1", "K_z2"])
BOUNDS = {"K_Frame": (0.9, 1.1), "K_Truss": (0.9, 1.1),
          **{f"K_Conc{i}": (0.8, 1.4) for i in range(1, 12)},
          # source: alpha in [-1, 10]; the library needs a factor > 0 (K stays positive definite)
          **{s: (0.01, 11.0) for s in ("K_y1", "K_y2", "K_z1", "K_z2")}}


def data_dir(path=None):
    """The data directory: ``path``, else $CRE_NLP_SMU_DATA, else the sibling ``shared`` tree."""
    d = pathlib.Path(path or os.environ.get(ENV_VAR) or DEFAULT_DATA)
    for f in (MODEL_FILE, TEST_FILE):
        if not (d / f).is_file():
            raise InputError(f"footbridge data: {d / f} not found (set {ENV_VAR} to the "
                             f"steel_pedestrian_bridge directory of the SMU data)")
    return d


def load_footbridge(data_dir_=None):
    """(ParametricModel, TestData) of the footbridge, read from the SMU .mat files."""
    d = data_dir(data_dir_)
    src_m, src_t = f"{d.name}/{MODEL_FILE}", f"{d.name}/{TEST_FILE}"
    mat = sio.loadmat(d / MODEL_FILE)
    parts = [(nm.removeprefix("K_"), sp.csc_matrix(np.asarray(mat[nm], dtype=float))) for nm in PARTS]
    K0 = sp.csc_matrix(np.asarray(mat["K_whole"], dtype=float))
    M0 = sp.csc_matrix(np.asarray(mat["M0"], dtype=float))
    n = K0.shape[0]
    # K_whole must be the sum of the parts (K(0) = K0 and the factors act on the parts)
    gap = abs(K0 - sum((k for _, k in parts), sp.csc_matrix((n, n)))).max()
    if gap > 1e-9 * abs(K0).max():
        raise InputError(f"{src_m}: K_whole differs from the sum of the 17 parts by {gap:.3g}")
    labels = [(k + 1, "dof") for k in range(n)]
    pm = ParametricModel.from_matrices(
        K0, M0, parts, dof_labels=labels, name="steel pedestrian bridge (SMU, SAP2000 model)",
        source=src_m, bounds={nm.removeprefix("K_"): b for nm, b in BOUNDS.items()})

    exp = sio.loadmat(d / TEST_FILE)
    meas = np.asarray(mat["measDOFs"]).ravel().astype(int)  # 1-based
    lam = np.asarray(exp["lambdaExp"], float).ravel()  # (rad/s)^2
    freq = np.sqrt(lam) / (2 * math.pi)
    # lam = (2 pi f)^2  =>  d lam = 8 pi^2 f d f
    freq_std = np.asarray(exp["std_lambdaExp"], float).ravel() / (8 * math.pi**2 * freq)
    test = TestData(sensors=[(int(k), "dof") for k in meas], freq=freq,
                    shapes=np.asarray(exp["psiExp_m"], float), freq_std=freq_std,
                    shape_std=np.asarray(exp["std_psiExp"], float),
                    source=f"field modal test ({src_t})")
    return pm, test


def nominal_check(pm, test, n_fe=10):
    """Nominal FE modes paired to the test: (modes, pairing, lines of text)."""
    idx = pm.sensor_index(test.sensors, test.source)
    modes = pm.modes(n_fe)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PairingWarning)
        pr = pair_modes(test.shapes, modes.phi[idx, :])
    lines = [f"nominal FE frequencies (Hz): {', '.join(f'{f:.3f}' for f in modes.freq[:6])}, ..."]
    lines += [f"pairing: {m}" for m in pr.messages]
    lines.append(f"  {'test':>4} {'f test':>8} {'std':>6} {'FE':>3} {'f FE':>8} {'err %':>7} {'MAC':>6}")
    for i in range(test.n_modes):
        f_fe = modes.freq[pr.fe[i]]
        lines.append(f"  {i + 1:>4} {test.freq[i]:>8.3f} {test.freq_std[i]:>6.3f} {pr.fe[i] + 1:>3} {f_fe:>8.3f} "
                     f"{100 * (f_fe - test.freq[i]) / test.freq[i]:>+7.2f} {pr.mac[i]:>6.3f}")
    return modes, pr, lines


# %% The FE model and the measured modes
pm, test = load_footbridge()
n_massless = int(np.count_nonzero(pm.M0.diagonal() == 0))

# %% What the nominal model gets wrong
# Modes 1 (lateral) and 2 (vertical) are close and appear in the opposite
# order in the test: the MAC pairing assigns test 1 -> FE 2, test 2 -> FE 1.
# The nominal model is stiff in mode 1-2 (+15%, +7%) and mode 4 (+14%), soft
# in mode 3 (-2.5%): errors of 2-15 standard... far above the test's std
# (0.1-1%); the paired MAC values are 0.90-0.99.
nominal_modes, nominal_pairing, nominal_lines = nominal_check(pm, test)

# %% Update settings
# - r = 0.5 and the std-weighted measurement norm (the library default when the
#   test states shape std, weighting="auto"): the channels' std vary by a
#   factor > 5, and r = 0.5 gives the data and the model equal confidence, the
#   paper's "current value".
# - max_per_stage = 1, max_stages = 4: forward selection, one substructure per
#   stage.  With 5 modes (4 in cross-validation) and 17 candidates a few
#   parameters at most are identifiable; each stage must also beat the
#   Monte Carlo noise floor, so the update stops earlier if the data do not
#   carry more.  Four stages keep the run under a minute on 2 cores.
# - min_gain = 0.05 (default): a substructure must remove 5% of the CRE.
# - noise_floor_draws = 8 (default), seed 0: reproducible.
strategy = Staged(max_stages=4, max_per_stage=1)


def run(progress=None, data_dir=None, strategy=strategy):
    """The update of the footbridge model from all 5 measured modes."""
    model, data = (pm, test) if data_dir is None else load_footbridge(data_dir)
    if progress is not None:
        progress(f"{model.name}: {model.n_dofs} DOFs ({n_massless} massless), {model.n_params} substructures; "
                 f"{data.n_modes} test modes at {len(data.sensors)} channels")
        for line in nominal_lines:
            progress(line)
    return update(model, data, strategy=strategy, progress=progress)


if __name__ == "__main__":
    print(run(progress=print).summary())
