"""Reading/writing model and test files (cre_nlp.io.models, cre_nlp.io.testfiles) and one-line input errors."""
import copy
import dataclasses
import json

import numpy as np
import pytest

from cre_nlp import Frame2D, InputError
from cre_nlp.data.simulate import simulate_test
from cre_nlp.data.testdata import TestData
from cre_nlp.io import models as io
from cre_nlp.io import testfiles


# --------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------
def good_model():
    """A small portal frame: 2 columns of 2 elements, a beam of 2 elements."""
    return {
        "name": "portal",
        "mass": "lumped",
        "rotary_inertia": True,
        "nodes": [{"id": 0, "x": 0.0, "y": 0.0}, {"id": 1, "x": 0.0, "y": 0.5},
                  {"id": 2, "x": 0.0, "y": 1.0}, {"id": 3, "x": 0.5, "y": 1.0},
                  {"id": 4, "x": 1.0, "y": 1.0}, {"id": 5, "x": 1.0, "y": 0.5},
                  {"id": 6, "x": 1.0, "y": 0.0}],
        "materials": {"steel": {"E": 2.1e11, "rho": 7800}},
        "sections": {"bar": {"A": 1e-4, "I": 8.33e-10}, "beam": {"A": 2e-4, "I": 6.67e-9}},
        "elements": [{"id": 1, "nodes": [0, 1], "material": "steel", "section": "bar"},
                     {"id": 2, "nodes": [1, 2], "material": "steel", "section": "bar"},
                     {"id": 3, "nodes": [2, 3], "material": "steel", "section": "beam"},
                     {"id": 4, "nodes": [3, 4], "material": "steel", "section": "beam"},
                     {"id": 5, "nodes": [4, 5], "material": "steel", "section": "bar"},
                     {"id": 6, "nodes": [5, 6], "material": "steel", "section": "bar"}],
        "supports": [{"node": 0, "dofs": ["ux", "uy", "rz"]}, {"node": 6, "dofs": ["ux", "uy"]}],
        "point_masses": [{"node": 3, "m": 0.1}],
        "springs": [{"node": 6, "dof": "rz", "k": 1e4}],
        "parameters": [{"element": 1, "type": "I"}, {"element": 4, "type": "A"}],
    }


def good_test():
    return {
        "sensors": [{"node": 1, "dof": "ux"}, {"node": 3, "dof": "uy"}, {"node": 5, "dof": "ux"}],
        "modes": [{"frequency": 10.5, "shape": [0.5, 0.01, 0.5], "frequency_std": 0.05,
                   "shape_std": [0.01, 0.01, 0.01]},
                  {"frequency": 30.25, "shape": [0.1, 1.0, -0.1], "frequency_std": 0.1,
                   "shape_std": [0.02, 0.02, 0.02]}],
    }


def write(tmp_path, name, data):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data, indent=1))
    return p


def assert_same_frame(a, b):
    assert dataclasses.replace(a, source="x") == dataclasses.replace(b, source="x")


def assert_same_matrices(pa, pb):
    for A, B in ((pa.K0, pb.K0), (pa.M0, pb.M0)):
        assert A.shape == B.shape
        assert np.array_equal(A.toarray(), B.toarray())
    assert pa.dof_labels == pb.dof_labels
    assert [p.key for p in pa.parameters] == [p.key for p in pb.parameters]
    for p, q in zip(pa.parameters, pb.parameters):
        assert np.array_equal(p.dK, q.dK) and np.array_equal(p.dM, q.dM)


# --------------------------------------------------------------------------
# reading and round trips
# --------------------------------------------------------------------------
def test_load_model(tmp_path):
    frame, cand = io.load_model(write(tmp_path, "model.json", good_model()))
    assert frame.name == "portal" and frame.source == "model.json"
    assert frame.mass == "lumped" and frame.rotary_inertia is True
    assert frame.nodes[3] == (0.5, 1.0)
    assert frame.elements[2] == frame.elements[2].__class__(3, (2, 3), 2.1e11, 2e-4, 6.67e-9, 7800.0)
    assert frame.supports == {0: ("ux", "uy", "rz"), 6: ("ux", "uy")}
    assert frame.point_masses == {3: 0.1}
    assert frame.springs == ((6, "rz", 1e4),)
    assert cand == [(1, "I"), (4, "A")]
    pm = frame.parametric(cand)
    assert pm.n_dofs == 7 * 3 - 5 and pm.n_params == 2
    assert np.all(pm.modes(3).freq > 0)


def test_load_model_defaults(tmp_path):
    d = good_model()
    for k in ("name", "rotary_inertia", "point_masses", "springs", "parameters"):
        del d[k]
    d["comment"] = "comments are ignored"
    frame, cand = io.load_model(write(tmp_path, "bare.json", d))
    assert cand is None and frame.name == "bare" and frame.rotary_inertia is True
    assert frame.point_masses == {} and frame.springs == ()


@pytest.mark.parametrize("mass, rotary", [("lumped", True), ("lumped", False), ("consistent", True)])
def test_model_round_trip(tmp_path, mass, rotary):
    E, A, I, rho = 2.1e11, 1.0 / 3 * 1e-4, 8.333333333333333e-10, 7812.345678901234
    beam = Frame2D.beam(1.2345678901, 7, E, A, I, rho, mass=mass, rotary_inertia=rotary, name="b")
    beam = beam.with_factors({(3, "I"): 0.7, (5, "A"): 1.1 / 3, (6, "rho"): np.pi})  # distinct values
    beam = beam.with_point_masses({7: 0.123456789}).with_springs([(7, "uy", 12345.6789)])
    cand = [(3, "I"), (5, "A"), (6, "E"), (2, "rho")]
    path = io.save_model(tmp_path / "saved.json", beam, cand)
    back, cand2 = io.load_model(path)
    assert cand2 == cand
    assert_same_frame(back, beam)
    assert_same_matrices(back.parametric(cand2), beam.parametric(cand))
    assert_same_matrices(back.parametric(), beam.parametric())
    # materials/sections are deduplicated: 3 distinct (E, rho) and 3 distinct (A, I)
    d = json.loads(path.read_text())
    assert len(d["materials"]) == 2 and len(d["sections"]) == 3
    # saving again gives the same text
    assert io.save_model(tmp_path / "again.json", back, cand2).read_text() == path.read_text()


def test_model_round_trip_from_file(tmp_path):
    frame, cand = io.load_model(write(tmp_path, "model.json", good_model()))
    back, cand2 = io.load_model(io.save_model(tmp_path / "copy.json", frame, cand))
    assert cand2 == cand
    assert_same_frame(back, frame)
    assert_same_matrices(back.parametric(cand2), frame.parametric(cand))


def test_save_model_skips_empty_supports(tmp_path):
    beam = Frame2D.beam(1.0, 3, 2e11, 1e-4, 8.33e-10, 7800).with_supports({0: ("ux", "uy", "rz"), 2: ()})
    back, _ = io.load_model(io.save_model(tmp_path / "m.json", beam))
    assert back.supports == {0: ("ux", "uy", "rz")}
    assert_same_matrices(back.parametric(), beam.parametric())


def test_model_to_dict_rejects_bad_candidates():
    beam = Frame2D.beam(1.0, 3, 2e11, 1e-4, 8.33e-10, 7800)
    with pytest.raises(InputError, match="unknown element 9"):
        io.model_to_dict(beam, [(9, "I")])
    with pytest.raises(InputError, match="unknown parameter type 'Iz'"):
        io.model_to_dict(beam, [(1, "Iz")])


def test_load_test(tmp_path):
    t = testfiles.load_test(write(tmp_path, "test.json", good_test()))
    assert isinstance(t, TestData) and t.source == "test.json"
    assert t.sensors == ((1, "ux"), (3, "uy"), (5, "ux"))
    assert t.shapes.shape == (3, 2) and t.shapes[1, 1] == 1.0
    assert np.array_equal(t.freq, [10.5, 30.25]) and np.array_equal(t.freq_std, [0.05, 0.1])
    assert t.shape_std.shape == (3, 2)
    d = good_test()
    for m in d["modes"]:
        del m["frequency_std"], m["shape_std"]
    t = testfiles.load_test(write(tmp_path, "nostd.json", d))
    assert t.freq_std is None and t.shape_std is None


@pytest.mark.parametrize("noise", [(0.0, 0.0), (0.02, 0.1)])
def test_test_round_trip(tmp_path, noise):
    beam = Frame2D.beam(1.0, 6, 2e11, 1e-4, 8.33e-10, 7800)
    sensors = [(k, "uy") for k in range(1, 7)] + [(6, "rz")]
    t = simulate_test(beam, sensors, 3, noise=noise, seed=3)
    back = testfiles.load_test(testfiles.save_test(tmp_path / "t.json", t))
    assert back.sensors == t.sensors
    assert np.array_equal(back.freq, t.freq) and np.array_equal(back.shapes, t.shapes)
    for a, b in ((back.freq_std, t.freq_std), (back.shape_std, t.shape_std)):
        assert (a is None and b is None) or np.array_equal(a, b)
    # the loaded test fits the model it was simulated on
    assert list(beam.parametric().sensor_index(back.sensors, back.source)) == \
        list(beam.parametric().sensor_index(t.sensors))


# --------------------------------------------------------------------------
# bad input: one-line InputError naming the file and the problem
# --------------------------------------------------------------------------
def _set(path, value):
    """Mutation setting d[path...] = value (path items are keys / indices)."""
    def f(d):
        obj = d
        for k in path[:-1]:
            obj = obj[k]
        obj[path[-1]] = value
    return f


def _del(path):
    def f(d):
        obj = d
        for k in path[:-1]:
            obj = obj[k]
        del obj[path[-1]]
    return f


def _model_text(old, new):
    """Raw-text edit of the good model (for what json.dumps cannot write)."""
    text = json.dumps(good_model(), indent=1)
    assert old in text
    return text.replace(old, new, 1)


BAD_MODELS = [
    # (id, mutation of good_model() or raw text, words expected in the message)
    ("not-json", "{\"nodes\": [1, 2,,]}", ["not valid JSON", "line 1", "column"]),
    ("not-json-multiline", _model_text('"mass": "lumped",', '"mass": "lumped"'), ["not valid JSON", "line 4"]),
    ("empty-file", "", ["empty"]),
    ("top-level-list", "[1, 2]", ["top level", "JSON object", "list"]),
    ("missing-key", _del(["elements"]), ["missing key", "elements"]),
    ("unknown-top-key", _set(["suports"], []), ["unknown key", "suports"]),
    ("duplicate-json-key", _model_text('"name": "portal",', '"name": "portal", "name": "p2",'),
     ["appears twice", "name"]),
    ("nodes-not-list", _set(["nodes"], {"0": [0, 0]}), ["nodes", "JSON list"]),
    ("materials-not-object", _set(["materials"], [{"E": 1, "rho": 1}]), ["materials", "JSON object"]),
    ("elements-empty", _set(["elements"], []), ["elements", "empty"]),
    ("mass-kind", _set(["mass"], "diagonal"), ["mass", "consistent"]),
    ("rotary-not-bool", _set(["rotary_inertia"], "yes"), ["rotary_inertia", "true or false"]),
    ("rotary-consistent", lambda d: d.update(mass="consistent", rotary_inertia=False),
     ["rotary_inertia", "lumped"]),
    ("node-id-float", _set(["nodes", 2, "id"], 2.5), ["nodes[2]", "integer"]),
    ("node-id-bool", _set(["nodes", 2, "id"], True), ["nodes[2]", "integer"]),
    ("node-missing-y", _del(["nodes", 3, "y"]), ["nodes[3]", "missing key", "'y'"]),
    ("duplicate-node", _set(["nodes", 3, "id"], 2), ["duplicate node id 2"]),
    ("node-x-string", _set(["nodes", 3, "x"], "0.5"), ["node 3", "x must be a number"]),
    ("node-x-nan", _model_text('"x": 0.5', '"x": NaN'), ["node 3", "NaN", "line", "finite"]),
    ("node-y-inf", _model_text('"y": 0.5', '"y": -Infinity'), ["node 1", "-Infinity", "finite"]),
    ("node-x-overflow", _model_text('"x": 0.5', '"x": 1e999'), ["node 3", "x is too large"]),
    ("duplicate-element", _set(["elements", 3, "id"], 3), ["duplicate element id 3"]),
    ("element-unknown-node", _set(["elements", 2, "nodes"], [2, 9]), ["element 3", "unknown node 9"]),
    ("element-three-nodes", _set(["elements", 2, "nodes"], [1, 2, 3]), ["element 3", "exactly 2 node ids"]),
    ("element-same-node", _set(["elements", 2, "nodes"], [2, 2]), ["element 3", "both ends"]),
    ("element-zero-length", _set(["nodes", 3, "x"], 0.0), ["element 3", "zero length"]),
    ("unknown-material", _set(["elements", 2, "material"], "stel"),
     ["element 3: unknown material 'stel'; known: steel"]),
    ("unknown-section", _set(["elements", 0, "section"], "bra"), ["element 1", "unknown section 'bra'", "bar, beam"]),
    ("negative-E", _set(["materials", "steel", "E"], -2e11), ["material 'steel'", "E must be a positive"]),
    ("zero-rho", _set(["materials", "steel", "rho"], 0), ["material 'steel'", "rho must be a positive"]),
    ("zero-A", _set(["sections", "bar", "A"], 0.0), ["section 'bar'", "A must be a positive"]),
    ("negative-I", _set(["sections", "beam", "I"], -1e-9), ["section 'beam'", "I must be a positive"]),
    ("I-string", _set(["sections", "beam", "I"], "6.67e-9"), ["section 'beam'", "I must be a number"]),
    ("material-missing-E", _del(["materials", "steel", "E"]), ["material 'steel'", "missing key 'E'"]),
    ("support-unknown-dof", _set(["supports", 0, "dofs"], ["ux", "uz"]), ["support at node 0", "unknown dof 'uz'"]),
    ("support-dofs-string", _set(["supports", 0, "dofs"], "ux"), ["support at node 0", "JSON list"]),
    ("support-unknown-node", _set(["supports", 1, "node"], 17), ["supports[1]", "unknown node 17"]),
    ("support-twice", lambda d: d["supports"].append({"node": 0, "dofs": ["ux"]}), ["node 0", "twice"]),
    ("spring-unknown-dof", _set(["springs", 0, "dof"], "theta"), ["spring at node 6", "unknown dof 'theta'"]),
    ("spring-on-fixed-dof", _set(["springs", 0, "dof"], "uy"), ["spring at node 6 uy", "fixed by a support"]),
    ("spring-negative", _set(["springs", 0, "k"], -1.0), ["spring at node 6", "k must be a positive"]),
    ("point-mass-negative", _set(["point_masses", 0, "m"], -0.1), ["point mass at node 3", ">= 0"]),
    ("point-mass-unknown-node", _set(["point_masses", 0, "node"], 99), ["point_masses[0]", "unknown node 99"]),
    ("loose-node", lambda d: d["nodes"].append({"id": 7, "x": 3.0, "y": 3.0}), ["node 7", "no element"]),
    ("parameter-unknown-type", _set(["parameters", 1], {"element": 8, "type": "Iz"}),
     ["unknown parameter type 'Iz' for element 8; choose from I, A, E, rho"]),
    ("parameter-unknown-element", _set(["parameters", 1], {"element": 8, "type": "I"}),
     ["parameter I on unknown element 8"]),
    ("parameter-twice", _set(["parameters", 1], {"element": 1, "type": "I"}), ["element 1", "twice"]),
    ("parameters-empty", _set(["parameters"], []), ["parameters", "empty"]),
    ("parameter-typo-key", _set(["parameters", 0], {"elem": 1, "type": "I"}), ["parameters[0]", "missing key"]),
]


def _check_message(exc, name, words):
    msg = str(exc.value)
    assert "\n" not in msg, msg
    assert "Traceback" not in msg
    assert msg.startswith(name + ": "), msg
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"


@pytest.mark.parametrize("bad, words", [b[1:] for b in BAD_MODELS], ids=[b[0] for b in BAD_MODELS])
def test_bad_model(tmp_path, bad, words):
    if callable(bad):
        d = copy.deepcopy(good_model())
        bad(d)
        bad = json.dumps(d, indent=1)
    path = write(tmp_path, "model.json", bad)
    with pytest.raises(InputError) as exc:
        io.load_model(path)
    _check_message(exc, "model.json", words)


def _test_text(old, new):
    text = json.dumps(good_test(), indent=1)
    assert old in text
    return text.replace(old, new, 1)


BAD_TESTS = [
    ("not-json", '{"sensors": [}', ["not valid JSON", "line 1", "column"]),
    ("top-level-string", '"modes"', ["top level", "JSON object"]),
    ("missing-modes", _del(["modes"]), ["missing key", "modes"]),
    ("unknown-key", _set(["mode"], []), ["unknown key 'mode'"]),
    ("sensors-not-list", _set(["sensors"], {"node": 1, "dof": "ux"}), ["sensors", "JSON list"]),
    ("no-sensors", _set(["sensors"], []), ["sensors", "empty"]),
    ("empty-modes", _set(["modes"], []), ["modes", "empty"]),
    ("sensor-bad-dof", _set(["sensors", 1, "dof"], "uw"), ["sensor 2", "unknown dof 'uw'", "ux, uy, uz, rx, ry, rz"]),
    ("sensor-node-string", _set(["sensors", 1, "node"], "3"), ["sensor 2", "node must be an integer"]),
    ("sensor-twice", _set(["sensors", 2], {"node": 1, "dof": "ux"}), ["sensor 3", "twice", "sensor 1"]),
    ("shape-length", lambda d: d["modes"][1]["shape"].pop(),
     ["mode 2: shape has 2 values but there are 3 sensors"]),
    ("shape-std-length", lambda d: d["modes"][0]["shape_std"].append(0.1),
     ["mode 1: shape_std has 4 values but there are 3 sensors"]),
    ("shape-not-list", _set(["modes", 0, "shape"], 1.0), ["mode 1: shape", "JSON list"]),
    ("shape-nan", _test_text("1.0", "NaN"), ["mode 2: shape value 2", "NaN", "line"]),
    ("shape-inf", _test_text("-0.1", "-Infinity"), ["mode 2: shape value 3", "-Infinity"]),
    ("shape-string", _set(["modes", 0, "shape", 1], "x"), ["mode 1: shape value 2", "must be a number"]),
    ("shape-zeros", _set(["modes", 0, "shape"], [0, 0, 0.0]), ["mode 1", "all zeros"]),
    ("frequency-nan", _test_text("30.25", "NaN"), ["mode 2: frequency", "NaN", "finite"]),
    ("frequency-infinity", _test_text("10.5", "Infinity"), ["mode 1: frequency", "Infinity"]),
    ("frequency-negative", _set(["modes", 1, "frequency"], -3.0), ["mode 2: frequency", "> 0"]),
    ("frequency-missing", _del(["modes", 1, "frequency"]), ["mode 2", "missing key 'frequency'"]),
    ("frequency-null", _set(["modes", 1, "frequency"], None), ["mode 2: frequency", "number", "null"]),
    ("frequency-std-negative", _set(["modes", 0, "frequency_std"], -0.1), ["mode 1: frequency_std", ">= 0"]),
    ("frequency-std-partial", _del(["modes", 1, "frequency_std"]), ["mode 2", "frequency_std", "every mode"]),
    ("mode-unknown-key", _set(["modes", 0, "freq"], 3.0), ["mode 1", "unknown key 'freq'"]),
]


@pytest.mark.parametrize("bad, words", [b[1:] for b in BAD_TESTS], ids=[b[0] for b in BAD_TESTS])
def test_bad_test(tmp_path, bad, words):
    if callable(bad):
        d = copy.deepcopy(good_test())
        bad(d)
        bad = json.dumps(d, indent=1)
    path = write(tmp_path, "test.json", bad)
    with pytest.raises(InputError) as exc:
        testfiles.load_test(path)
    _check_message(exc, "test.json", words)


@pytest.mark.parametrize("loader", [io.load_model, testfiles.load_test])
def test_missing_file(tmp_path, loader):
    with pytest.raises(InputError) as exc:
        loader(tmp_path / "nothere.json")
    _check_message(exc, "nothere.json", ["not found"])


@pytest.mark.parametrize("loader", [io.load_model, testfiles.load_test])
def test_directory_and_binary(tmp_path, loader):
    (tmp_path / "adir.json").mkdir()
    with pytest.raises(InputError) as exc:
        loader(tmp_path / "adir.json")
    _check_message(exc, "adir.json", ["directory"])
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(InputError) as exc:
        loader(tmp_path / "bin.json")
    _check_message(exc, "bin.json", ["UTF-8"])


def test_nan_position_is_reported(tmp_path):
    text = _model_text('"x": 0.5', '"x": NaN')
    line = text[:text.index("NaN")].count("\n") + 1
    with pytest.raises(InputError, match=f"line {line},"):
        io.load_model(write(tmp_path, "m.json", text))
    # a "NaN" inside a string does not confuse the position of the real one
    text = text.replace('"portal"', '"NaN portal"')
    with pytest.raises(InputError, match=f"line {line},"):
        io.load_model(write(tmp_path, "m.json", text))


# --------------------------------------------------------------------------
# errors further on: unsupported structures, sensors on fixed DOFs
# --------------------------------------------------------------------------
def test_mechanism_raises_input_error(tmp_path):
    free = Frame2D.beam(1.0, 4, 2e11, 1e-4, 8.33e-10, 7800, clamp=None)
    with pytest.raises(InputError, match="mechanism"):
        free.parametric().modes(3)
    # the same from a file: the message names the file
    d = good_model()
    d["supports"], d["springs"] = [], []
    pm = io.load_model(write(tmp_path, "free.json", d))[0].parametric()
    with pytest.raises(InputError) as exc:
        pm.modes(3)
    _check_message(exc, "free.json", ["mechanism"])
    # a pin alone leaves a rigid rotation
    pinned = free.with_supports({0: ("ux", "uy")})
    with pytest.raises(InputError, match="mechanism"):
        pinned.parametric().modes(2)


def test_all_fixed_raises_input_error():
    beam = Frame2D.beam(1.0, 1, 2e11, 1e-4, 8.33e-10, 7800).with_supports({0: ("ux", "uy", "rz"),
                                                                           1: ("ux", "uy", "rz")})
    with pytest.raises(InputError, match="every DOF is fixed"):
        beam.parametric()


def test_sensor_on_clamped_dof(tmp_path):
    frame, _ = io.load_model(write(tmp_path, "model.json", good_model()))
    d = good_test()
    d["sensors"][0] = {"node": 0, "dof": "uy"}
    t = testfiles.load_test(write(tmp_path, "test.json", d))
    pm = frame.parametric()
    with pytest.raises(InputError) as exc:
        pm.sensor_index(t.sensors, t.source)
    _check_message(exc, "test.json", ["sensor 1", "fixed by a support"])
    d["sensors"][0] = {"node": 42, "dof": "uy"}
    t = testfiles.load_test(write(tmp_path, "test.json", d))
    with pytest.raises(InputError) as exc:
        pm.sensor_index(t.sensors, t.source)
    _check_message(exc, "test.json", ["sensor 1", "node 42", "not in the model"])
