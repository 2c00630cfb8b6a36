"""Does ``cre-nlp plan`` predict what ``diagnose`` detects?  Simulated tests at the predicted change.

For the cantilever (7 sensors, 5 modes), the portal frame (14 sensors, 6 modes)
and the space frame (32 sensors, 4 modes), each with the four hidden-effect
places of ``cre_nlp.lab.structures.EFFECTS`` (an element's bending stiffness
lowered, a point mass, a support and a joint made flexible), ``plan`` predicts
the smallest change its noise test detects with probability 80 % at level 1 %
(noise 0.5 % / 3 %, channel noise).  Tests of the structure with the effect
at that change ("predicted") and at half of it ("half": half the stiffness
loss, half the mass, twice the spring's stiffness, i.e. half its compliance)
are simulated as a test produces them (``simulate_test``, additive channel
noise, the std stated as generated; the real structure is the frame with the
effect written in, ``Effect.real``, not the plan's parametrization) and
diagnosed with the defaults.  A run is *detected* when the verdict is
anything but "adequate", *found* when the effect's kind and place is accepted.
Target: detection rate 80 % +- 10 % at the predicted change, well below at half.

``--placement``: on the portal and the space frame, ``plan`` places as many
sensors as the case has among every translational DOF for the same four
hypotheses, and prints the gain and its bound (every candidate at once); then,
five sensors crowded near the cantilever's clamp (nodes 1-5, uy) against the
five ``plan`` places among all 15 uy DOFs for the tip's hypotheses, and the space
frame's 32 sensors against the 32 ``plan`` places among every translation for all
284 default hypotheses: the worst hypothesis at the proposed set's predicted
change is simulated with both sets.

    OPENBLAS_NUM_THREADS=1 python studies/plan_check.py --seeds 100 --workers 2 --out studies/results/plan_check.csv
    OPENBLAS_NUM_THREADS=1 python studies/plan_check.py --placement --seeds 100 --out studies/results/plan_placement.csv

Rows are appended as runs finish, seeds round-robin over the cases (a stopped
study is balanced, and resumes when run again; ``--first cantilever`` runs one
structures' seeds first, in order); the table is printed at the end
(``--table`` prints it alone).  Seeds start at 1000.
"""
from __future__ import annotations

import argparse
import csv
import functools
import math
import os
import sys
import time
import warnings

import resumable

FIELDS = ["structure", "effect", "point", "seed", "size", "unit", "verdict", "detected", "found", "draws",
          "seconds"]
NOISE = (0.005, 0.03)
LEVEL = 0.01
SEED0 = 1000
#: effect name -> the plan's hypothesis (kind and place) and how the effect is written at a size
CASES = {
    "cantilever": {"stiffness down": ("element", {"element": 3, "type": "I"}),
                   "missing mass": ("point_mass", {"node": 11}),
                   "flexible support": ("support_spring", {"node": 0, "dof": "rz"}),
                   "flexible joint": ("hinge_spring", {"node": 6, "element": 7})},
    "portal": {"stiffness down": ("element", {"element": 3, "type": "I"}),
               "missing mass": ("point_mass", {"node": 10}),
               "flexible support": ("support_spring", {"node": 20, "dof": "rz"}),
               "flexible joint": ("hinge_spring", {"node": 6, "element": 7})},
    "space frame": {"column Iy down": ("element", {"element": 1, "type": "Iy"}),
                    "corner mass": ("point_mass", {"node": 11}),
                    "flexible base": ("support_spring", {"node": 0, "dof": "ry"}),
                    "semi-rigid joint": ("hinge_spring", {"node": 11, "element": 28, "dof": "ry"})},
}


#: ``--placement``: the planned set (None: the case's), the candidate DOFs, the hypotheses the
#: placement serves (None: every default one) -- sensors crowded near the cantilever's clamp
#: for the tip's hypotheses, and the space frame's own 32 sensors for all 284 hypotheses (the
#: cases' own sets see the four effects of CASES about as well as any set: ``plan`` prints the
#: gain and its bound for them)
CROWDED = ((1, "uy"), (2, "uy"), (3, "uy"), (4, "uy"), (5, "uy"))
PLACED = {"cantilever": (CROWDED, ("uy",), ("element 15: I", "joint of element 15 at node 14",
                                             "point mass at node 15")),
          "space frame": (None, ("ux", "uy", "uz"), None)}


def _case(structure, name):
    return CASES[structure][name]


def _row_of(assessment, kind, where):
    for r in assessment.hypotheses:
        if r.where.get("kind") == kind and all(r.where.get(k) == v for k, v in where.items()):
            return r
    raise KeyError(f"no hypothesis {kind} {where}")


@functools.cache
def planned(structure, placement=False):
    """The plan of the case's sensors (and, with ``placement``, the proposed set)."""
    from cre_nlp import plan
    from cre_nlp.lab import STRUCTURES

    build, sensors, n_modes = STRUCTURES[structure]
    model = build()
    kw = {}
    if placement:
        mine, dofs, named = PLACED[structure]
        sensors = mine or sensors
        kw = {"candidate_dofs": dofs, "hypotheses": None if named is None else list(named)}
    return plan(model, n_modes, noise=NOISE, sensors=list(sensors), level=LEVEL, **kw)


def _label(model, kind, where):
    from cre_nlp.hypotheses import extension
    from cre_nlp.planning import HypothesisRow

    pm = extension(model).pm
    for par in pm.parameters:
        row = HypothesisRow.of(par, None, None, math.nan)
        if row.where.get("kind") == kind and all(row.where.get(k) == v for k, v in where.items()):
            return row.label
    raise KeyError(f"no hypothesis {kind} {where}")


def effect_at(structure, name, size, case=None):
    """The ``Effect`` ``name`` at ``size`` (a factor's loss, kg, or N/m | N m/rad); ``case``: its
    (kind, place), default ``CASES``'."""
    from cre_nlp.lab import Effect

    kind, w = case or _case(structure, name)
    if kind == "element":
        return Effect(name, structure, factors=((w["element"], w["type"], 1.0 - size),))
    if kind == "point_mass":
        return Effect(name, structure, masses=((w["node"], size),))
    if kind == "support_spring":
        return Effect(name, structure, support_springs=((w["node"], w["dof"], size),))
    if "dof" in w:
        return Effect(name, structure, hinges=((w["node"], w["element"], w["dof"], size),))
    return Effect(name, structure, hinges=((w["node"], w["element"], size),))


def predicted(structure, name, assessment):
    """(size at the predicted detectable change, unit): a factor's decrease, kg, a spring's k."""
    kind, w = _case(structure, name)
    r = _row_of(assessment, kind, w)
    if kind == "element":
        return r.detectable_decrease, "loss"
    return r.detectable_change, r.unit


def at_point(kind, size, point):
    if point in ("predicted", "planned", "proposed"):
        return size
    return 2.0 * size if kind in ("support_spring", "hinge_spring") else 0.5 * size


def _one(structure, name, point, seed, placement):
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("CRE_NLP_WORKERS", "1")
    warnings.simplefilter("ignore")
    from cre_nlp import diagnose, simulate_test
    from cre_nlp.lab import STRUCTURES

    t0 = time.perf_counter()
    pl = planned(structure, placement)
    build, sensors, n_modes = STRUCTURES[structure]
    if placement:
        case, size, unit = placement_case(structure, name)
        sensors = pl.proposed.sensors if point == "proposed" else (PLACED[structure][0] or sensors)
    else:
        case = _case(structure, name)
        size, unit = predicted(structure, name, pl.planned)
        size = at_point(case[0], size, point)
    eff = effect_at(structure, name, size, case)
    model = build()
    from cre_nlp import InputError

    test = simulate_test(eff.real(model), sensors=[tuple(s) for s in sensors], n_modes=n_modes, noise=NOISE,
                         seed=seed, noise_model="channel")
    try:  # diagnose refuses a test whose modes look alike at the sensors: a set that cannot be used
        dg = diagnose(model, test, level=LEVEL)
    except InputError as exc:
        return {"structure": structure, "effect": name, "point": point, "seed": seed, "size": f"{size:.6g}",
                "unit": unit, "verdict": "refused: " + str(exc).split(": ", 1)[-1][:60], "detected": 0, "found": 0,
                "draws": 0, "seconds": f"{time.perf_counter() - t0:.2f}"}
    (ex,) = eff.expected()
    return {"structure": structure, "effect": name, "point": point, "seed": seed, "size": f"{size:.6g}",
            "unit": unit, "verdict": dg.verdict, "detected": int(dg.verdict != "adequate"),
            "found": int(any(ex.matches(h) for h in dg.findings())), "draws": len(dg.noise_floor.eps_draws),
            "seconds": f"{time.perf_counter() - t0:.2f}"}


def placement_cases(structure):
    """The hypotheses the placement check simulates: the worst at the proposed set and the worst
    at the planned set (labels; one when they are the same)."""
    pl = planned(structure, True)
    cols = pl.compared
    worst = [max(cols, key=lambda c, a=a: a.hypotheses[c].relative) for a in (pl.proposed, pl.planned)]
    return list(dict.fromkeys(pl.proposed.hypotheses[c].label for c in worst))


def placement_case(structure, label):
    """((kind, place), size, unit) of the hypothesis ``label`` at the proposed set's worst
    detectable change, on ``detect.relative``'s scale: a spring's DOF stiffness over k, a mass in
    structure masses, a factor's change (from the hypothesis' own row: k = k_h r_h / r, m = m_h
    r / r_h)."""
    from cre_nlp.lab import STRUCTURES

    pl = planned(structure, True)
    r_p = pl.proposed.worst(pl.compared)
    row = next(r for r in pl.proposed.hypotheses if r.label == label)
    w = {k: v for k, v in row.where.items() if k != "kind"}
    kind = row.where["kind"]
    if kind in ("support_spring", "hinge_spring"):
        if kind == "hinge_spring" and getattr(STRUCTURES[structure][0](), "dim", 2) != 3:
            w.pop("dof", None)
        return (kind, w), row.detectable_change * row.relative / r_p, row.unit
    if kind == "point_mass":
        return (kind, w), row.detectable_change * r_p / row.relative, "kg"
    return (kind, w), r_p, "loss"


def jobs(seeds, placement, first=None):
    """The runs, seeds round-robin over the cases; ``first``: those structures' runs first, in order."""
    out = []
    for s in range(SEED0, SEED0 + seeds):
        if placement:
            for st in PLACED:
                out += [(st, name, pt, s) for name in placement_cases(st) for pt in ("planned", "proposed")]
        else:
            for st, effs in CASES.items():
                out += [(st, name, pt, s) for name in effs for pt in ("predicted", "half")]
    if not first:
        return out
    first = [first] if isinstance(first, str) else list(first)
    return sorted(out, key=lambda j: first.index(j[0]) if j[0] in first else len(first))


def table(path):
    """The Markdown table: per case, the detection rates at the two points, in ``CASES`` order."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    groups = {}
    for r in rows:
        groups.setdefault((r["structure"], r["effect"]), {}).setdefault(r["point"], []).append(r)
    order = [(st, ef) for st, effs in CASES.items() for ef in effs]
    order += [k for k in dict.fromkeys((r["structure"], r["effect"]) for r in rows) if k not in order]
    points = sorted({r["point"] for r in rows}, key=["predicted", "half", "planned", "proposed"].index)
    print("| structure | effect | change at " + " | ".join(points) + " | runs | "
          + " | ".join(f"detected at {p} (95 %)" for p in points) + f" | found at {points[0]} |")
    print("|---|---|" + "---|" * len(points) + "---|" + "---|" * len(points) + "---|")
    for key in order:
        if key not in groups:
            continue
        g = groups[key]
        cells, sizes = [], []
        for p in points:
            rs = g.get(p, [])
            n, det = len(rs), sum(int(r["detected"]) for r in rs)
            sizes.append(f"{float(rs[-1]['size']):.4g} {rs[-1]['unit']}" if rs else "-")  # the latest code's
            half = 1.96 * math.sqrt(det * (n - det) / n) / n if n else math.nan
            cells.append(f"{100 * det / n:.0f} % (+- {100 * half:.0f})" if n else "-")
        first = g.get(points[0], [])
        fnd = sum(int(r["found"]) for r in first)
        n = min(len(g.get(p, [])) for p in points)
        print(f"| {key[0]} | {key[1]} | " + " | ".join(sizes) + f" | {n} | " + " | ".join(cells)
              + f" | {100 * fnd / max(len(first), 1):.0f} % |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--placement", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--first", choices=sorted(CASES), nargs="+",
                    help="run these structures' seeds before the others', in this order")
    a = ap.parse_args(argv)
    out = a.out or os.path.join(os.path.dirname(__file__), "results",
                                "plan_placement.csv" if a.placement else "plan_check.csv")
    if not a.table:
        if a.placement:
            for st in ("portal", "space frame"):  # the cases' sets, as many sensors, all translations
                from cre_nlp import plan
                from cre_nlp.lab import STRUCTURES

                build, sensors, n_modes = STRUCTURES[st]
                model = build()
                names = [_label(model, k, w) for k, w in CASES[st].values()]
                dofs = ("ux", "uy", "uz") if getattr(model, "dim", 2) == 3 else ("ux", "uy")
                pc = plan(model, n_modes, noise=NOISE, sensors=list(sensors), candidate_dofs=dofs, hypotheses=names)
                print(f"{st}: worst detectable change of {len(names)} hypotheses: planned "
                      f"{pc.planned.worst(pc.named):.4g}, proposed {pc.proposed.worst(pc.named):.4g} ({pc.gain:.3g} x; "
                      f"every candidate at once, first order: {pc.gain_bound:.3g} x)", file=sys.stderr)
            for st in PLACED:
                pl = planned(st, True)
                print(f"{st}: worst detectable change planned {pl.planned.worst(pl.compared):.4g}, proposed "
                      f"{pl.proposed.worst(pl.compared):.4g} ({pl.gain:.3g} x); proposed sensors "
                      f"{list(pl.proposed.sensors)}", file=sys.stderr)
        resumable.run(jobs(a.seeds, a.placement, a.first), _one, out, FIELDS, ["structure", "effect", "point", "seed"],
                      a.workers, extra=(a.placement,))
    table(out)


if __name__ == "__main__":
    main()
