"""``cre-nlp study STUDY.py``: run a study script's grid (``cre_nlp.lab.study``),
resumable, on a local or remote Dask cluster.  Exit status 0, 2 for bad input,
1 for a system error (a full disk), 130 when interrupted (Ctrl-C or SIGTERM:
the finished runs are kept)."""
from __future__ import annotations

import argparse
import os
import signal
import sys
from types import ModuleType

from cre_nlp.cli.scripts import load_script
from cre_nlp.errors import InputError
from cre_nlp.lab.study import Study, check_grid, execute, restrict


def load_study(path: str) -> tuple[ModuleType, Study]:
    """Import a study script; it must define ``study`` (a Study) whose grid holds JSON values
    (``lab.study.check_grid``: a one-line InputError naming the script and the grid item)."""
    module = load_script(path, "study script", "cre_study_", register=True)
    st = getattr(module, "study", None)
    if not isinstance(st, Study):
        raise InputError(f"{path}: a study script must define study = Study(...)")
    check_grid(st, path)
    return module, st


def _terminate(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def main_from_args(args: argparse.Namespace) -> int:
    """Run ``cre-nlp study`` from the parsed arguments; the exit status."""
    try:  # a batch system's SIGTERM stops the study like Ctrl-C: finished runs kept, children ended
        previous = signal.signal(signal.SIGTERM, _terminate)
    except ValueError:  # not in the main thread
        previous = None
    try:
        module, st = load_study(args.study)
        st = restrict(st, args.where)
        out = args.out or os.path.join("study-results", st.name)
        rows = execute(st, out, executor=args.executor, scheduler=args.scheduler, workers=args.workers,
                       max_runs=args.max_runs, progress=not args.quiet, retry_errors=args.retry_errors,
                       module=module)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; finished runs are in the results folder", file=sys.stderr)
        return 130
    except OSError as exc:  # a full disk, a folder made read-only meanwhile: one line, not a traceback
        print(f"error: {exc}", file=sys.stderr)
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    n_err = sum(str(r.get("status", "")).startswith("error") for r in rows)
    print(f"{len(rows)} runs in {os.path.join(out, 'results.csv')} ({n_err} errors); "
          f"summary: {os.path.join(out, 'summary.md')}")
    return 0

