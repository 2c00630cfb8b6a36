"""``cre-nlp plan MODEL.json --modes M --noise FREQ SHAPE``: before the test, what a sensor set
can detect (every hypothesis' smallest detectable change at the level and power), its blind
spots and twins, the modes it cannot tell apart, and with candidate DOFs a better set of the
same size (``cre_nlp.planning``)."""
from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from cre_nlp.cli.outputs import print_summary
from cre_nlp.errors import InputError, require


def _check_options(args):
    if not (args.modes >= 1):
        raise InputError(f"--modes must be >= 1, got {args.modes}")
    for name, v in zip(("FREQ", "SHAPE"), args.noise):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"--noise {name}: a relative std > 0 (e.g. 0.005 0.03), got {v:g}")
    if args.n_sensors is not None and args.n_sensors < 2:
        raise InputError(f"--n-sensors must be >= 2, got {args.n_sensors}")
    if args.n_sensors is not None and not (args.candidates or args.candidate_dofs):
        raise InputError("--n-sensors: give the candidate sensors too (--candidates or --candidate-dofs)")


def _check_outputs(args):
    from cre_nlp.io.outputs import check_outputs

    inputs = [(what, path) for what, path in (("the model file", args.model), ("the sensors file", args.sensors),
                                              ("the candidates file", args.candidates)) if path]
    check_outputs(inputs, [("--json", args.json)] if args.json else [],
                  ("--report", args.report) if args.report else None)
    if args.report:
        require("matplotlib", "report", "--report")


def plan_from_args(args: argparse.Namespace, progress: Callable[[str], None] | None = None):
    """(plan, model) from the parsed arguments; bad input raises ``InputError``."""
    from cre_nlp.io import models as io
    from cre_nlp.io.sensors import read_sensor_dofs
    from cre_nlp.planning.planner import plan

    _check_options(args)
    _check_outputs(args)
    model, params = io.load_model(args.model)
    if params is not None:
        raise InputError(f"{args.model}: plan generates its own hypotheses; remove \"parameters\"")
    sensors = read_sensor_dofs(args.sensors, "sensors") if args.sensors else None
    cands = read_sensor_dofs(args.candidates, "candidates") if args.candidates else None
    pl = plan(model, args.modes, noise=tuple(args.noise), sensors=sensors, candidates=cands,
              candidate_dofs=tuple(args.candidate_dofs) if args.candidate_dofs else None,
              n_sensors=args.n_sensors, kinds=tuple(args.kinds) if args.kinds else None, level=args.level,
              power=args.power, hypotheses=args.hypotheses, noise_model=args.noise_model, progress=progress)
    return pl, model


def run_plan(args: argparse.Namespace, progress: Callable[[str], None] | None = None) -> None:
    """Run ``cre-nlp plan``: the plan, its outputs (the JSON first), the summary."""
    from cre_nlp.io.outputs import atomic_write_json

    pl, model = plan_from_args(args, progress)
    written = []
    if args.json:
        atomic_write_json(args.json, pl.to_dict(), "the plan (JSON)")
        written.append(f"Plan written to {args.json}")
    if args.report:
        from cre_nlp.report.plan import write_plan_report

        write_plan_report(pl, model, args.report)
        written.append(f"Report written to {args.report}/report.html and report.md")
    print_summary([pl.summary(), *written])
