"""Steel pedestrian bridge (Georgia Tech campus): FE model updating from a field modal test.

Data: SMU, the open-source MATLAB package for structural model updating
(GitHub ``ywang-structures/Structural-Model-Updating``, commit 474892b8),
example ``SteelPedestrianBridge``.  Cite: Y. Otsuki, P. Lander, X. Dong,
Y. Wang (2022), "Formulation and application of SMU - an open-source MATLAB
package for structural model updating", Advances in Structural Engineering
25(4):698-715; and Y. Wang, X. Dong, D. Li, Y. Otsuki, SMU: MATLAB Package for
Structural Model Updating, v1.2 (2019).

The data are GPL-3.0.  They are NOT part of this repository and nothing is
copied from them: ``cases/footbridge.json`` (the model) and
``cases/footbridge_test.json`` (the test) name the .mat files by their path
relative to this folder, ``../../shared/data/smu-ywang-structures/
steel_pedestrian_bridge``, and ``cre_nlp.io.matrices`` reads them at run time.
The environment variable ``CRE_NLP_SMU_DATA``, or ``load_footbridge(data_dir)``,
points at another copy of that folder instead.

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
import os
import pathlib
import time
import warnings

import numpy as np
from threadpoolctl import threadpool_limits

from cre_nlp import Staged, update
from cre_nlp.data import PairingWarning, pair_modes
from cre_nlp.errors import InputError
from cre_nlp.io import load_mat_test, load_matrix_model

ENV_VAR = "CRE_NLP_SMU_DATA"
CASE_DIR = pathlib.Path(__file__).resolve().parent
MODEL_JSON = CASE_DIR / "footbridge.json"  # K_whole, M0, the 17 substructures and their bounds
TEST_JSON = CASE_DIR / "footbridge_test.json"  # lambdaExp, std_lambdaExp, psiExp_m, std_psiExp, measDOFs
DEFAULT_DATA = (CASE_DIR.parent.parent / "shared" / "data" / "smu-ywang-structures" / "steel_pedestrian_bridge")
MODEL_FILE = "SteelPedestrianBridgeExp.mat"
TEST_FILE = "ExpModeInfo_FEM.mat"

#: the 17 substructures (the source's names without "K_") and the source's bounds, as factors
#: (as written in footbridge.json)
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
    """(ParametricModel, TestData) of the footbridge: footbridge.json and footbridge_test.json,
    their .mat files read from ``data_dir`` or $CRE_NLP_SMU_DATA if given."""
    d = find_data_dir(data_dir)
    relocated = d if (data_dir or os.environ.get(ENV_VAR)) else None
    pm = load_matrix_model(MODEL_JSON, data_dir=relocated)
    # K0 must be the nominal sum of the parts: K(p) = K0 + sum p_j K_j
    gap = abs(pm.K0 - pm.triplets("K").matrix(pm.n_dofs)).max()
    if gap > 1e-9 * abs(pm.K0).max():
        raise InputError(f"{MODEL_FILE}: K_whole differs from the sum of the 17 parts by {gap:.3g}")
    test = load_mat_test(TEST_JSON, data_dir=relocated)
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
# The figures: studies/results/README.md, "Steel footbridge" (cre-nlp run cases/footbridge.py).

# %% Update settings
# - r = 0.1.  r is the confidence in the measured shapes; the paper: "a
#   current value is 1/2.  For very noisy measures, low values should be
#   chosen", and it takes 0.1 for its noisy example.  These field shapes are
#   very noisy (stated std 6-16% of the shape norm for modes 1-4, 79% for mode
#   5) while the frequencies are good to 0.5-2%, so r = 0.1.  (The library's
#   default with shape std, 0.5, picks a vertical spring z1 first instead
#   of the lateral spring y1; studies/footbridge_cv.py --r 0.5 compares both
#   on held-out modes.  We looked at the stage-1 screening for r = 0.1 ... 0.8
#   before fixing r: say so when quoting the result.)
# - weighting "auto": the shape residuals are weighted by 1/std^2 of each
#   channel (the std of the 58 channels differ by more than 5x).
# - the noise test at level 1 % (as diagnose's): the model's chi2 in the stated std of the
#   frequencies and shapes, and the likelihood ratio of the CRE's best candidates, against
#   Monte Carlo draws of the stated noise on the nominal model; later stages need the nested
#   likelihood ratio of maximum-likelihood fits; the accepted values are refined to the
#   maximum likelihood at the end.  (The CRE share rule -- a candidate must remove more of the
#   CRE than the best one removes from noise alone -- stopped after y1 with modes 1 and 4 at
#   12 and 8 std of their frequency: the CRE of these data is dominated by the shapes.)
# - min_gain = 1 %: a candidate is tried when freeing it alone removes >= 1 % of the stage's
#   CRE; the likelihood ratio decides.
# - max_per_stage = 1: forward selection; 5 modes (4 in cross-validation)
#   cannot identify many of the 17 factors at once.
# - max_stages = 6: every stage costs a joint NLP of 9460 field unknowns.
strategy = Staged(r=0.1, max_stages=6, max_per_stage=1, selection="greedy", floor_rule="level", level=0.01,
                  noise_floor_draws=199, min_gain=0.01)
# MUMPS ordering METIS (as the library default; faster than QAMD here, see studies/results/README.md)
IPOPT_OPTIONS = {"mumps_pivot_order": 5}


# %% What comes out: studies/results/README.md, "Steel footbridge" (cre-nlp run cases/footbridge.py)


def update_footbridge(model, data, strategy=strategy, progress=None):
    """``update`` with this case's settings (dense LAPACK on one BLAS thread: on a shared
    machine the multi-threaded dense eigen-solutions were much slower)."""
    with threadpool_limits(limits=1, user_api="blas"):
        return update(model, data, strategy=strategy, progress=progress, ipopt_options=IPOPT_OPTIONS)


def run(progress=None, data_dir=None, strategy=strategy):
    """Update the footbridge model from all 5 measured modes; returns the UpdateResult."""
    model, data = (pm, test) if data_dir is None else load_footbridge(data_dir)
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        for line in nominal_lines(model, data):
            say(line)
    say(f"(nominal modes {time.perf_counter() - t0:.2f} s)")
    return update_footbridge(model, data, strategy=strategy, progress=progress)


if __name__ == "__main__":
    print(run(progress=print).summary())
