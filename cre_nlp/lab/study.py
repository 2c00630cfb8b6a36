"""Studies: a grid of independent, seeded runs, resumable, on any executor.

A study script (``cre-nlp study STUDY.py``) defines ``study = Study(...)``::

    from cre_nlp.lab.study import Study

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
"""
from __future__ import annotations

import concurrent.futures as cf
import csv
import errno
import glob
import importlib.util
import io
import itertools
import json
import math
import os
import signal
import socket
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field

try:
    import fcntl
except ImportError:  # not a POSIX system: the lock falls back to the owner's pid
    fcntl = None

from cre_nlp.errors import InputError, require

STANDARD = ("key", "status", "wall_seconds", "peak_rss_mb", "worker", "finished")
REWRITTEN = ("results.csv", "summary.md", "hit_rate_vs_noise.png", "time_vs_dofs.png")  # via _write_atomically
CONNECT_TIMEOUT = 10.0  # seconds to wait for a --scheduler to answer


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

    def points(self):
        axes = list(self.grid)
        pts = [dict(zip(axes, vals)) for vals in itertools.product(*(list(self.grid[a]) for a in axes))]
        return [p for p in pts if self.keep is None or self.keep(p)]


def run_key(point):
    """The run's identity: its axis values, as a stable string."""
    return json.dumps({k: _plain(v) for k, v in point.items()}, sort_keys=True)


def _plain(v):
    if hasattr(v, "item") and not isinstance(v, (list, tuple, dict, str)):
        v = v.item()
    if isinstance(v, tuple):
        return list(v)
    return v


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


def _error_text(exc):
    """``Type: message (file.py:line)``, the line where the exception was raised, on one line."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" ({os.path.basename(tb[-1].filename)}:{tb[-1].lineno})" if tb else ""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}{where}"


def execute_point(fn, point, key):
    """Run one point (on the worker); never raises an Exception: errors become rows."""
    t0 = time.perf_counter()
    row = {}
    with _PeakRSS() as mem:
        try:
            out = fn(**point)
            row.update(out or {})
            row.setdefault("status", "ok")
        except Exception as exc:  # noqa: BLE001 - a failed run is a result too
            row["status"] = f"error: {_error_text(exc)}"[:500]
    row.update({k: _plain(v) for k, v in point.items()})
    row.update({"key": key, "wall_seconds": time.perf_counter() - t0, "peak_rss_mb": mem.peak,
                "worker": f"{socket.gethostname()}:{os.getpid()}:{threading.get_ident() % 10000}",
                "finished": time.strftime("%Y-%m-%dT%H:%M:%S")})
    return {k: _plain(v) for k, v in row.items()}


def execute_blob(blob, point, key):
    """``execute_point`` for a run function shipped by value (cloudpickle) to a remote worker."""
    import cloudpickle

    return execute_point(cloudpickle.loads(blob), point, key)


def _by_value(fn, module=None):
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


# ---------------------------------------------------------------- storage
class _BadRow(ValueError):
    """A line of ``results.jsonl`` that is not a run's row."""


class _NotJSON(_BadRow):
    """A line that does not parse: on the last line without its newline, what a killed append leaves."""


_JSON_KINDS = {list: "an array", str: "a string", int: "a number", float: "a number", bool: "a boolean",
               type(None): "null"}


def _row_of(raw):
    """The row on one line of ``results.jsonl`` (None for a blank line); ValueError says what is wrong."""
    text = raw.strip()
    if not text:
        return None
    try:
        row = json.loads(text.decode("utf-8"))
    except UnicodeDecodeError:
        raise _NotJSON("not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise _NotJSON(f"not valid JSON ({exc.msg} at column {exc.colno})") from None
    if not isinstance(row, dict):
        raise _BadRow(f"{_JSON_KINDS.get(type(row), 'a JSON value')}, not a run's row (a JSON object)")
    if not isinstance(row.get("key"), str):
        raise _BadRow('a JSON object without the run key "key"')
    return row


def read_rows(out_dir, repair=False, stream=None):
    """The rows of ``OUT/results.jsonl``, in file order.

    A last line without its newline that is not JSON is what a study killed
    while appending leaves: it is skipped; with ``repair`` (a study holding the
    folder's lock) it is cut off, with a one-line warning, so that the next row
    starts on a line of its own, and its run is recomputed.  Any other line that
    is not a JSON object with the run's ``key`` is an InputError naming the
    file and the line."""
    path = os.path.join(out_dir, "results.jsonl")
    if not os.path.exists(path):
        return []
    rows, good, torn, n = [], 0, None, 0
    with open(path, "rb") as fh:
        for n, raw in enumerate(fh, 1):
            try:
                row = _row_of(raw)
            except _NotJSON as exc:
                if raw.endswith(b"\n"):
                    raise InputError(f"{path}: line {n} is {exc}; repair or remove that line, "
                                     f"or choose another --out") from None
                torn = n
                break
            except _BadRow as exc:
                raise InputError(f"{path}: line {n} is {exc}; repair or remove that line, "
                                 f"or choose another --out") from None
            if row is not None:
                rows.append(row)
            good += len(raw)
    if repair:
        _repair_end(path, good, torn, complete=n == 0 or raw.endswith(b"\n"), stream=stream)
    return rows


def _repair_end(path, good, torn, complete, stream=None):
    """Make ``results.jsonl`` end with a whole line before rows are appended."""
    if torn is not None:
        _warn(stream, f"{path}: line {torn} is incomplete (a run interrupted while writing); "
                      f"it will be recomputed")
        os.truncate(path, good)
    elif not complete:  # a whole row, only its newline missing: keep the row
        fd = os.open(path, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, b"\n")
            os.fsync(fd)
        finally:
            os.close(fd)


def _warn(stream, message):
    out = sys.stderr if stream is None else stream
    try:
        out.write(f"warning: {message}\n")
        out.flush()
    except (OSError, ValueError):
        pass


def last_per_key(rows):
    """One row per run key, the last one written (a key appended twice counts once)."""
    by_key = {}
    for r in rows:
        by_key[r.get("key")] = r
    return list(by_key.values())


def _append(out_dir, row):
    """One row as one line, written whole by one write on a file opened O_APPEND, then fsynced:
    an interrupted append can only leave a torn last line, which ``read_rows`` repairs."""
    line = (json.dumps(row, default=str) + "\n").encode("utf-8")
    fd = os.open(os.path.join(out_dir, "results.jsonl"), os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        done = os.write(fd, line)
        while done < len(line):  # a short write (a full disk, a signal): finish the line
            done += os.write(fd, line[done:])
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomically(path, write, binary=False):
    """Write ``path`` whole or not at all (``outputs.atomic_write``: a temporary file of a
    unique name in its folder, then ``os.replace``): a reader sees the old file or the new
    one, and two writers never share a temporary file.  ``write(fh)`` writes the content,
    to a text file (UTF-8, newlines as written) unless ``binary``."""
    from cre_nlp.io.outputs import atomic_write

    def text(fh):
        wrapper = io.TextIOWrapper(fh, encoding="utf-8", newline="")
        write(wrapper)
        wrapper.flush()
        wrapper.detach()

    return atomic_write(path, write if binary else text, os.path.basename(path))


def write_csv(out_dir, rows, axes=()):
    """The tidy table: one row per run, axes first, then metrics, then the runner's columns."""
    rows = last_per_key(rows)
    cols = list(axes)
    for r in rows:
        for k in r:
            if k not in cols and k not in STANDARD:
                cols.append(k)
    cols += [k for k in STANDARD if k != "key"] + ["key"]

    def write(fh):
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in r.items()})

    return _write_atomically(os.path.join(out_dir, "results.csv"), write)


# ---------------------------------------------------------------- the folder's lock
_HELD_LOCKS = set()  # descriptors of the locks this process holds (forked workers close them)


def _alive(pid):
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class OutputLock:
    """The exclusive lock of a results folder, held while a study writes there.

    ``OUT/.lock`` names its owner (pid, host) and is ``flock``-ed; the kernel
    drops a flock when its process dies, even by ``kill -9``, so a lock file
    whose flock can be taken was left by a dead study: it is taken over, with a
    one-line warning.  A second study on the folder is an InputError at once.
    (Where flock is not available the owner's pid decides: alive on this host
    means taken.)"""

    def __init__(self, out_dir, stream=None):
        self.out_dir, self.path, self.stream, self.fd = out_dir, os.path.join(out_dir, ".lock"), stream, None

    def __enter__(self):
        while True:  # again if the file was removed or replaced between open and flock
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                self._take(fd)
                current = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                current = False
            except BaseException:
                os.close(fd)
                raise
            if current:
                break
            os.close(fd)
        previous = _lock_owner(fd)
        if previous:
            _warn(self.stream, f"{self.path}: left by a study ({_who(previous)}) that is no longer running; "
                               f"taken over")
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me) + "\n").encode("utf-8"), 0)
        self.fd = fd
        _HELD_LOCKS.add(fd)
        return self

    def __exit__(self, *exc):
        fd, self.fd = self.fd, None
        _HELD_LOCKS.discard(fd)
        try:
            if os.path.samestat(os.fstat(fd), os.stat(self.path)):
                os.unlink(self.path)  # while still flock-ed: an opener waiting on this file sees it is gone
        except FileNotFoundError:
            pass
        finally:
            os.close(fd)

    def _take(self, fd):
        """flock ``fd``, or InputError naming the study that holds the folder."""
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return
            except BlockingIOError:
                self._refuse(_lock_owner(fd))
            except OSError as exc:
                if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                    raise
        owner = _lock_owner(fd)  # no flock on this file system: the owner's pid decides
        if owner and owner.get("host") == socket.gethostname() and _alive(owner.get("pid")):
            self._refuse(owner)

    def _refuse(self, owner):
        raise InputError(f"{self.out_dir}: another study ({_who(owner)}) is writing here; "
                         f"wait for it or choose another --out")


def _lock_owner(fd):
    """The owner a lock file names: a dict, None for an empty file."""
    try:
        owner = json.loads(os.pread(fd, 4096, 0).decode("utf-8") or "null")
    except (ValueError, OSError):
        return {"pid": "unknown"}
    return owner if isinstance(owner, dict) or owner is None else {"pid": "unknown"}


def _who(owner):
    owner = owner or {}
    pid, host = owner.get("pid", "unknown"), owner.get("host")
    return f"pid {pid}" + (f" on {host}" if host and host != socket.gethostname() else "")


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
    for fd in list(_HELD_LOCKS):  # the folder's lock stays with the study process alone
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


def _check_executor(executor, scheduler, workers):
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


def make_executor(executor=None, scheduler=None, workers=1, module=None):
    """(executor, n_workers, owned).  ``executor``: None/"dask" (local in-process
    Dask cluster, or ``scheduler``'s), "process", "thread", "serial", or an
    Executor object (not shut down here)."""
    _check_executor(executor, scheduler, workers)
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


# ---------------------------------------------------------------- the loop
def _fmt(sec):
    if not math.isfinite(sec):
        return "?"
    sec = round(sec)
    h, rem = divmod(sec, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"


class Progress:
    def __init__(self, total, already, stream=None, every=0.5):
        self.total, self.already, self.done, self.errors = total, already, 0, 0
        self.t0 = time.perf_counter()
        self.stream = sys.stderr if stream is None else stream
        self.every, self._last = every, 0.0

    def line(self):
        n = self.already + self.done
        el = time.perf_counter() - self.t0
        left = self.total - n
        eta = el / self.done * left if self.done else float("nan")
        width = 24
        fill = int(width * n / max(self.total, 1))
        return (f"[{'#' * fill}{'.' * (width - fill)}] {n}/{self.total} runs"
                + (f" ({self.already} from before)" if self.already else "")
                + (f", {self.errors} errors" if self.errors else "")
                + f", elapsed {_fmt(el)}, ETA {_fmt(eta) if left else '0s'}")

    def update(self, row=None, force=False):
        if row is not None:
            self.done += 1
            self.errors += str(row.get("status", "")).startswith("error")
        now = time.perf_counter()
        if force or now - self._last >= self.every or self.already + self.done == self.total:
            self._last = now
            end = "\n" if self.already + self.done == self.total or force else ""
            try:
                self.stream.write("\r" + self.line() + end)
                self.stream.flush()
            except (OSError, ValueError):
                pass


def execute(study, out_dir, executor=None, scheduler=None, workers=1, max_runs=None, progress=True,
            retry_errors=False, module=None, summarize=True, stream=None):
    """Run the study's missing points; returns all rows (old and new), one per run key.

    ``max_runs``: stop after this many new runs (the rest stay for a later
    call).  ``retry_errors``: rerun points whose row is an error.  A
    KeyboardInterrupt stops submitting, keeps every finished row, writes the
    table and summary, and is re-raised.  The study holds the folder's lock
    (``OutputLock``) from its start to its end: a second study on the same
    folder is an InputError at once."""
    _check_executor(executor, scheduler, workers)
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
                _warn(stream, str(exc))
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
        runner, fn = execute_blob, _by_value(study.run, module)
    pending, meta, it = set(), {}, iter(todo)

    def take(f):
        k, p = meta.pop(f)
        try:
            row = f.result()
        except Exception as exc:  # noqa: BLE001 - the executor lost the run
            row = {**{a: _plain(v) for a, v in p.items()}, "key": k,
                   "status": f"error: {type(exc).__name__}: {exc}"[:500],
                   "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
        _append(out_dir, row)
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


# ---------------------------------------------------------------- summary
def _num(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x


def _median(vals):
    xs = sorted(x for x in map(_num, vals) if math.isfinite(x))
    if not xs:
        return float("nan")
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def _cell(x, digits=3):
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, (int,)) and not isinstance(x, bool):
        return str(x)
    if abs(x) >= 1e4 or (abs(x) < 1e-3 and x != 0):
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


METRICS = [("hit", "hit rate", "mean"), ("hit_fraction", "hit fraction (mean)", "mean"),
           ("param_error", "param. error (median)", "median"),
           ("freq_error_pct", "freq. error % (median)", "median"),
           ("heldout_error_pct", "held-out freq. error % (median)", "median"),
           ("wall_seconds", "wall s (median)", "median"), ("iterations", "iterations (median)", "median"),
           ("peak_rss_mb", "peak MB (max)", "max")]


def group_table(rows, by, metrics=METRICS):
    """Markdown table of the metrics per group of ``by`` axes."""
    groups = {}
    for r in rows:
        groups.setdefault(tuple(_plain(r.get(a)) if not isinstance(r.get(a), list) else json.dumps(r.get(a))
                                for a in by), []).append(r)
    present = [(k, lab, how) for k, lab, how in metrics if any(k in r for r in rows)]
    head = "| " + " | ".join(list(by) + ["runs", "errors"] + [lab for _, lab, _ in present]) + " |"
    lines = [head, "|" + "---|" * (len(by) + 2 + len(present))]
    for g, rs in groups.items():
        vals = []
        for k, _, how in present:
            xs = [r.get(k) for r in rs if k in r and r.get(k) not in (None, "")]
            if how == "mean":
                nums = [float(bool(x) if isinstance(x, bool) else _num(x)) for x in xs]
                nums = [x for x in nums if math.isfinite(x)]
                vals.append(sum(nums) / len(nums) if nums else float("nan"))
            elif how == "max":
                nums = [x for x in map(_num, xs) if math.isfinite(x)]
                vals.append(max(nums) if nums else float("nan"))
            else:
                vals.append(_median(xs))
        n_err = sum(str(r.get("status", "")).startswith("error") for r in rs)
        lines.append("| " + " | ".join([str(x) for x in g] + [str(len(rs)), str(n_err)] + [_cell(v) for v in vals]) + " |")
    return "\n".join(lines)


def plot_hit_rate(rows, path, x="noise", series="formulation", panel="case", y="hit"):
    """Hit rate vs noise per formulation (one panel per case).  Returns the path or None."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in rows if y in r and x in r]
    if not rows:
        return None
    panels = sorted({str(r.get(panel, "")) for r in rows})  # an axis the grid lacks: one panel
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 3.4), squeeze=False)
    names = sorted({str(r.get(series, "")) for r in rows})
    span = (max(_num(r[x]) for r in rows) - min(_num(r[x]) for r in rows)) or 1.0
    styles = ["-", "--", "-.", ":"]
    for ax, pn in zip(axes[0], panels):
        for k, s in enumerate(names):
            pts = {}
            for r in rows:
                if str(r.get(panel, "")) == pn and str(r.get(series, "")) == s:
                    pts.setdefault(_num(r[x]), []).append(float(bool(r[y])) if isinstance(r[y], bool) else _num(r[y]))
            xs = sorted(pts)
            dx = 0.012 * span * (k - (len(names) - 1) / 2)  # a small offset: coinciding series stay visible
            ax.plot([v + dx for v in xs], [sum(pts[v]) / len(pts[v]) for v in xs], marker="o", ms=4,
                    ls=styles[k % len(styles)], label=s or y)
        ax.set_title(pn)
        ax.set_xlabel(x)
        ax.set_ylabel(f"{y} rate")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    try:
        _write_atomically(path, lambda fh: fig.savefig(fh, format="png", dpi=110), binary=True)
    finally:
        plt.close(fig)
    return path


def plot_time_vs_dofs(rows, path, x="dofs", y="wall_seconds", series="formulation", ref="eigsh_seconds"):
    """Time vs DOF per formulation, log-log, with the eigsh reference line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in rows if x in r and math.isfinite(_num(r.get(y))) and math.isfinite(_num(r.get(x)))
            and not str(r.get("status", "")).startswith(("error", "skipped"))]
    if not rows:
        return None
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for s in sorted({str(r.get(series, "")) for r in rows}):  # an axis the grid lacks: one series
        pts = {}
        for r in rows:
            if str(r.get(series, "")) == s:
                pts.setdefault(_num(r[x]), []).append(_num(r[y]))
        xs = sorted(pts)
        ax.loglog(xs, [_median(pts[v]) for v in xs], marker="o", label=s or y)
    refs = {}
    for r in rows:
        if math.isfinite(_num(r.get(ref))):
            refs.setdefault(_num(r[x]), []).append(_num(r[ref]))
    if refs:
        xs = sorted(refs)
        ax.loglog(xs, [_median(refs[v]) for v in xs], "k--", label="eigsh (10 modes)")
    ax.set_xlabel("DOFs")
    ax.set_ylabel("seconds")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    try:
        _write_atomically(path, lambda fh: fig.savefig(fh, format="png", dpi=110), binary=True)
    finally:
        plt.close(fig)
    return path


def write_summary(study, rows, out_dir):
    """``summary.md``: what ran, a table per group, the plots, and the study's own part.
    Rows are counted once per run key (the last row of a key is the one shown).  If
    the study's own ``summary`` fails, the file is written without that part and an
    InputError names the failure."""
    rows = last_per_key(rows)
    axes = list(study.grid)
    by = [a for a in axes if a not in ("seed",)]
    keys = {run_key(p) for p in study.points()}
    n_in = sum(r.get("key") in keys for r in rows)
    other = len(rows) - n_in
    parts = [f"# Study `{study.name}`", "", study.description.strip(), "",
             f"{n_in} of {len(keys)} runs of this grid finished"
             + (f", plus {other} rows from other restrictions of the grid" if other else "")
             + f" ({sum(str(r.get('status', '')).startswith('error') for r in rows)} errors). "
             f"Table: `results.csv` (one row per run).", ""]
    failure = None
    if rows:
        parts += ["## Per group (medians over seeds)", "", group_table(rows, by), ""] + _plots(rows, axes, out_dir)
        if study.summary is not None:
            try:
                parts += [study.summary(rows, out_dir) or "", ""]
            except Exception as exc:  # noqa: BLE001 - the standard part is still written
                failure = f"study {study.name}: its summary(rows, out_dir) failed: {_error_text(exc)}"
                if isinstance(exc, KeyError) and exc.args and exc.args[0] not in axes:
                    failure += f"; {exc.args[0]!r} is not an axis of the grid (axes: {', '.join(axes)})"
                parts += [f"(The study's own summary failed: {failure}.)", ""]
    path = _write_atomically(os.path.join(out_dir, "summary.md"),
                             lambda fh: fh.write("\n".join(parts).rstrip() + "\n"))
    if failure is not None:
        raise InputError(f"{failure}; {path} has the standard part only")
    return path


def _plots(rows, axes, out_dir):
    """The standard plots the grid's axes call for, as Markdown lines."""
    parts = []
    try:
        if ("noise" in axes and any("hit" in r for r in rows)
                and plot_hit_rate(rows, os.path.join(out_dir, "hit_rate_vs_noise.png"))):
            parts += ["![hit rate vs noise](hit_rate_vs_noise.png)", ""]
        if "dofs" in axes:
            x = "n_dofs" if any("n_dofs" in r for r in rows) else "dofs"
            y = "stage_seconds" if any("stage_seconds" in r for r in rows) else "wall_seconds"
            if plot_time_vs_dofs(rows, os.path.join(out_dir, "time_vs_dofs.png"), x=x, y=y):
                parts += ["![time vs DOFs](time_vs_dofs.png)", ""]
    except ImportError:
        parts += ["(plots need matplotlib)", ""]
    return parts


# ---------------------------------------------------------------- loading
def load_study(path):
    """Import a study script; it must define ``study`` (a Study)."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: study script not found")
    name = "cre_study_" + os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise InputError(f"{path}: not a Python script")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # workers (threads, forked processes) find its functions by name
    try:
        spec.loader.exec_module(module)
    except SyntaxError as exc:
        raise InputError(f"{path}: line {exc.lineno}: syntax error: {exc.msg}") from None
    st = getattr(module, "study", None)
    if not isinstance(st, Study):
        raise InputError(f"{path}: a study script must define study = Study(...)")
    return module, st


def restrict(study, where):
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
        kept = [v for v in grid[axis] if str(_plain(v)) in want]
        if not kept:
            raise InputError(f"--where {w!r}: none of {vals} is a value of {axis!r}")
        grid[axis] = kept
    return dataclasses.replace(study, grid=grid)


# ---------------------------------------------------------------- command line
def add_arguments(p):
    p.add_argument("study", help="study script defining study = Study(...)")
    p.add_argument("--out", metavar="DIR", help="results folder (default: study-results/NAME)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="send the runs to this Dask scheduler "
                   "(default: a local in-process Dask cluster)")
    p.add_argument("--executor", choices=("dask", "process", "thread", "serial"), default="dask",
                   help="how runs execute locally (process: a fresh process per run, exact per-run memory)")
    p.add_argument("--workers", type=int, default=1, help="runs at a time locally (default 1)")
    p.add_argument("--where", action="append", metavar="AXIS=V1,V2",
                   help="restrict an axis of the grid (repeatable; seed=0:5 for a range)")
    p.add_argument("--max-runs", type=int, default=None, help="stop after this many new runs")
    p.add_argument("--retry-errors", action="store_true", help="rerun the runs that ended in an error")
    p.add_argument("--quiet", action="store_true", help="no progress line")


def _terminate(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def main_from_args(args):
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
