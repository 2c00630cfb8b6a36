"""The universal file (UFF / UNV) as cre_nlp reads it: the six components of a node, the
warning of what is ignored, and the checks that come before pyuff parses a file.

A damaged file is refused, not read in part: before pyuff parses it, the file
is split at its -1 lines as pyuff splits it, and every dataset used is checked
field by field.  A dataset without its closing -1 line (a truncated file),
text outside any dataset, a record with fewer lines or values than its header
says, and a field that is not a finite number (not E-format, NaN, inf, longer
than its fixed-width field or than 40 characters, or beyond the largest float)
each raise an ``InputError`` naming the dataset and the line of the file.

``split_datasets`` splits a file into its datasets exactly as pyuff does,
``check_dataset`` checks one of them, ``pyuff_sets`` opens the file with pyuff
and checks that it sees the same datasets.  Used by ``cre_nlp.io.uff`` (modes)
and ``cre_nlp.io.record_uff`` (records).
"""
from __future__ import annotations

import itertools
import math
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import NamedTuple, NoReturn

import numpy as np

from cre_nlp.errors import InputError

__all__ = [
    "COMPONENTS",
    "MODAL",
    "WORDS",
    "UFFWarning",
    "check_dataset",
    "fail",
    "g6",
    "pyuff_sets",
    "show",
    "split_datasets",
]

#: The six values per node of dataset 55, in their order.
COMPONENTS = ("ux", "uy", "uz", "rx", "ry", "rz")
#: The components in words.
WORDS = {"ux": "x translation", "uy": "y translation", "uz": "z translation",
         "rx": "rotation about x", "ry": "rotation about y", "rz": "rotation about z"}
#: The analysis types of a dataset 55 that is a mode: normal mode, complex eigenvalue (first, second order).
MODAL = (2, 3, 7)


class UFFWarning(UserWarning):
    """Something in a UFF file was ignored or looks suspicious."""


def fail(name: str, msg: str) -> NoReturn:
    """Raise the one-line ``InputError`` "name: msg"."""
    raise InputError(" ".join(f"{name}: {msg}".split()))  # one line whatever pyuff said


def g6(x: float) -> str:
    """``x`` with 6 significant digits."""
    return f"{x:.6g}"


# --------------------------------------------------------------------------
# Checking the file line by line, before pyuff reads it
# --------------------------------------------------------------------------
# pyuff splits a file at its -1 lines and reads fixed-width fields: a record
# cut short, a missing terminator or a number that runs over its field is read
# silently as something else.  These checks find such damage and say where.
_DELIM = b"    -1"
_NUM = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_NUM_D = _NUM.replace("eE", "eEdD")  # datasets 164 and 2411 take D exponents too
_REAL, _REAL_D, _WHOLE = re.compile(_NUM), re.compile(_NUM_D), re.compile(r"[+-]?\d+")
#: The characters of numbers, for the quick test of a whole record at once (which float() then parses).
_CHARS = {False: str.maketrans("", "", "0123456789+-.eE "), True: str.maketrans("", "", "0123456789+-.eEdD ")}
_NOT_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_LONGEST = 40  # characters: no number in a free-format record is longer
_NEWLINE = re.compile(r"\r\n|\r|\n")
_ODD_BREAK = re.compile("[\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")  # line breaks pyuff also splits at
#: Record 8 of dataset 55 by analysis type: (name, what a non-finite value must be instead).
_HZ = "; it must be a finite number of Hz"
_RECORD8 = {2: (("frequency", _HZ), ("modal mass", ""), ("viscous damping ratio", ""), ("hysteretic damping ratio", "")),
            3: (("eigenvalue (real part)", ""), ("eigenvalue (imaginary part)", ""), ("modal A (real part)", ""),
                ("modal A (imaginary part)", ""), ("modal B (real part)", ""), ("modal B (imaginary part)", "")),
            5: (("frequency", _HZ),)}
_RECORD8[7] = _RECORD8[3]
_RECORD6 = tuple((w, "") for w in ("model type", "analysis type", "data characteristic", "specific data type",
                                    "data type", "number of values per node"))
_RECORD7 = (("number of integer values", ""), ("number of real values", ""))
_NODE_FIELDS = ("node number", "definition coordinate system", "displacement coordinate system", "colour",
                "x coordinate", "y coordinate", "z coordinate")
_UNIT_FIELDS = ("length factor", "force factor", "temperature factor", "temperature offset")


class _Dataset(NamedTuple):
    """One block of the file between -1 lines: its type, its number among its type (1, 2, ...), its
    position in the file (1, 2, ...), the line number of its opening -1 line and its bytes."""
    type: int | None
    k: int
    i: int
    line: int
    raw: bytes

    def where(self):
        """The dataset as messages name it."""
        return f"dataset {self.type} record {self.k} (dataset {self.i} in the file)"


class _Bad(Exception):
    """A record that cannot be read: its row in the dataset (0: the opening -1 line) and why."""

    def __init__(self, row, why):
        super().__init__(why)
        self.row, self.why = row, why


class _NotFinite(Exception):
    """A field holding NaN or inf: its row, what it is, its value and what it must be instead."""

    def __init__(self, row, what, value, after=""):
        super().__init__(what)
        self.row, self.what, self.value, self.after, self.mode = row, what, value, after, ""


def show(text: str) -> str:
    """``text`` quoted on one line, shortened when long."""
    return ascii(text) if len(text) <= 30 else f"{text[:12] + '...' + text[-6:]!a} ({len(text)} characters)"


def _number(row, text, whole=False, d_exp=False, what=("value", "")):
    """The value of one field; one that is not a finite number raises ``_Bad`` or ``_NotFinite``."""
    t = text.strip()
    if not t:
        raise _Bad(row, f"the {what[0]} is blank")
    if len(t) > _LONGEST:
        raise _Bad(row, f"{show(t)} is not a number")
    if not whole and _NOT_FINITE.fullmatch(t):
        v = float(t)
        raise _NotFinite(row, what[0], "NaN" if math.isnan(v) else str(v), what[1])
    if not (_WHOLE if whole else _REAL_D if d_exp else _REAL).fullmatch(t):
        raise _Bad(row, f"{show(t)} is not {'a whole number' if whole else 'a number'} (the {what[0]})")
    if whole:
        return int(t)
    v = float(t.replace("D", "E").replace("d", "e"))
    if not math.isfinite(v):
        raise _Bad(row, f"{show(t)} overflows: it is beyond the largest number, {sys.float_info.max:.4g}")
    return v


def _fields(row, line, width, most, need, whole=False, names=(), record="the record"):
    """The values of a fixed-width record: ``need`` to ``most`` fields of ``width`` characters."""
    text = line.rstrip()

    def name(j):
        return names[j] if j < len(names) else (f"value {j + 1}", "")

    for m in re.finditer(r"\S+", text):
        _token(row, m.group(), m.start(), width, whole, name(m.start() // width))
    cells = [text[i:i + width] for i in range(0, len(text), width)]
    for j, c in enumerate(cells):
        if len(c.split()) > 1 or (j and cells[j - 1][-1] != " " and c[0] not in " +-"):
            raise _Bad(row, f"the {name(j)[0]} is not a number in columns {j * width + 1}-{(j + 1) * width}: "
                            f"{show(c.strip())} (fields out of line?)")
    if len(cells) > most:
        raise _Bad(row, f"{record} has text after its {most} fields of {width} characters: "
                        f"{show(text[most * width:].strip())}")
    if len(cells) < need:
        raise _Bad(row, f"{record} has {len(cells)} value{'s' if len(cells) != 1 else ''} where {need} are "
                        f"needed (record cut short?)")
    return [_number(row, c, whole, what=name(j)) for j, c in enumerate(cells)]


def _token(row, token, col, width, whole, what):
    """Check one blank-delimited token of a fixed-width record (its first character in column ``col`` + 1):
    a number, or numbers that fill their fields and touch (a negative one after another)."""
    try:
        _number(row, token, whole, what=what)
    except _Bad:
        cuts = [0] + [p for p in range(1, len(token)) if (col + p) % width == 0] + [len(token)]
        pieces = [token[a:b] for a, b in itertools.pairwise(cuts)]
        ok = len(pieces) > 1 and all((_WHOLE if whole else _REAL).fullmatch(x) for x in pieces)
        if not (ok and (whole or all(x[0] in "+-" for x in pieces[1:]))):
            raise


def _all_finite(tokens, whole=False, d_exp=False):
    """Quick test: every token is a finite number of at most ``_LONGEST`` characters.  It does not say
    which one is not: the field-by-field checks find that."""
    if not tokens:
        return True
    text = " ".join(tokens)
    if max(map(len, tokens)) > _LONGEST or text.translate(_CHARS[d_exp]):
        return False  # a token too long, or a character no number has (nan, inf, letters, ...)
    if d_exp:
        tokens = text.replace("D", "E").replace("d", "e").split()
    try:  # over these characters numpy's conversion accepts exactly what _REAL (or _WHOLE) accepts
        values = np.array(tokens, dtype=np.int64 if whole else float)
    except (ValueError, OverflowError):
        return False
    return whole or bool(np.isfinite(values).all())


def _node_data_ok(lines, per):
    """Quick test of dataset 55's node data: node lines of one whole number, lines of ``per`` finite values
    in 13-character fields, each number ending at its field's end."""
    nodes, data = lines[10::2], lines[11::2]
    if len(nodes) != len(data) or not data:
        return not nodes
    rows = [s.rstrip() for s in data]
    if {len(s) for s in rows} != {13 * per}:
        return False
    text = "".join(rows)
    if " " in text[12::13] or not set(text[13::13]) <= set(" +-"):
        return False
    node_tokens, tokens = " ".join(nodes).split(), text.split()
    return (len(node_tokens) == len(nodes) and len(tokens) == per * len(data)
            and _all_finite(node_tokens, whole=True) and _all_finite(tokens))


def _check_55(lines):
    """Dataset 55: records 6 to 8 as their counts say, then for each node its number and a line of values."""
    if len(lines) < 10:
        raise _Bad(len(lines) - 1, f"the header ends after {max(len(lines) - 2, 0)} of its 8 lines (record cut short?)")
    rec6 = _fields(7, lines[7], 10, 6, 6, whole=True, names=_RECORD6, record="record 6")
    at, dtype, ndv = rec6[1], rec6[4], rec6[5]
    rec7 = _fields(8, lines[8], 10, 8, 2, whole=True, names=_RECORD7, record="record 7")
    n_int, n_real = rec7[0], rec7[1]
    if len(rec7) < min(2 + n_int, 8):
        raise _Bad(8, f"{len(rec7) - 2} integer values where it says {n_int} (record cut short?)")
    if not 0 <= n_real <= 6:
        raise _Bad(8, f"it says {n_real} real values in record 8; 0 to 6 (one line) can be read")
    per = ndv * (2 if dtype == 5 else 1)
    if dtype not in (2, 5) or not 0 < per <= 6:
        raise _Bad(7, f"data type {dtype} with {ndv} values per node cannot be read: real (2) or complex (5) "
                      f"data of at most 6 numbers (one line) per node")
    try:
        _fields(9, lines[9], 13, 6, n_real, names=_RECORD8.get(at, ()), record="record 8")
        if not _node_data_ok(lines, per):
            _node_data(lines, ndv, dtype == 5)
    except _NotFinite as exc:
        exc.mode = f" (mode {rec7[3]})" if at in MODAL and len(rec7) > 3 else ""
        raise


def _node_data(lines, ndv, cplx):
    """Dataset 55 from its 11th line on: a line with the node number, then a line of its values."""
    step = 2 if cplx else 1
    for r in range(10, len(lines), 2):
        node = _number(r, lines[r], whole=True, what=("node number", ""))
        if r + 1 == len(lines):
            raise _Bad(r, f"node {node} has no line of values: the record ends after its node number")
        names = [(f"shape of node {node}", f" ({WORDS[COMPONENTS[j // step]]})" if ndv in (3, 6) else "")
                 for j in range(ndv * step)]
        _fields(r + 1, lines[r + 1], 13, ndv * step, ndv * step, names=names,
                record=f"the line of node {node}")


def _check_nodes(lines, layout, d_exp=False):
    """Datasets 15 and 2411: 7 values per node (4 integers, then x, y, z), on lines of ``layout`` values."""
    tokens = " ".join(lines[2:]).split()
    if len(tokens) % 7 == 0 and _all_finite(tokens, d_exp=d_exp):
        return
    count, node, rows = 0, None, []
    for r in range(2, len(lines)):
        tokens = lines[r].split()
        if tokens:
            rows.append((r, len(tokens)))
        for t in tokens:
            j = count % 7
            node = t if j == 0 else node
            _number(r, t, d_exp=d_exp, what=(_NODE_FIELDS[j] + ("" if j == 0 else f" of node {node}"), ""))
            count += 1
    if count % 7:
        for n, (r, got) in enumerate(rows):
            want = layout[n % len(layout)]
            if got != want:
                raise _Bad(r, f"{got} values where a node record's line has {want} (incomplete node record?)")
        raise _Bad(rows[-1][0], f"node {node}: {count % 7} of its 7 values (the node record is cut short)")


def _check_18(lines):
    """Dataset 18: 4 lines per coordinate system (numbers, name, origin and +x point, +xz-plane point)."""
    if (len(lines) - 2) % 4:
        raise _Bad(len(lines) - 1, f"the last coordinate system has {(len(lines) - 2) % 4} of its 4 lines "
                                   f"(record cut short?)")
    for r in range(2, len(lines), 4):
        tokens = lines[r].split()
        if len(tokens) != 5:
            raise _Bad(r, f"{len(tokens)} values where a coordinate system's first line has 5")
        for t in tokens:
            _number(r, t)
        _fields(r + 2, lines[r + 2], 13, 6, 6, record="the origin and +x point line")
        _fields(r + 3, lines[r + 3], 13, 3, 3, record="the +xz-plane point line")


_MATRIX_ROWS = ("x axis", "y axis", "z axis", "origin")


def _check_2420(lines):
    """Dataset 2420: part UID and name; then 6 lines per coordinate system (label, type and colour; name;
    the 4 rows of 3 values of its transformation matrix, D exponents allowed)."""
    if len(lines) < 4:
        raise _Bad(len(lines) - 1, "the part records are missing (record cut short?)")
    for t in lines[2].split():
        _number(2, t, whole=True, what=("part UID", ""))
    if (len(lines) - 4) % 6:
        raise _Bad(len(lines) - 1, f"the last coordinate system has {(len(lines) - 4) % 6} of its 6 lines "
                                   f"(record cut short?)")
    for r in range(4, len(lines), 6):
        tokens = lines[r].split()
        if len(tokens) != 3:
            raise _Bad(r, f"{len(tokens)} values where a coordinate system's first line has 3 (label, type, colour)")
        for t, what in zip(tokens, ("coordinate system label", "coordinate system type", "colour")):
            _number(r, t, whole=True, what=(what, ""))
        for j, row in enumerate(_MATRIX_ROWS):
            tokens = lines[r + 2 + j].split()
            what = (f"{row} (row {j + 1} of the transformation matrix) of coordinate system {lines[r].split()[0]}", "")
            if len(tokens) != 3:
                raise _Bad(r + 2 + j, f"{len(tokens)} values where the {what[0]} has 3")
            for t in tokens:
                _number(r + 2 + j, t, d_exp=True, what=what)


def _check_164(lines):
    """Dataset 164: units code, description and temperature mode; then 4 factors (D exponents allowed)."""
    if len(lines) < 3:
        raise _Bad(len(lines) - 1, "the units record is missing (record cut short?)")
    _number(2, lines[2][:10], whole=True, what=("units code", ""))
    tokens = [(r, t) for r in range(3, len(lines)) for t in lines[r].split()]
    if len(tokens) < 4:
        raise _Bad(len(lines) - 1, f"{len(tokens)} unit factors where 4 are needed (record cut short?)")
    for j, (r, t) in enumerate(tokens):
        _number(r, t, d_exp=True, what=(_UNIT_FIELDS[j] if j < 4 else f"value {j + 1}", ""))


_CHECKS = {15: lambda lines: _check_nodes(lines, (7,)),
           2411: lambda lines: _check_nodes(lines, (4, 3), d_exp=True),
           18: _check_18, 55: _check_55, 164: _check_164, 2420: _check_2420}


def check_dataset(name: str, ds: _Dataset) -> None:
    """Check one dataset that we read: damage is an InputError naming the file, the dataset and the line."""
    text = ds.raw.decode("utf-8", errors="replace")  # as pyuff decodes it
    odd = _ODD_BREAK.search(text)
    try:
        if odd:
            raise _Bad(len(_NEWLINE.findall(text, 0, odd.start())),
                       f"a control character {odd.group()!a}: binary data, or a garbled file?")
        _CHECKS[ds.type](text.splitlines())  # \r\n, \r or \n: the same lines as the file's line numbers
    except _Bad as exc:
        fail(name, f"{ds.where()}: cannot be read: line {ds.line + exc.row}: {exc.why}")
    except _NotFinite as exc:
        fail(name, f"dataset {ds.type} record {ds.k}{exc.mode}: {exc.what} is {exc.value}{exc.after} "
                   f"(line {ds.line + exc.row})")


# --------------------------------------------------------------------------
# Splitting the file into datasets
# --------------------------------------------------------------------------
def _delimiters(raw):
    """Offsets of the -1 lines, found exactly as pyuff finds them, so that both see the same datasets."""
    out, n = [], len(raw)
    i = raw.find(_DELIM)
    while i != -1:
        j = i + 6
        if j == n or raw[j] in (10, 13) or (i + 80 < n and raw[j:i + 80] == b" " * 74):
            out.append(i)
        i = raw.find(_DELIM, i + 1)
    return out


def _line_counter(raw):
    """line_at(offset): the line number (1, 2, ...) of a byte offset; offsets asked for in increasing order."""
    state = [0, 1]

    def line_at(offset):
        a = state[0]
        state[1] += raw.count(b"\n", a, offset) + raw.count(b"\r", a, offset) - raw.count(b"\r\n", a, offset)
        state[0] = offset
        return state[1]

    return line_at


def split_datasets(name: str, raw: bytes) -> list:
    """The file's datasets, in order; a file that is not a row of blocks between -1 lines raises InputError."""
    marks = _delimiters(raw)
    if not marks:
        fail(name, "not a universal file (UFF): no datasets (blocks between lines holding -1) found")
    line_at, out, count = _line_counter(raw), [], {}
    for q in range(0, len(marks), 2):
        a = marks[q]
        _outside(name, raw, marks[q - 1] + 6 if q else 0, a, line_at, out[-1] if out else None)
        line = line_at(a)
        end = marks[q + 1] if q + 1 < len(marks) else len(raw)
        head = raw[a:min(end, a + 256)].splitlines()  # the -1 line and the dataset number
        try:
            t = int(head[1][:6])
        except (IndexError, ValueError):
            t = None
        k = count[t] = count.get(t, 0) + 1
        ds = _Dataset(t, k, len(out) + 1, line, raw[a:end])
        if q + 1 == len(marks):
            _unterminated(name, ds, line_at(len(raw)) - int(raw.endswith((b"\n", b"\r"))))
        if t is None:
            why = (f"{show(head[1].strip().decode('utf-8', errors='replace'))} is not a dataset number"
                   if len(head) > 1 else "an empty dataset: two -1 lines in a row (one too many, or one missing?)")
            fail(name, f"dataset {ds.i} in the file: cannot be read: line {line + (len(head) > 1)}: {why}")
        out.append(ds)
    _outside(name, raw, marks[-1] + 6, len(raw), line_at, out[-1])
    return out


def _outside(name, raw, start, end, line_at, before):
    """Bytes ``start:end`` lie outside any dataset (``before``: the dataset before them): they must be blank."""
    gap = raw[start:end]
    if not gap.strip():
        return
    line = line_at(start + len(gap) - len(gap.lstrip()))
    text = show(gap.strip().splitlines()[0].strip().decode("utf-8", errors="replace"))
    if before is None:
        fail(name, f"not a universal file (UFF): line {line}: {text} comes before the first dataset (-1 line)")
    fail(name, f"line {line}: {text} is outside any dataset, after {before.where()} (a -1 line missing, "
               f"or the file garbled?)")


def _unterminated(name, ds, last):
    """The last dataset has no closing -1 line."""
    if ds.type is None:
        fail(name, f"dataset {ds.i} in the file: cannot be read: line {last}: the file ends after its opening "
                   f"-1 line (file truncated?)")
    fail(name, f"{ds.where()}: cannot be read: line {last}: the file ends before the dataset's -1 terminator "
               f"(it starts at line {ds.line}; file truncated?)")


# --------------------------------------------------------------------------
# Reading the datasets
# --------------------------------------------------------------------------
def pyuff_sets(pyuff: ModuleType, path: str | Path, name: str, blocks: list) -> tuple:
    """(pyuff.UFF of ``path``, its dataset types), checked against our own split of the
    file into ``blocks`` (``split_datasets``): a one-line error where pyuff fails or disagrees."""
    try:
        uff = pyuff.UFF(str(path))
        types = [int(t) for t in uff.get_set_types()]
    except Exception as exc:  # noqa: BLE001  (pyuff raises bare Exceptions: one-line error)
        fail(name, f"not a readable universal file (UFF): {exc}")
    if types != [ds.type for ds in blocks]:
        fail(name, "not a readable universal file (UFF): pyuff splits it into other datasets than its -1 lines")
    return uff, types
