"""Where the runs of a study execute: one run on a worker (``execute_point``, its
peak memory sampled), and the executors (serial, threads, a fresh forked process
per run, a local or remote Dask cluster) that ``make_executor`` chooses."""
from __future__ import annotations

import concurrent.futures as cf
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from types import ModuleType

from cre_nlp.errors import InputError, require
from cre_nlp.lab.lock import HELD_LOCKS
from cre_nlp.lab.rows import error_text, plain

CONNECT_TIMEOUT = 10.0  # seconds to wait for a --scheduler to answer


# ---------------------------------------------------------------- one run
class _PeakRSS:
    """Samples this process' resident memory in a thread while a run runs."""

    def __init__(self, every=0.02):
        self.every, self.peak, self._stop = every, 0.0, threading.Event()
        self._page = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096

    def _rss(self):
        try:
            with open("/proc/self/statm") as fh:
                return int(fh.read().split()[1]) * self._page / 2**20
        except OSError:
            import resource

            return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    def _loop(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, self._rss())
            self._stop.wait(self.every)

    def __enter__(self):
        self.peak = self._rss()
        self._t = threading.Thread(target=self._loop, daemon=True)
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, self._rss())


def execute_point(fn: Callable[..., dict | None], point: dict, key: str) -> dict:
    """Run one point (on the worker); never raises an Exception: errors become rows."""
    t0 = time.perf_counter()
    row = {}
    with _PeakRSS() as mem:
        try:
            out = fn(**point)
            row.update(out or {})
            row.setdefault("status", "ok")
        except Exception as exc:  # noqa: BLE001 - a failed run is a result too
            row["status"] = f"error: {error_text(exc)}"[:500]
    row.update({k: plain(v) for k, v in point.items()})
    row.update({"key": key, "wall_seconds": time.perf_counter() - t0, "peak_rss_mb": mem.peak,
                "worker": f"{socket.gethostname()}:{os.getpid()}:{threading.get_ident() % 10000}",
                "finished": time.strftime("%Y-%m-%dT%H:%M:%S")})
    return {k: plain(v) for k, v in row.items()}


def execute_blob(blob: bytes, point: dict, key: str) -> dict:
    """``execute_point`` for a run function shipped by value (cloudpickle) to a remote worker."""
    import cloudpickle

    return execute_point(cloudpickle.loads(blob), point, key)


def by_value(fn: Callable, module: ModuleType | None = None) -> bytes:
    """The run function as cloudpickle bytes, its study module pickled by value
    (a study script is not importable on a remote cluster's workers)."""
    import inspect

    import cloudpickle

    mod = module or inspect.getmodule(fn)
    if mod is not None and mod.__name__ in sys.modules and mod.__name__ != "__main__":
        try:
            cloudpickle.register_pickle_by_value(mod)
        except ValueError:
            pass
    return cloudpickle.dumps(fn)


# ---------------------------------------------------------------- executors
class SerialExecutor(cf.Executor):
    """Runs each submission at once in the calling thread (KeyboardInterrupt propagates)."""

    def submit(self, fn, /, *args, **kwargs):
        f = cf.Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001
            f.set_exception(exc)
        return f


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_parent(parent):
    """In a forked worker: end when the study process ends, even by ``kill -9``.
    Linux: the kernel sends SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``);
    elsewhere a thread watches the parent's pid."""
    armed = False
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            armed = ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)
    if not armed:
        def watch():
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()


def _child(conn, parent, fn, args, kwargs):
    _die_with_parent(parent)
    for fd in list(HELD_LOCKS):  # the folder's lock stays with the study process alone
        try:
            os.close(fd)
        except OSError:
            pass
    try:
        conn.send(("ok", fn(*args, **kwargs)))
    except BaseException as exc:  # noqa: BLE001
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


class ForkExecutor(cf.Executor):
    """A fresh forked process per submission, at most ``workers`` at a time: the
    run's peak memory is its own (functions need not be importable by name).
    A worker dies with the study process, even when that is killed by ``kill -9``."""

    def __init__(self, workers=1):
        import multiprocessing as mp

        _check_workers(workers)

        self._ctx = mp.get_context("fork")
        self._slots = threading.Semaphore(workers)
        self._procs = set()
        self._lock = threading.Lock()

    def submit(self, fn, /, *args, **kwargs):
        fut = cf.Future()

        def go():
            with self._slots:
                if fut.cancelled():
                    return
                fut.set_running_or_notify_cancel()
                recv, send = self._ctx.Pipe(duplex=False)
                proc = self._ctx.Process(target=_child, args=(send, os.getpid(), fn, args, kwargs), daemon=True)
                with self._lock:
                    self._procs.add(proc)
                proc.start()  # this thread outlives the child: PR_SET_PDEATHSIG fires when the forking thread ends
                send.close()
                try:
                    kind, val = recv.recv()
                except EOFError:
                    kind, val = "error", f"worker process died (exit code {proc.exitcode})"
                proc.join()
                with self._lock:
                    self._procs.discard(proc)
                if kind == "ok":
                    fut.set_result(val)
                else:
                    fut.set_exception(RuntimeError(val))

        threading.Thread(target=go, daemon=True).start()
        return fut

    def shutdown(self, wait=True, cancel_futures=False):
        if not wait:
            with self._lock:
                for p in list(self._procs):
                    p.terminate()


class _DaskExecutor:
    """A Dask client's concurrent.futures executor, closing the client it started."""

    def __init__(self, client, own):
        self.client, self.own = client, own
        self.executor = client.get_executor()
        self.workers = max(1, sum(client.nthreads().values()))

    def submit(self, fn, *args, **kwargs):
        return self.executor.submit(fn, *args, **kwargs)

    def shutdown(self, wait=True, cancel_futures=False):
        try:
            self.executor.shutdown(wait=wait)
        finally:
            if self.own:
                self.client.close()
                if getattr(self, "cluster", None) is not None:
                    self.cluster.close()


def _check_workers(workers):
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"--workers {workers!r}: the number of runs at a time must be 1 or more")


def check_executor(executor: str | cf.Executor | None, scheduler: str | None, workers: int) -> None:
    """InputError for settings no executor can run with, before anything starts."""
    _check_workers(workers)
    if executor is not None and not isinstance(executor, str):
        return
    kind = executor or "dask"
    if kind not in ("dask", "process", "thread", "serial"):
        raise InputError(f"unknown executor {kind!r}: use dask, process, thread or serial")
    if scheduler is not None and kind != "dask":
        raise InputError(f"--scheduler needs the dask executor, not {kind!r}")


def _connect(client_class, scheduler, timeout=None):
    """A Dask client of the scheduler at ``scheduler``; InputError naming it if none answers."""
    timeout = CONNECT_TIMEOUT if timeout is None else timeout
    try:
        return client_class(scheduler, timeout=timeout)
    except ValueError as exc:
        raise InputError(f"--scheduler {scheduler}: not a scheduler address ({' '.join(str(exc).split())})") from None
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler {scheduler}: no Dask scheduler answered within {timeout:g} s "
                         f"({' '.join(str(exc).split()) or type(exc).__name__})") from None


def make_executor(executor: str | cf.Executor | None = None, scheduler: str | None = None, workers: int = 1,
                  module: ModuleType | None = None) -> tuple:
    """(executor, n_workers, owned).  ``executor``: None/"dask" (local in-process
    Dask cluster, or ``scheduler``'s), "process", "thread", "serial", or an
    Executor object (not shut down here)."""
    check_executor(executor, scheduler, workers)
    if executor is not None and not isinstance(executor, str):
        return executor, workers, False
    kind = executor or "dask"
    if kind == "serial":
        return SerialExecutor(), 1, True
    if kind == "thread":
        return cf.ThreadPoolExecutor(max_workers=workers), workers, True
    if kind == "process":
        return ForkExecutor(workers), workers, True
    distributed = require("distributed", "study", "the dask executor")
    Client, LocalCluster = distributed.Client, distributed.LocalCluster
    if scheduler:
        ex = _DaskExecutor(_connect(Client, scheduler), own=True)
        return ex, ex.workers, True
    cluster = LocalCluster(n_workers=1, threads_per_worker=workers, processes=False,
                           dashboard_address="127.0.0.1:0", worker_dashboard_address="127.0.0.1:0")
    client = Client(cluster)
    ex = _DaskExecutor(client, own=True)
    ex.cluster = cluster
    return ex, workers, True


