"""JSON files with one-line errors: reading, and the value checks of every file format.

``read_json`` parses a file and refuses, with the file name and the line, what
JSON allows but a model or test file must not hold: duplicate keys, NaN and
Infinity tokens (kept as markers that the checks name), integer literals
longer than ``MAX_INTEGER_DIGITS``.  ``Checker`` checks values; its errors
read ``<file>: <item>: <problem>`` on one line.
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from cre_nlp.errors import InputError
from cre_nlp.io.files import read_bytes

#: keys every object may hold and every reader ignores
IGNORED_KEYS = ("comment",)


# --------------------------------------------------------------------------
# JSON reading with one-line errors
# --------------------------------------------------------------------------
class _Constant:
    """A NaN/Infinity token met while parsing; remembers where it was."""

    def __init__(self, token, line=None, col=None):
        self.token, self.line, self.col = token, line, col

    def where(self):
        return "" if self.line is None else f" (line {self.line}, column {self.col})"

    def __repr__(self):
        return self.token


class _HugeInteger(_Constant):
    """An integer literal too long to be a number here (``MAX_INTEGER_DIGITS``); remembers
    its digit count and where it was, and is never converted (Python limits int parsing
    to 4300 digits, and a float overflows beyond 308)."""

    def __init__(self, token, line=None, col=None):
        super().__init__(token, line, col)
        self.digits = len(token.lstrip("-"))

    def __repr__(self):
        return f"an integer of {self.digits} digits{self.where()}"


#: integer literals with more digits than this are never converted (1e300 is beyond
#: every admissible value, and a float overflows past 308 digits)
MAX_INTEGER_DIGITS = 300
#: ids (nodes, elements) are integers of at most this many digits (exact as floats and int64)
MAX_ID_DIGITS = 15

# A JSON string, a NaN / Infinity / -Infinity token, or a long integer literal outside strings.
_TOKENS = re.compile(r'"(?:[^"\\]|\\.)*"|(-?Infinity|NaN)|(?<![\w.+-])(-?\d{' + str(MAX_INTEGER_DIGITS + 1)
                     + r',})(?![\d.eE])')


def _token_positions(text):
    """Positions (line, column) of the NaN / Infinity tokens and of the long integers, in order."""
    constants, integers = [], []
    for m in _TOKENS.finditer(text):
        group = 1 if m.group(1) else 2 if m.group(2) else 0
        if group:
            line = text.count("\n", 0, m.start()) + 1
            col = m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1
            (constants if group == 1 else integers).append((line, col))
    return constants, integers


class _DuplicateKey(Exception):
    pass


def _no_duplicates(pairs):
    out = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


def read_json(path):
    """(data, name): the parsed file and the file name used in messages."""
    raw, name = read_bytes(path)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{name}: not UTF-8 text (byte {exc.start}); is this a JSON file?") from None
    if not text.strip():
        raise InputError(f"{name}: the file is empty")
    positions, int_positions = _token_positions(text)
    seen, seen_int = [], []

    def constant(token):
        k = len(seen)
        line, col = positions[k] if k < len(positions) else (None, None)
        c = _Constant(token, line, col)
        seen.append(c)
        return c

    def integer(token):
        if len(token.lstrip("-")) <= MAX_INTEGER_DIGITS:
            return int(token)
        k = len(seen_int)
        line, col = int_positions[k] if k < len(int_positions) else (None, None)
        c = _HugeInteger(token, line, col)
        seen_int.append(c)
        return c

    try:
        data = json.loads(text, parse_constant=constant, parse_int=integer, object_pairs_hook=_no_duplicates)
    except json.JSONDecodeError as exc:
        raise InputError(f"{name}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from None
    except _DuplicateKey as exc:
        raise InputError(f"{name}: key {exc.args[0]!r} appears twice in the same JSON object") from None
    except RecursionError:
        raise InputError(f"{name}: not valid JSON: nested too deeply") from None
    return data, name


def write_json(path, data):
    text = json.dumps(data, indent=1, allow_nan=False)
    Path(path).write_text(text + "\n", encoding="utf-8")
    return path


# --------------------------------------------------------------------------
# Checking values
# --------------------------------------------------------------------------
def describe(v):
    if isinstance(v, _HugeInteger):
        return repr(v)
    if isinstance(v, _Constant):
        return f"{v.token}{v.where()}"
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**20:
        return f"an integer of about {int(v.bit_length() * math.log10(2)) + 1} digits"  # str() fails past 4300
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "null"
    if isinstance(v, str):
        return repr(v) if len(v) <= 40 else repr(v[:37] + "...")
    if isinstance(v, dict):
        return "an object"
    if isinstance(v, list):
        return "a list"
    return repr(v)


class Checker:
    """Value checks whose errors read ``<file>: <item>: <problem>``."""

    def __init__(self, name):
        self.name = name

    def fail(self, where, problem, sep=": "):
        msg = f"{self.name}: {where}{sep}{problem}" if where else f"{self.name}: {problem}"
        raise InputError(" ".join(msg.split()))  # one line whatever the input held

    def bad(self, what, problem):
        """``what`` names a value ("node 3: x"), ``problem`` continues the sentence ("must be ...")."""
        self.fail(what, problem, sep=" ")

    def obj(self, v, where, required=(), optional=(), any_keys=False):
        if not isinstance(v, dict):
            self.bad(where or "the top level", f"must be a JSON object {{...}}, got {describe(v)}")
        missing = [k for k in required if k not in v]
        if missing:
            self.fail(where, f"missing key{'s' if len(missing) > 1 else ''} "
                             f"{', '.join(repr(k) for k in missing)}")
        known = tuple(required) + tuple(optional)
        for k in () if any_keys else v:
            if k not in known and k not in IGNORED_KEYS:
                self.fail(where, f"unknown key {k!r}; known: {', '.join(known)}")
        return v

    def lst(self, v, where, nonempty=False):
        if not isinstance(v, list):
            self.bad(where, f"must be a JSON list [...], got {describe(v)}")
        if nonempty and not v:
            self.bad(where, "is an empty list")
        return v

    def number(self, v, where, positive=False, nonnegative=False):
        if isinstance(v, _HugeInteger):
            self.bad(where, f"is {v!r}, too large to be a number here")
        if isinstance(v, _Constant):
            self.bad(where, f"is {v.token}{v.where()}; numbers must be finite")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.bad(where, f"must be a number, got {describe(v)}")
        try:
            x = float(v)
        except OverflowError:  # an int beyond the largest float
            x = math.inf if v > 0 else -math.inf
        if not math.isfinite(x):
            self.bad(where, f"is too large to be a finite number (overflows to {x})")
        if positive and not x > 0:
            self.bad(where, f"must be a positive number, got {describe(v)}")
        if nonnegative and not x >= 0:
            self.bad(where, f"must be >= 0, got {describe(v)}")
        return x

    def integer(self, v, where):
        if isinstance(v, _HugeInteger) or (isinstance(v, int) and not isinstance(v, bool)
                                           and abs(v) >= 10**MAX_ID_DIGITS):
            self.bad(where, f"must be an integer of at most {MAX_ID_DIGITS} digits, got {describe(v)}")
        if isinstance(v, bool) or not isinstance(v, int):
            self.bad(where, f"must be an integer, got {describe(v)}")
        return v

    def in_range(self, value, where, lo, hi, unit):
        """``value`` within [lo, hi] (``unit``), else an error naming ``where``."""
        if value < lo or value > hi:
            side = "below" if value < lo else "above"
            self.bad(where, f"= {value:.6g} {unit} is {side} the admissible {lo if value < lo else hi:g} {unit}")
        return value

    def string(self, v, where):
        if not isinstance(v, str):
            self.bad(where, f"must be a string, got {describe(v)}")
        return v

    def dof(self, v, where, names=("ux", "uy", "rz")):
        if not isinstance(v, str) or v not in names:
            self.fail(where, f"unknown dof {describe(v)}; choose from {', '.join(names)}")
        return v

    def numbers(self, v, where, n=None, what="values", count_text=None, nonnegative=False):
        self.lst(v, where)
        if n is not None and len(v) != n:
            self.bad(where, f"has {len(v)} {what} but {count_text}")
        return [self.number(x, f"{where} value {i + 1}", nonnegative=nonnegative) for i, x in enumerate(v)]


def known(names, limit=12):
    """Up to ``limit`` names, comma-separated, with the count of the rest."""
    names = [str(n) for n in names]
    if not names:
        return "(none)"
    return ", ".join(names[:limit]) + (f", ... ({len(names)} in all)" if len(names) > limit else "")


def plain_int(v, what, source):
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise InputError(f"{source}: {what} {v!r}: only integer ids can be saved")
    return int(v)


def element_item(ck, item, k, nodes, materials, sections, seen, optional=()):
    """``(id, (node 1, node 2), material, section)`` of item ``k`` of a model file's
    ``"elements"`` (plane and space frames): one-line errors for a duplicate id, unknown
    nodes, materials and sections, and both ends on one node or one place."""
    where = f"elements[{k}]"
    ck.obj(item, where, ("id", "nodes", "material", "section"), optional)
    eid = ck.integer(item["id"], f"{where}: id")
    where = f"element {eid}"
    if eid in seen:
        ck.fail("elements", f"duplicate element id {eid}")
    seen.add(eid)
    ends = ck.lst(item["nodes"], f"{where}: nodes")
    if len(ends) != 2:
        ck.bad(f"{where}: nodes", f"must list exactly 2 node ids, got {len(ends)}")
    ends = tuple(ck.integer(n, f"{where}: nodes") for n in ends)
    for n in ends:
        if n not in nodes:
            ck.fail(where, f"unknown node {n}; known: {known(nodes)}")
    if ends[0] == ends[1]:
        ck.fail(where, f"both ends are node {ends[0]}")
    mat, sec = item["material"], item["section"]
    if not isinstance(mat, str) or mat not in materials:
        ck.fail(where, f"unknown material {describe(mat)}; known: {known(materials)}")
    if not isinstance(sec, str) or sec not in sections:
        ck.fail(where, f"unknown section {describe(sec)}; known: {known(sections)}")
    if math.dist(nodes[ends[0]], nodes[ends[1]]) <= 0:
        ck.fail(where, f"zero length (nodes {ends[0]} and {ends[1]} are at the same place)")
    return eid, ends, mat, sec


def frame_header(ck, data, default_name):
    """``(name, mass, rotary_inertia)`` of a frame's model file (plane or space)."""
    name = ck.string(data["name"], "name") if "name" in data else default_name
    mass = data["mass"]
    if mass not in ("lumped", "consistent"):
        ck.bad("mass", f"must be \"lumped\" or \"consistent\", got {describe(mass)}")
    rotary = True
    if "rotary_inertia" in data:
        rotary = data["rotary_inertia"]
        if not isinstance(rotary, bool):
            ck.bad("rotary_inertia", f"must be true or false, got {describe(rotary)}")
        if mass == "consistent" and not rotary:
            ck.fail("rotary_inertia", "false applies to lumped mass only; the consistent mass matrix "
                                      "always has rotary inertia (remove the key or use \"mass\": \"lumped\")")
    return name, mass, rotary


def property_table(ck, data, key, required, optional=()):
    """{name: {field: value}} of a model file's ``materials`` or ``sections`` table (plane
    and space frames): each entry an object with the ``required`` fields (and any of the
    ``optional`` ones), numbers > 0 (``nu`` may be any number: its range is the caller's)."""
    tab = data[key]
    ck.obj(tab, key, any_keys=True)
    if not [k for k in tab if k not in IGNORED_KEYS]:
        ck.bad(key, "is empty")
    what = key[:-1]
    out = {}
    for nm, props in tab.items():
        if nm in IGNORED_KEYS:
            continue
        ck.obj(props, f"{what} {nm!r}", required, optional)
        out[nm] = {f: ck.number(props[f], f"{what} {nm!r}: {f}", positive=f != "nu")
                   for f in tuple(required) + tuple(optional) if f in props}
    return out


def node_item(ck, item, where, nodes):
    """The node id of a model file's item at ``where``: an integer among ``nodes``."""
    nid = ck.integer(item["node"], f"{where}: node")
    if nid not in nodes:
        ck.fail(where, f"unknown node {nid}; known: {known(nodes)}")
    return nid


def support_items(ck, items, nodes, dof_names):
    """{node: fixed DOFs} of a model file's ``"supports"`` (plane and space frames): one
    entry per node, known nodes, DOFs among ``dof_names``, none listed twice."""
    supports = {}
    for k, item in enumerate(ck.lst(items, "supports")):
        where = f"supports[{k}]"
        ck.obj(item, where, ("node", "dofs"))
        nid = node_item(ck, item, where, nodes)
        where = f"support at node {nid}"
        if nid in supports:
            ck.fail("supports", f"node {nid} is listed twice; give all its fixed dofs in one entry")
        dofs = tuple(ck.dof(d, where, names=dof_names) for d in ck.lst(item["dofs"], f"{where}: dofs", nonempty=True))
        if len(set(dofs)) != len(dofs):
            ck.fail(where, f"a dof is listed twice in {list(dofs)}")
        supports[nid] = dofs
    return supports
