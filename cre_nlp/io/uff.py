"""Measured modes from universal files (UFF / UNV), as modal-test software writes them.

Read with ``pyuff``.  What is used:

* dataset 55 (data at nodes): every record with modal data is one mode --
  analysis type 2 (normal mode; frequency in Hz from record 8) or 3 / 7
  (complex eigenvalue; natural frequency |s| / 2 pi with the eigenvalue s in
  rad/s, and the complex shape turned into the real one closest to it);
  3 values per node (x, y, z translations) or 6 (and rotations about x, y, z).
  A node missing from a record is zero in that mode (UFF convention).
* dataset 15 or 2411 (nodes): coordinates, to map test nodes to model nodes,
  and each node's definition and displacement coordinate systems;
* dataset 18 or 2420 (coordinate systems, cartesian): node coordinates given
  in a local system, and shape values given in a node's displacement system,
  are turned into global ones (translations and rotations alike are rotated
  by the system's axes).  A dataset 18 system may be defined relative to
  another one (nested, to any depth); a dataset 2420 system is relative to the
  global one, its transformation matrix holding the local x, y, z axes in
  global coordinates in rows 1-3 and the origin in row 4.  A node on a
  cylindrical or spherical system is an error; a system number the file does
  not define is the global system (with a warning, except 1: I-DEAS's global);
* dataset 164 (units): coordinates are divided by its length factor (to metres).

The model sets which components are kept.  A plane frame in the x-y plane (a
``Frame2D``, or no model): x -> ``ux``, y -> ``uy``, rotation about z -> ``rz``;
non-zero out-of-plane components (z translation, rotations about x and y),
after the turn to global axes, are ignored with a ``UFFWarning``.  A 3D model
(``dim == 3``, or 3 coordinates per node: a ``Frame3D``, or a
``ParametricModel`` with ``dof_coords`` of 3 columns) keeps all six: ``ux uy
uz rx ry rz``, those its DOF labels name.  Test nodes map to model nodes in x,
y, z.  A component that is zero in every mode was not measured and is
dropped.  Anything wrong in a file raises ``InputError`` with one line naming
the file, the item and the problem.

A damaged file is refused, not read in part: before pyuff parses it, the file
is split at its -1 lines as pyuff splits it, and every dataset used is checked
field by field.  A dataset without its closing -1 line (a truncated file),
text outside any dataset, a record with fewer lines or values than its header
says, and a field that is not a finite number (not E-format, NaN, inf, longer
than its fixed-width field or than 40 characters, or beyond the largest float)
each raise an ``InputError`` naming the dataset and the line of the file.

``save_test_uff`` writes dataset 15 (when a model gives the coordinates) and
one dataset 55 (normal mode) per mode, in global axes: 3 values per node (x, y,
z translations), or 6 when a sensor is a rotation (``rx``, ``ry`` or ``rz``).
pyuff writes record values in the standard E13.5 format, i.e. 6 significant
digits: a round trip reproduces frequencies and every shape component to 5e-6
of its value.
"""
from __future__ import annotations

import itertools
import math
import re
import sys
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np

from cre_nlp.errors import InputError, require
from cre_nlp.io.files import read_bytes
from cre_nlp.data.testdata import TestData

__all__ = ["UFFWarning", "load_test_uff", "save_test_uff"]

#: The six values per node of dataset 55, in their order.
_COMPONENTS = ("ux", "uy", "uz", "rx", "ry", "rz")
_IN_PLANE = (0, 1, 5)  # ux, uy, rz: the plane frame's dofs
_PLURAL = ("x translations", "y translations", "z translations",
           "rotations about x", "rotations about y", "rotations about z")
_CS_TYPES = {0: "cartesian", 1: "cylindrical", 2: "spherical"}
#: A value after the turn to global axes at most this fraction of the largest
#: in its triple is round-off of the turn: it is set to zero (so that a plane
#: frame's z translations stay zero after a turn about z, say).
_ROUND_OFF = 1e-12
_WORDS = {"ux": "x translation", "uy": "y translation", "uz": "z translation",
          "rx": "rotation about x", "ry": "rotation about y", "rz": "rotation about z"}
_ANALYSIS = {0: "unknown", 1: "static", 2: "normal mode", 3: "complex eigenvalue", 4: "transient",
             5: "frequency response", 6: "buckling", 7: "complex eigenvalue (second order)"}
_MODAL = (2, 3, 7)
_WANTED = (15, 18, 55, 164, 2411, 2420)  # the datasets we read; others (58 FRFs, ...) are skipped unread
#: Default node tolerance for mapping by coordinates: this fraction of the
#: model's bounding-box diagonal.
DEFAULT_TOL_FRACTION = 0.01


class UFFWarning(UserWarning):
    """Something in a UFF file was ignored or looks suspicious."""


def _fail(name, msg):
    raise InputError(" ".join(f"{name}: {msg}".split()))  # one line whatever pyuff said


def _g(x):
    return f"{x:.6g}"


def _m(x):
    """A distance in metres, 4 digits."""
    return f"{x:.4g} m"


def _xyz(c):
    return "(" + ", ".join(_g(float(v)) for v in c) + ")"


def _pyuff():
    """pyuff, or the one-line error of the missing extra [uff]."""
    return require("pyuff", "uff", "reading or writing UFF files")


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


def _show(text):
    """``text`` quoted on one line, shortened when long."""
    return ascii(text) if len(text) <= 30 else f"{text[:12] + '...' + text[-6:]!a} ({len(text)} characters)"


def _number(row, text, whole=False, d_exp=False, what=("value", "")):
    """The value of one field; one that is not a finite number raises ``_Bad`` or ``_NotFinite``."""
    t = text.strip()
    if not t:
        raise _Bad(row, f"the {what[0]} is blank")
    if len(t) > _LONGEST:
        raise _Bad(row, f"{_show(t)} is not a number")
    if not whole and _NOT_FINITE.fullmatch(t):
        v = float(t)
        raise _NotFinite(row, what[0], "NaN" if math.isnan(v) else str(v), what[1])
    if not (_WHOLE if whole else _REAL_D if d_exp else _REAL).fullmatch(t):
        raise _Bad(row, f"{_show(t)} is not {'a whole number' if whole else 'a number'} (the {what[0]})")
    if whole:
        return int(t)
    v = float(t.replace("D", "E").replace("d", "e"))
    if not math.isfinite(v):
        raise _Bad(row, f"{_show(t)} overflows: it is beyond the largest number, {sys.float_info.max:.4g}")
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
                            f"{_show(c.strip())} (fields out of line?)")
    if len(cells) > most:
        raise _Bad(row, f"{record} has text after its {most} fields of {width} characters: "
                        f"{_show(text[most * width:].strip())}")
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
        exc.mode = f" (mode {rec7[3]})" if at in _MODAL and len(rec7) > 3 else ""
        raise


def _node_data(lines, ndv, cplx):
    """Dataset 55 from its 11th line on: a line with the node number, then a line of its values."""
    step = 2 if cplx else 1
    for r in range(10, len(lines), 2):
        node = _number(r, lines[r], whole=True, what=("node number", ""))
        if r + 1 == len(lines):
            raise _Bad(r, f"node {node} has no line of values: the record ends after its node number")
        names = [(f"shape of node {node}", f" ({_WORDS[_COMPONENTS[j // step]]})" if ndv in (3, 6) else "")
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


def _check(name, ds):
    """Check one dataset that we read: damage is an InputError naming the file, the dataset and the line."""
    text = ds.raw.decode("utf-8", errors="replace")  # as pyuff decodes it
    odd = _ODD_BREAK.search(text)
    try:
        if odd:
            raise _Bad(len(_NEWLINE.findall(text, 0, odd.start())),
                       f"a control character {odd.group()!a}: binary data, or a garbled file?")
        _CHECKS[ds.type](text.splitlines())  # \r\n, \r or \n: the same lines as the file's line numbers
    except _Bad as exc:
        _fail(name, f"{ds.where()}: cannot be read: line {ds.line + exc.row}: {exc.why}")
    except _NotFinite as exc:
        _fail(name, f"dataset {ds.type} record {ds.k}{exc.mode}: {exc.what} is {exc.value}{exc.after} "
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


def _blocks(name, raw):
    """The file's datasets, in order; a file that is not a row of blocks between -1 lines raises InputError."""
    marks = _delimiters(raw)
    if not marks:
        _fail(name, "not a universal file (UFF): no datasets (blocks between lines holding -1) found")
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
            why = (f"{_show(head[1].strip().decode('utf-8', errors='replace'))} is not a dataset number"
                   if len(head) > 1 else "an empty dataset: two -1 lines in a row (one too many, or one missing?)")
            _fail(name, f"dataset {ds.i} in the file: cannot be read: line {line + (len(head) > 1)}: {why}")
        out.append(ds)
    _outside(name, raw, marks[-1] + 6, len(raw), line_at, out[-1])
    return out


def _outside(name, raw, start, end, line_at, before):
    """Bytes ``start:end`` lie outside any dataset (``before``: the dataset before them): they must be blank."""
    gap = raw[start:end]
    if not gap.strip():
        return
    line = line_at(start + len(gap) - len(gap.lstrip()))
    text = _show(gap.strip().splitlines()[0].strip().decode("utf-8", errors="replace"))
    if before is None:
        _fail(name, f"not a universal file (UFF): line {line}: {text} comes before the first dataset (-1 line)")
    _fail(name, f"line {line}: {text} is outside any dataset, after {before.where()} (a -1 line missing, "
                f"or the file garbled?)")


def _unterminated(name, ds, last):
    """The last dataset has no closing -1 line."""
    if ds.type is None:
        _fail(name, f"dataset {ds.i} in the file: cannot be read: line {last}: the file ends after its opening "
                    f"-1 line (file truncated?)")
    _fail(name, f"{ds.where()}: cannot be read: line {last}: the file ends before the dataset's -1 terminator "
                f"(it starts at line {ds.line}; file truncated?)")


# --------------------------------------------------------------------------
# Reading the datasets
# --------------------------------------------------------------------------
def pyuff_sets(pyuff, path, name, blocks):
    """(pyuff.UFF of ``path``, its dataset types), checked against our own split of the
    file into ``blocks`` (``_blocks``): a one-line error where pyuff fails or disagrees."""
    try:
        uff = pyuff.UFF(str(path))
        types = [int(t) for t in uff.get_set_types()]
    except Exception as exc:  # noqa: BLE001  (pyuff raises bare Exceptions: one-line error)
        _fail(name, f"not a readable universal file (UFF): {exc}")
    if types != [ds.type for ds in blocks]:
        _fail(name, "not a readable universal file (UFF): pyuff splits it into other datasets than its -1 lines")
    return uff, types


def _open(path):
    """(name, list of (type, number among its type, dset)) of the datasets we use."""
    p = Path(path)
    raw, name = read_bytes(p)
    if not raw.strip():
        raise InputError(f"{name}: the file is empty")
    pyuff = _pyuff()
    blocks = _blocks(name, raw)
    for ds in blocks:
        if ds.type in _WANTED:
            _check(name, ds)
    uff, types = pyuff_sets(pyuff, p, name, blocks)
    sets = []
    for j, ds in enumerate(blocks):
        if ds.type not in _WANTED:
            continue
        try:
            d = uff.read_sets(j)
        except Exception as exc:  # noqa: BLE001  (pyuff: any failure becomes a one-line error)
            _fail(name, f"{ds.where()}: cannot be read (the dataset from line {ds.line} on; pyuff: {exc}); "
                        f"is the record garbled?")
        sets.append((ds.type, ds.k, d))
    if not any(t == 55 for t in types):
        found = {}
        for t in types:
            found[t] = found.get(t, 0) + 1
        listing = ", ".join(f"{t} (x{n})" if n > 1 else str(t) for t, n in found.items())
        _fail(name, f"no dataset 55 (data at nodes: the mode shapes) in the file; it holds dataset{'s' if len(found) > 1 else ''} {listing}")
    return name, sets


def _int_ids(name, where, values):
    out = []
    for v in np.asarray(values, dtype=float).reshape(-1):
        if not math.isfinite(v) or v != round(v):
            _fail(name, f"{where}: node number {v!r} is not an integer")
        out.append(round(v))
    return out


class _Systems:
    """The file's coordinate systems (datasets 18 and 2420), resolved to global ones on demand."""

    def __init__(self, name, sets):
        self.name, self.raw, self.done, self.undefined = name, {}, {}, set()
        for t, k, d in sets:
            where = f"dataset {t} record {k}"
            try:
                if t == 18:
                    for j, c in enumerate(_int_ids(name, where, d["cs_num"])):
                        self._add(c, where, (int(d["cs_type"][j]), int(d["ref_cs_num"][j]),
                                             ("points", np.asarray(d["ref_o"][j], float),
                                              np.asarray(d["x_point"][j], float), np.asarray(d["xz_point"][j], float))))
                elif t == 2420:
                    labels, types, mats = d["CS_sys_labels"], d["CS_types"], d["CS_matrices"]
                    if not len(labels) == len(types) == len(mats):
                        raise ValueError
                    for c, typ, mat in zip(_int_ids(name, where, labels), types, mats):
                        mat = np.asarray(mat, float)
                        if mat.shape != (4, 3):
                            raise ValueError
                        self._add(c, where, (int(typ), 0, ("matrix", mat)))
            except (KeyError, IndexError, TypeError, ValueError):
                _fail(name, f"{where}: incomplete coordinate system definition")

    def _add(self, c, where, definition):
        if c in self.raw:
            before, first = self.raw[c]
            same = before[:2] == definition[:2] and before[2][0] == definition[2][0] and all(
                np.array_equal(x, y) for x, y in zip(before[2][1:], definition[2][1:]))
            if not same:
                _fail(self.name, f"coordinate system {c} is defined twice, differently ({first} and {where})")
            return
        self.raw[c] = (definition, where)

    def resolve(self, c, chain=()):
        """(origin (3,), axes A (3, 3), type, where) of system ``c``: A's columns its axes in global."""
        if c in self.done:
            return self.done[c]
        if c not in self.raw:  # system 0, or a number the file does not define: the global system
            if c not in (0, 1):
                self.undefined.add(c)
            return np.zeros(3), np.eye(3), 0, ""
        if c in chain:
            _fail(self.name, f"coordinate systems {' -> '.join(map(str, chain + (c,)))} refer to each other in a loop")
        (typ, ref, (how, *values)), where = self.raw[c]
        if not all(np.all(np.isfinite(v)) for v in values):
            _fail(self.name, f"{where}: coordinate system {c} has NaN or inf in its definition")
        if how == "points":  # dataset 18: origin, a point on +x and one in the +xz half-plane, in system ref
            o, xp, xzp = values
            e1, v = xp - o, xzp - o
            e2 = -np.cross(e1, v)
            if np.linalg.norm(e1) == 0 or np.linalg.norm(e2) <= 1e-12 * np.linalg.norm(e1) * np.linalg.norm(v):
                _fail(self.name, f"{where}: coordinate system {c}: its origin, +x point and +xz-plane point are "
                                 f"collinear")
            e1 = e1 / np.linalg.norm(e1)
            e2 = e2 / np.linalg.norm(e2)
            A = np.column_stack([e1, e2, np.cross(e1, e2)])
        else:  # dataset 2420: rows 1-3 the axes in global, row 4 the origin
            A, o = values[0][:3].T, values[0][3]
            err = float(np.max(np.abs(A.T @ A - np.eye(3))))
            if err > 1e-6:
                _fail(self.name, f"{where}: coordinate system {c}: rows 1-3 of its transformation matrix are not "
                                 f"orthonormal axes (off by {_g(err)})")
            if np.linalg.det(A) < 0:
                _fail(self.name, f"{where}: coordinate system {c}: its axes (rows 1-3 of the transformation "
                                 f"matrix) are left-handed")
        o_ref, A_ref, _, _ = self.resolve(ref, chain + (c,))
        self.done[c] = (o_ref + A_ref @ o, A_ref @ A, typ, where)
        return self.done[c]

    def cartesian(self, c, what):
        """(origin, axes) of system ``c``; one that is not cartesian is an error naming ``what`` uses it."""
        o, A, typ, where = self.resolve(c)
        if typ != 0:
            kind = _CS_TYPES.get(typ, f"of type {typ}")
            _fail(self.name, f"{what} coordinate system {c} ({where}), which is {kind}: unsupported, only "
                             f"cartesian systems can be read")
        return o, A


def _coordinates(name, sets, systems):
    """(test node -> global coordinates (3,) in metres, or {} when the file has none;
    test node -> (displacement coordinate system, the dataset that says so))."""
    length = 1.0
    for t, k, d in sets:
        if t == 164:
            f = float(d.get("length", 1.0))
            if not (math.isfinite(f) and f > 0):
                _fail(name, f"dataset 164 record {k}: the length unit factor must be > 0, got {f!r}")
            length = f
    found = {15: {}, 2411: {}}  # node -> (coordinates, displacement cs, where), per dataset type
    for t, k, d in sets:
        if t not in (15, 2411):
            continue
        where = f"dataset {t} record {k}"
        try:
            ids = _int_ids(name, where, d["node_nums"])
            xyz = np.column_stack([np.asarray(d[c], float).reshape(-1) for c in ("x", "y", "z")])
            def_cs = np.asarray(d.get("def_cs", np.zeros(len(ids))), float).reshape(-1)
            dcs = np.asarray(d.get("disp_cs", np.zeros(len(ids))), float).reshape(-1)
        except (KeyError, TypeError, ValueError):
            _fail(name, f"{where}: incomplete node records")
        if xyz.shape[0] != len(ids):
            _fail(name, f"{where}: {len(ids)} node numbers but {xyz.shape[0]} coordinate triples")
        if len(def_cs) != len(ids) or len(dcs) != len(ids):
            _fail(name, f"{where}: {len(ids)} node numbers but {len(def_cs)} definition and {len(dcs)} "
                        f"displacement coordinate system numbers")
        for j, n in enumerate(ids):
            if not np.all(np.isfinite(xyz[j])):
                _fail(name, f"{where}: node {n}: coordinates {_xyz(xyz[j])} are not finite")
            o, A = systems.cartesian(int(def_cs[j]), f"{where}: node {n} is defined in")
            g = (o + A @ xyz[j]) / length
            prev = found[t].get(n)
            if prev is not None and np.max(np.abs(prev[0] - g)) > 1e-9 * max(1.0, np.max(np.abs(g))):
                _fail(name, f"{where}: node {n} is listed twice, at {_xyz(prev[0])} and {_xyz(g)}")
            found[t][n] = (g, int(dcs[j]), where)
    both = {**found[15], **found[2411]}  # dataset 2411 (double precision) takes precedence over 15
    return {n: v[0] for n, v in both.items()}, {n: v[1:] for n, v in both.items()}


def _to_global(name, modes, disp_cs, systems, kept):
    """Shape values given in their node's displacement coordinate system, turned to global axes in place.

    A local component zero in every mode was not measured; when a kept global component (``kept``:
    indices into ``_COMPONENTS``) takes both a measured and an unmeasured one, it is incomplete: warned."""
    partial = []
    for n, (c, where) in disp_cs.items():
        rows = [m["values"][n] for m in modes if n in m["values"]]
        if not c or not rows:
            continue
        _, A = systems.cartesian(c, f"{where}: node {n} has its displacements in")
        local = np.array(rows)
        on = np.abs(A) > _ROUND_OFF
        for first, words in ((0, "translations"), (3, "rotations")):
            part = slice(first, first + 3)
            measured = np.any(local[:, part] != 0, axis=0)
            mixed = [g for g in range(3) if first + g in kept and on[g, measured].any() and on[g, ~measured].any()]
            if mixed:
                which = " and ".join(_WORDS[_COMPONENTS[first + i]] for i in np.flatnonzero(measured))
                partial.append((n, c, words, which))
            for v in rows:
                g = A @ v[part]
                g[np.abs(g) <= _ROUND_OFF * np.max(np.abs(v[part]))] = 0.0
                v[part] = g
    if partial:
        n, c, words, which = partial[0]
        warnings.warn(f"{name}: at {len(partial)} node(s) the displacement coordinate system is turned from the "
                      f"global axes and only some of its {words} are measured (test node {n}, system {c}: "
                      f"{which} only); their global components mix the measured ones with the others, taken "
                      f"as zero", UFFWarning, stacklevel=3)


def _real_shape(v):
    """(real shape, relative size of the imaginary part left) of a complex shape."""
    flat = v.reshape(-1)
    s = np.sum(flat * flat)
    w = flat * np.exp(-0.5j * np.angle(s)) if s != 0 else flat
    norm = np.linalg.norm(w)
    return w.real.reshape(v.shape), (np.linalg.norm(w.imag) / norm if norm > 0 else 0.0)


def _modes(name, sets):
    """Every modal dataset-55 record: list of dict(label, freq, values {node: (6,) array})."""
    modes, skipped = [], {}
    for t, k, d in sets:
        if t != 55:
            continue
        try:
            at = int(d["analysis_type"])
        except (KeyError, TypeError, ValueError):
            _fail(name, f"dataset 55 record {k}: no analysis type in record 6")
        if at not in _MODAL:
            skipped[at] = skipped.get(at, 0) + 1
            continue
        mode_n = d.get("mode_n")
        label = f"dataset 55 record {k}" + (f" (mode {mode_n})" if mode_n is not None else "")
        ndv = int(d.get("n_data_per_node", 0))
        if ndv not in (3, 6):
            _fail(name, f"{label}: {ndv} values per node; mode shapes need 3 (x, y, z translations) "
                        f"or 6 (translations and rotations)")
        # frequency (Hz)
        if at == 2:
            f = float(d.get("freq", float("nan")))
            what = "frequency"
        else:
            eig = complex(d.get("eig", complex("nan")))
            if not (math.isfinite(eig.real) and math.isfinite(eig.imag)):
                _fail(name, f"{label}: eigenvalue {eig} is NaN or inf")
            f = abs(eig) / (2 * math.pi)
            what = f"frequency |eigenvalue| / 2 pi (eigenvalue {eig})"
        if not math.isfinite(f):
            _fail(name, f"{label}: {what} is {f}; it must be a finite number of Hz")
        if not f > 0:
            _fail(name, f"{label}: {what} must be > 0 Hz, got {_g(f)}")
        # shape
        try:
            nodes = [int(n) for n in np.asarray(d["node_nums"]).reshape(-1)]
            vals = np.column_stack([np.asarray(d[f"r{c + 1}"]).reshape(-1) for c in range(ndv)])
        except (KeyError, TypeError, ValueError):
            _fail(name, f"{label}: incomplete node data")
        if not nodes:
            _fail(name, f"{label}: no node data (every value zero)")
        if vals.shape[0] != len(nodes):
            _fail(name, f"{label}: {len(nodes)} node numbers but {vals.shape[0]} value sets")
        bad = ~np.isfinite(vals)
        if bad.any():
            j, c = np.argwhere(bad)[0]
            v = vals[j, c]
            kind = "NaN" if (np.isnan(v.real) or np.isnan(getattr(v, "imag", 0.0))) else "inf"
            _fail(name, f"{label}: shape of node {nodes[j]} is {kind} ({_WORDS[_COMPONENTS[c]]})")
        first = {}
        for j, n in enumerate(nodes):
            if n in first:
                _fail(name, f"{label}: node {n} appears twice")
            first[n] = j
        if np.iscomplexobj(vals):
            vals, imag = _real_shape(vals)
            if imag > 0.1:
                warnings.warn(f"{name}: {label}: the mode shape is complex (imaginary part {100 * imag:.0f} % "
                              f"of it after the best rotation); using its real part", UFFWarning, stacklevel=3)
        full = np.zeros((len(nodes), 6))
        full[:, :ndv] = vals.real
        modes.append({"label": label, "freq": f, "values": dict(zip(nodes, full))})
    if not modes:
        kinds = ", ".join(f"{n} of analysis type {a} ({_ANALYSIS.get(a, 'unknown')})" for a, n in skipped.items())
        _fail(name, f"dataset 55 holds no modes (analysis type 2 normal mode, or 3 / 7 complex eigenvalue): "
                    f"its records: {kinds}")
    if skipped:
        kinds = ", ".join(f"{n} of analysis type {a} ({_ANALYSIS.get(a, 'unknown')})" for a, n in skipped.items())
        warnings.warn(f"{name}: ignored the dataset 55 records that are not modes: {kinds}", UFFWarning, stacklevel=3)
    return modes


# --------------------------------------------------------------------------
# The model: its dimension, nodes and dofs
# --------------------------------------------------------------------------
class _ModelView(NamedTuple):
    """What the mapping needs of a model: ``dim`` (2: a plane frame in x-y, 3); ``nodes`` {id: global
    (x, y, z)}, NaN when unknown; ``supports`` {node: fixed dofs}; ``free`` the (node, dof) labels of
    its free dofs, or None (every dof a support does not fix); ``kept`` the components it has (indices
    into ``_COMPONENTS``)."""
    dim: int
    nodes: dict
    supports: dict
    free: frozenset | None
    kept: tuple
    name: str


def _padded(c):
    c = [float(v) for v in np.asarray(c, float).reshape(-1)[:3]]
    return np.array(c + [0.0] * (3 - len(c)))


def _dim_of(model, width, names, name, source):
    """2 or 3: ``model.dim``, else the width of its node coordinates, else its dof names."""
    dim = getattr(model, "dim", None)
    if dim is None and width in (2, 3):
        dim = width
    if dim is None:
        dim = 3 if names & {"uz", "rx", "ry"} else 2
    if dim not in (2, 3):
        _fail(name, f"model {source}: dimension {dim!r}; test data map onto 2D (x-y) or 3D models only")
    return int(dim)


def _model_view(model, name):
    """The model (a frame with ``nodes`` and ``supports``, or a ``ParametricModel``) as ``_ModelView``;
    ``name``: the UFF file's, for the messages."""
    if model is None:
        return None
    source = getattr(model, "source", None) or getattr(model, "name", None) or "model"
    if hasattr(model, "dof_labels"):  # a ParametricModel: its labels are its free dofs
        labels = tuple(tuple(lab) for lab in model.dof_labels)
        frame = getattr(model, "frame", None)
        coords = getattr(model, "dof_coords", None)
        coords = None if coords is None else np.asarray(coords, float)
        if coords is not None and (coords.ndim != 2 or coords.shape[0] != len(labels)):
            _fail(name, f"model {source}: dof_coords has shape {coords.shape}, expected ({len(labels)}, 3)")
        nodes = {}
        for i, (n, _) in enumerate(labels):
            if n not in nodes or (coords is not None and not np.all(np.isfinite(nodes[n]))):
                nodes[n] = np.full(3, np.nan) if coords is None else _padded(coords[i])
        if frame is not None and hasattr(frame, "nodes"):
            nodes.update({n: _padded(c) for n, c in frame.nodes.items()})
        names = {d for _, d in labels}
        width = None if coords is None else coords.shape[1]
        dim = _dim_of(model if hasattr(model, "dim") else frame, width, names, name, source)
        supports = dict(getattr(frame, "supports", {}) or {})
        free = frozenset(labels)
    elif hasattr(model, "nodes") and hasattr(model, "supports"):  # a frame
        nodes = {n: _padded(c) for n, c in model.nodes.items()}
        first = next(iter(model.nodes.values()), ())
        names = set(getattr(model, "dof_names", ()) or ())
        dim = _dim_of(model, len(first), names, name, source)
        supports, free = dict(model.supports), None
        names = names or set(_COMPONENTS if dim == 3 else (_COMPONENTS[c] for c in _IN_PLANE))
    else:
        _fail(name, f"the model to map the test nodes onto must be a frame model (with nodes and supports) "
                    f"or a ParametricModel, got {type(model).__name__}")
    allowed = range(6) if dim == 3 else _IN_PLANE
    kept = tuple(c for c in allowed if _COMPONENTS[c] in names)
    if not kept:
        _fail(name, f"model {source}: no dof is named {', '.join(_COMPONENTS[c] for c in allowed)} (its dof "
                    f"names: {_short(sorted({str(d) for _, d in free or ()}))}), so the test data cannot be "
                    f"mapped onto it")
    return _ModelView(dim, nodes, supports, free, kept, getattr(model, "name", None) or source)


# --------------------------------------------------------------------------
# Mapping test nodes to model nodes
# --------------------------------------------------------------------------
def _map_nodes(name, nodes, coords, view, tol):
    """test node -> model node, for the measured test ``nodes``."""
    if view is None:
        if tol is not None:
            _fail(name, "a node tolerance needs a model to map the test nodes to")
        return {n: n for n in nodes}
    ids = [n for n, c in view.nodes.items() if np.all(np.isfinite(c))]  # the nodes with coordinates
    mxyz = np.array([view.nodes[n] for n in ids]).reshape(-1, 3)
    span = float(np.linalg.norm(mxyz.max(axis=0) - mxyz.min(axis=0))) if ids else 0.0
    if tol is None and all(n in view.nodes for n in nodes):
        # by id; say so if the file's coordinates disagree with the model's
        far = [(n, float(np.linalg.norm(coords[n] - view.nodes[n]))) for n in nodes
               if n in coords and np.all(np.isfinite(view.nodes[n]))]
        far = [(n, dist) for n, dist in far if dist > DEFAULT_TOL_FRACTION * span]
        if far:
            n, dist = max(far, key=lambda x: x[1])
            warnings.warn(f"{name}: test nodes mapped to model nodes by id, but {len(far)} of them lie away from "
                          f"the model node of the same id (test node {n} at {_xyz(coords[n])} is {_m(dist)} "
                          f"from model node {n}); give a node tolerance to map by coordinates instead",
                          UFFWarning, stacklevel=3)
        return {n: n for n in nodes}
    default = tol is None
    if default:
        tol = DEFAULT_TOL_FRACTION * span
    else:
        tol = float(tol)
        if not (math.isfinite(tol) and tol > 0):
            _fail(name, f"the node tolerance must be a positive number of metres, got {tol!r}")
    tol_text = (f"{_m(tol)} (the default, 1 % of the model's size {_m(span)})" if default else _m(tol))
    if not coords:
        n = next((n for n in nodes if n not in view.nodes), nodes[0])
        why = "is not a model node" if n not in view.nodes else "must be mapped by coordinates (a tolerance was given)"
        _fail(name, f"test node {n} {why}, and the file has no node coordinates (dataset 15 or 2411) to map "
                    f"it by; model nodes: {_short(list(view.nodes))}")
    if not ids:
        n = next((n for n in nodes if n not in view.nodes), nodes[0])
        _fail(name, f"test node {n} must be mapped by coordinates, but the model {view.name!r} has no node "
                    f"coordinates (dof_coords); name its nodes in the file by model node ids")
    hint = ""
    txyz = np.array([coords[n] for n in nodes if n in coords])
    big = float(np.abs(mxyz).max())
    if len(txyz) and big > 0:
        ratio = float(np.abs(txyz).max()) / big
        if ratio > 10 or 0 < ratio < 0.1:
            hint = (f" (the test coordinates are about {float(f'{ratio:.2g}'):g} times the model's"
                    f"{': millimetres?' if 300 < ratio < 3000 else ''} a units dataset 164 "
                    f"converts them to metres)")
    out, by_model = {}, {}
    for n in nodes:
        if n not in coords:
            _fail(name, f"test node {n} has shape data but no coordinates in dataset 15 or 2411, so it cannot be "
                        f"mapped to a model node by coordinates")
        dist = np.linalg.norm(mxyz - coords[n], axis=1)
        j = int(np.argmin(dist))
        if dist[j] > tol:
            _fail(name, f"test node {n} at {_xyz(coords[n])} matches no model node within {tol_text}: the nearest "
                        f"is model node {ids[j]} at {_xyz(mxyz[j][:view.dim])}, {_m(float(dist[j]))} away{hint}")
        m = ids[j]
        if m in by_model:
            o = by_model[m]
            _fail(name, f"test nodes {o} and {n} both map to model node {m} ({_m(float(np.linalg.norm(mxyz[j] - coords[o])))} "
                        f"and {_m(float(dist[j]))} away; node tolerance {tol_text})")
        by_model[m] = n
        out[n] = m
    return out


def _short(ids, limit=12):
    ids = [str(i) for i in ids]
    return ", ".join(ids[:limit]) + (f", ... ({len(ids)} in all)" if len(ids) > limit else "")


def _ignored(name, data, nodes, modes, view):
    """Warn about components the model does not have that are not zero; return the kept ones."""
    kept = _IN_PLANE if view is None else view.kept
    plane = view is None or view.dim == 2
    kept_max = np.abs(data[:, list(kept), :]).max(axis=(0, 1))
    for c in range(6):
        if c in kept:
            continue
        a = np.abs(data[:, c, :])
        if not a.any():
            continue
        i, k = np.unravel_index(int(np.argmax(a)), a.shape)
        ratio = a[i, k] / kept_max[k] if kept_max[k] > 0 else float("inf")
        if plane and c not in _IN_PLANE:
            ref, why = "in-plane", "the model is a plane frame in x-y"
        else:
            ref, why = "kept", f"the model has no {_WORDS[_COMPONENTS[c]]} dofs"
        warnings.warn(f"{name}: {_PLURAL[c]} are not zero at {int(np.count_nonzero(a.any(axis=1)))} node(s) "
                      f"(largest: {_g(ratio)} times the largest {ref} value, node {nodes[i]}, {modes[k]['label']}); "
                      f"{why}, so they are ignored", UFFWarning, stacklevel=3)
    return kept


# --------------------------------------------------------------------------
# Public functions
# --------------------------------------------------------------------------
def load_test_uff(path, model=None, tol=None, n_modes=None):
    """Read measured modes from a UFF/UNV file: ``TestData`` (Hz, shapes per sensor).

    ``model``: a ``Frame2D`` (plane frame in x-y: ``ux``, ``uy``, ``rz`` are
    kept), a 3D model (``Frame3D``: all six components) or a
    ``ParametricModel`` (its ``dof_labels`` and ``dof_coords``; 3D when its
    coordinates have 3 columns).  Test nodes map to its nodes -- by id when
    every measured test node id is a model node and ``tol`` is None, else by
    nearest coordinates (dataset 15 / 2411; x, y, z) within ``tol`` metres
    (default 1 % of the model's bounding-box diagonal); no measured dof may be
    fixed by a support or missing from the model's dofs.  Without a model,
    the file is read as for a plane frame and sensors keep the file's node
    ids.  Shape values are turned from each node's displacement coordinate
    system to global axes first.  ``n_modes``: keep the lowest ``n_modes``
    modes.  Modes are sorted by frequency; sensors follow the file's node
    order, components in the order ux, uy, uz, rx, ry, rz per node.
    """
    name, sets = _open(path)
    view = _model_view(model, name)
    systems = _Systems(name, sets)
    coords, disp_cs = _coordinates(name, sets, systems)
    modes = _modes(name, sets)
    modes.sort(key=lambda m: m["freq"])
    if n_modes is not None:
        if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
            _fail(name, f"the number of modes must be a positive integer, got {n_modes!r}")
        if n_modes > len(modes):
            _fail(name, f"{n_modes} modes asked for but the file has {len(modes)}")
        modes = modes[:n_modes]
    _to_global(name, modes, disp_cs, systems, _IN_PLANE if view is None else view.kept)
    if systems.undefined:
        cs = sorted(systems.undefined)
        warnings.warn(f"{name}: the nodes refer to coordinate system{'s' if len(cs) > 1 else ''} "
                      f"{', '.join(map(str, cs))}, which the file does not define (dataset 18 or 2420); "
                      f"taken as the global system", UFFWarning, stacklevel=2)

    nodes = list(dict.fromkeys(n for m in modes for n in m["values"]))  # file order
    data = np.zeros((len(nodes), 6, len(modes)))
    row = {n: i for i, n in enumerate(nodes)}
    for k, m in enumerate(modes):
        for n, v in m["values"].items():
            data[row[n], :, k] = v
    kept = _ignored(name, data, nodes, modes, view)

    # sensors: kept components not zero in every mode
    sensor_rows = [(i, c) for i in range(len(nodes)) for c in kept if np.any(data[i, c, :])]
    words = ", ".join(_WORDS[_COMPONENTS[c]] for c in kept)
    if not sensor_rows:
        if kept == _IN_PLANE:
            _fail(name, "every x translation, y translation and rotation about z is zero: nothing was measured in "
                        "the model's x-y plane")
        _fail(name, f"every value the model has a dof for ({words}) is zero: nothing was measured")
    shapes = np.array([data[i, c, :] for i, c in sensor_rows]).reshape(len(sensor_rows), len(modes))
    for k, m in enumerate(modes):
        if not np.any(shapes[:, k]):
            if kept == _IN_PLANE:
                _fail(name, f"{m['label']}: every in-plane value (x, y translation, rotation about z) is zero")
            _fail(name, f"{m['label']}: every value the model has a dof for ({words}) is zero")
    measured = list(dict.fromkeys(nodes[i] for i, _ in sensor_rows))
    mapping = _map_nodes(name, measured, coords, view, tol)
    sensors = []
    for i, c in sensor_rows:
        n, dof = nodes[i], _COMPONENTS[c]
        mn = mapping[n]
        if view is not None:
            which = f"test node {n}" + (f" (model node {mn})" if mn != n else "")
            k = int(np.argmax(np.abs(data[i, c, :])))
            value = f"measured ({_g(float(data[i, c, k]))} in {modes[k]['label']})"
            if dof in view.supports.get(mn, ()):
                _fail(name, f"{which} {dof}: {value} but the model's support fixes that dof; remove it from the "
                            f"file or free it in the model")
            if view.free is not None and (mn, dof) not in view.free:
                _fail(name, f"{which} {dof}: {value} but the model {view.name!r} has no free dof {dof} at node "
                            f"{mn}")
        sensors.append((mn, dof))
    return TestData(tuple(sensors), np.array([m["freq"] for m in modes]), shapes, source=name)


def save_test_uff(path, test, model=None):
    """Write ``test`` (a ``TestData``) as a UFF file; returns ``path``.

    Dataset 15 holds the sensor nodes' coordinates (x, y, z; z = 0 for a
    plane frame) when ``model`` (a frame model or a ``ParametricModel`` with
    ``dof_coords``) gives them; then one dataset 55 (normal mode,
    displacement, global axes) per mode: x, y, z translations per node, and
    rotations about x, y, z when a sensor is a rotation.  Sensors may be any of
    ``ux uy uz rx ry rz``; with a model, only the components it has.  Values
    are written with 6 significant digits (pyuff's E13.5); ``freq_std`` /
    ``shape_std`` have no place in UFF and are not written.
    """
    pyuff = _pyuff()
    p = Path(path)
    name = p.name or str(path)
    src = getattr(test, "source", "test data")
    view = _model_view(model, name)
    allowed = _COMPONENTS if view is None else tuple(_COMPONENTS[c] for c in view.kept)
    nodes, rows = [], {}
    for k, (n, dof) in enumerate(test.sensors):
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)):
            raise InputError(f"{src}: sensor {k + 1}: node {n!r}: only integer node ids can be saved to UFF")
        if dof not in allowed:
            of = "" if view is None else f" for the model {view.name!r}"
            raise InputError(f"{src}: sensor {k + 1}: dof {dof!r} cannot be saved to UFF{of}; "
                             f"choose from {', '.join(allowed)}")
        if n not in rows:
            rows[n] = len(nodes)
            nodes.append(int(n))
    rot = any(d in ("rx", "ry", "rz") for _, d in test.sensors)
    ndv = 6 if rot else 3
    if view is not None:
        missing = [n for n in nodes if n not in view.nodes]
        if missing:
            raise InputError(f"{src}: sensor node {missing[0]} is not in the model {getattr(model, 'name', '')!r}")
    if test.freq_std is not None or test.shape_std is not None:
        warnings.warn(f"{name}: UFF has no place for frequency_std / shape_std; they are not written",
                      UFFWarning, stacklevel=2)
    sets = []
    if view is not None:
        xyz = np.array([view.nodes[n] for n in nodes])
        if np.all(np.isfinite(xyz)):
            sets.append({"type": 15, "node_nums": np.array(nodes, dtype=int),
                         "def_cs": np.zeros(len(nodes), dtype=int), "disp_cs": np.zeros(len(nodes), dtype=int),
                         "color": np.zeros(len(nodes), dtype=int),
                         "x": xyz[:, 0].copy(), "y": xyz[:, 1].copy(), "z": xyz[:, 2].copy()})
        else:
            n = nodes[int(np.flatnonzero(~np.all(np.isfinite(xyz), axis=1))[0])]
            warnings.warn(f"{name}: the model gives no coordinates of sensor node {n}; no node coordinates "
                          f"(dataset 15) are written", UFFWarning, stacklevel=2)
    idx = {d: _COMPONENTS.index(d) for d in _COMPONENTS}
    ident = " ".join(str(src).split())[:80] or "NONE"
    for k in range(test.n_modes):
        vals = np.zeros((len(nodes), 6))
        for s, (n, dof) in enumerate(test.sensors):
            vals[rows[n], idx[dof]] = test.shapes[s, k]
        d = {"type": 55, "id1": "cre_nlp test data", "id2": ident, "id3": "NONE", "id4": f"Mode {k + 1}",
             "id5": "NONE", "model_type": 1, "analysis_type": 2, "data_ch": 3 if rot else 2,
             "spec_data_type": 8, "load_case": 1, "mode_n": k + 1, "freq": float(test.freq[k]),
             "modal_m": 0.0, "modal_damp_vis": 0.0, "modal_damp_his": 0.0,
             "node_nums": np.array(nodes, dtype=int)}
        for c in range(ndv):
            d[f"r{c + 1}"] = vals[:, c].copy()
        sets.append(d)
    try:
        pyuff.UFF(str(p)).write_sets(sets, mode="overwrite")
    except Exception as exc:  # noqa: BLE001  (pyuff: any failure becomes a one-line error)
        _fail(name, f"cannot write the UFF file: {exc}")
    return path
