"""The paper's second example: GARTEUR SM-11 style plane truss (Ladeveze et al. 1994, Fig. 2).

HYPOTHETICAL GEOMETRY.  The published geometry was never released; this case
uses ``../shared/data/garteur-sm11-truss-HYPOTHETICAL/truss_proposal.json``,
our own reconstruction that fits every stated fact (78 frame elements, 216
DOFs, the 9 published element-node pairs, E = 0.75e11 Pa, I = 0.0756 m^4,
rho = 2800 kg/m^3, A by member kind; bay length and height 1 m are
placeholders).  Frequencies therefore do not match the paper's Table 2.

Simulated real structure: the paper's Table 1 -- elements 6, 7, 8: A +100 %;
6, 7: I +25 %; 17, 18: I -80 %; 19-22: I -83.3 %.  Lumped mass, as in the
paper.  Measured: 78 translational DOFs -- uy at all 72 free nodes and ux at
the six column joints (nodes 5, 6, 29, 30, 53, 54) -- and q = 10 modes.

``NOISE``: None for exact data, or (frequency, shape) relative std; the
paper's level is PAPER_NOISE = (0.02, 0.10), seeded by ``SEED``.
Run:  cre-nlp run cases/garteur_truss.py
"""
import json
import os
import pathlib

from cre_nlp import Element, Frame2D, InputError
from cre_nlp.strategy import Staged, update
from cre_nlp.testdata import PAPER_NOISE, simulate_test  # noqa: F401

NOISE = None
SEED = 0
DATA = pathlib.Path(os.environ.get("CRE_NLP_TRUSS_DATA", pathlib.Path(__file__).resolve().parents[1].parent
                                   / "shared" / "data" / "garteur-sm11-truss-HYPOTHETICAL" / "truss_proposal.json"))

#: Table 1 of the paper: factor per (element, parameter)
TABLE_1 = {(6, "A"): 2.0, (7, "A"): 2.0, (8, "A"): 2.0, (6, "I"): 1.25, (7, "I"): 1.25,
           (17, "I"): 0.2, (18, "I"): 0.2, (19, "I"): 1 / 6, (20, "I"): 1 / 6, (21, "I"): 1 / 6, (22, "I"): 1 / 6}
SENSORS = [(n, "uy") for n in range(1, 73)] + [(n, "ux") for n in (5, 6, 29, 30, 53, 54)]


def load_truss(path=DATA):
    """The HYPOTHETICAL truss as a Frame2D (lumped mass)."""
    try:
        d = json.loads(pathlib.Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: truss data not found (set CRE_NLP_TRUSS_DATA)") from None
    mat, areas = d["material"], d["areas_by_kind"]
    nodes = {int(k): tuple(v) for k, v in d["nodes"].items()}
    elements = tuple(Element(e["id"], (e["n1"], e["n2"]), mat["E"], areas[e["kind"]], mat["I"], mat["rho"])
                     for e in d["elements"])
    supports = {n: ("ux", "uy", "rz") for n in d["clamped_nodes"]}
    return Frame2D(nodes=nodes, elements=elements, supports=supports, mass="lumped",
                   name="GARTEUR-style truss (HYPOTHETICAL reconstruction)", source=str(path))


# %% Structure and the simulated real structure (Table 1)
model = load_truss()
real = model.with_factors(TABLE_1)

# %% Measured modes: 78 translational DOFs, 10 modes
test = simulate_test(real, sensors=SENSORS, n_modes=10, noise=NOISE or (0.0, 0.0), seed=SEED)

# %% Staged updating: several parameters per stage (the paper's stage 1 took five).
# Three stages: the forward selection does not yet reach Table 1 here (see README).
strategy = Staged(max_stages=3, max_per_stage=4)


def run(progress=None):
    return update(model, test, strategy=strategy, progress=progress)


if __name__ == "__main__":
    print(run(progress=print).summary())
