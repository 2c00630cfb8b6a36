"""Independent work on the cores this process may use: ``map_draws``.

Every Monte Carlo loop of the package (noise draws, resampling, the parallel
candidate scoring) maps a function over independent items with ``map_draws``;
``workers()`` says how many run at once ($CRE_NLP_WORKERS, else the cores).
"""
from __future__ import annotations

import multiprocessing
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

from threadpoolctl import threadpool_limits

from cre_nlp.errors import InputError

#: environment variable: how many draws run at once (default: the cores this process may use)
WORKERS_VARIABLE = "CRE_NLP_WORKERS"


def workers():
    """How many noise draws run at once: $CRE_NLP_WORKERS, else the cores this process may use."""
    text = os.environ.get(WORKERS_VARIABLE, "").strip()
    if text:
        try:
            n = int(text)
        except ValueError:
            n = 0
        if n < 1:
            raise InputError(f"${WORKERS_VARIABLE} must be a whole number >= 1, got {text!r}")
        return n
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


#: the work of the forked draw processes: (function, draws), set just before the fork
_JOB = None


def _run_draw(k):
    fn, draws = _JOB
    return fn(draws[k])


def map_draws(fn, draws, meanwhile=None):
    """``[fn(d) for d in draws]``, on up to ``workers()`` cores at once.

    The draws are independent.  On Linux, from a process with no other
    thread running, they run in forked processes (which inherit the model:
    nothing is pickled but the results); otherwise in threads, which overlap
    only where LAPACK and BLAS release the GIL (measured on the footbridge's
    8 draws, 2 cores: 44 s in one thread, 29 s in two threads, see
    studies/results/README.md).  BLAS runs one thread per draw.  The results
    are in the order of ``draws``, the same as in one thread.  ``meanwhile``:
    optional work this process does while the forked draws run (work that
    would be done later anyway, e.g. building the first correction's NLP);
    skipped when the draws do not run in other processes."""
    global _JOB
    draws = list(draws)
    n = min(workers(), len(draws))
    if n > 1 and sys.platform.startswith("linux") and threading.active_count() == 1:
        with threadpool_limits(limits=1, user_api="blas"):
            _JOB = (fn, draws)
            try:
                with multiprocessing.get_context("fork").Pool(n) as pool:
                    pending = pool.map_async(_run_draw, range(len(draws)), chunksize=1)
                    if meanwhile is not None:
                        meanwhile()
                    return pending.get()
            finally:
                _JOB = None
    if n <= 1:
        return [fn(d) for d in draws]
    with threadpool_limits(limits=1, user_api="blas"), ThreadPoolExecutor(max_workers=n) as pool:
        return list(pool.map(fn, draws))
