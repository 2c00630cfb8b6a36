"""Studies: a grid of independent, seeded runs, resumable, on any executor.

A study script (``cre-nlp study STUDY.py``) defines ``study = Study(...)``::

    from cre_nlp.lab import Study

    def run(case, formulation, noise, seed):       # one run; returns a dict of metrics
        ...
        return {"hit": True, "param_error": 1e-5, "iterations": 9, "status": "Solve_Succeeded"}

    study = Study(name="noise", grid={"case": ["cantilever"], "formulation": ["cre_joint"],
                                      "noise": [0.0, 1.0], "seed": range(50)}, run=run)

Every grid point is one run, keyed by its axis values.  ``execute`` runs the
points not yet in ``OUT/results.jsonl`` (resume: finished runs are never
recomputed), appends each row as soon as its run finishes (flushed and
fsynced: an interrupted study loses nothing that had finished), rewrites the
tidy table ``OUT/results.csv`` and, at the end (also after an interruption),
``OUT/summary.md`` with its plots.  One study at a time writes in a folder:
``OUT/.lock`` is held for the whole run, a second study on the folder is
refused at once, and a lock left by a killed study is taken over.  The
runner adds to every row ``key``,
``wall_seconds``, ``peak_rss_mb`` (the largest resident memory of the
executing process seen while the run ran, sampled every 20 ms; it includes
what earlier runs left allocated in a long-lived worker: exact per run with
``executor="process"``), ``status`` (the run's own, or
``error: ...``), ``worker`` and ``finished``.  A progress line on stderr shows
runs done / total and the ETA.

Execution goes through a ``concurrent.futures.Executor``: by default a local
Dask ``Client(processes=False)`` (an in-process cluster, no server to start);
``scheduler="tcp://host:8786"`` sends the same study to an existing Dask
cluster (its workers need cre_nlp installed; the study module is shipped by
value); ``executor="process"`` uses a fresh process per run (exact per-run
peak memory); ``"thread"`` and ``"serial"`` the obvious; or pass any Executor.

The runner is this module; the pieces it drives are ``lab.rows`` (the record
and the table), ``lab.lock`` (the folder's lock), ``lab.executors`` (one run on
a worker, the executors), ``lab.progress`` (the progress line) and
``lab.summary`` (``summary.md`` and its plots).
"""
from __future__ import annotations

import concurrent.futures as cf
import glob
import itertools
import json
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from types import ModuleType
from typing import TextIO

from cre_nlp.errors import InputError
from cre_nlp.lab.executors import (
    by_value,
    check_executor,
    execute_blob,
    execute_point,
    make_executor,
)
from cre_nlp.lab.lock import OutputLock
from cre_nlp.lab.progress import Progress
from cre_nlp.lab.rows import (
    REWRITTEN,
    append_row,
    plain,
    read_rows,
    run_key,
    warn,
    write_csv,
)
from cre_nlp.lab.summary import write_summary


@dataclass
class Study:
    """``grid``: axis name -> values (points are the Cartesian product, in
    order); ``run(**point)`` -> dict; ``keep(point)`` -> bool filters points
    (e.g. one seed for noise-free data); ``summary(rows, out_dir)`` -> extra
    Markdown appended to the standard summary; ``top_k`` etc. are free-form
    ``options`` for the study's own use."""

    name: str
    grid: dict
    run: object
    keep: object = None
    summary: object = None
    description: str = ""
    options: dict = field(default_factory=dict)

    def points(self) -> list[dict]:
        """The grid's points (axis name -> value) in order, those ``keep`` rejects left out."""
        axes = list(self.grid)
        pts = [dict(zip(axes, vals)) for vals in itertools.product(*(list(self.grid[a]) for a in axes))]
        return [p for p in pts if self.keep is None or self.keep(p)]


def _shown(value) -> str:
    """A grid value as the errors show it: its repr on one line, at most 60 characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= 60 else text[:57] + "..."


def check_grid(study: Study, where: str | None = None) -> None:
    """The grid is axis name (a string) -> values (a list), each value one JSON holds (a number,
    string, boolean, None, or a list or dict of them: a run's key is the JSON of its point).
    Otherwise a one-line InputError naming the axis and the value, after ``where`` (default
    "study NAME")."""
    where = where or f"study {study.name}"
    if not isinstance(study.grid, dict):
        raise InputError(f"{where}: grid must be a dict of axis name -> list of values, "
                         f"got a {type(study.grid).__name__}")
    for axis, values in study.grid.items():
        if not isinstance(axis, str):
            raise InputError(f"{where}: grid axis {_shown(axis)}: an axis name must be a string")
        if isinstance(values, (str, bytes, dict)) or not isinstance(values, Iterable):
            raise InputError(f"{where}: grid axis {axis!r}: give a list of values, got {_shown(values)}")
        if iter(values) is values:  # a one-shot iterator (a generator): not consumed here, so not checked
            continue
        for v in values:
            try:
                json.dumps(plain(v), sort_keys=True)
            except (TypeError, ValueError) as exc:
                raise InputError(f"{where}: grid {axis}={_shown(v)}: not a JSON value ({exc}); give numbers, "
                                 f"strings, booleans, None, or lists and dicts of them") from None


def execute(study: Study, out_dir: str, executor: str | cf.Executor | None = None, scheduler: str | None = None,
            workers: int = 1, max_runs: int | None = None, progress: bool = True, retry_errors: bool = False,
            module: ModuleType | None = None, summarize: bool = True, stream: TextIO | None = None) -> list[dict]:
    """Run the study's missing points; returns all rows (old and new), one per run key.

    ``max_runs``: stop after this many new runs (the rest stay for a later
    call).  ``retry_errors``: rerun points whose row is an error.  A
    KeyboardInterrupt stops submitting, keeps every finished row, writes the
    table and summary, and is re-raised.  The study holds the folder's lock
    (``OutputLock``) from its start to its end: a second study on the same
    folder is an InputError at once."""
    check_executor(executor, scheduler, workers)
    check_grid(study)
    if max_runs is not None and (isinstance(max_runs, bool) or not isinstance(max_runs, int) or max_runs < 0):
        raise InputError(f"--max-runs {max_runs!r}: must be 0 or more")
    points = study.points()
    keys = [run_key(p) for p in points]
    if len(set(keys)) != len(keys):
        raise InputError(f"study {study.name}: two grid points have the same key")
    _make_folder(out_dir)
    with OutputLock(out_dir, stream):
        rows = _resume(out_dir, retry_errors, stream)
        todo = [(k, p) for k, p in zip(keys, points) if k not in rows]
        if max_runs is not None:
            todo = todo[:max_runs]
        prog = Progress(len(points), sum(k in rows for k in keys), stream) if progress else None
        if prog:
            prog.update(force=not todo)
        interrupted = _run(study, out_dir, todo, rows, prog, executor, scheduler, workers, module) if todo else None
        write_csv(out_dir, list(rows.values()), study.grid)
        if summarize:
            try:
                write_summary(study, list(rows.values()), out_dir)
            except InputError as exc:
                if interrupted is None:
                    raise
                warn(stream, str(exc))
    if interrupted is not None:
        raise interrupted
    return list(rows.values())


def _make_folder(out_dir):
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise InputError(f"--out {out_dir}: a file, not a folder; choose a folder for the results")
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out_dir}: cannot make the folder ({exc.strerror})") from None


def _resume(out_dir, retry_errors, stream):
    """The finished runs of an earlier study in ``out_dir``: run key -> its last row."""
    table, record = os.path.join(out_dir, "results.csv"), os.path.join(out_dir, "results.jsonl")
    if os.path.exists(table) and not os.path.exists(record):
        # the table is rewritten from results.jsonl: without it the rows in the table would be lost
        raise InputError(f"{table}: a results table without its run record "
                         f"results.jsonl; resuming would overwrite it: move it away or choose another --out")
    for name in REWRITTEN:  # temporary files a killed study left behind (the lock is ours: no writer is busy)
        for left in glob.glob(os.path.join(glob.escape(out_dir), f".{name}.*.tmp")):
            os.unlink(left)
    rows = {r["key"]: r for r in read_rows(out_dir, repair=True, stream=stream)}
    if retry_errors:
        rows = {k: r for k, r in rows.items() if not str(r.get("status", "")).startswith("error")}
    return rows


def _run(study, out_dir, todo, rows, prog, executor, scheduler, workers, module):
    """Run ``todo`` (key, point) pairs, appending each row to the record as its run
    finishes and setting ``rows[key]``; returns the KeyboardInterrupt that stopped it, or None."""
    ex, n_workers, owned = make_executor(executor, scheduler, workers, module)
    window = max(1, 2 * n_workers)
    runner, fn = execute_point, study.run
    if scheduler:  # a remote cluster: the run function travels by value
        runner, fn = execute_blob, by_value(study.run, module)
    pending, meta, it = set(), {}, iter(todo)

    def take(f):
        k, p = meta.pop(f)
        try:
            row = f.result()
        except Exception as exc:  # noqa: BLE001 - the executor lost the run
            row = {**{a: plain(v) for a, v in p.items()}, "key": k,
                   "status": f"error: {type(exc).__name__}: {exc}"[:500],
                   "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
        append_row(out_dir, row)
        rows[k] = row
        if prog:
            prog.update(row)

    interrupted, clean = None, False
    try:
        while True:
            while len(pending) < window and (nxt := next(it, None)) is not None:
                fut = ex.submit(runner, fn, nxt[1], nxt[0])
                meta[fut] = nxt
                pending.add(fut)
            if not pending:
                break
            finished, pending = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for f in [f for f in meta if f in finished]:  # in the order submitted
                take(f)
            write_csv(out_dir, list(rows.values()), study.grid)
        clean = True
    except KeyboardInterrupt as exc:
        interrupted = exc
        for f in list(pending):  # keep what finished meanwhile, cancel the rest
            if f.done() and not f.cancelled():
                take(f)
            else:
                f.cancel()
    finally:
        if owned:  # after an interruption or an error: end the running workers, do not wait
            try:
                ex.shutdown(wait=clean, cancel_futures=True)
            except TypeError:
                ex.shutdown(wait=clean)
        if prog and interrupted is not None:
            prog.stream.write("\ninterrupted: finished runs are kept; run the study again to resume\n")
    return interrupted


def restrict(study: Study, where: Iterable[str] | None) -> Study:
    """A copy of the study with axes restricted: ``where`` = ["seed=0,1", "case=cantilever"]."""
    import dataclasses

    grid = dict(study.grid)
    for w in where or ():
        if "=" not in w:
            raise InputError(f"--where {w!r}: expected AXIS=V1,V2,...")
        axis, vals = w.split("=", 1)
        if axis not in grid:
            raise InputError(f"--where {w!r}: the study has no axis {axis!r}; axes: {', '.join(grid)}")
        want = vals.split(",")
        if axis == "seed" and len(want) == 1 and ":" in want[0]:
            try:
                a, b = (int(x) for x in want[0].split(":"))
            except ValueError:
                raise InputError(f"--where {w!r}: a seed range is two whole numbers START:STOP, "
                                 f"e.g. seed=0:5") from None
            want = [str(i) for i in range(a, b)]
        kept = [v for v in grid[axis] if str(plain(v)) in want]
        if not kept:
            raise InputError(f"--where {w!r}: none of {vals} is a value of {axis!r}")
        grid[axis] = kept
    return dataclasses.replace(study, grid=grid)


