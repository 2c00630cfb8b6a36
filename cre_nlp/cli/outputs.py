"""The outputs of ``run``, ``update`` and ``diagnose``: every output path checked
before the run, the JSON report, the updated model and the report folder written
after it (each whole or not at all, each whatever became of the others), then the
readable report printed."""
from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Callable
from typing import Any

from cre_nlp.errors import InputError, require


def run_and_report(args: argparse.Namespace, compute: Callable[[], tuple]) -> int:
    """Check the outputs, run ``compute()`` -> (result, model), write the outputs,
    print the warnings, the result's summary and what was written; the exit status.

    An output that could not be written is an InputError after the printing
    (naming what was written); a broken stdout ends the printing quietly, a
    stdout that cannot be written (a full disk) is one more error line, exit status 2."""
    check_outputs(args)  # before any work: a bad output path must not cost a run
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result, model = compute()
    problems, written = write_outputs(args, result, model)  # results first: nothing lost if printing fails
    failed = None  # the one-line error of outputs that could not be written
    if problems:
        done = "written: " + ", ".join(o for o, _ in written) if written else "no output written"
        failed = "; ".join(problems) + f" ({done})"
    try:
        for w in caught:
            print(f"warning: {w.message}", file=sys.stderr)
        print(result.summary())
        for _, line in written:
            print(line)
        sys.stdout.flush()
    except BrokenPipeError:  # output piped into head & co.
        if failed:
            print(f"error: {failed}", file=sys.stderr)
        sys.stderr.close()
        return 2 if failed else 0
    except OSError as exc:  # a full disk or device behind stdout
        print(f"error: {'; '.join(filter(None, (failed, stdout_lost(exc))))}", file=sys.stderr)
        return 2
    if failed:
        raise InputError(failed)
    return 0


def check_outputs(args: argparse.Namespace) -> None:
    """Every output path against the inputs and the other outputs, and writable (``outputs.check_outputs``)."""
    from cre_nlp.io.outputs import check_outputs as check_paths

    if args.command == "run":
        inputs = [("the case script", args.case)]
    else:
        inputs = [("the model file", args.model), ("the test file", args.test)]
    files = [(option, path) for option, path in (("--json", args.json),
                                                 ("--updated-model", getattr(args, "updated_model", None))) if path]
    check_paths(inputs, files, ("--report", args.report) if args.report else None)
    if args.report:  # the figures need matplotlib: say so before the run, not after it
        require("matplotlib", "report", "--report")


def write_outputs(args: argparse.Namespace, result: Any, model: Callable[[], dict] | None) -> tuple[list, list]:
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
            from cre_nlp.report.write import write_report
            write_report(result, args.report)
        steps.append((f"--report {args.report}",
                      report_written(args.report), report))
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



def report_written(directory: str) -> str:
    """The line saying where the report of ``--report DIR`` was written."""
    return (f"Report written to {os.path.join(directory, 'report.md')} and "
            f"{os.path.join(directory, 'report.html')} (the page to open or send)")


def stdout_lost(exc: OSError) -> str:
    """The one-line problem of a standard output that could not be written (``exc``); the
    standard output is sent to the null device, so that the exit does not try it again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, sys.stdout.fileno())
        finally:
            os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no file descriptor (a captured stdout)
        pass
    return f"the standard output: cannot write the summary: {exc.strerror or exc}"


def print_summary(lines: list[str]) -> None:
    """Print ``lines`` on the standard output and flush it; a write that fails (a full disk,
    not a closed pipe) is the one-line InputError of ``stdout_lost``."""
    try:
        for line in lines:
            print(line)
        sys.stdout.flush()
    except BrokenPipeError:  # output piped into head & co.: cli.main ends quietly
        raise
    except OSError as exc:
        raise InputError(stdout_lost(exc)) from None
