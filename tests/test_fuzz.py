"""Generated bad input for the command line: every case is one clear line, never a traceback.

The cases start from a small valid cantilever (6 elements, a point mass, a spring,
a hinge) and its measured modes, written with the package's own writers: the
model file, the test as JSON (with stated std) and the same test as a universal
file.  A seeded generator (``SEED``) damages them: deleted keys, wrong types,
NaN / inf / 1e308 / 1e-300 / -1 / 0, 400- and 5000-digit integers written as raw
JSON text, dangling references, duplicated ids, empty lists, deep nesting,
truncated text, binary garbage; truncated universal files, dropped lines and
corrupted numbers; named pipes, devices, directories and missing files; and bad
command-line options.  Every generated input is invalid by construction; a
valid file whose modes do not belong to the model (say, E given in MPa) is not
among them: the update answers it with a verdict (``testdata.mismatch``).

Each case runs ``cre_nlp.cli.app.main`` in this process under a ``CASE_TIMEOUT``
alarm and gets one outcome:

* ``clear``: exit status 2 (or 3 for a failed solve) and stderr one line
  starting ``error:`` (or ``solver error:``) that names the damaged file or option;
* ``unclear``: the right status but not such a line;
* ``traceback``: an exception escaped ``main``;
* ``hang``: the alarm fired;
* ``silent``: exit status 0 on invalid input;
* option errors found by the parser exit through ``SystemExit(2)`` with the
  same one line; the few cases listed in ``OUTSIDE`` have their outcome
  printed, not asserted.

Valid controls (the base files, and shapes scaled by 1e200 and 1e-200, which
the README allows) must exit 0 with the base run's findings.  ``test_totals``
prints the totals and fails if any failure kind is non-zero.
"""
import contextlib
import copy
import dataclasses
import io
import json
import os
import random
import signal
import time
import traceback
import warnings

import numpy as np
import pytest

pytest.importorskip("pyuff")
if not (hasattr(signal, "SIGALRM") and hasattr(os, "mkfifo")):
    pytest.skip("the per-case alarm and the named pipes need a POSIX system", allow_module_level=True)

from cre_nlp import Frame2D
from cre_nlp.cli.app import main
from cre_nlp.data.simulate import simulate_test
from cre_nlp.data.testdata import TestData
from cre_nlp.io import models as cio
from cre_nlp.io import testfiles

SEED = 20240611
CASE_TIMEOUT = 10  # s per case
N_MODEL, N_TEST, N_UFF, N_CLI = 190, 110, 45, 40  # generated cases per kind (plus the fixed ones)
SENSORS = [(n, "uy") for n in (2, 3, 4, 5, 6)]
FAILURES = ("unclear", "traceback", "hang", "silent")

#: cases whose failure is known and printed rather than asserted: name -> where (none today)
OUTSIDE = {}

HUGE = ("1" + "0" * 400, "-" + "9" * 400, "1" + "0" * 5000)
NONFINITE = ("NaN", "Infinity", "-Infinity", "1e999")
WRONG_TYPES = ('"text"', "null", "true", "[]", "{}", "[1, 2]")
BAD = {  # raw JSON texts that are invalid for each kind of value
    "property": NONFINITE + HUGE + WRONG_TYPES + ("1e308", "1e-300", "-1", "0", "-0.0"),
    "coordinate": NONFINITE + HUGE + WRONG_TYPES + ("1e308", "-1e308", "2e6"),
    "stiffness": NONFINITE + HUGE + WRONG_TYPES + ("1e308", "-1", "0"),
    "mass value": NONFINITE + HUGE + WRONG_TYPES + ("1e308", "-1"),
    "node id": HUGE + ('"3"', "1.5", "null", "true", "[]", "999", "-1", "1e3"),
    "element id": HUGE + ('"3"', "1.5", "null", "true", "[]", "1e3"),
    "node ref": HUGE + ('"0"', "1.5", "null", "true", "[]", "999", "-1"),
    "element ref": HUGE + ('"3"', "1.5", "null", "999"),
    "dof": ('"uz"', '""', '"UX"', '"rx"', "1", "null", "[]"),
    "name ref": ('"nosuch"', '""', "1", "null", "[]"),
    "mass kind": ('"diagonal"', '"Lumped"', "1", "null", "true", "[]"),
    "flag": ('"yes"', "1", "0", "null", "[]"),
    "name": ("1", "null", "[]", "{}", "true"),
    "parameter type": ('"Iz"', '"i"', '""', "1", "null"),
    "frequency": NONFINITE + HUGE + WRONG_TYPES + ("1e308", "1e-300", "-1", "0", "2e9"),
    "shape value": NONFINITE + HUGE + WRONG_TYPES,
    "frequency std": NONFINITE + HUGE + WRONG_TYPES + ("-1", "1e308", "1e5"),
    "shape std": NONFINITE + HUGE + WRONG_TYPES + ("-1", "1e308", "1e6"),
    "sensor node": HUGE + ('"2"', "1.5", "null", "true", "[]", "999", "-1", "0"),
    "sensor dof": ('"uz"', '""', '"rx"', '"UY"', "1", "null", "[]"),
}


@dataclasses.dataclass
class Case:
    """One run of the command line: ``argv`` with ``{model}``, ``{test}``, ``{dir}``
    placeholders; ``files`` maps a file name to its content (bytes, str, or a maker
    taking the case folder); ``subject``: words of which the message must name one;
    ``says``: words the message must all hold."""

    name: str
    argv: list
    files: dict = dataclasses.field(default_factory=dict)
    subject: tuple = ()
    valid: bool = False
    says: tuple = ()


# --------------------------------------------------------------------------
# The valid cantilever and its test
# --------------------------------------------------------------------------
def base_frame():
    beam = Frame2D.beam(1.8, 6, 2e11, 1e-4, 8.33e-10, 7800, clamp=0)
    return beam.with_point_masses({4: 0.05}).with_springs([(6, "ux", 1e5)]).with_hinges([(3, 3, 2e3)])


def base_files(folder):
    """Write the valid files; returns {name: path} and the parsed model and test."""
    frame = base_frame()
    real = frame.with_factors({(3, "I"): 0.7})
    test = simulate_test(real, SENSORS, 3, noise=(0.005, 0.03), seed=1)
    exact = simulate_test(real, SENSORS, 3)
    paths = {"model": folder / "model.json", "plain": folder / "plain_model.json",
             "test": folder / "test.json", "exact": folder / "exact_test.json", "uff": folder / "test.uff"}
    cio.save_model(paths["model"], frame, [(3, "I"), (5, "A"), (2, "E")])
    cio.save_model(paths["plain"], dataclasses.replace(frame, hinges=()))
    testfiles.save_test(paths["test"], test)
    testfiles.save_test(paths["exact"], exact)
    from cre_nlp.io.uff import save_test_uff
    save_test_uff(paths["uff"], exact, frame)
    for scale in (1e200, 1e-200):
        scaled = TestData(test.sensors, test.freq, test.shapes * scale, test.freq_std, test.shape_std * scale)
        paths[f"x{scale:g}"] = testfiles.save_test(folder / f"test_x{scale:g}.json", scaled)
    high = TestData(exact.sensors, exact.freq * 1e28, exact.shapes)  # 2.4e28 ... 3.9e29 Hz
    paths["high uff"] = save_test_uff(folder / "high.uff", high, frame)
    return paths, json.loads(paths["model"].read_text()), json.loads(paths["test"].read_text())


# --------------------------------------------------------------------------
# Mutations of the JSON files
# --------------------------------------------------------------------------
def _raw(k):
    return f"@raw{k}@"


def dump(d, raws=()):
    """JSON text of ``d`` with the placeholders ``_raw(k)`` replaced by the raw texts ``raws[k]``."""
    text = json.dumps(d, indent=1)
    for k, raw in enumerate(raws):
        text = text.replace(json.dumps(_raw(k)), raw)
    return text


def model_fields(d):
    """(path, kind) of every value of a model dict that a mutation may replace."""
    out = [(("name",), "name"), (("mass",), "mass kind"), (("rotary_inertia",), "flag")]
    for i, _ in enumerate(d["nodes"]):
        out += [(("nodes", i, "id"), "node id"), (("nodes", i, "x"), "coordinate"), (("nodes", i, "y"), "coordinate")]
    for table, keys in (("materials", ("E", "rho")), ("sections", ("A", "I"))):
        out += [((table, nm, k), "property") for nm in d[table] for k in keys]
    for i, e in enumerate(d["elements"]):
        out += [(("elements", i, "id"), "element id"), (("elements", i, "material"), "name ref"),
                (("elements", i, "section"), "name ref")]
        out += [(("elements", i, "nodes", j), "node ref") for j in range(2)]
    for i, s in enumerate(d["supports"]):
        out += [(("supports", i, "node"), "node ref")] + [(("supports", i, "dofs", j), "dof")
                                                          for j in range(len(s["dofs"]))]
    out += [(("point_masses", 0, "node"), "node ref"), (("point_masses", 0, "m"), "mass value"),
            (("springs", 0, "node"), "node ref"), (("springs", 0, "dof"), "dof"), (("springs", 0, "k"), "stiffness"),
            (("hinges", 0, "node"), "node ref"), (("hinges", 0, "element"), "element ref"),
            (("hinges", 0, "k"), "stiffness")]
    out += [(("parameters", i, "element"), "element ref") for i in range(len(d["parameters"]))]
    out += [(("parameters", i, "type"), "parameter type") for i in range(len(d["parameters"]))]
    return out


def measured_fields(d):
    """(path, kind) of every value of a test dict that a mutation may replace."""
    out = []
    for i, _ in enumerate(d["sensors"]):
        out += [(("sensors", i, "node"), "sensor node"), (("sensors", i, "dof"), "sensor dof")]
    for i, m in enumerate(d["modes"]):
        out += [(("modes", i, "frequency"), "frequency"), (("modes", i, "frequency_std"), "frequency std")]
        out += [(("modes", i, "shape", j), "shape value") for j in range(len(m["shape"]))]
        out += [(("modes", i, "shape_std", j), "shape std") for j in range(len(m["shape_std"]))]
    return out


def _at(d, path):
    for k in path:
        d = d[k]
    return d


def _parent(d, path):
    return _at(d, path[:-1])


def set_raw(d, path, raw):
    """A copy of ``d`` with the value at ``path`` written as the raw JSON text ``raw``."""
    d = copy.deepcopy(d)
    _parent(d, path)[path[-1]] = _raw(0)
    return dump(d, [raw])


def objects(d, path=()):
    """Paths of every JSON object in ``d``."""
    if isinstance(d, dict):
        yield path
        for k, v in d.items():
            yield from objects(v, path + (k,))
    elif isinstance(d, list):
        for k, v in enumerate(d):
            yield from objects(v, path + (k,))


def delete_key(rng, d, optional=()):
    """A copy of ``d`` without one required key of one of its objects."""
    paths = [p + (k,) for p in objects(d) for k in _at(d, p) if k not in optional]
    path = rng.choice(paths)
    d = copy.deepcopy(d)
    del _parent(d, path)[path[-1]]
    return "/".join(map(str, path)), dump(d)


def structural(rng, d, fields, optional):
    """(label, text): one of the mutations that are not a single bad value."""
    kind = rng.choice(["delete", "unknown key", "deep", "truncate", "garbage", "utf8", "type at object"])
    text = dump(d)
    if kind == "delete":
        label, text = delete_key(rng, d, optional)
        return f"delete {label}", text
    if kind == "unknown key":
        path = rng.choice(list(objects(d)))
        d2 = copy.deepcopy(d)
        _at(d2, path)["surplus"] = 1
        return f"unknown key in {'/'.join(map(str, path)) or 'top'}", dump(d2)
    if kind == "deep":
        depth = rng.choice([60, 100_000])
        path, _ = rng.choice(fields)
        return f"nesting {depth} at {'/'.join(map(str, path))}", set_raw(d, path, "[" * depth + "]" * depth)
    if kind == "truncate":
        k = rng.randrange(0, len(text.rstrip()) - 1)
        return f"truncated at {k}", text[:k]
    if kind == "garbage":
        return "binary garbage", bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
    if kind == "utf8":
        k = rng.randrange(len(text))
        return f"invalid UTF-8 at {k}", text[:k].encode() + b"\xff\xfe" + text[k:].encode()
    path = rng.choice([p for p in objects(d) if p])
    return f"list for object {'/'.join(map(str, path))}", set_raw(d, path, "[1, 2, 3]")


# --------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------
def _update(model="{model}", test="{test}", *extra):
    return ["update", model, test, "--quiet", *extra]


def model_cases(rng, d):
    cases = []
    fields = model_fields(d)
    optional = ("name", "rotary_inertia", "point_masses", "springs", "hinges", "parameters", "comment")
    for k in range(N_MODEL):
        if k % 5 == 4:
            label, text = structural(rng, d, fields, optional)
        else:
            path, kind = rng.choice(fields)
            raw = rng.choice(BAD[kind])
            label, text = f"{'/'.join(map(str, path))} = {raw[:12]}", set_raw(d, path, raw)
        cases.append(Case(f"model {label}", _update("{dir}/bad_model.json"), {"bad_model.json": text},
                          ("bad_model.json",)))
    return cases + model_fixed_cases(d)


def _edit(d, change):
    d = copy.deepcopy(d)
    change(d)
    return dump(d)


def model_fixed_cases(d):
    """The measured defects and the structural edits that a random draw may miss."""
    e_soft = lambda m: (m["materials"].update(soft={"E": 0.2, "rho": 7800.0}),
                        m["elements"][2].update(material="soft"))
    short = lambda m: (m["nodes"].append({"id": 7, "x": 1.8 + 1e-12, "y": 0.0}),
                       m["elements"].append({"id": 7, "nodes": [6, 7], "material": "m1", "section": "s1"}))
    edits = {
        "stiffness ratio 1e12": e_soft, "element 1e-12 m long": short,
        "spring 1e20": lambda m: m["springs"][0].update(k=1e20),
        "point mass 1e30": lambda m: m["point_masses"][0].update(m=1e30),
        "E 1e-300": lambda m: m["materials"]["m1"].update(E=1e-300),
        "rho 1e-300": lambda m: m["materials"]["m1"].update(rho=1e-300),
        "E 1e308": lambda m: m["materials"]["m1"].update(E=1e308),
        "rho 1e308": lambda m: m["materials"]["m1"].update(rho=1e308),
        "no supports": lambda m: m.update(supports=[]),
        "nodes empty": lambda m: m.update(nodes=[]), "elements empty": lambda m: m.update(elements=[]),
        "materials empty": lambda m: m.update(materials={}), "parameters empty": lambda m: m.update(parameters=[]),
        "support dofs empty": lambda m: m["supports"][0].update(dofs=[]),
        "duplicate node id": lambda m: m["nodes"][2].update(id=m["nodes"][1]["id"]),
        "duplicate element id": lambda m: m["elements"][2].update(id=m["elements"][1]["id"]),
        "duplicate parameter": lambda m: m["parameters"].append(dict(m["parameters"][0])),
        "duplicate hinge": lambda m: m["hinges"].append(dict(m["hinges"][0])),
        "element both ends one node": lambda m: m["elements"][1].update(nodes=[2, 2]),
        "coincident nodes": lambda m: m["nodes"][2].update(x=m["nodes"][1]["x"]),
    }
    text = dump(d)
    cases = [Case(f"model {name}", _update("{dir}/bad_model.json"), {"bad_model.json": _edit(d, f)},
                  ("bad_model.json",)) for name, f in edits.items()]
    raw = {"duplicate key": text.replace('"mass":', '"name": "x", "name": "y", "mass":', 1),
           "empty file": "", "whitespace only": " \n\t ", "top level list": "[1, 2]", "top level number": "1e999",
           "trailing data": text + "{}", "NaN in a string and a value": text.replace('"beam"', '"NaN"', 1)
           .replace('"x": 0.3', '"x": NaN', 1)}
    cases += [Case(f"model {name}", _update("{dir}/bad_model.json"), {"bad_model.json": t}, ("bad_model.json",))
              for name, t in raw.items()]
    return cases


def measured_cases(rng, d):
    cases = []
    fields = measured_fields(d)
    for k in range(N_TEST):
        if k % 5 == 4:
            label, text = structural(rng, d, fields, ("frequency_std", "shape_std", "comment"))
        else:
            path, kind = rng.choice(fields)
            raw = rng.choice(BAD[kind])
            label, text = f"{'/'.join(map(str, path))} = {raw[:12]}", set_raw(d, path, raw)
        cases.append(Case(f"test {label}", _update("{model}", "{dir}/bad_test.json"), {"bad_test.json": text},
                          ("bad_test.json",)))
    return cases + measured_fixed_cases(d)


def measured_fixed_cases(d):
    def scaled(factor, what="shape"):
        def change(t):
            for m in t["modes"]:
                m[what] = [v * factor for v in m[what]] if isinstance(m[what], list) else m[what] * factor
        return change
    edits = {
        "shape std 1e6 x": lambda t: t["modes"][1].update(shape_std=[abs(v) * 1e6 for v in t["modes"][1]["shape"]]),
        "frequency std 0.5 f": lambda t: t["modes"][1].update(frequency_std=0.5 * t["modes"][1]["frequency"]),
        "shape x 1e-310": scaled(1e-310), "frequencies x 1e9": scaled(1e9, "frequency"),
        "frequencies x 1e-7": scaled(1e-7, "frequency"),
        "sensors empty": lambda t: t.update(sensors=[]), "modes empty": lambda t: t.update(modes=[]),
        "shape too short": lambda t: t["modes"][0]["shape"].pop(),
        "shape too long": lambda t: t["modes"][0]["shape"].append(0.1),
        "shape std too short": lambda t: t["modes"][2]["shape_std"].pop(),
        "shape all zeros": lambda t: t["modes"][1].update(shape=[0.0] * len(SENSORS)),
        "std for one mode only": lambda t: t["modes"][1].pop("frequency_std"),
        "duplicate sensor": lambda t: t["sensors"].__setitem__(1, dict(t["sensors"][0])),
        "sensor on the clamp": lambda t: t["sensors"][0].update(node=0),
        "more modes than the model": lambda t: t["modes"].extend(copy.deepcopy(t["modes"]) * 20),
    }
    return [Case(f"test {name}", _update("{model}", "{dir}/bad_test.json"), {"bad_test.json": _edit(d, f)},
                 ("bad_test.json",)) for name, f in edits.items()]


def uff_cases(rng, text, high):
    """Damaged copies of the valid universal file: truncated inside a dataset, a line of a
    mode dataset dropped, a number of a mode dataset corrupted."""
    lines = text.splitlines(keepends=True)
    starts = np.cumsum([0] + [len(s) for s in lines])
    in55, numeric, current = [], [], None
    for i, s in enumerate(lines):  # lines inside dataset 55 blocks, between the header and the closing -1
        if s.strip() == "55":
            current = i
        elif s.strip() == "-1":
            current = None
        elif current is not None:
            in55.append(i)
            if i - current >= 6:  # records 6 on: numbers (records 1-5 are free text)
                numeric.append(i)
    cases = []
    for k in range(N_UFF):
        how = k % 3
        i = rng.choice(numeric if how == 2 else in55)
        if how == 0:
            cut = int(rng.randrange(starts[i], starts[i + 1]))
            label, bad = f"truncated at byte {cut}", text[:cut]
        elif how == 1:
            label, bad = f"line {i + 1} dropped", "".join(lines[:i] + lines[i + 1:])
        else:
            fields = lines[i].split()
            if not fields:
                continue
            j = rng.randrange(len(fields))
            token = rng.choice(["nan", "inf", "-inf", "1.0E+999", "abc", "*****", "1.2.3", "0x1p3", "--1"])
            new = lines[i].replace(fields[j], token.rjust(len(fields[j])), 1)
            label, bad = f"line {i + 1} field {j + 1} = {token}", "".join(lines[:i] + [new] + lines[i + 1:])
        cases.append(Case(f"uff {label}", _update("{model}", "{dir}/bad_test.uff"), {"bad_test.uff": bad},
                          ("bad_test.uff",)))
    for name, bad in {"empty": "", "garbage": bytes(range(256)), "text": "not a universal file\n",
                      "frequencies x 1e28": high}.items():
        cases.append(Case(f"uff {name}", _update("{model}", "{dir}/bad_test.uff"), {"bad_test.uff": bad},
                          ("bad_test.uff",)))
    return cases


def _fifo(name):
    def make(folder):
        os.mkfifo(folder / name)
    return make


def _folder(name):
    def make(folder):
        (folder / name).mkdir()
    return make


def file_cases():
    """Paths that are not readable regular files, as the model and as the test."""
    cases = []
    for role in ("model", "test"):
        for name, make, word in (("fifo_{}.json", _fifo, "named pipe"), ("dir_{}.json", _folder, "directory"),
                                 ("fifo_{}.uff", _fifo, "named pipe"), ("missing_{}.json", None, "not found"),
                                 ("line\nbreak_{}.json", None, "not found")):
            fname = name.format(role)
            argv = _update("{dir}/" + fname) if role == "model" else _update("{model}", "{dir}/" + fname)
            files = {fname: make(fname)} if make else {}
            cases.append(Case(f"file {role} {fname!r}", argv, files, (fname.split("\n")[-1],), says=(word,)))
    for dev in ("/dev/null", "/dev/zero"):
        says = ("character device",)
        cases.append(Case(f"file model {dev}", _update(dev), {}, (os.path.basename(dev),), says=says))
        cases.append(Case(f"file test {dev}", _update("{model}", dev), {}, (os.path.basename(dev),), says=says))
    cases.append(Case("file uff for the model", _update("{uff}"), {}, ("test.uff",), says=("not",)))
    return cases


def cli_cases(rng):
    """Bad options: fixed ones, then random values for the numeric and named options."""
    fixed = [  # (name, extra argv, subject)
        ("cli --r 1.5", ["--r", "1.5"], ("--r", "confidence r")),
        ("cli --r nan", ["--r", "nan"], ("--r", "confidence r")),
        ("cli --r 0.5 inf", ["--r", "0.5", "inf"], ("--r", "confidence r")),
        ("cli --max-stages 0", ["--max-stages", "0"], ("--max-stages", "max_stages")),
        ("cli --ipopt garbage", ["--ipopt", "garbage"], ("--ipopt",)),
        ("cli --ipopt =1", ["--ipopt", "=1"], ("--ipopt",)),
        ("cli --ipopt key=", ["--ipopt", "max_iter="], ("--ipopt",)),
        ("cli --formulation unknown", ["--formulation", "unknown"], ("--formulation",)),
        ("cli --formulation empty", ["--formulation", ""], ("--formulation",)),
        ("cli --node-tol on a JSON test", ["--node-tol", "0.01"], ("--node-tol", "node tolerance")),
        ("cli --json into a missing folder", ["--json", "{dir}/no/such/out.json"], ("--json",)),
        ("cli --json is a folder", ["--json", "{dir}"], ("--json",)),
        ("cli --updated-model is the model", ["--updated-model", "{model}"], ("--updated-model",)),
        ("cli --report is a file", ["--report", "{model}"], ("--report",)),
        ("cli --ipopt unknown key", ["--ipopt", "no_such_option=1"], ("--ipopt", "no_such_option")),
        ("cli --ipopt max_iter=text", ["--ipopt", "max_iter=many"], ("--ipopt", "max_iter")),
        ("cli --ipopt tol=nan", ["--ipopt", "tol=nan"], ("--ipopt", "tol")),
    ]
    cases = [Case(name, _update("{model}", "{test}", *extra), {}, subject) for name, extra, subject in fixed]
    words = ["abc", "", "0x1g", "1,5", "--", "1e", "nan%", "\u00e9", "1 2"]
    alias = {"--r": "confidence r", "--max-stages": "max_stages"}  # the words of the checks behind them
    for _ in range(N_CLI):
        option = rng.choice(["--r", "--max-stages", "--selection", "--formulation", "--ipopt", "--bogus", "-x"])
        if option == "--r":
            value = rng.choice(words + ["-1", "0", "1", "1e308", "-inf", "2"])
        elif option == "--max-stages":
            value = rng.choice(words + ["-1", "0", "1.5", "-" + "9" * 30])
        elif option == "--ipopt":
            value = rng.choice(["garbage", "=", "=1", "max_iter", "max_iter=", " = "])
        else:
            value = rng.choice(words + ["Greedy", "cre-joint", "none"])
        cases.append(Case(f"cli {option} {value!r}", _update("{model}", "{test}", option, value), {},
                          (option, alias.get(option, option))))
    diagnose = ["diagnose", "{plain}", "{exact}", "--quiet"]
    cases += [Case("cli diagnose with parameters", ["diagnose", "{model}", "{test}", "--quiet"], {}, ("model.json",)),
              Case("cli diagnose --kinds bogus", diagnose + ["--kinds", "bogus"], {}, ("--kinds",)),
              Case("cli diagnose --noise nan", diagnose + ["--noise", "nan", "0.03"], {}, ("noise",)),
              Case("cli diagnose --draws -1", diagnose + ["--draws", "-1"], {}, ("--draws",)),
              Case("cli diagnose --n-modes 0", diagnose + ["--n-modes", "0"], {}, ("--n-modes", "number of modes")),
              Case("cli diagnose --noise 0.5 5", diagnose + ["--noise", "0.5", "5"], {}, ("--noise",)),
              Case("cli no command", [], {}, ("command",)),
              Case("cli unknown command", ["frobnicate"], {}, ("frobnicate",)),
              Case("cli update without files", ["update"], {}, ("model",)),
              Case("cli run a missing script", ["run", "{dir}/missing_case.py"], {}, ("missing_case.py",))]
    return cases


def valid_cases():
    """Controls: the valid files, and the test with shapes (and std) scaled by 1e200 and 1e-200."""
    return [Case("valid base", _update("{model}", "{test}", "--json", "{dir}/report.json"), valid=True),
            Case("valid shapes x 1e200", _update("{model}", "{x1e+200}", "--json", "{dir}/report.json"), valid=True),
            Case("valid shapes x 1e-200", _update("{model}", "{x1e-200}", "--json", "{dir}/report.json"), valid=True),
            Case("valid universal file", _update("{model}", "{uff}"), valid=True)]


# --------------------------------------------------------------------------
# Running a case
# --------------------------------------------------------------------------
class _Hang(BaseException):
    """Raised by the alarm: the case ran past CASE_TIMEOUT (a BaseException, so that no
    ``except Exception`` on the way swallows it)."""


def _on_alarm(signum, frame):
    where = traceback.extract_stack(frame)[-4:]
    raise _Hang(" <- ".join(f"{os.path.basename(f.filename)}:{f.lineno} {f.name}" for f in reversed(where)))


def run_cli(argv):
    """(status, failure, stderr, seconds): ``failure`` is None, "hang", "usage" (argparse's
    exit) or "traceback: <the exception>".  Warnings that escape ``main`` count as stderr
    lines, as Python would print them there."""
    err, out, caught = io.StringIO(), io.StringIO(), []
    previous = signal.signal(signal.SIGALRM, _on_alarm)
    start = time.perf_counter()
    status, failure, stuck = None, None, ""
    try:
        signal.alarm(CASE_TIMEOUT)
        with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stderr(err), \
                contextlib.redirect_stdout(out):
            warnings.simplefilter("always")
            try:
                status = main(argv)
            except SystemExit as exc:
                status, failure = exc.code, "usage"
    except _Hang as exc:
        failure, stuck = "hang", str(exc)
    except BaseException as exc:  # noqa: BLE001 -- any escaping exception is the finding
        failure = "traceback: " + " ".join("".join(traceback.format_exception_only(type(exc), exc)).split())
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    stderr = err.getvalue() + "".join(f"warning: {w.message}\n" for w in caught or ())
    if stuck:
        stderr += f"stuck at: {stuck}\n"
    return status, failure, stderr, time.perf_counter() - start


def outcome(case, status, failure, stderr):
    """The outcome of one case (module docstring)."""
    lines = stderr.strip().splitlines()
    if failure == "hang" or (failure or "").startswith("traceback"):
        return failure.split(":")[0]
    if case.valid:
        return "ok" if status == 0 else "failed control"
    if status == 0:
        return "silent"
    prefix = {2: "error:", 3: "solver error:"}.get(status)
    if (prefix and len(lines) == 1 and lines[0].startswith(prefix) and any(s in lines[0] for s in case.subject)
            and all(w in lines[0] for w in case.says)):
        return "clear"
    return "unclear"


def _materialise(case, folder, paths):
    """Write the case's files into ``folder``; returns its argv with the placeholders filled."""
    folder.mkdir()
    for name, content in case.files.items():
        if callable(content):
            content(folder)
        else:
            (folder / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    names = {k: str(v) for k, v in paths.items()}
    return [a.format(dir=folder, **names) for a in case.argv]


@dataclasses.dataclass
class Run:
    """What one case gave: its ``outcome``, exit ``status``, ``stderr``, ``seconds``, the
    ``failure`` of ``run_cli`` and the case's ``folder``."""

    case: Case
    outcome: str
    status: object
    stderr: str
    seconds: float
    failure: str | None
    folder: object


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Every case run once, in order: a list of ``Run``."""
    root = tmp_path_factory.mktemp("fuzz")
    paths, model, test = base_files(root)
    rng = random.Random(SEED)
    cases = (model_cases(rng, model) + measured_cases(rng, test)
             + uff_cases(rng, paths["uff"].read_text(), paths["high uff"].read_text())
             + file_cases() + cli_cases(rng) + valid_cases())
    runs = []
    for k, case in enumerate(cases):
        folder = root / f"case{k:04d}"
        status, failure, stderr, seconds = run_cli(_materialise(case, folder, paths))
        runs.append(Run(case, outcome(case, status, failure, stderr), status, stderr, seconds, failure, folder))
    return runs


# --------------------------------------------------------------------------
# Tests
# --------------------------------------------------------------------------
def _said(r):
    """What a failed case gave: its failure (a hang with where it was stuck) or its stderr."""
    text = f"hang, {r.stderr.strip()}" if r.failure == "hang" else (r.failure or r.stderr).strip()
    return text[:300]


def _failures(results, prefix):
    return [f"{r.case.name}: {r.outcome} (status {r.status}, {r.seconds:.1f} s): {_said(r)!r}"
            for r in results if r.case.name.startswith(prefix) and r.case.name not in OUTSIDE
            and r.outcome in FAILURES + ("failed control",)]


@pytest.mark.parametrize("kind", ["model", "test", "uff", "file", "cli", "valid"])
def test_every_case_of_a_kind_is_a_clear_error(results, kind):
    bad = _failures(results, kind + " ")
    assert not bad, f"{len(bad)} {kind} case(s) failed:\n" + "\n".join(bad)


def test_valid_controls_give_the_base_findings(results):
    controls = [r for r in results if r.case.valid]
    assert controls and all(r.outcome == "ok" for r in controls), [(r.case.name, r.stderr) for r in controls]
    findings = [[(f["element"], f["type"], round(f["factor"], 4))
                 for f in json.loads((r.folder / "report.json").read_text())["findings"]]
                for r in controls if "--json" in r.case.argv]
    assert len(findings) == 3 and findings[0] and findings[1:] == [findings[0]] * 2, findings


def test_totals(results, capsys):
    """Prints the totals (shown even under pytest's capture) and fails on any failure kind."""
    counts = {}
    for r in results:
        key = f"outside ({r.outcome})" if r.case.name in OUTSIDE else r.outcome
        counts[key] = counts.get(key, 0) + 1
    failed = {k: counts.get(k, 0) for k in FAILURES}
    outside = ", ".join(f"{k[9:-1]} {v}" for k, v in sorted(counts.items()) if k.startswith("outside")) or "none"
    with capsys.disabled():
        print(f"\nfuzz: {len(results)} cases in {sum(r.seconds for r in results):.1f} s: clear errors "
              f"{counts.get('clear', 0)}, tracebacks {failed['traceback']}, hangs {failed['hang']}, silent "
              f"successes {failed['silent']}, unclear messages {failed['unclear']}, "
              f"valid controls ok {counts.get('ok', 0)}; outside the guarded files: "
              f"{outside}")
        for r in results:
            if r.case.name in OUTSIDE:
                print(f"  {r.case.name}: {r.outcome}: {(r.failure or r.stderr).strip()[:160]!r} "
                      f"({OUTSIDE[r.case.name]})")
    assert len(results) >= 300
    assert not any(failed.values()) and not counts.get("failed control"), counts
