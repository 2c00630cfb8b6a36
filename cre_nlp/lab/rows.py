"""The rows of a study: one run's row, the run record ``OUT/results.jsonl``
(appended whole, fsynced, a torn last line repaired) and the tidy table
``OUT/results.csv`` (rewritten whole or not at all)."""
from __future__ import annotations

import csv
import io
import json
import os
import sys
import traceback
from collections.abc import Callable, Iterable
from typing import IO, Any, TextIO

from cre_nlp.errors import InputError

STANDARD = ("key", "status", "wall_seconds", "peak_rss_mb", "worker", "finished")
REWRITTEN = ("results.csv", "summary.md", "hit_rate_vs_noise.png", "time_vs_dofs.png")  # via write_atomically


def run_key(point: dict) -> str:
    """The run's identity: its axis values, as a stable string."""
    return json.dumps({k: plain(v) for k, v in point.items()}, sort_keys=True)


def plain(v: Any) -> Any:
    """A value as JSON writes it: a numpy scalar as a Python number, a tuple as a list."""
    if hasattr(v, "item") and not isinstance(v, (list, tuple, dict, str)):
        v = v.item()
    if isinstance(v, tuple):
        return list(v)
    return v


def error_text(exc: BaseException) -> str:
    """``Type: message (file.py:line)``, the line where the exception was raised, on one line."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" ({os.path.basename(tb[-1].filename)}:{tb[-1].lineno})" if tb else ""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}{where}"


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


def read_rows(out_dir: str, repair: bool = False, stream: TextIO | None = None) -> list[dict]:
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
        warn(stream, f"{path}: line {torn} is incomplete (a run interrupted while writing); "
                      f"it will be recomputed")
        os.truncate(path, good)
    elif not complete:  # a whole row, only its newline missing: keep the row
        fd = os.open(path, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, b"\n")
            os.fsync(fd)
        finally:
            os.close(fd)


def warn(stream: TextIO | None, message: str) -> None:
    """``warning: MESSAGE`` on ``stream`` (default stderr); a closed stream is no error."""
    out = sys.stderr if stream is None else stream
    try:
        out.write(f"warning: {message}\n")
        out.flush()
    except (OSError, ValueError):
        pass


def last_per_key(rows: list[dict]) -> list[dict]:
    """One row per run key, the last one written (a key appended twice counts once)."""
    by_key = {}
    for r in rows:
        by_key[r.get("key")] = r
    return list(by_key.values())


def append_row(out_dir: str, row: dict) -> None:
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


def write_atomically(path: str, write: Callable[[IO], object], binary: bool = False) -> str:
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


def write_csv(out_dir: str, rows: list[dict], axes: Iterable[str] = ()) -> str:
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

    return write_atomically(os.path.join(out_dir, "results.csv"), write)

