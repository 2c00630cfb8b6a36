"""Record files: time series (or FRFs) per channel, read and written as UFF 58, CSV or NumPy files.

The identification (``cre_nlp.identify.ssi``) works on a ``Records`` object
(``cre_nlp.identify.records``); the sensors file (``cre_nlp.io.sensors``) says
which model node and DOF each channel measures.

Record files (``read_records``), by extension:

* ``.uff`` / ``.unv``: universal files, one dataset 58 per channel (time responses or
  FRFs), read with ``pyuff`` (the extra ``[uff]``): see ``cre_nlp.io.record_uff``.
* ``.csv`` / ``.txt``: one column per channel, delimited by commas,
  semicolons (then decimal commas are read too) or blanks; ``#`` lines are
  comments.  A first row that is not all numbers names the channels (else
  they are ``"1"``, ``"2"``, ...); a column named ``t``, ``time`` or
  ``time_s`` (any case; also ``t_s``, ``time(s)``, ``time[s]``) is the time
  axis, s: it must be uniform to ``TIME_STEP_RTOL`` of its step.
* ``.npy``: one 2-D array (n_samples, n_channels), channels ``"1"``, ``"2"``, ...
* ``.npz``: an array ``data`` (2-D as above) with optional ``fs`` (Hz, a
  scalar), ``t`` (time axis, s), ``t0`` (time of the first sample, s) and
  ``channels`` (names); or one 1-D array per channel (named by its key, in
  file order) with optional ``fs``, ``t`` and ``t0``.

Without a time axis in the file the sampling rate ``fs`` (Hz) must be given;
given as well, it must agree with the file's (``FS_RTOL``), and is used.
Records must hold at least ``MIN_SAMPLES`` samples of finite values, no
channel constant, channel names distinct (``cre_nlp.io.record_checks``).  Anything wrong raises
``InputError`` with one line naming the file, the item and the problem.
"""
from __future__ import annotations

import io as _io
import math
from pathlib import Path

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.identify.records import Records
from cre_nlp.io.files import read_bytes
from cre_nlp.io.jsonfile import describe
from cre_nlp.io.record_checks import (
    FS_RTOL,
    TIME_COLUMNS,
    channel_name,
    check_distinct,
    checked,
    fail,
    g6,
    given_fs,
    refuse_transposed,
    sampling_rate,
    uniform_rate,
)
from cre_nlp.io.record_uff import read_uff_records, write_uff_records

__all__ = ["read_records", "write_records"]

#: Record file extensions and their formats.
FORMATS = {".uff": "uff", ".unv": "uff", ".csv": "csv", ".txt": "csv", ".npy": "npy", ".npz": "npz"}
_NPZ_KEYS = ("data", "fs", "t", "t0", "channels")


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------
def _format(path):
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in FORMATS:
        name = p.name or str(path)
        what = f"unknown extension {ext!r}" if ext else "no extension"
        fail(name, f"{what}: records are read from {', '.join(FORMATS)} files "
                   f"(UFF 58, CSV or text columns, NumPy)")
    return FORMATS[ext]


def read_records(path: str | Path, fs: float | None = None) -> Records:
    """Read a record file: ``Records`` (time records, or FRFs from UFF).

    ``fs``: sampling rate, Hz, for files without a time axis; when the file
    has one they must agree (``FS_RTOL``; UFF ``UFF_FS_RTOL``), and ``fs`` is
    used.  The formats and checks are in the module's description.
    """
    kind = _format(path)
    name = Path(path).name or str(path)
    fs = given_fs(name, fs)
    if kind == "uff":
        return read_uff_records(path, fs)
    raw, name = read_bytes(path)
    if not raw.strip():
        fail(name, "the file is empty")
    if kind == "csv":
        return _read_csv(raw, name, fs)
    return _read_npy(raw, name, fs) if kind == "npy" else _read_npz(raw, name, fs)


# ---------------------------------------------------------------- CSV
def _csv_rows(raw, name):
    """(line numbers, lines): the file's data and header lines, blank and ``#`` lines dropped."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        fail(name, f"not UTF-8 text (byte {exc.start}); is this a CSV or text file?")
    numbers, lines = [], []
    for k, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if s and not s.startswith("#"):
            numbers.append(k)
            lines.append(s)
    if not lines:
        fail(name, "no data: every line is blank or a # comment")
    return numbers, lines


def _split(line, delim):
    return [c.strip() for c in line.split(delim)] if delim else line.split()


def _number(cell):
    try:
        return float(cell)
    except ValueError:
        return None


def _cells(name, rows, lines_of, names, delim, decimal_comma, first):
    """The values read cell by cell, or the error of the first row of another length than the
    header (``first`` names it) or cell that is not a number."""
    m = len(names)
    out = np.empty((len(rows), m))
    for i, ln in enumerate(rows):
        cells = _split(ln, delim)
        if len(cells) != m:
            fail(name, f"line {lines_of[i]} has {len(cells)} values where the {first} {m} columns")
        for k, c in enumerate(cells):
            v = _number((c.replace(",", ".") if decimal_comma else c).replace('"', ""))
            if v is None:
                shown = "an empty value" if not c else f"{describe(c)} is not a number"
                fail(name, f"line {lines_of[i]}, column {channel_name(names[k])}: {shown}")
            out[i, k] = v
    return out


def _read_csv(raw, name, fs):
    numbers, lines = _csv_rows(raw, name)
    first = lines[0]
    delim = ";" if ";" in first else "," if "," in first else None
    head = _split(first, delim)
    decimal_comma = delim == ";"
    cells = [c.replace(",", ".") if decimal_comma else c for c in head]
    if all(_number(c) is not None for c in cells):
        names, start = [str(k + 1) for k in range(len(head))], 0
    else:
        names = [c.strip().strip('"').strip("'").strip() for c in head]
        for k, c in enumerate(names):
            if not c:
                fail(name, f"line {numbers[0]}: column {k + 1} of the header has no name")
        start = 1
    rows, lines_of = lines[start:], numbers[start:]
    m = len(names)
    if not rows:
        fail(name, "no data: the file holds the header only")
    source = [ln.replace(",", ".") for ln in rows] if decimal_comma else rows
    try:
        values = np.loadtxt(source, delimiter=delim, dtype=float, ndmin=2, comments=None,
                            quotechar='"' if delim else None)
    except ValueError:
        values = None
    if values is None or values.shape != (len(rows), m):
        values = _cells(name, rows, lines_of, names, delim, decimal_comma, "header has" if start else "first line has")
    key = [c.lower().replace(" ", "") for c in names]
    tcols = [k for k, c in enumerate(key) if c in TIME_COLUMNS]
    if len(tcols) > 1:
        fail(name, f"two time columns, {channel_name(names[tcols[0]])} and {channel_name(names[tcols[1]])}; give one")
    refuse_transposed(name, (values.shape[0], m - len(tcols)))
    found, t0 = None, 0.0
    if tcols:
        tc = tcols[0]
        found, t0 = uniform_rate(name, values[:, tc], f"the time column {channel_name(names[tc])}",
                                  lambda i: f"line {lines_of[i]}")
        keep = [k for k in range(m) if k != tc]
        if not keep:
            fail(name, "the file holds a time column only: no channel")
        values, names = values[:, keep], [names[k] for k in keep]
    rate = sampling_rate(name, fs, found, "the time column")
    rec = Records(np.ascontiguousarray(values), rate, tuple(names), source=name, t0=t0)
    return checked(name, rec, line=lambda i: lines_of[i])


# ---------------------------------------------------------------- NumPy
def _real_array(name, a, what):
    """``a`` as a float array: numbers only (integers become floats; complex values are refused)."""
    if not isinstance(a, np.ndarray) or a.dtype.kind not in "biuf":
        kind = "complex values" if getattr(a, "dtype", None) is not None and a.dtype.kind == "c" else \
            f"values of type {getattr(a, 'dtype', type(a))}"
        fail(name, f"{what} holds {kind}; it must hold real numbers")
    return np.asarray(a, dtype=float)


def _records_2d(name, a, what):
    a = _real_array(name, a, what)
    if a.ndim != 2:
        fail(name, f"{what} has shape {a.shape}: it must be 2-D (n_samples, n_channels); "
                   f"one channel is shape (n, 1)")
    refuse_transposed(name, a.shape)
    return a


def _read_npy(raw, name, fs):
    try:
        a = np.load(_io.BytesIO(raw), allow_pickle=False)
    except Exception as exc:  # noqa: BLE001  (numpy: any failure becomes a one-line error)
        fail(name, f"not a readable NumPy .npy file: {exc}")
    a = _records_2d(name, a, "the array")
    rate = sampling_rate(name, fs, None, "", where="")
    rec = Records(np.ascontiguousarray(a), rate, tuple(str(k + 1) for k in range(a.shape[1])), source=name)
    return checked(name, rec)


def _scalar(name, a, key):
    a = _real_array(name, a, f"array {key!r}")
    if a.size != 1:
        fail(name, f"array {key!r} has shape {a.shape}: it must be one number")
    return float(a.reshape(-1)[0])


def _read_npz(raw, name, fs):
    try:
        z = np.load(_io.BytesIO(raw), allow_pickle=False)
        if isinstance(z, np.ndarray):
            fail(name, "holds a single array (.npy format), not an .npz archive: name the file .npy")
        with z:
            arrays = {k: z[k] for k in z.files}
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001  (numpy, zipfile: any failure becomes a one-line error)
        fail(name, f"not a readable NumPy .npz file: {exc}")
    if not arrays:
        fail(name, "the .npz file holds no arrays")
    t0 = None if "t0" not in arrays else _scalar(name, arrays["t0"], "t0")
    if t0 is not None and not math.isfinite(t0):
        fail(name, f"array 't0' is {t0!r}; it must be a finite number of seconds")
    found = None if "fs" not in arrays else _scalar(name, arrays["fs"], "fs")
    what = "its array 'fs'"
    if "data" in arrays:
        extra = [k for k in arrays if k not in _NPZ_KEYS]
        if extra:
            fail(name, f"unknown array {extra[0]!r} next to 'data'; known: {', '.join(_NPZ_KEYS)}")
        data = _records_2d(name, arrays["data"], "array 'data'")
        n, m = data.shape
        if "channels" in arrays:
            c = arrays["channels"]
            if c.dtype.kind not in "US" or c.ndim != 1:
                fail(name, f"array 'channels' must be a 1-D array of names (strings), got shape {c.shape} "
                           f"of type {c.dtype}")
            if c.size != m:
                fail(name, f"array 'channels' has {c.size} names but 'data' has {m} channels")
            channels = tuple(v.decode("utf-8", errors="replace") if isinstance(v, bytes) else str(v) for v in c)
        else:
            channels = tuple(str(k + 1) for k in range(m))
    else:
        if "channels" in arrays:
            fail(name, "array 'channels' names the columns of an array 'data', which the file does not hold")
        keys = [k for k in arrays if k not in ("fs", "t", "t0")]
        if not keys:
            fail(name, "no channel: the file holds only " + ", ".join(repr(k) for k in arrays))
        cols = []
        for k in keys:
            a = _real_array(name, arrays[k], f"array {k!r}")
            if a.ndim != 1:
                fail(name, f"array {k!r} has shape {a.shape}: a channel is a 1-D array (or give one 2-D array "
                           f"'data')")
            cols.append(a)
        for k, a in zip(keys[1:], cols[1:]):
            if a.size != cols[0].size:
                fail(name, f"channels of different lengths: {channel_name(keys[0])} has {cols[0].size} samples, "
                           f"{channel_name(k)} has {a.size}")
        data = np.column_stack(cols)
        channels = tuple(keys)
        n = data.shape[0]
    if "t" in arrays:
        t = _real_array(name, arrays["t"], "array 't'")
        if t.ndim != 1 or t.size != n:
            fail(name, f"array 't' has shape {t.shape}: the time axis must be 1-D, one time per sample ({n})")
        rate_t, t_first = uniform_rate(name, t, "array 't'", lambda i: f"sample index {i}")
        if found is not None and abs(found - rate_t) > FS_RTOL * rate_t:
            fail(name, f"array 'fs' ({g6(found)} Hz) disagrees with array 't', which gives {rate_t:.9g} Hz")
        if t0 is not None and abs(t0 - t_first) > 0.5 / rate_t:
            fail(name, f"array 't0' ({g6(t0)} s) disagrees with array 't', which starts at {g6(t_first)} s")
        t0 = t_first
        if found is None:
            found, what = rate_t, "its time axis 't'"
    rate = sampling_rate(name, fs, found, what, where="an array 'fs' or 't' in the file")
    rec = Records(np.ascontiguousarray(data), rate, channels, source=name, t0=0.0 if t0 is None else t0)
    return checked(name, rec)


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------
def _csv_name_problem(c):
    if not c:
        return "is empty"
    if c != c.strip():
        return "begins or ends with blanks"
    if any(ch in c for ch in ',;"\'\n\r\t'):
        return "holds a delimiter, quote or line break, which a CSV header cannot keep"
    if c.lower().replace(" ", "") in TIME_COLUMNS:
        return "is a time column's name"
    return None


def write_records(path: str | Path, records: Records) -> str | Path:
    """Write ``records`` to ``path``: ``.csv`` / ``.txt`` (a ``t`` column, s, then one column per
    channel, named), ``.npz`` (``data``, ``fs``, ``channels``; ``t0`` when not 0), ``.npy`` (the
    data only: reading it back needs ``fs``) or ``.uff`` /
    ``.unv`` (one dataset 58 per channel, named by ID line 1, with its response node and direction
    when the records have locations; function type 1, or 4 for FRFs).  Values are written to full
    precision (UFF: the abscissa in pyuff's E13.5, 6 digits); ``read_records`` reads them back.
    Returns ``path``."""
    kind = _format(path)
    name = Path(path).name or str(path)
    data = np.asarray(records.data)
    channels = tuple(str(c) for c in records.channels)
    if data.ndim != 2 or data.shape[1] != len(channels):
        fail(name, f"the records' data has shape {data.shape} for {len(channels)} channels; it must be "
                   f"(n_samples, n_channels)")
    check_distinct(name, channels)
    frf = records.kind == "frf"
    if frf and kind != "uff":
        fail(name, "FRFs can be written to .uff / .unv files only")
    if not frf and np.iscomplexobj(data):
        fail(name, "time records with complex values; time records are real (FRFs: kind \"frf\")")
    if not frf:
        if records.fs is None:
            fail(name, "the records have no sampling rate (fs)")
        fs = given_fs(name, records.fs)
        t = float(records.t0) + np.arange(data.shape[0]) / fs
    try:
        if kind == "csv":
            for c in channels:
                problem = _csv_name_problem(c)
                if problem:
                    fail(name, f"channel name {channel_name(c)} {problem}")
            with open(path, "w", encoding="utf-8", newline="\n") as fh:
                np.savetxt(fh, np.column_stack([t, data.astype(float)]), fmt="%.17g", delimiter=",",
                           header=",".join(("t",) + channels), comments="")
        elif kind == "npz":
            arrays = {"data": np.ascontiguousarray(data, dtype=float), "fs": np.float64(fs),
                      "channels": np.array(channels, dtype=str)}
            if float(records.t0) != 0.0:
                arrays["t0"] = np.float64(records.t0)
            with open(path, "wb") as fh:
                np.savez(fh, **arrays)
        elif kind == "npy":
            with open(path, "wb") as fh:
                np.save(fh, np.ascontiguousarray(data, dtype=float))
        else:
            write_uff_records(path, name, records, data, channels, frf, None if frf else t)
    except OSError as exc:
        fail(name, f"cannot write the file: {exc.strerror or exc}")
    return path
