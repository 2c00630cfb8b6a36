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

Selection: ``Staged(selection="sparse")`` (cre_nlp/select/sparse.py): one L1
joint fit of all 156 candidates in the eliminated CRE, refit and pruned,
then the joint CasADi/IPOPT NLP on its support.  The greedy one-at-a-time
selection takes parameters that mimic Table 1's (A_9, A_11 for A_7, A_8).

Run:  cre-nlp run cases/garteur_truss.py      (the report)
      python cases/garteur_truss.py           (the report and the paper's Tables 2-6)
"""
import json
import os
import pathlib

from cre_nlp import Element, Frame2D, InputError, Staged, update
from cre_nlp.data import PAPER_NOISE, simulate_test  # noqa: F401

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

# %% Staged updating: the sparse joint selection frees Table 1's 11 parameters in one stage here
strategy = Staged(max_stages=3, selection="sparse")


def run(progress=None):
    # noise-free data are stated exact (update would otherwise assume 0.5 % / 3 %)
    return update(model, test, strategy=strategy, progress=progress, noise=(0.0, 0.0) if NOISE is None else None)


# %% The paper's tables, for comparison (its geometry, not ours: frequencies differ)
PAPER_TABLE_2 = (-20.3, 0.7, -3.25, -11.85, 0.25)  # initial frequency errors %, modes 1-5
PAPER_TABLE_5 = {(6, "I"): 1.21, (7, "I"): 1.28, (18, "I"): 0.20, (19, "I"): 0.290, (20, "I"): 0.157,
                 (21, "I"): 0.228, (22, "I"): 0.110, (6, "A"): 1.91, (7, "A"): 1.75}  # with noise
PAPER_TABLE_6 = (1.55, 2.55, -0.30, -1.80, 0.15)  # final frequency errors %, modes 1-5 (with noise)


def _nominal(key):
    e = next(el for el in model.elements if el.id == key[0])
    return {"I": (e.I, "m^4"), "A": (e.A, "m^2")}[key[1]]


def frequency_errors(result, which="updated"):
    """(f_FE - f_test) / f_test in %, per test mode (paired FE modes)."""
    f_test, f_init, f_upd = result.frequencies()
    f = f_init if which == "initial" else f_upd
    return 100.0 * (f - f_test) / f_test


def factors(result):
    """Final factor of every candidate parameter: {key: factor}."""
    pm = result.model
    return {par.key: 1.0 + float(result.p[j]) for j, par in enumerate(pm.parameters)}


def tables(result, table_1=None, n_modes=5, paper=True, tol=0.02):
    """The paper's Tables 2, 3-5 and 6 for ``result`` (text)."""
    table_1 = TABLE_1 if table_1 is None else table_1
    out = []
    modes = range(1, n_modes + 1)
    head = "  Mode no.            " + "".join(f"{i:>8}" for i in modes)
    err0, err1 = frequency_errors(result, "initial"), frequency_errors(result, "updated")
    out += ["Table 2  Initial analyzed vs experimental eigenfrequencies, df/f %  (HYPOTHETICAL geometry)", head,
            "  this model          " + "".join(f"{v:>8.2f}" for v in err0[:n_modes])]
    if paper:
        out.append("  paper (its geometry)" + "".join(f"{v:>8.2f}" for v in PAPER_TABLE_2[:n_modes]))
    for st in result.stages:
        if st.solver is None:
            continue
        changed = [j for j in dict.fromkeys(list(st.active) + [int(k) for k in range(len(st.p_after))
                                                               if st.p_after[k] != st.p_before[k]])]
        out += ["", (f"Table {2 + st.number}-like  Results of correction stage {st.number} (r = {st.r:g}, "
                     f"eps^q {st.localization.eps:.4g} before)")]
        for j in changed:
            key = result.model.parameters[j].key
            nom, unit = _nominal(key)
            f0, f1 = 1 + st.p_before[j], 1 + st.p_after[j]
            out.append(f"  d{key[1]}_{key[0]:<3} = {(f1 - f0) * nom:+.4g} {unit}   (factor {f0:.4f} -> {f1:.4f})")
    fac = factors(result)
    elems = sorted({k[0] for k in table_1} | {k[0] for k, f in fac.items() if abs(f - 1) > tol})
    cols = "".join(f"{e:>8}" for e in elems)
    out += ["", "Table 5  Final corrections of the structural parameters (factor on the model's value)",
            "  Element             " + cols]
    for t in ("I", "A"):
        out.append(f"  {t} simulated         " + "".join(f"{table_1.get((e, t), 1.0):>8.3f}" for e in elems))
        out.append(f"  {t} corrected         " + "".join(f"{fac.get((e, t), 1.0):>8.3f}" for e in elems))
        if paper and table_1 is TABLE_1:
            out.append(f"  {t} paper (noisy)     " + "".join(
                f"{PAPER_TABLE_5[(e, t)]:>8.3f}" if (e, t) in PAPER_TABLE_5 else f"{'-':>8}" for e in elems))
    wrong = {k: f for k, f in fac.items() if abs(f / table_1.get(k, 1.0) - 1) > tol}
    out.append(f"  parameters off by more than {100 * tol:.0f}% of the simulated factor: "
               + (", ".join(f"{k[1]}_{k[0]} {f:.3f} (simulated {table_1.get(k, 1.0):.3f})"
                            for k, f in sorted(wrong.items())) if wrong else "none"))
    out += ["", "Table 6  Final analyzed vs experimental eigenfrequencies, df/f %", head,
            "  this model          " + "".join(f"{v:>8.3f}" for v in err1[:n_modes])]
    if paper:
        out.append("  paper (noisy)       " + "".join(f"{v:>8.2f}" for v in PAPER_TABLE_6[:n_modes]))
    out.append(f"  ({result.seconds:.1f} s, {len(result.stages)} stages; {result.stop_reason})")
    return "\n".join(out)


if __name__ == "__main__":
    res = run(progress=print)
    print(res.summary())
    print()
    print(tables(res))
