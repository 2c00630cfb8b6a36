"""Command line: ``cre-nlp run CASE.py``, ``cre-nlp update MODEL.json TEST.json``,
``cre-nlp diagnose MODEL.json TEST.json`` and ``cre-nlp identify RECORDS --out TEST.json``.

Each prints the readable report; ``--json OUT`` also writes the JSON report,
``--updated-model OUT`` the updated model, ``--report DIR`` a Markdown report.
Every output path is checked before the run (not an input file, not another
output, in a writable folder); each output is replaced whole or not at all
(``outputs.atomic_write``), the JSON report first.  Errors in the input or the
outputs are one line on stderr (exit status 2); a failed solve exits with
status 3.
"""
from __future__ import annotations

import argparse
import importlib.util
import math
import os
import sys
import warnings

from cre_nlp.errors import InputError, SolverError


def load_case(path):
    """Import a case script; it must define ``run(progress=None)`` returning an
    UpdateResult, or the names ``model`` and ``test`` (and optionally ``strategy``)."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: case script not found")
    name = "cre_case_" + os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise InputError(f"{path}: not a Python script")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except (InputError, SolverError):
        raise
    except SyntaxError as exc:
        raise InputError(f"{path}: line {exc.lineno}: syntax error: {exc.msg}") from None
    return module


def run_case(path, progress=None):
    from cre_nlp.pipeline.update import update

    module = load_case(path)
    if hasattr(module, "run"):
        return module.run(progress=progress)
    if hasattr(module, "model") and hasattr(module, "test"):
        return update(module.model, module.test, getattr(module, "strategy", None), progress=progress)
    raise InputError(f"{path}: a case script must define run(progress=None), or model and test")


def _staged_from_args(args, **defaults):
    from cre_nlp.pipeline.update import Staged

    kw = dict(defaults)
    if getattr(args, "r", None):
        bad = [r for r in args.r if not 0.0 < r < 1.0]
        if bad:
            raise InputError(f"--r: the confidence r is between 0 and 1 (exclusive), got {bad[0]!r}")
        kw["r"] = tuple(args.r)
    if args.max_stages is not None:
        if args.max_stages < 1:
            raise InputError(f"--max-stages must be >= 1, got {args.max_stages}")
        kw["max_stages"] = args.max_stages
    if getattr(args, "max_per_stage", None) is not None:
        if args.max_per_stage < 1:
            raise InputError(f"--max-per-stage must be >= 1, got {args.max_per_stage}")
        kw["max_per_stage"] = args.max_per_stage
    kw["selection"] = args.selection
    return Staged(**kw)


def _update_rule(args):
    """``update``'s decision settings from --level and --min-gain."""
    from cre_nlp.decide.noise import draws_for

    kw = {}
    if args.level is not None:
        if not (math.isfinite(args.level) and 0.0 < args.level < 0.5):
            raise InputError(f"--level: a probability between 0 and 0.5 (e.g. 0.01), got {args.level!r}")
        kw.update(floor_rule="level", level=args.level, noise_floor_draws=draws_for(args.level / 2))
    if args.min_gain is not None:
        if not (math.isfinite(args.min_gain) and 0.0 <= args.min_gain < 1.0):
            raise InputError(f"--min-gain: a share of the CRE between 0 and 1 (e.g. 0.05), got {args.min_gain!r}")
        kw["min_gain"] = args.min_gain
    return kw


class _Parser(argparse.ArgumentParser):
    """argparse with the package's one-line errors: ``error: cre-nlp update: PROBLEM`` (exit 2)."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def _ipopt_value(key, text):
    for conv in (int, float):
        try:
            v = conv(text)
        except ValueError:
            continue
        if isinstance(v, float) and not math.isfinite(v):
            raise InputError(f"--ipopt {key}={text}: the value must be a finite number")
        return v
    return text


def ipopt_options(items):
    """{key: value} from ``--ipopt KEY=VALUE`` items (ints and floats converted), or None."""
    if not items:
        return None
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise InputError(f"--ipopt: expected KEY=VALUE (e.g. max_iter=200), got {item!r}")
        out[key.strip()] = _ipopt_value(key.strip(), value.strip())
    return out


def _formulation_from_args(args):
    from formulations import get, names

    if args.formulation is None:
        return None
    if args.formulation not in names():
        raise InputError(f"--formulation: unknown formulation {args.formulation!r}; choose from {', '.join(names())}")
    return get(args.formulation)


def _add_solver_arguments(p):
    p.add_argument("--max-per-stage", type=int, default=None, metavar="N",
                   help="at most N parameters freed per stage (default: see README)")
    p.add_argument("--selection", choices=("auto", "greedy", "sparse"), default="auto",
                   help="how a stage picks the parameters it frees (default auto: the sparse joint fit for "
                        "data without std, greedy for data with std and when the candidates include springs)")
    p.add_argument("--formulation", metavar="NAME", default=None,
                   help="the correction formulation (default cre_joint; also cre_reduced, cre_eliminated, "
                        "eigensensitivity)")
    p.add_argument("--ipopt", metavar="KEY=VALUE", action="append", default=None,
                   help="an IPOPT option for the NLP formulations (repeatable), e.g. --ipopt max_iter=200")


def _parser():
    """The argument parser of ``cre-nlp`` and its subcommands."""
    parser = _Parser(prog="cre-nlp", description="FE model updating from modal tests by the "
                                     "error in constitutive relation (joint CasADi/IPOPT NLP).")
    sub = parser.add_subparsers(dest="command", required=True)
    p_run = sub.add_parser("run", help="run a case script (cases/*.py) and print the report")
    p_run.add_argument("case")
    p_upd = sub.add_parser("update", help="update a model (JSON) from test data (JSON, or UFF .uff/.unv)")
    p_upd.add_argument("model")
    p_upd.add_argument("test")
    p_upd.add_argument("--r", type=float, nargs="+", help="confidence r per stage (default: see README)")
    p_upd.add_argument("--max-stages", type=int, default=None)
    p_upd.add_argument("--updated-model", metavar="OUT", help="write the updated model (same JSON format)")
    p_upd.add_argument("--node-tol", type=float, metavar="METRES", help="UFF test: map test nodes to the nearest "
                       "model node within this distance (default: by id, else 1%% of the model's size)")
    p_upd.add_argument("--level", type=float, default=None, metavar="P",
                       help="decide with the noise test at level P, as diagnose does (the modal data's chi2 in "
                            "their stated std and the candidates' likelihood ratio; up to 199 noise draws at "
                            "P = 0.01); default: the CRE share rule against 8 draws")
    p_upd.add_argument("--min-gain", type=float, default=None, metavar="SHARE",
                       help="the smallest share of a stage's CRE a candidate must remove to be tried "
                            "(default 0.05)")
    _add_solver_arguments(p_upd)
    p_dia = sub.add_parser("diagnose", help="what the model gets wrong, the cause in words, the model "
                           "extended, and the gain (MODEL JSON, TEST JSON or UFF)")
    p_dia.add_argument("model")
    p_dia.add_argument("test")
    p_dia.add_argument("--kinds", nargs="+", metavar="KIND", default=None,
                       help="hypothesis kinds (default all): element point_mass support_spring hinge_spring")
    p_dia.add_argument("--noise", type=float, nargs=2, metavar=("FREQ", "SHAPE"), default=None,
                       help="relative std assumed when the test states none (default 0.005 0.03; 0 0 = exact data)")
    p_dia.add_argument("--held-out", type=int, nargs="*", metavar="MODE", default=None,
                       help="test modes (1-based) held out for the gain check (default: the highest of >= 4 modes; "
                            "give the flag alone for none)")
    p_dia.add_argument("--n-modes", type=int, default=None, help="use only the first N test modes")
    p_dia.add_argument("--draws", type=int, default=0, help="noise-resampling refits for a resampling std "
                       "(default 0: the std given is the linearized std of the CRE estimate, with its Cramer-Rao bound)")
    p_dia.add_argument("--level", type=float, default=0.01, help="level of the noise test: the chance that an exact "
                       "model with its noise as stated is judged anything but adequate (default 0.01)")
    p_dia.add_argument("--noise-scale", default=None, metavar="FACTOR|auto",
                       help="a factor on the stated (or assumed) std, or 'auto': estimated from the corrected "
                            "model's residuals and applied when above 1")
    p_dia.add_argument("--posterior", default="0", metavar="N",
                       help="N MCMC samples of the accepted parameters' posterior (e.g. 1000; needs emcee: "
                            "pip install 'cre_nlp[posterior]'); default 0: none")
    p_dia.add_argument("--r", type=float, nargs="+", help="confidence r per stage (default: see README)")
    p_dia.add_argument("--max-stages", type=int, default=None)
    p_dia.add_argument("--updated-model", metavar="OUT",
                       help="write the corrected and extended model (same JSON format)")
    p_dia.add_argument("--node-tol", type=float, metavar="METRES", help="UFF test: map test nodes to the nearest "
                       "model node within this distance")
    _add_solver_arguments(p_dia)
    p_id = sub.add_parser("identify", help="identify modes from vibration records (UFF 58, CSV, .npy/.npz) "
                          "by SSI-cov (pyOMA2) and write a test file for update/diagnose")
    p_id.add_argument("records")
    p_id.add_argument("--sensors", metavar="SENSORS.json", help="which model node and DOF each channel measures "
                      "(default: the UFF 58 file's own nodes and directions)")
    p_id.add_argument("--model", metavar="MODEL.json", help="check the sensors against this model's nodes and "
                      "free DOFs")
    p_id.add_argument("--fs", type=float, metavar="HZ", help="sampling rate (when the file has no time axis)")
    p_id.add_argument("--n-modes", type=int, metavar="N", help="how many modes (default: every stable one)")
    p_id.add_argument("--band", type=float, nargs=2, metavar=("F1", "F2"), help="the modes' band, Hz "
                      "(default 0 to 0.9 x Nyquist)")
    p_id.add_argument("--block-rows", type=int, metavar="N", help="SSI block rows (default: lags over half a "
                      "period of the lowest spectral peak, 10..100)")
    p_id.add_argument("--max-order", type=int, metavar="N", help="highest model order (default 40, or "
                      "4 x N + 20)")
    p_id.add_argument("--segments", type=int, default=16, metavar="N", help="record segments for the stds "
                      "(default 16)")
    p_id.add_argument("--out", metavar="TEST.json", required=True, help="the test file to write")
    p_id.add_argument("--json", metavar="OUT", help="write the identification (JSON) here")
    p_id.add_argument("--report", metavar="DIR", help="write the stabilization diagram, auto-MAC and "
                      "table here")
    p_id.add_argument("--quiet", action="store_true", help="no progress lines")
    p_std = sub.add_parser("study", help="run a study script (studies/*.py): a grid of runs, resumable, "
                           "on a local or remote Dask cluster")
    from cre_nlp.lab.study import add_arguments as _study_arguments
    _study_arguments(p_std)
    for p in (p_run, p_upd, p_dia):
        p.add_argument("--json", metavar="OUT", help="write the JSON report here")
        p.add_argument("--quiet", action="store_true", help="no progress lines")
        p.add_argument("--report", metavar="DIR", help="write a Markdown report with figures and the JSON report here")
    return parser


def main(argv=None):
    args = _parser().parse_args(argv)
    if args.command == "study":
        from cre_nlp.lab.study import main_from_args
        return main_from_args(args)
    progress = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    failed = None  # the one-line error of outputs that could not be written
    try:
        if args.command == "identify":
            from cre_nlp.cli.identify import run_identify

            run_identify(args, progress)
            return 0
        _check_outputs(args)  # before any work: a bad output path must not cost a run
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if args.command == "run":
                result, model = run_case(args.case, progress), None
            elif args.command == "diagnose":
                result, model = _diagnose_from_args(args, progress)
            else:
                result, model = _update_from_args(args, progress)
        problems, written = _write_outputs(args, result, model)  # results first: nothing lost if printing fails
        if problems:
            done = "written: " + ", ".join(o for o, _ in written) if written else "no output written"
            failed = "; ".join(problems) + f" ({done})"
        for w in caught:
            print(f"warning: {w.message}", file=sys.stderr)
        print(result.summary())
        for _, line in written:
            print(line)
        if failed:
            raise InputError(failed)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"solver error: {exc}", file=sys.stderr)
        return 3
    except BrokenPipeError:  # output piped into head & co.
        if failed:
            print(f"error: {failed}", file=sys.stderr)
        sys.stderr.close()
        return 2 if failed else 0
    return 0


def _update_from_args(args, progress):
    """(result, model): ``model()`` gives the updated model's JSON structure (``io.model_to_dict``)."""
    from cre_nlp.io import models as io
    from cre_nlp.pipeline.update import update

    frame, candidates = io.load_model(args.model)
    test = io.load_test(args.test, model=frame, tol=args.node_tol)
    result = update(frame, test, _staged_from_args(args, **_update_rule(args)), candidates=candidates, progress=progress,
                    formulation=_formulation_from_args(args), ipopt_options=ipopt_options(args.ipopt))
    if not frame.is_frame:  # FE matrices: the model file with the substructures' factors
        from cre_nlp.io.matrices import updated_model_dict

        factors = {key[0]: fac for _, key, fac in result.corrections()}
        return result, lambda: updated_model_dict(args.model, factors, args.updated_model)
    return result, lambda: io.model_to_dict(updated_frame(frame, result), candidates)


def _check_outputs(args):
    """Every output path against the inputs and the other outputs, and writable (``outputs.check_outputs``)."""
    from cre_nlp.io.outputs import check_outputs

    if args.command == "run":
        inputs = [("the case script", args.case)]
    else:
        inputs = [("the model file", args.model), ("the test file", args.test)]
    files = [(option, path) for option, path in (("--json", args.json),
                                                 ("--updated-model", getattr(args, "updated_model", None))) if path]
    check_outputs(inputs, files, ("--report", args.report) if args.report else None)


def _write_outputs(args, result, model):
    """Write the JSON report, then the updated model, then the report folder, each whatever
    became of the others.  Returns (problems, written): the one-line errors of the outputs
    that failed, and ``(option, message)`` of those written."""
    from cre_nlp.io.outputs import atomic_write_json

    steps = []
    if args.json:
        steps.append((f"--json {args.json}", f"JSON report written to {args.json}",
                      lambda: atomic_write_json(args.json, result.to_dict(), "the JSON report")))
    if getattr(args, "updated_model", None) and model is not None:
        steps.append((f"--updated-model {args.updated_model}", f"Updated model written to {args.updated_model}",
                      lambda: atomic_write_json(args.updated_model, model(), "the updated model",
                                                indent=1, allow_nan=False)))
    if args.report:
        def report():
            from cre_nlp.report.figures import write_report
            write_report(result, args.report)
        steps.append((f"--report {args.report}",
                      f"Report written to {os.path.join(args.report, 'report.md')}", report))
    problems, written = [], []
    for option, message, write in steps:
        try:
            write()
        except InputError as exc:
            problems.append(str(exc))
        except OSError as exc:
            problems.append(f"{option}: {exc.strerror or exc}")
        else:
            written.append((option, message))
    return problems, written


def _diagnose_from_args(args, progress):
    """(diagnosis, model): ``model()`` gives the corrected and extended model's JSON structure."""
    from cre_nlp.io import models as io
    from cre_nlp.pipeline.diagnose import diagnose
    from cre_nlp.hypotheses.kinds import KINDS
    from cre_nlp.hypotheses.matrix import MATRIX_KINDS

    frame, candidates = io.load_model(args.model)
    if candidates is not None:
        raise InputError(f"{args.model}: diagnose generates its own hypotheses; remove \"parameters\" "
                         f"(or use cre-nlp update to update just those)")
    is_frame = frame.is_frame
    allowed = KINDS if is_frame else MATRIX_KINDS
    kinds = tuple(args.kinds) if args.kinds else allowed
    for k in kinds:
        if k not in allowed:
            what = "a frame model" if is_frame else "a matrix model"
            known = k in KINDS or k in MATRIX_KINDS
            raise InputError(f"--kinds: {'' if known else 'unknown hypothesis kind '}{k!r}"
                             f"{' is not a hypothesis kind of ' + what if known else ''}; "
                             f"choose from {', '.join(allowed)}")
    if not is_frame and getattr(args, "updated_model", None):
        raise InputError(f"--updated-model: {args.model} is a matrix model; its diagnosis is in the report "
                         f"(--json); cre-nlp update --updated-model writes updated substructure factors")
    test = io.load_test(args.test, model=frame, tol=args.node_tol)
    held = "auto" if args.held_out is None else (args.held_out or None)
    _check_diagnose_options(args)
    from cre_nlp.decide.noise import draws_for

    strategy = _staged_from_args(args, max_stages=4, noise_floor_draws=draws_for(args.level / 2), floor_rule="level",
                                 level=args.level)
    dg = diagnose(frame, test, kinds=kinds, strategy=strategy, noise=args.noise, held_out=held,
                  draws=args.draws, n_modes=args.n_modes, progress=progress,
                  formulation=_formulation_from_args(args), ipopt_options=ipopt_options(args.ipopt),
                  level=args.level, noise_scale=_noise_scale(args.noise_scale),
                  posterior=_posterior(args.posterior))
    if dg.updated_model is None:
        return dg, None
    return dg, lambda: io.model_to_dict(dg.updated_model)


#: the most noise-resampling draws ``--draws`` takes (each is one refit)
MAX_DRAWS = 1000
#: the most posterior samples ``--posterior`` takes
MAX_POSTERIOR = 100000


def _noise_scale(text):
    """--noise-scale: None, "auto" or a positive factor."""
    if text is None or text == "auto":
        return text
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"--noise-scale: a positive factor (e.g. 2) or 'auto', got {text!r}")
    return v


def _posterior(text):
    """--posterior: a number of samples, 0 to ``MAX_POSTERIOR``."""
    try:
        v = int(text)
    except ValueError:
        v = -1
    if not 0 <= v <= MAX_POSTERIOR:
        raise InputError(f"--posterior: a number of samples between 0 and {MAX_POSTERIOR} (e.g. 1000), got {text!r}")
    return v


def _check_diagnose_options(args):
    """The diagnose options' ranges, before any solve: one line naming the option."""
    if not (math.isfinite(args.level) and 0.0 < args.level < 0.5):
        raise InputError(f"--level: a probability between 0 and 0.5 (e.g. 0.01), got {args.level!r}")
    _noise_scale(args.noise_scale)
    _posterior(args.posterior)
    if not 0 <= args.draws <= MAX_DRAWS:
        raise InputError(f"--draws must be between 0 and {MAX_DRAWS}, got {args.draws}")
    if args.noise is not None:
        for name, v in zip(("FREQ", "SHAPE"), args.noise):
            if not (math.isfinite(v) and 0.0 <= v <= 0.5):
                raise InputError(f"--noise {name}: a relative std between 0 and 0.5 (e.g. 0.005 0.03), got {v!r}")
    if args.held_out and any(m < 1 for m in args.held_out):
        raise InputError(f"--held-out: test modes are numbered from 1, got {min(args.held_out)}")
    if args.n_modes is not None and args.n_modes < 1:
        raise InputError(f"--n-modes must be >= 1, got {args.n_modes}")


def updated_frame(frame, result):
    """The Frame2D with the update's factors applied (element parameters only)."""
    factors = {}
    for j, key, fac in result.corrections():
        if result.model.parameters[j].hyp.is_factor:
            factors[key] = factors.get(key, 1.0) * fac
    return frame.with_factors(factors)


if __name__ == "__main__":
    sys.exit(main())
