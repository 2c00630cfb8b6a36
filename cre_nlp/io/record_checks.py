"""The checks every record file gets, whatever its format (``cre_nlp.io.records``,
``cre_nlp.io.record_uff``), and their one-line messages.

Records must hold at least ``MIN_SAMPLES`` samples (or frequency lines) of
finite values, no channel constant, channel names distinct; a time axis must
increase with a uniform step (``TIME_STEP_RTOL``); a sampling rate given and
one the file gives must agree (``FS_RTOL``; UFF: ``UFF_FS_RTOL``).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, NoReturn

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.io.jsonfile import describe

if TYPE_CHECKING:
    from cre_nlp.identify.records import Records

__all__ = [
    "FS_RTOL",
    "MIN_SAMPLES",
    "TIME_COLUMNS",
    "TIME_STEP_RTOL",
    "UFF_FS_RTOL",
    "channel_name",
    "check_distinct",
    "checked",
    "fail",
    "g6",
    "given_fs",
    "refuse_transposed",
    "sampling_rate",
    "too_few",
    "uniform_rate",
]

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


# --------------------------------------------------------------------------
# Messages
# --------------------------------------------------------------------------
def fail(name: str, msg: str) -> NoReturn:
    """Raise the one-line ``InputError`` "name: msg"."""
    raise InputError(" ".join(f"{name}: {msg}".split()))  # one line whatever a library said


def channel_name(channel: object) -> str:
    """A channel name as messages show it."""
    return describe(str(channel))


def g6(x: float) -> str:
    """``x`` with 6 significant digits."""
    return f"{x:.6g}"


# --------------------------------------------------------------------------
# Checks shared by every format
# --------------------------------------------------------------------------
def given_fs(name: str, fs: object) -> float | None:
    """The ``fs`` argument checked: None, or a finite number > 0 (Hz)."""
    if fs is None:
        return None
    if isinstance(fs, (bool, np.bool_)) or not isinstance(fs, (int, float, np.integer, np.floating)):
        fail(name, f"the sampling rate fs must be a number of Hz, got {fs!r}")
    fs = float(fs)
    if not (math.isfinite(fs) and fs > 0):
        fail(name, f"the sampling rate fs must be a finite number > 0 Hz, got {fs!r}")
    return fs


def sampling_rate(name: str, given: float | None, found: float | None, what: str, rtol: float = FS_RTOL,
                  where: str = "a time column (t, time)") -> float:
    """The sampling rate, Hz: ``found`` (from the file, ``what`` saying where; None: none there)
    or ``given`` (the checked ``fs`` argument); both: they must agree within ``rtol``, and
    ``given`` is used.  Neither: an error saying to give ``--fs`` or ``where``."""
    if found is None:
        if given is None:
            fail(name, f"no sampling rate: give --fs HZ{f' or {where}' if where else ''}")
        return given
    if not (math.isfinite(found) and found > 0):
        fail(name, f"{what} gives a sampling rate of {found!r} Hz; it must be finite and > 0")
    if given is not None and abs(given - found) > rtol * found:
        fail(name, f"--fs {g6(given)} Hz disagrees with {what}, which gives {found:.9g} Hz "
                   f"(relative difference {abs(given - found) / found:.2g}); give one or make them agree")
    return found if given is None else given


def too_few(name: str, n: int, frf: bool = False) -> NoReturn:
    """Raise the error of ``n`` samples (``frf``: frequency lines), fewer than ``MIN_SAMPLES``."""
    what = "frequency lines" if frf else "samples"
    fail(name, f"{n} {what} per channel; at least {MIN_SAMPLES} are needed")


def uniform_rate(name: str, t: np.ndarray, what: str, where: Callable[[int], str]) -> tuple[float, float]:
    """(fs, t0) of the time axis ``t`` (s; ``what`` names it, ``where(i)`` its i-th entry): it must
    increase with a uniform step (``TIME_STEP_RTOL``)."""
    t = np.asarray(t, dtype=float)
    n = t.size
    if n < 2:
        too_few(name, n)
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        fail(name, f"{what}: {where(bad[0])} is {t[bad[0]]!r}; times must be finite numbers of seconds")
    steps = np.diff(t)
    down = np.flatnonzero(steps <= 0)
    if down.size:
        i = down[0]
        fail(name, f"{what} does not increase: {where(i + 1)} is {g6(t[i + 1])} s after {g6(t[i])} s")
    typical = float(np.median(steps))  # a gap or a jump stands out against it, not against the mean
    tol = TIME_STEP_RTOL * typical + 4 * np.spacing(max(abs(t[0]), abs(t[-1])))
    off = np.flatnonzero(np.abs(steps - typical) > tol)
    if off.size:
        i = off[0]
        fail(name, f"{what} is not uniform: the step from {where(i)} to {where(i + 1)} is {g6(steps[i])} s, "
                   f"the median step {g6(typical)} s (relative difference {abs(steps[i] - typical) / typical:.2g}; "
                   f"at most {TIME_STEP_RTOL:g} is accepted): missing samples, or times written with too few digits?")
    return (n - 1) / (t[-1] - t[0]), float(t[0])


def refuse_transposed(name: str, shape: tuple) -> None:
    """An array of more columns (channels) than rows (samples) is refused: it is probably transposed."""
    rows, cols = shape
    if cols > rows:
        fail(name, f"{rows} rows (samples) and {cols} columns (channels): more channels than samples; "
                   f"is the array transposed? Records are (n_samples, n_channels)")


def check_distinct(name: str, channels: tuple | list) -> None:
    """Channel names must be distinct: the first repeated one is an error."""
    first = {}
    for j, c in enumerate(channels):
        if c in first:
            fail(name, f"channel name {channel_name(c)} appears twice (channels {first[c] + 1} and {j + 1}); "
                       f"channel names must be distinct")
        first[c] = j


def checked(name: str, rec: Records, line: Callable[[int], int] | None = None) -> Records:
    """``rec`` after the checks of every format: distinct names, enough samples, finite values (the
    first NaN or inf named by channel, sample index and time; ``line(i)``: the file line of sample i),
    no constant channel."""
    data = rec.data
    n, m = data.shape
    if len(rec.channels) != m:  # pragma: no cover - the readers build them together
        fail(name, f"{len(rec.channels)} channel names for {m} channels")
    check_distinct(name, rec.channels)
    frf = rec.kind == "frf"
    if n < MIN_SAMPLES:
        too_few(name, n, frf)
    finite = np.isfinite(data)
    if not finite.all():
        i, j = (int(v) for v in np.argwhere(~finite)[0])
        v = data[i, j]
        what = "NaN" if np.isnan(v) else "not finite" if frf else str(float(v))
        if frf:
            at = f"frequency line {i} (f = {g6(rec.freq[i])} Hz)"
        else:
            at = f"sample index {i} (t = {g6(rec.t0 + i / rec.fs)} s{'' if line is None else f', line {line(i)}'})"
        fail(name, f"channel {channel_name(rec.channels[j])}: {at} is {what}; records must be finite")
    flat = np.flatnonzero(np.all(data == data[:1], axis=0))
    if flat.size:
        j = flat[0]
        v = data[0, j]
        fail(name, f"channel {channel_name(rec.channels[j])} is constant (every {'line' if frf else 'sample'} is "
                   f"{g6(v) if not frf else v}): a dead or disconnected sensor? Remove the channel")
    return rec
