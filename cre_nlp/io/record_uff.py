"""Records in universal files: one dataset 58 per channel (``cre_nlp.io.records`` reads and writes
them through ``read_uff_records`` and ``write_uff_records``).

``.uff`` / ``.unv``: universal files, read with ``pyuff`` (the extra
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

A damaged file is refused as the modes' UFF reader refuses it (``cre_nlp.io.uff_format``).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cre_nlp.errors import require
from cre_nlp.identify.records import Records
from cre_nlp.io.files import read_bytes
from cre_nlp.io.record_checks import (
    FS_RTOL,
    MIN_SAMPLES,
    UFF_FS_RTOL,
    channel_name,
    check_distinct,
    checked,
    fail,
    g6,
    sampling_rate,
    too_few,
    uniform_rate,
)
from cre_nlp.io.uff_format import pyuff_sets, split_datasets

__all__ = ["DIRECTIONS", "read_uff_records", "write_uff_records"]

#: UFF response directions 1..6.
DIRECTIONS = ("ux", "uy", "uz", "rx", "ry", "rz")
_FUNCTIONS = {0: "general", 1: "time response", 2: "auto spectrum", 3: "cross spectrum", 4: "FRF",
              5: "transmissibility", 6: "coherence", 7: "auto correlation", 8: "cross correlation",
              9: "PSD", 10: "ESD", 11: "probability density", 12: "spectrum"}


def _pyuff(name):
    """pyuff, or the one-line error of the missing extra, naming the file."""
    return require("pyuff", "uff", f"{name}: reading or writing UFF files")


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
        fail(name, f"{where}: the {what} is {v!r}, not a whole number")
    return round(f)


def _real(name, where, d, key, what):
    v = d.get(key)
    f = _float(v)
    if not math.isfinite(f):
        fail(name, f"{where}: the {what} is {v!r}, not a finite number")
    return f


def _location(name, where, node, direction, what):
    """``(node, dof, sign)`` of a UFF node and direction (``what``: "response" or "reference");
    None for a scalar (direction 0)."""
    if direction == 0:
        return None
    if abs(direction) > 6:
        fail(name, f"{where}: {what} direction {direction} is not one of -6 to 6 "
                   f"(1 to 6: {' '.join(DIRECTIONS)}; negative: the opposite sense; 0: scalar)")
    return (int(node), DIRECTIONS[abs(direction) - 1], 1 if direction > 0 else -1)


def _loc_name(loc):
    node, dof, sign = loc
    return f"{node}{'-' if sign < 0 else ''}{dof}"


def _uff_sets(path, name, raw):
    """The file's datasets 58, as (where, dataset dict): ``where`` names it in messages."""
    pyuff = _pyuff(name)
    blocks = split_datasets(name, raw)  # a truncated file or text outside the datasets: a one-line error
    uff, types = pyuff_sets(pyuff, path, name, blocks)
    idx = [j for j, t in enumerate(types) if t == 58]
    if not idx:
        found = {}
        for t in types:
            found[t] = found.get(t, 0) + 1
        listing = ", ".join(f"{t} (x{n})" if n > 1 else str(t) for t, n in found.items())
        fail(name, f"no dataset 58 (function at a nodal DOF: time records or FRFs) in the file; it holds "
                   f"dataset{'s' if len(found) > 1 else ''} {listing}")
    sets = []
    for k, j in enumerate(idx, 1):
        where = f"dataset 58 record {k} (line {blocks[j].line})"
        try:
            d = uff.read_sets(j)
        except Exception as exc:  # noqa: BLE001  (pyuff: any failure becomes a one-line error)
            fail(name, f"{where}: cannot be read (pyuff: {exc}); is the record garbled?")
        sets.append((where, d))
    return sets


def read_uff_records(path: str | Path, fs: float | None) -> Records:
    """The records of a UFF file (its datasets 58: time responses or FRFs); ``fs``: the checked
    sampling rate given, or None."""
    raw, name = read_bytes(path)
    if not raw.strip():
        fail(name, "the file is empty")
    sets = _uff_sets(path, name, raw)
    funcs = [_whole(name, w, d, "func_type", "function type") for w, d in sets]
    for (where, _), ft in zip(sets, funcs):
        if ft not in (1, 4):
            fail(name, f"{where}: function type {ft} ({_FUNCTIONS.get(ft, 'unknown')}) cannot be read; "
                       f"records are time responses (1) or FRFs (4)")
    if 1 in funcs and 4 in funcs:
        fail(name, f"mixes time responses (function type 1: dataset 58 record {funcs.index(1) + 1}) and FRFs "
                   f"(function type 4: record {funcs.index(4) + 1}); give one kind per file")
    frf = funcs[0] == 4
    if frf and fs is not None:
        fail(name, "holds FRFs (function type 4): a sampling rate (--fs) does not apply")
    cols, locs, refs, axes, ids = [], [], [], [], []
    for where, d in sets:
        col, loc, ref, axis, ident = _channel(name, where, d, frf)
        cols.append(col)
        locs.append(loc)
        if frf:
            refs.append(ref)
        axes.append(axis)
        ids.append(ident)
    names = _channel_names(locs, ids)
    for j in range(1, len(cols)):
        if cols[j].size != cols[0].size:
            fail(name, f"channels of different lengths: {channel_name(names[0])} has {cols[0].size} "
                       f"{'lines' if frf else 'samples'}, {channel_name(names[j])} has {cols[j].size}")
    check_distinct(name, names)
    n = cols[0].size
    if n < MIN_SAMPLES:
        too_few(name, n, frf)
    data = np.column_stack(cols)
    locations = tuple(locs) if any(loc is not None for loc in locs) else None
    if frf:
        return _frf_records(name, data, names, locations, refs, axes)
    return _time_records(name, data, names, locations, axes, fs)


def _channel(name, where, d, frf):
    """(values, location, reference (FRFs) or None, abscissa (start, step or None, values or None),
    ID line 1) of one dataset 58."""
    n_pts = _whole(name, where, d, "num_pts", "number of values")
    y = d.get("data")
    y = np.asarray([] if y is None else y)
    if y.ndim != 1 or y.size != n_pts:
        fail(name, f"{where}: {y.size} values where its header says {n_pts} (record cut short?)")
    if y.dtype.kind not in "biufc":
        fail(name, f"{where}: the values are not numbers")
    if not frf and np.iscomplexobj(y):
        fail(name, f"{where}: a time response with complex values; time records are real")
    col = y.astype(complex if frf else float)
    loc = _location(name, where, _whole(name, where, d, "rsp_node", "response node"),
                    _whole(name, where, d, "rsp_dir", "response direction"), "response")
    ref = None
    if frf:
        ref = _location(name, where, _whole(name, where, d, "ref_node", "reference node"),
                        _whole(name, where, d, "ref_dir", "reference direction"), "reference")
    if _whole(name, where, d, "abscissa_spacing", "abscissa spacing") == 1:
        inc = _real(name, where, d, "abscissa_inc", "abscissa increment")
        start = _real(name, where, d, "abscissa_min", "abscissa minimum")
        if not inc > 0:
            fail(name, f"{where}: the abscissa increment ({'frequency' if frf else 'time'} step) is "
                       f"{g6(inc)}; it must be > 0")
        axis = (start, inc, None)
    else:
        x = np.asarray(d.get("x"), dtype=float).reshape(-1)
        if x.size != n_pts:
            fail(name, f"{where}: {x.size} abscissa values for {n_pts} values (record cut short?)")
        if frf:
            if not (np.all(np.isfinite(x)) and np.all(np.diff(x) > 0)):
                fail(name, f"{where}: the frequencies (abscissa values) do not increase")
            axis = (float(x[0]), None, x)
        else:
            rate, start = uniform_rate(name, x, f"{where}: the time axis (abscissa)", lambda i: f"value {i}")
            axis = (start, 1.0 / rate, None)
    return col, loc, ref, axis, str(d.get("id1", "")).strip()


def _channel_names(locs, ids):
    """The channels' names: ID line 1 when each channel has its own, else node and direction."""
    if all(i and i.upper() != "NONE" for i in ids) and len(set(ids)) == len(ids):
        return ids
    return [_loc_name(loc) if loc is not None else i if i and i.upper() != "NONE" else str(k + 1)
            for k, (loc, i) in enumerate(zip(locs, ids))]


def _frf_records(name, data, names, locations, refs, axes):
    """FRF records: every channel on the first one's frequency lines."""
    n = data.shape[0]

    def axis(a):
        return a[2] if a[2] is not None else a[0] + np.arange(n) * a[1]

    freq = axis(axes[0])
    step = (freq[-1] - freq[0]) / (n - 1)
    for j in range(1, len(axes)):
        off = np.flatnonzero(np.abs(axis(axes[j]) - freq) > FS_RTOL * step)
        if off.size:
            i = off[0]
            fail(name, f"channel {channel_name(names[j])} has other frequency lines than channel "
                       f"{channel_name(names[0])} (line {i}: {g6(axis(axes[j])[i])} Hz, not {g6(freq[i])} Hz)")
    rec = Records(data, None, tuple(names), locations, kind="frf", freq=freq,
                  references=tuple(refs) if any(r is not None for r in refs) else None, source=name)
    return checked(name, rec)


def _time_records(name, data, names, locations, axes, fs):
    """Time records: every channel at the first one's time step and start."""
    start, inc = axes[0][0], axes[0][1]
    for j in range(1, len(axes)):
        if abs(axes[j][1] - inc) > FS_RTOL * inc:
            fail(name, f"channel {channel_name(names[j])} has a time step of {g6(axes[j][1])} s but channel "
                       f"{channel_name(names[0])} has {g6(inc)} s; the channels must share one sampling rate")
        if abs(axes[j][0] - start) > 0.5 * inc:
            fail(name, f"channel {channel_name(names[j])} starts at t = {g6(axes[j][0])} s but channel "
                       f"{channel_name(names[0])} at t = {g6(start)} s: the records are not simultaneous")
    rate = sampling_rate(name, fs, 1.0 / inc, "the file's time step (abscissa increment)", UFF_FS_RTOL)
    return checked(name, Records(data, rate, tuple(names), locations, source=name, t0=start))


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------
def _uff_dir(name, where, loc):
    """UFF (node, direction) of a location ``(node, dof, sign)`` (None: scalar, 0 0)."""
    if loc is None:
        return 0, 0
    node, dof, sign = loc
    if isinstance(node, (bool, np.bool_)) or not isinstance(node, (int, np.integer)) or not 0 <= node < 10**10:
        fail(name, f"{where}: node {node!r} cannot be written to UFF (a whole number, 0 to 9999999999)")
    if dof not in DIRECTIONS:
        fail(name, f"{where}: dof {dof!r} has no UFF direction; choose from {', '.join(DIRECTIONS)}")
    if sign not in (1, -1):
        fail(name, f"{where}: sign {sign!r} must be 1 or -1")
    return int(node), (DIRECTIONS.index(dof) + 1) * int(sign)


def write_uff_records(path: str | Path, name: str, records: Records, data: np.ndarray, channels: tuple, frf: bool,
                      t: np.ndarray | None) -> None:
    """Write ``records`` (``data`` and ``channels`` checked by ``write_records``; ``t`` the time axis of
    time records) as one dataset 58 per channel."""
    pyuff = _pyuff(name)
    for c in channels:
        if not c.isprintable() or len(c) > 80 or not c.strip() or c.strip().upper() == "NONE" or c != c.strip():
            fail(name, f"channel name {channel_name(c)} cannot be written to UFF ID line 1 (1 to 80 printable "
                       f"characters, no leading or trailing blanks, not NONE)")
    if frf:
        if records.freq is None or len(records.freq) != data.shape[0]:
            fail(name, "the FRFs have no frequency axis of one value per line (freq)")
        x = np.asarray(records.freq, dtype=float)
        ftype, xtype, values = 4, 18, data.astype(complex)
    else:
        x, ftype, xtype, values = t, 1, 17, data.astype(float)
    finite = np.isfinite(values)
    if not finite.all():  # pyuff would write them as 0
        i, j = (int(v) for v in np.argwhere(~finite)[0])
        fail(name, f"channel {channel_name(channels[j])}: value {i} is {values[i, j]}; UFF files (written by pyuff) "
                   f"cannot hold NaN or inf")
    sets = []
    for j, c in enumerate(channels):
        where = f"channel {channel_name(c)}"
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
        fail(name, f"cannot write the UFF file: {exc}")
