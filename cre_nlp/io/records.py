"""Vibration records: time series (or FRFs) per channel, read from UFF 58, CSV or NumPy files.

The identification (``cre_nlp.identify.ssi``) works on a ``Records`` object; the
sensors file says which model node and DOF each channel measures.

Record files (``read_records``), by extension:

* ``.uff`` / ``.unv``: universal files, read with ``pyuff`` (the extra
  ``[uff]``).  One dataset 58 per channel: function type 1 (time response,
  real values; the sampling rate is 1 / the abscissa increment, s) or 4 (FRF,
  complex values on a frequency axis in Hz), not both in one file.  The
  response node and direction (1 to 6: ``ux uy uz rx ry rz``, negative: the
  opposite sense) give each channel's location, the reference node and
  direction an FRF's excitation.  A channel is named by ID line 1 when every
  channel has a distinct one (not ``NONE``), else by its node and direction
  (``"3uy"``; ``"5-ux"`` for a negative direction; a scalar channel by its
  ID line 1 or its number).  Other datasets are ignored.  pyuff writes the
  abscissa in E13.5 (6 significant digits), so a given sampling rate need
  only agree with the file's to ``UFF_FS_RTOL``.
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
channel constant, channel names distinct.  Anything wrong raises
``InputError`` with one line naming the file, the item and the problem.

Sensors file (``read_sensors``), JSON::

    {"sensors": [{"channel": "A1", "node": 3, "dof": "uy"},
                 {"channel": 2, "node": 5, "dof": "ux", "sign": -1}, ...]}

``channel`` is a channel name or a 1-based channel number; without any
``channel``, sensor k is channel k.  ``dof`` is one of ``ux uy uz rx ry rz``
(``dof`` for a matrix model's numbered DOFs).  ``sign`` (+1 or -1, default
+1) multiplies the channel to give the model DOF's sense.  Channels no sensor
names are unused.  Without a sensors file, ``sensors_from_records`` takes
the UFF 58 locations; ``check_against_model`` checks either against the
model (nodes, supports, DOFs).
"""
from __future__ import annotations

import io as _io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.io.files import read_bytes
from cre_nlp.io.jsonfile import Checker, describe, known, read_json

__all__ = ["Records", "SensorMap", "check_against_model", "read_records", "read_sensors", "sensors_from_records",
           "write_records"]

#: Fewest samples (or frequency lines) per channel: below, no mode can be identified.
MIN_SAMPLES = 64
#: A given sampling rate agrees with the file's (a time column, an ``fs`` array) within this, relative.
FS_RTOL = 1e-6
#: ... with a UFF file's: the abscissa increment is written with 6 significant digits (E13.5),
#: so it is known to half a unit of its 6th digit.
UFF_FS_RTOL = 5e-6
#: A time axis is uniform when every step is within this fraction of the mean step (plus the
#: rounding of the time values themselves, 4 units in their last place).
TIME_STEP_RTOL = 1e-6
#: Names of a CSV time column (compared in lower case, blanks removed).
TIME_COLUMNS = ("t", "time", "time_s", "t_s", "time(s)", "time[s]", "t(s)", "t[s]")
#: Record file extensions and their formats.
FORMATS = {".uff": "uff", ".unv": "uff", ".csv": "csv", ".txt": "csv", ".npy": "npy", ".npz": "npz"}
#: UFF response directions 1..6.
DIRECTIONS = ("ux", "uy", "uz", "rx", "ry", "rz")
_FUNCTIONS = {0: "general", 1: "time response", 2: "auto spectrum", 3: "cross spectrum", 4: "FRF",
              5: "transmissibility", 6: "coherence", 7: "auto correlation", 8: "cross correlation",
              9: "PSD", 10: "ESD", 11: "probability density", 12: "spectrum"}
_NPZ_KEYS = ("data", "fs", "t", "t0", "channels")


@dataclass(frozen=True)
class Records:
    """Records of ``n_channels`` channels.

    ``data``: (n_samples, n_channels) float, in the file's units (time records), or
    (n_freq, n_channels) complex (FRFs, ``kind == "frf"``, ``freq`` the axis in Hz);
    ``fs``: sampling rate, Hz (time records); ``channels``: one name per channel;
    ``locations``: per channel ``(node, dof, sign)`` when the file gives it (UFF 58), else None;
    ``references``: per channel the excitation ``(node, dof, sign)`` of an FRF, else None;
    ``source``: the file name, for messages; ``t0``: time of the first sample, s.
    A channel without a location (a UFF scalar direction) has None in ``locations``.
    """

    data: np.ndarray
    fs: float | None
    channels: tuple
    locations: tuple | None = None
    kind: str = "time"
    freq: np.ndarray | None = None
    references: tuple | None = None
    source: str = "records"
    t0: float = 0.0

    @property
    def n_channels(self):
        return self.data.shape[1]

    @property
    def n_samples(self):
        return self.data.shape[0]

    @property
    def duration(self):
        """Record length, s (time records)."""
        return self.n_samples / self.fs

    @property
    def time(self):
        """Time of each sample, s (time records)."""
        return self.t0 + np.arange(self.n_samples) / self.fs


@dataclass(frozen=True)
class SensorMap:
    """Which channel measures which model DOF.

    ``channels``: per sensor the 0-based column of ``Records.data``; ``sensors``: per sensor
    ``(node, dof)``; ``signs``: per sensor +1.0 or -1.0 (the channel times its sign is the
    DOF's motion); ``source``: the file they come from, for messages; ``names``: per sensor
    its channel's name; ``unused``: names of the channels no sensor uses.
    """

    channels: np.ndarray
    sensors: tuple
    signs: np.ndarray
    source: str = "sensors"
    names: tuple = ()
    unused: tuple = ()

    @property
    def n_sensors(self):
        return len(self.sensors)

    def take(self, data):
        """The sensors' columns of ``data`` (n_rows, n_channels), signs applied: (n_rows, n_sensors)."""
        return np.asarray(data)[:, self.channels] * self.signs


# --------------------------------------------------------------------------
# Messages
# --------------------------------------------------------------------------
def _fail(name, msg):
    raise InputError(" ".join(f"{name}: {msg}".split()))  # one line whatever a library said


def _ch(channel):
    """A channel name as messages show it."""
    return describe(str(channel))


def _g(x):
    return f"{x:.6g}"


# --------------------------------------------------------------------------
# Checks shared by every format
# --------------------------------------------------------------------------
def _given_fs(name, fs):
    """The ``fs`` argument checked: None, or a finite number > 0 (Hz)."""
    if fs is None:
        return None
    if isinstance(fs, (bool, np.bool_)) or not isinstance(fs, (int, float, np.integer, np.floating)):
        _fail(name, f"the sampling rate fs must be a number of Hz, got {fs!r}")
    fs = float(fs)
    if not (math.isfinite(fs) and fs > 0):
        _fail(name, f"the sampling rate fs must be a finite number > 0 Hz, got {fs!r}")
    return fs


def _rate(name, given, found, what, rtol=FS_RTOL, where="a time column (t, time)"):
    """The sampling rate, Hz: ``found`` (from the file, ``what`` saying where; None: none there)
    or ``given`` (the checked ``fs`` argument); both: they must agree within ``rtol``, and
    ``given`` is used.  Neither: an error saying to give ``--fs`` or ``where``."""
    if found is None:
        if given is None:
            _fail(name, f"no sampling rate: give --fs HZ{f' or {where}' if where else ''}")
        return given
    if not (math.isfinite(found) and found > 0):
        _fail(name, f"{what} gives a sampling rate of {found!r} Hz; it must be finite and > 0")
    if given is not None and abs(given - found) > rtol * found:
        _fail(name, f"--fs {_g(given)} Hz disagrees with {what}, which gives {found:.9g} Hz "
                    f"(relative difference {abs(given - found) / found:.2g}); give one or make them agree")
    return found if given is None else given


def _too_few(name, n, frf=False):
    what = "frequency lines" if frf else "samples"
    _fail(name, f"{n} {what} per channel; at least {MIN_SAMPLES} are needed")


def _uniform_rate(name, t, what, where):
    """(fs, t0) of the time axis ``t`` (s; ``what`` names it, ``where(i)`` its i-th entry): it must
    increase with a uniform step (``TIME_STEP_RTOL``)."""
    t = np.asarray(t, dtype=float)
    n = t.size
    if n < 2:
        _too_few(name, n)
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        _fail(name, f"{what}: {where(bad[0])} is {t[bad[0]]!r}; times must be finite numbers of seconds")
    steps = np.diff(t)
    down = np.flatnonzero(steps <= 0)
    if down.size:
        i = down[0]
        _fail(name, f"{what} does not increase: {where(i + 1)} is {_g(t[i + 1])} s after {_g(t[i])} s")
    typical = float(np.median(steps))  # a gap or a jump stands out against it, not against the mean
    tol = TIME_STEP_RTOL * typical + 4 * np.spacing(max(abs(t[0]), abs(t[-1])))
    off = np.flatnonzero(np.abs(steps - typical) > tol)
    if off.size:
        i = off[0]
        _fail(name, f"{what} is not uniform: the step from {where(i)} to {where(i + 1)} is {_g(steps[i])} s, "
                    f"the median step {_g(typical)} s (relative difference {abs(steps[i] - typical) / typical:.2g}; "
                    f"at most {TIME_STEP_RTOL:g} is accepted): missing samples, or times written with too few digits?")
    return (n - 1) / (t[-1] - t[0]), float(t[0])


def _transposed(name, shape):
    """An array of more columns (channels) than rows (samples) is refused: it is probably transposed."""
    rows, cols = shape
    if cols > rows:
        _fail(name, f"{rows} rows (samples) and {cols} columns (channels): more channels than samples; "
                    f"is the array transposed? Records are (n_samples, n_channels)")


def _distinct(name, channels):
    first = {}
    for j, c in enumerate(channels):
        if c in first:
            _fail(name, f"channel name {_ch(c)} appears twice (channels {first[c] + 1} and {j + 1}); "
                        f"channel names must be distinct")
        first[c] = j


def _checked(name, rec, line=None):
    """``rec`` after the checks of every format: distinct names, enough samples, finite values (the
    first NaN or inf named by channel, sample index and time; ``line(i)``: the file line of sample i),
    no constant channel."""
    data = rec.data
    n, m = data.shape
    if len(rec.channels) != m:  # pragma: no cover - the readers build them together
        _fail(name, f"{len(rec.channels)} channel names for {m} channels")
    _distinct(name, rec.channels)
    frf = rec.kind == "frf"
    if n < MIN_SAMPLES:
        _too_few(name, n, frf)
    finite = np.isfinite(data)
    if not finite.all():
        i, j = (int(v) for v in np.argwhere(~finite)[0])
        v = data[i, j]
        what = "NaN" if np.isnan(v) else "not finite" if frf else str(float(v))
        if frf:
            at = f"frequency line {i} (f = {_g(rec.freq[i])} Hz)"
        else:
            at = f"sample index {i} (t = {_g(rec.t0 + i / rec.fs)} s{'' if line is None else f', line {line(i)}'})"
        _fail(name, f"channel {_ch(rec.channels[j])}: {at} is {what}; records must be finite")
    flat = np.flatnonzero(np.all(data == data[:1], axis=0))
    if flat.size:
        j = flat[0]
        v = data[0, j]
        _fail(name, f"channel {_ch(rec.channels[j])} is constant (every {'line' if frf else 'sample'} is "
                    f"{_g(v) if not frf else v}): a dead or disconnected sensor? Remove the channel")
    return rec


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------
def _format(path):
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in FORMATS:
        name = p.name or str(path)
        what = f"unknown extension {ext!r}" if ext else "no extension"
        _fail(name, f"{what}: records are read from {', '.join(FORMATS)} files "
                    f"(UFF 58, CSV or text columns, NumPy)")
    return FORMATS[ext]


def read_records(path, fs=None) -> Records:
    """Read a record file: ``Records`` (time records, or FRFs from UFF).

    ``fs``: sampling rate, Hz, for files without a time axis; when the file
    has one they must agree (``FS_RTOL``; UFF ``UFF_FS_RTOL``), and ``fs`` is
    used.  The formats and checks are in the module's description.
    """
    kind = _format(path)
    name = Path(path).name or str(path)
    fs = _given_fs(name, fs)
    if kind == "uff":
        return _read_uff(path, fs)
    raw, name = read_bytes(path)
    if not raw.strip():
        _fail(name, "the file is empty")
    if kind == "csv":
        return _read_csv(raw, name, fs)
    return _read_npy(raw, name, fs) if kind == "npy" else _read_npz(raw, name, fs)


# ---------------------------------------------------------------- CSV
def _csv_rows(raw, name):
    """(line numbers, lines): the file's data and header lines, blank and ``#`` lines dropped."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        _fail(name, f"not UTF-8 text (byte {exc.start}); is this a CSV or text file?")
    numbers, lines = [], []
    for k, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if s and not s.startswith("#"):
            numbers.append(k)
            lines.append(s)
    if not lines:
        _fail(name, "no data: every line is blank or a # comment")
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
            _fail(name, f"line {lines_of[i]} has {len(cells)} values where the {first} {m} columns")
        for k, c in enumerate(cells):
            v = _number((c.replace(",", ".") if decimal_comma else c).replace('"', ""))
            if v is None:
                shown = "an empty value" if not c else f"{describe(c)} is not a number"
                _fail(name, f"line {lines_of[i]}, column {_ch(names[k])}: {shown}")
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
                _fail(name, f"line {numbers[0]}: column {k + 1} of the header has no name")
        start = 1
    rows, lines_of = lines[start:], numbers[start:]
    m = len(names)
    if not rows:
        _fail(name, "no data: the file holds the header only")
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
        _fail(name, f"two time columns, {_ch(names[tcols[0]])} and {_ch(names[tcols[1]])}; give one")
    _transposed(name, (values.shape[0], m - len(tcols)))
    found, t0 = None, 0.0
    if tcols:
        tc = tcols[0]
        found, t0 = _uniform_rate(name, values[:, tc], f"the time column {_ch(names[tc])}",
                                  lambda i: f"line {lines_of[i]}")
        keep = [k for k in range(m) if k != tc]
        if not keep:
            _fail(name, "the file holds a time column only: no channel")
        values, names = values[:, keep], [names[k] for k in keep]
    rate = _rate(name, fs, found, "the time column")
    rec = Records(np.ascontiguousarray(values), rate, tuple(names), source=name, t0=t0)
    return _checked(name, rec, line=lambda i: lines_of[i])


# ---------------------------------------------------------------- NumPy
def _real_array(name, a, what):
    """``a`` as a float array: numbers only (integers become floats; complex values are refused)."""
    if not isinstance(a, np.ndarray) or a.dtype.kind not in "biuf":
        kind = "complex values" if getattr(a, "dtype", None) is not None and a.dtype.kind == "c" else \
            f"values of type {getattr(a, 'dtype', type(a))}"
        _fail(name, f"{what} holds {kind}; it must hold real numbers")
    return np.asarray(a, dtype=float)


def _records_2d(name, a, what):
    a = _real_array(name, a, what)
    if a.ndim != 2:
        _fail(name, f"{what} has shape {a.shape}: it must be 2-D (n_samples, n_channels); "
                    f"one channel is shape (n, 1)")
    _transposed(name, a.shape)
    return a


def _read_npy(raw, name, fs):
    try:
        a = np.load(_io.BytesIO(raw), allow_pickle=False)
    except Exception as exc:  # noqa: BLE001  (numpy: any failure becomes a one-line error)
        _fail(name, f"not a readable NumPy .npy file: {exc}")
    a = _records_2d(name, a, "the array")
    rate = _rate(name, fs, None, "", where="")
    rec = Records(np.ascontiguousarray(a), rate, tuple(str(k + 1) for k in range(a.shape[1])), source=name)
    return _checked(name, rec)


def _scalar(name, a, key):
    a = _real_array(name, a, f"array {key!r}")
    if a.size != 1:
        _fail(name, f"array {key!r} has shape {a.shape}: it must be one number")
    return float(a.reshape(-1)[0])


def _read_npz(raw, name, fs):
    try:
        z = np.load(_io.BytesIO(raw), allow_pickle=False)
        if isinstance(z, np.ndarray):
            _fail(name, "holds a single array (.npy format), not an .npz archive: name the file .npy")
        with z:
            arrays = {k: z[k] for k in z.files}
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001  (numpy, zipfile: any failure becomes a one-line error)
        _fail(name, f"not a readable NumPy .npz file: {exc}")
    if not arrays:
        _fail(name, "the .npz file holds no arrays")
    t0 = None if "t0" not in arrays else _scalar(name, arrays["t0"], "t0")
    if t0 is not None and not math.isfinite(t0):
        _fail(name, f"array 't0' is {t0!r}; it must be a finite number of seconds")
    found = None if "fs" not in arrays else _scalar(name, arrays["fs"], "fs")
    what = "its array 'fs'"
    if "data" in arrays:
        extra = [k for k in arrays if k not in _NPZ_KEYS]
        if extra:
            _fail(name, f"unknown array {extra[0]!r} next to 'data'; known: {', '.join(_NPZ_KEYS)}")
        data = _records_2d(name, arrays["data"], "array 'data'")
        n, m = data.shape
        if "channels" in arrays:
            c = arrays["channels"]
            if c.dtype.kind not in "US" or c.ndim != 1:
                _fail(name, f"array 'channels' must be a 1-D array of names (strings), got shape {c.shape} "
                            f"of type {c.dtype}")
            if c.size != m:
                _fail(name, f"array 'channels' has {c.size} names but 'data' has {m} channels")
            channels = tuple(v.decode("utf-8", errors="replace") if isinstance(v, bytes) else str(v) for v in c)
        else:
            channels = tuple(str(k + 1) for k in range(m))
    else:
        if "channels" in arrays:
            _fail(name, "array 'channels' names the columns of an array 'data', which the file does not hold")
        keys = [k for k in arrays if k not in ("fs", "t", "t0")]
        if not keys:
            _fail(name, "no channel: the file holds only " + ", ".join(repr(k) for k in arrays))
        cols = []
        for k in keys:
            a = _real_array(name, arrays[k], f"array {k!r}")
            if a.ndim != 1:
                _fail(name, f"array {k!r} has shape {a.shape}: a channel is a 1-D array (or give one 2-D array "
                            f"'data')")
            cols.append(a)
        for k, a in zip(keys[1:], cols[1:]):
            if a.size != cols[0].size:
                _fail(name, f"channels of different lengths: {_ch(keys[0])} has {cols[0].size} samples, "
                            f"{_ch(k)} has {a.size}")
        data = np.column_stack(cols)
        channels = tuple(keys)
        n = data.shape[0]
    if "t" in arrays:
        t = _real_array(name, arrays["t"], "array 't'")
        if t.ndim != 1 or t.size != n:
            _fail(name, f"array 't' has shape {t.shape}: the time axis must be 1-D, one time per sample ({n})")
        rate_t, t_first = _uniform_rate(name, t, "array 't'", lambda i: f"sample index {i}")
        if found is not None and abs(found - rate_t) > FS_RTOL * rate_t:
            _fail(name, f"array 'fs' ({_g(found)} Hz) disagrees with array 't', which gives {rate_t:.9g} Hz")
        if t0 is not None and abs(t0 - t_first) > 0.5 / rate_t:
            _fail(name, f"array 't0' ({_g(t0)} s) disagrees with array 't', which starts at {_g(t_first)} s")
        t0 = t_first
        if found is None:
            found, what = rate_t, "its time axis 't'"
    rate = _rate(name, fs, found, what, where="an array 'fs' or 't' in the file")
    rec = Records(np.ascontiguousarray(data), rate, channels, source=name, t0=0.0 if t0 is None else t0)
    return _checked(name, rec)


# ---------------------------------------------------------------- UFF
def _uff_module(name):
    """pyuff, or the one-line error of the missing extra, naming the file."""
    from cre_nlp.io.uff import _pyuff

    try:
        return _pyuff()
    except InputError as exc:  # pragma: no cover - pyuff is the optional extra [uff]
        raise InputError(f"{name}: {exc}") from None


def _float(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _whole(name, where, d, key, what):
    """Dataset field ``key`` (``what`` names it) as an integer."""
    v = d.get(key)
    f = _float(v)
    if not (math.isfinite(f) and f == round(f)):
        _fail(name, f"{where}: the {what} is {v!r}, not a whole number")
    return round(f)


def _real(name, where, d, key, what):
    v = d.get(key)
    f = _float(v)
    if not math.isfinite(f):
        _fail(name, f"{where}: the {what} is {v!r}, not a finite number")
    return f


def _location(name, where, node, direction, what):
    """``(node, dof, sign)`` of a UFF node and direction (``what``: "response" or "reference");
    None for a scalar (direction 0)."""
    if direction == 0:
        return None
    if abs(direction) > 6:
        _fail(name, f"{where}: {what} direction {direction} is not one of -6 to 6 "
                    f"(1 to 6: {' '.join(DIRECTIONS)}; negative: the opposite sense; 0: scalar)")
    return (int(node), DIRECTIONS[abs(direction) - 1], 1 if direction > 0 else -1)


def _loc_name(loc):
    node, dof, sign = loc
    return f"{node}{'-' if sign < 0 else ''}{dof}"


def _uff_sets(path, name, raw):
    """The file's datasets 58, as (where, dataset dict): ``where`` names it in messages."""
    from cre_nlp.io.uff import _blocks, pyuff_sets

    pyuff = _uff_module(name)
    blocks = _blocks(name, raw)  # a truncated file or text outside the datasets: a one-line error
    uff, types = pyuff_sets(pyuff, path, name, blocks)
    idx = [j for j, t in enumerate(types) if t == 58]
    if not idx:
        found = {}
        for t in types:
            found[t] = found.get(t, 0) + 1
        listing = ", ".join(f"{t} (x{n})" if n > 1 else str(t) for t, n in found.items())
        _fail(name, f"no dataset 58 (function at a nodal DOF: time records or FRFs) in the file; it holds "
                    f"dataset{'s' if len(found) > 1 else ''} {listing}")
    sets = []
    for k, j in enumerate(idx, 1):
        where = f"dataset 58 record {k} (line {blocks[j].line})"
        try:
            d = uff.read_sets(j)
        except Exception as exc:  # noqa: BLE001  (pyuff: any failure becomes a one-line error)
            _fail(name, f"{where}: cannot be read (pyuff: {exc}); is the record garbled?")
        sets.append((where, d))
    return sets


def _read_uff(path, fs):
    raw, name = read_bytes(path)
    if not raw.strip():
        _fail(name, "the file is empty")
    sets = _uff_sets(path, name, raw)
    funcs = [_whole(name, w, d, "func_type", "function type") for w, d in sets]
    for (where, _), ft in zip(sets, funcs):
        if ft not in (1, 4):
            _fail(name, f"{where}: function type {ft} ({_FUNCTIONS.get(ft, 'unknown')}) cannot be read; "
                        f"records are time responses (1) or FRFs (4)")
    if 1 in funcs and 4 in funcs:
        _fail(name, f"mixes time responses (function type 1: dataset 58 record {funcs.index(1) + 1}) and FRFs "
                    f"(function type 4: record {funcs.index(4) + 1}); give one kind per file")
    frf = funcs[0] == 4
    if frf and fs is not None:
        _fail(name, "holds FRFs (function type 4): a sampling rate (--fs) does not apply")
    cols, locs, refs, axes, ids = [], [], [], [], []
    for where, d in sets:
        n_pts = _whole(name, where, d, "num_pts", "number of values")
        y = d.get("data")
        y = np.asarray([] if y is None else y)
        if y.ndim != 1 or y.size != n_pts:
            _fail(name, f"{where}: {y.size} values where its header says {n_pts} (record cut short?)")
        if y.dtype.kind not in "biufc":
            _fail(name, f"{where}: the values are not numbers")
        if not frf and np.iscomplexobj(y):
            _fail(name, f"{where}: a time response with complex values; time records are real")
        cols.append(y.astype(complex if frf else float))
        locs.append(_location(name, where, _whole(name, where, d, "rsp_node", "response node"),
                              _whole(name, where, d, "rsp_dir", "response direction"), "response"))
        if frf:
            refs.append(_location(name, where, _whole(name, where, d, "ref_node", "reference node"),
                                  _whole(name, where, d, "ref_dir", "reference direction"), "reference"))
        if _whole(name, where, d, "abscissa_spacing", "abscissa spacing") == 1:
            inc = _real(name, where, d, "abscissa_inc", "abscissa increment")
            start = _real(name, where, d, "abscissa_min", "abscissa minimum")
            if not inc > 0:
                _fail(name, f"{where}: the abscissa increment ({'frequency' if frf else 'time'} step) is "
                            f"{_g(inc)}; it must be > 0")
            axes.append((start, inc, None))
        else:
            x = np.asarray(d.get("x"), dtype=float).reshape(-1)
            if x.size != n_pts:
                _fail(name, f"{where}: {x.size} abscissa values for {n_pts} values (record cut short?)")
            if frf:
                if not (np.all(np.isfinite(x)) and np.all(np.diff(x) > 0)):
                    _fail(name, f"{where}: the frequencies (abscissa values) do not increase")
                axes.append((float(x[0]), None, x))
            else:
                rate, start = _uniform_rate(name, x, f"{where}: the time axis (abscissa)", lambda i: f"value {i}")
                axes.append((start, 1.0 / rate, None))
        ids.append(str(d.get("id1", "")).strip())
    # names: ID line 1 when each channel has its own, else node and direction
    if all(i and i.upper() != "NONE" for i in ids) and len(set(ids)) == len(ids):
        names = ids
    else:
        names = [_loc_name(loc) if loc is not None else i if i and i.upper() != "NONE" else str(k + 1)
                 for k, (loc, i) in enumerate(zip(locs, ids))]
    for j in range(1, len(cols)):
        if cols[j].size != cols[0].size:
            _fail(name, f"channels of different lengths: {_ch(names[0])} has {cols[0].size} "
                        f"{'lines' if frf else 'samples'}, {_ch(names[j])} has {cols[j].size}")
    _distinct(name, names)
    n = cols[0].size
    if n < MIN_SAMPLES:
        _too_few(name, n, frf)
    data = np.column_stack(cols)
    locations = tuple(locs) if any(loc is not None for loc in locs) else None
    if frf:
        def axis(a):
            return a[2] if a[2] is not None else a[0] + np.arange(n) * a[1]

        freq = axis(axes[0])
        step = (freq[-1] - freq[0]) / (n - 1)
        for j in range(1, len(axes)):
            off = np.flatnonzero(np.abs(axis(axes[j]) - freq) > FS_RTOL * step)
            if off.size:
                i = off[0]
                _fail(name, f"channel {_ch(names[j])} has other frequency lines than channel {_ch(names[0])} "
                            f"(line {i}: {_g(axis(axes[j])[i])} Hz, not {_g(freq[i])} Hz)")
        rec = Records(data, None, tuple(names), locations, kind="frf", freq=freq,
                      references=tuple(refs) if any(r is not None for r in refs) else None, source=name)
        return _checked(name, rec)
    start, inc = axes[0][0], axes[0][1]
    for j in range(1, len(axes)):
        if abs(axes[j][1] - inc) > FS_RTOL * inc:
            _fail(name, f"channel {_ch(names[j])} has a time step of {_g(axes[j][1])} s but channel "
                        f"{_ch(names[0])} has {_g(inc)} s; the channels must share one sampling rate")
        if abs(axes[j][0] - start) > 0.5 * inc:
            _fail(name, f"channel {_ch(names[j])} starts at t = {_g(axes[j][0])} s but channel {_ch(names[0])} "
                        f"at t = {_g(start)} s: the records are not simultaneous")
    rate = _rate(name, fs, 1.0 / inc, "the file's time step (abscissa increment)", UFF_FS_RTOL)
    return _checked(name, Records(data, rate, tuple(names), locations, source=name, t0=start))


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


def write_records(path, records):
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
        _fail(name, f"the records' data has shape {data.shape} for {len(channels)} channels; it must be "
                    f"(n_samples, n_channels)")
    _distinct(name, channels)
    frf = records.kind == "frf"
    if frf and kind != "uff":
        _fail(name, "FRFs can be written to .uff / .unv files only")
    if not frf and np.iscomplexobj(data):
        _fail(name, "time records with complex values; time records are real (FRFs: kind \"frf\")")
    if not frf:
        if records.fs is None:
            _fail(name, "the records have no sampling rate (fs)")
        fs = _given_fs(name, records.fs)
        t = float(records.t0) + np.arange(data.shape[0]) / fs
    try:
        if kind == "csv":
            for c in channels:
                problem = _csv_name_problem(c)
                if problem:
                    _fail(name, f"channel name {_ch(c)} {problem}")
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
            _write_uff(path, name, records, data, channels, frf, None if frf else t)
    except OSError as exc:
        _fail(name, f"cannot write the file: {exc.strerror or exc}")
    return path


def _uff_dir(name, where, loc):
    """UFF (node, direction) of a location ``(node, dof, sign)`` (None: scalar, 0 0)."""
    if loc is None:
        return 0, 0
    node, dof, sign = loc
    if isinstance(node, (bool, np.bool_)) or not isinstance(node, (int, np.integer)) or not 0 <= node < 10**10:
        _fail(name, f"{where}: node {node!r} cannot be written to UFF (a whole number, 0 to 9999999999)")
    if dof not in DIRECTIONS:
        _fail(name, f"{where}: dof {dof!r} has no UFF direction; choose from {', '.join(DIRECTIONS)}")
    if sign not in (1, -1):
        _fail(name, f"{where}: sign {sign!r} must be 1 or -1")
    return int(node), (DIRECTIONS.index(dof) + 1) * int(sign)


def _write_uff(path, name, records, data, channels, frf, t):
    pyuff = _uff_module(name)
    for c in channels:
        if not c.isprintable() or len(c) > 80 or not c.strip() or c.strip().upper() == "NONE" or c != c.strip():
            _fail(name, f"channel name {_ch(c)} cannot be written to UFF ID line 1 (1 to 80 printable "
                        f"characters, no leading or trailing blanks, not NONE)")
    if frf:
        if records.freq is None or len(records.freq) != data.shape[0]:
            _fail(name, "the FRFs have no frequency axis of one value per line (freq)")
        x = np.asarray(records.freq, dtype=float)
        ftype, xtype, values = 4, 18, data.astype(complex)
    else:
        x, ftype, xtype, values = t, 1, 17, data.astype(float)
    finite = np.isfinite(values)
    if not finite.all():  # pyuff would write them as 0
        i, j = (int(v) for v in np.argwhere(~finite)[0])
        _fail(name, f"channel {_ch(channels[j])}: value {i} is {values[i, j]}; UFF files (written by pyuff) "
                    f"cannot hold NaN or inf")
    sets = []
    for j, c in enumerate(channels):
        where = f"channel {_ch(c)}"
        node, direction = _uff_dir(name, where, None if records.locations is None else records.locations[j])
        ref_node, ref_dir = _uff_dir(name, f"{where}: reference",
                                     None if records.references is None else records.references[j])
        sets.append({"type": 58, "func_type": ftype, "id1": c, "rsp_node": node, "rsp_dir": direction,
                     "ref_node": ref_node, "ref_dir": ref_dir, "rsp_ent_name": "NONE", "ref_ent_name": "NONE",
                     "abscissa_spacing": 1, "abscissa_spec_data_type": xtype, "ordinate_spec_data_type": 0,
                     "orddenom_spec_data_type": 0, "z_axis_spec_data_type": 0,
                     "data": np.ascontiguousarray(values[:, j]), "x": x.copy()})
    try:
        pyuff.UFF(str(path)).write_sets(sets, mode="overwrite")
    except Exception as exc:  # noqa: BLE001  (pyuff: any failure becomes a one-line error)
        _fail(name, f"cannot write the UFF file: {exc}")


# --------------------------------------------------------------------------
# Sensors
# --------------------------------------------------------------------------
def read_sensors(path, records) -> SensorMap:
    """Read a sensors file (JSON, see the module's description): which channel of ``records``
    measures which model node and DOF, with which sign."""
    from cre_nlp.io.testfiles import SENSOR_DOFS

    data, name = read_json(path)
    ck = Checker(name)
    ck.obj(data, "", ("sensors",))
    items = ck.lst(data["sensors"], "sensors", nonempty=True)
    rname, n = records.source, records.n_channels
    index = {c: j for j, c in enumerate(records.channels)}
    channels, sensors, signs = [], [], []
    by_channel, by_dof = {}, {}
    named = None
    for k, item in enumerate(items):
        where = f"sensor {k + 1}"
        ck.obj(item, where, ("node", "dof"), ("channel", "sign"))
        has = "channel" in item
        if named is None:
            named = has
        elif has != named:
            ck.fail(where, f"{'has' if has else 'has no'} \"channel\" but sensor 1 {'has none' if has else 'has one'}; "
                           f"give it for every sensor or for none (then sensor k is channel k)")
        node = ck.integer(item["node"], f"{where}: node")
        dof = ck.dof(item["dof"], f"{where} (node {node})", names=SENSOR_DOFS)
        sign = 1.0
        if "sign" in item:
            s = item["sign"]
            if isinstance(s, bool) or not isinstance(s, (int, float)) or s not in (1, -1):
                ck.bad(f"{where}: sign", f"must be 1 or -1, got {describe(s)}")
            sign = float(s)
        if has:
            c = item["channel"]
            if isinstance(c, str):
                if c not in index:
                    hint = f" (channel number {c}: write it without quotes)" if c.strip().isdigit() else ""
                    ck.fail(where, f"unknown channel {describe(c)} in {rname}{hint}; known: {known(records.channels)}")
                j = index[c]
            elif isinstance(c, int) and not isinstance(c, bool):
                if not 1 <= c <= n:
                    ck.fail(where, f"channel {c} is out of range: {rname} has {n} channel{'s' if n != 1 else ''} "
                                   f"(1 to {n})")
                j = c - 1
            else:
                ck.bad(f"{where}: channel", f"must be a channel name (string) or a 1-based channel number "
                                            f"(integer), got {describe(c)}")
        else:
            if len(items) > n:
                ck.fail("", f"{len(items)} sensors but {rname} has {n} channel{'s' if n != 1 else ''}; give "
                            f"each sensor its \"channel\"")
            j = k
        if j in by_channel:
            ck.fail(where, f"channel {_ch(records.channels[j])} is also sensor {by_channel[j] + 1}; "
                           f"a channel measures one DOF")
        if (node, dof) in by_dof:
            ck.fail(where, f"node {node} {dof} is listed twice (also sensor {by_dof[(node, dof)] + 1})")
        by_channel[j], by_dof[(node, dof)] = k, k
        channels.append(j)
        sensors.append((node, dof))
        signs.append(sign)
    return _sensor_map(records, channels, sensors, signs, name)


def _sensor_map(records, channels, sensors, signs, source):
    used = set(channels)
    return SensorMap(np.array(channels, dtype=np.int64), tuple(sensors), np.array(signs, dtype=float), source,
                     names=tuple(records.channels[j] for j in channels),
                     unused=tuple(c for j, c in enumerate(records.channels) if j not in used))


def sensors_from_records(records) -> SensorMap:
    """The sensors the records' own locations give (UFF 58 response nodes and directions; a negative
    direction is sign -1).  Channels without a location (scalar) are unused."""
    name = records.source
    if records.locations is None or all(loc is None for loc in records.locations):
        _fail(name, "the records give no sensor locations (UFF 58 response node and direction): "
                    "give --sensors FILE")
    channels, sensors, signs, first = [], [], [], {}
    for j, loc in enumerate(records.locations):
        if loc is None:
            continue
        node, dof, sign = loc
        if (node, dof) in first:
            _fail(name, f"channels {_ch(records.channels[first[(node, dof)]])} and {_ch(records.channels[j])} "
                        f"both measure node {node} {dof}; give --sensors FILE to choose")
        first[(node, dof)] = j
        channels.append(j)
        sensors.append((int(node), str(dof)))
        signs.append(-1.0 if sign < 0 else 1.0)
    return _sensor_map(records, channels, sensors, signs, name)


_TAG = "<<sensors>>"
_SENSOR_MSG = re.compile(re.escape(_TAG) + r": sensor (\d+)(?: \(([^()]*)\))?(.*)$", re.DOTALL)


def check_against_model(sensor_map, model):
    """The model DOF index of each sensor (``ParametricModel.sensor_index``; a frame is taken by
    its ``parametric()``).  A sensor on a node not in the model, on a DOF fixed by a support or on
    a DOF the model lacks raises ``InputError`` naming the sensors' file, the sensor and its channel."""
    pm = model.parametric()
    try:
        return pm.sensor_index(sensor_map.sensors, source=_TAG)
    except InputError as exc:
        msg = str(exc)
        m = _SENSOR_MSG.match(msg)
        if m is None:
            raise InputError(msg.replace(_TAG, sensor_map.source)) from None
        k = int(m.group(1))
        ch = sensor_map.names[k - 1] if len(sensor_map.names) >= k else int(sensor_map.channels[k - 1]) + 1
        inner = f"channel {_ch(ch)}" + (f", {m.group(2)}" if m.group(2) else "")
        raise InputError(f"{sensor_map.source}: sensor {k} ({inner}){m.group(3)}") from None
