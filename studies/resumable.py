"""Resumable study runs: one CSV row per run, appended as runs finish.

``run(jobs, one, path, fields, key_fields, workers, extra=())`` calls
``one(*job, *extra)`` for every job whose key (the first ``len(key_fields)``
items of the job, as text) is not already a row of ``path``, on ``workers``
processes, and appends the rows it returns.  A stopped study is resumed by
running it again.  A run that raises is named on stderr and not written (the
others go on); ``run`` returns the failed jobs.
"""
from __future__ import annotations

import csv
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed


def done(path, key_fields):
    """The keys (tuples of text) of the rows already in ``path``."""
    if not os.path.exists(path):
        return set()
    with open(path, newline="") as fh:
        return {tuple(str(r[k]) for k in key_fields) for r in csv.DictReader(fh)}


def run(jobs, one, path, fields, key_fields, workers, extra=()):
    """Run the jobs not yet in ``path`` (see the module's docstring); progress on stderr."""
    have = done(path, key_fields)
    todo = [j for j in jobs if tuple(str(x) for x in j[: len(key_fields)]) not in have]
    print(f"{len(jobs)} runs, {len(jobs) - len(todo)} already in {path}, {len(todo)} to go", file=sys.stderr)
    new = not os.path.exists(path)
    t0 = time.perf_counter()
    failed = []
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        if new:
            w.writeheader()
        with ProcessPoolExecutor(max_workers=workers) as ex:
            futs = {ex.submit(one, *j, *extra): j for j in todo}
            for k, f in enumerate(as_completed(futs), 1):
                try:
                    row = f.result()
                except Exception as exc:  # noqa: BLE001 -- one failed run is reported and left for a rerun
                    failed.append(futs[f])
                    print(f"\nrun {futs[f][: len(key_fields)]} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
                    continue
                w.writerow(row)
                fh.flush()
                el = time.perf_counter() - t0
                print(f"\r{k}/{len(todo)} runs, {el:.0f} s, ETA {el / k * (len(todo) - k):.0f} s", end="",
                      file=sys.stderr, flush=True)
    print(file=sys.stderr)
    if failed:
        print(f"{len(failed)} of {len(todo)} runs failed (not written; a rerun retries them)", file=sys.stderr)
    return failed
