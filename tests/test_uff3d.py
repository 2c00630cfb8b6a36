"""UFF test data on 3D models (cre_nlp.io.uff): all six components, local coordinate systems, round trips.

The coordinate-system checks run on a stand-in 3D matrix model (a ``ParametricModel``
with six named dofs per node and 3D ``dof_coords``) and on the plane cantilever; the
``Frame3D`` checks on a small space frame, skipped when ``cre_nlp.model.frame3d`` is absent.
"""
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sp

pyuff = pytest.importorskip("pyuff")

from cre_nlp import InputError
from cre_nlp.data.simulate import simulate_test
from cre_nlp.data.testdata import TestData
from cre_nlp.io.uff import load_test_uff, save_test_uff
from cre_nlp.io.uff_format import UFFWarning
from cre_nlp.model.parametric import ParametricModel

DOFS = ("ux", "uy", "uz", "rx", "ry", "rz")
RTOL = 5e-6  # pyuff's E13.5: 6 significant digits
#: stand-in nodes: an L in space, no three on a line
XYZ = {1: (0.4, 0.0, 0.0), 2: (0.8, 0.0, 0.0), 3: (0.8, 0.4, 0.0), 4: (0.8, 0.4, 0.4)}


def rot(axis, deg):
    """Rotation matrix (columns: the turned axes in global) by ``deg`` about ``axis`` (Rodrigues)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    t = np.radians(deg)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(t) * kx + (1 - np.cos(t)) * kx @ kx


RZ90, RX90 = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


# --------------------------------------------------------------------------
# models and test data
# --------------------------------------------------------------------------
@pytest.fixture
def standin():
    """A 3D matrix model: six dofs at each node of ``XYZ`` (its matrices play no part here)."""
    labels = [(n, d) for n in XYZ for d in DOFS]
    eye = sp.identity(len(labels), format="csc")
    pm = ParametricModel.from_matrices(eye, eye, [("all", eye)], dof_labels=labels, name="standin")
    return replace(pm, dof_coords=np.array([XYZ[n] for n, _ in labels]), _cache={})


@pytest.fixture
def test3d(standin):
    rng = np.random.default_rng(3)
    return TestData(standin.dof_labels, [11.0, 23.0, 37.0], rng.uniform(0.2, 1.0, (24, 3))
                    * rng.choice([-1, 1], (24, 3)))


@pytest.fixture
def frame3d():
    fe3d = pytest.importorskip("cre_nlp.model.frame3d")
    nodes = {0: (0.0, 0.0, 0.0), **XYZ}
    pipe = {"E": 2.1e11, "G": 8.1e10, "A": 3e-4, "Iy": 2e-8, "Iz": 3e-8, "J": 4e-8, "rho": 7850.0}
    elements = tuple(fe3d.Element3D(k, (k - 1, k), **pipe) for k in range(1, 5))
    return fe3d.Frame3D(nodes=nodes, elements=elements, supports={0: DOFS}, name="L frame")


def shape_of(test, node, k):
    """The six global components of ``node`` in mode ``k``: (6,)."""
    out = np.zeros(6)
    for s, (n, d) in enumerate(test.sensors):
        if n == node:
            out[DOFS.index(d)] = test.shapes[s, k]
    return out


def rec55(test, k, local=None):
    """Dataset 55 of mode ``k``, six values per node; ``local`` {node: axes A}: values in that system."""
    nodes = list(dict.fromkeys(n for n, _ in test.sensors))
    vals = np.array([shape_of(test, n, k) for n in nodes])
    for j, n in enumerate(nodes):
        A = (local or {}).get(n)
        if A is not None:
            vals[j] = np.r_[A.T @ vals[j, :3], A.T @ vals[j, 3:]]
    d = {"type": 55, "model_type": 1, "analysis_type": 2, "data_ch": 3, "spec_data_type": 8, "load_case": 1,
         "mode_n": k + 1, "freq": float(test.freq[k]), "node_nums": np.array(nodes, dtype=int)}
    d.update({f"r{c + 1}": vals[:, c].copy() for c in range(6)})
    return d


def rec2411(ids, xyz, def_cs=None, disp_cs=None):
    n = len(ids)
    xyz = np.asarray(xyz, float)
    return {"type": 2411, "node_nums": np.array(ids, dtype=int), "color": np.zeros(n, dtype=int),
            "def_cs": np.zeros(n, dtype=int) if def_cs is None else np.array(def_cs, dtype=int),
            "disp_cs": np.zeros(n, dtype=int) if disp_cs is None else np.array(disp_cs, dtype=int),
            "x": xyz[:, 0].copy(), "y": xyz[:, 1].copy(), "z": xyz[:, 2].copy()}


def rec18(systems):
    """Dataset 18: {number: (reference system, origin, axes A)}, origin and axes in the reference system."""
    nums = list(systems)
    o = [np.asarray(systems[c][1], float) for c in nums]
    A = [systems[c][2] for c in nums]
    return {"type": 18, "cs_num": nums, "cs_type": [0] * len(nums), "ref_cs_num": [systems[c][0] for c in nums],
            "color": [0] * len(nums), "method": [1] * len(nums), "cs_name": [f"cs{c}" for c in nums],
            "ref_o": [list(x) for x in o], "x_point": [list(x + a[:, 0]) for x, a in zip(o, A)],
            "xz_point": [list(x + a[:, 2]) for x, a in zip(o, A)]}


def rec2420(systems, types=None):
    """Dataset 2420: {label: (origin, axes A)} in global; rows 1-3 of the matrix the axes, row 4 the origin."""
    labels = list(systems)
    return {"type": 2420, "Part_UID": 1, "Part_Name": "test", "CS_sys_labels": labels,
            "CS_types": types or [0] * len(labels), "CS_colors": [8] * len(labels),
            "CS_names": [f"cs{c}" for c in labels],
            "CS_matrices": [np.vstack([systems[c][1].T, np.asarray(systems[c][0], float)]) for c in labels]}


def write(path, sets):
    pyuff.UFF(str(path)).write_sets(sets, mode="overwrite")
    return path


def global_file(path, test):
    xyz = [XYZ[n] for n in XYZ]
    return write(path, [rec2411(list(XYZ), xyz)] + [rec55(test, k) for k in range(test.n_modes)])


def one_line_error(fn, *words):
    with pytest.raises(InputError) as err:
        fn()
    msg = str(err.value)
    assert "\n" not in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def close(back, test):
    assert back.sensors == test.sensors
    np.testing.assert_allclose(back.freq, test.freq, rtol=RTOL)
    np.testing.assert_allclose(back.shapes, test.shapes, rtol=0, atol=2e-5 * np.abs(test.shapes).max())


# --------------------------------------------------------------------------
# all six components
# --------------------------------------------------------------------------
def test_all_six_components_map_onto_a_3d_matrix_model(standin, test3d, tmp_path):
    path = global_file(tmp_path / "six.uff", test3d)
    close(load_test_uff(path, model=standin), test3d)
    # without a model the file is read as for a plane frame: z, rx, ry dropped with a warning
    with pytest.warns(UFFWarning, match="the model is a plane frame in x-y"):
        back = load_test_uff(path)
    assert {d for _, d in back.sensors} == {"ux", "uy", "rz"}


def test_3d_nodes_map_by_x_y_z(standin, test3d, tmp_path):
    # renumbered test points, each 3 mm off its model node along z: mapped by coordinates in 3D
    ids = [100 + n for n in XYZ]
    xyz = np.array([XYZ[n] for n in XYZ]) + [0, 0, 0.003]
    sets = [rec2411(ids, xyz)] + [rec55(test3d, k) for k in range(3)]
    for s in sets[1:]:
        s["node_nums"] = np.array(ids)
    path = write(tmp_path / "renum.uff", sets)
    close(load_test_uff(path, model=standin, tol=0.005), test3d)
    one_line_error(lambda: load_test_uff(path, model=standin, tol=0.002), "renum.uff: test node 101 at (0.4, 0, 0.003)",
                   "the nearest is model node 1 at (0.4, 0, 0), 0.003 m away")
    # a matrix model without coordinates maps by id only
    bare = replace(standin, dof_coords=None, _cache={})
    one_line_error(lambda: load_test_uff(path, model=bare), "renum.uff: test node 101",
                   "the model 'standin' has no node coordinates")


def test_a_matrix_model_without_rotations_ignores_them_with_a_warning(standin, test3d, tmp_path):
    keep = [i for i, (_, d) in enumerate(standin.dof_labels) if d in ("ux", "uy", "uz")]
    labels = [standin.dof_labels[i] for i in keep]
    eye = sp.identity(len(keep), format="csc")
    pm = replace(ParametricModel.from_matrices(eye, eye, [("all", eye)], dof_labels=labels, name="solid"),
                 dof_coords=standin.dof_coords[keep], _cache={})
    path = global_file(tmp_path / "solid.uff", test3d)
    with pytest.warns(UFFWarning) as record:
        back = load_test_uff(path, model=pm)
    assert back.sensors == tuple(labels)
    said = [str(w.message) for w in record]
    assert len(said) == 3 and all(f"rotations about {a} are not zero at 4 node" in m and
                                  f"the model has no rotation about {a} dofs, so they are ignored" in m
                                  for a, m in zip("xyz", said)), said


# --------------------------------------------------------------------------
# local coordinate systems
# --------------------------------------------------------------------------
def test_local_displacement_systems_give_the_global_shapes(standin, test3d, tmp_path):
    o5, o7 = np.array([0.1, 0.2, 0.3]), np.array([0.5, -0.2, 0.1])  # system 7 inside system 5
    A7_in_5 = rot([0, 1, 0], 90)
    A7 = RZ90 @ A7_in_5
    oblique = rot([1, 2, 3], 37.0)
    cs18 = rec18({5: (0, o5, RZ90), 7: (5, o7, A7_in_5)})
    cs2420 = rec2420({6: (np.zeros(3), RX90), 8: (np.array([1.0, 2, 3]), oblique)})
    axes = {1: RZ90, 2: RX90, 3: A7, 4: oblique}  # node -> its displacement system's axes
    nodes = [rec2411(list(XYZ), [XYZ[n] for n in XYZ], disp_cs=[5, 6, 7, 8])]
    sets = [cs18, cs2420] + nodes + [rec55(test3d, k, local=axes) for k in range(3)]
    back = load_test_uff(write(tmp_path / "local.uff", sets), model=standin)
    close(back, test3d)
    ref = load_test_uff(global_file(tmp_path / "global.uff", test3d), model=standin)
    np.testing.assert_allclose(back.shapes, ref.shapes, rtol=0, atol=2e-5)


def test_nodes_defined_in_nested_local_systems_map_by_coordinates(standin, test3d, tmp_path):
    o5, o7 = np.array([0.1, 0.2, 0.3]), np.array([0.5, -0.2, 0.1])
    A7_in_5 = RX90
    cs = rec18({5: (0, o5, RZ90), 7: (5, o7, A7_in_5)})
    o7_global, A7 = o5 + RZ90 @ o7, RZ90 @ A7_in_5
    g = np.array([XYZ[n] for n in XYZ])
    local = (g - o7_global) @ A7  # rows: A7.T @ (x - o)
    ids = [500 + n for n in XYZ]
    sets = [cs, rec2411(ids, local, def_cs=[7] * 4, disp_cs=[7] * 4)]
    for k in range(3):
        d = rec55(test3d, k, local={n: A7 for n in XYZ})
        d["node_nums"] = np.array(ids)
        sets.append(d)
    close(load_test_uff(write(tmp_path / "nested.uff", sets), model=standin, tol=0.001), test3d)


def test_2d_model_warns_on_z_after_the_turn_and_not_for_a_turn_about_z(cantilever, sensors, tmp_path):
    t = simulate_test(cantilever, sensors=sensors, n_modes=3)
    nodes = [n for n, _ in t.sensors]
    xyz = [(*cantilever.nodes[n], 0.0) for n in nodes]

    def file(name, A, cs):
        sets = [cs, rec2411(nodes, xyz, disp_cs=[9] * len(nodes))]
        for k in range(3):
            loc = A.T @ np.vstack([np.zeros(len(nodes)), t.shapes[:, k], np.zeros(len(nodes))])
            sets.append({"type": 55, "model_type": 1, "analysis_type": 2, "data_ch": 2, "spec_data_type": 8,
                         "load_case": 1, "mode_n": k + 1, "freq": float(t.freq[k]),
                         "node_nums": np.array(nodes), "r1": loc[0], "r2": loc[1], "r3": loc[2]})
        return write(tmp_path / name, sets)

    turned = rot([0, 0, 1], 30.0)  # about z: y stays in the plane, z exactly zero after the turn
    back = load_test_uff(file("about_z.uff", turned, rec2420({9: (np.zeros(3), turned)})), model=cantilever)
    # the file's 6 digits leave x translations of 5e-6 of the y ones; y comes back to 6 digits
    uy = [i for i, (_, d) in enumerate(back.sensors) if d == "uy"]
    assert [back.sensors[i][0] for i in uy] == nodes
    np.testing.assert_allclose(back.shapes[uy], t.shapes, rtol=2e-5)
    # about x by 90 degrees, the file's values given as if it were global: they land on z
    path = file("about_x.uff", np.eye(3), rec2420({9: (np.zeros(3), RX90)}))
    with pytest.warns(UFFWarning, match="z translations are not zero at 7 node"):
        one_line_error(lambda: load_test_uff(path, model=cantilever), "about_x.uff", "every x translation")


def test_partly_measured_turned_system_and_undefined_system_warn(standin, test3d, tmp_path):
    turned = rot([0, 0, 1], 30.0)
    local = {1: turned}
    sets = [rec2420({3: (np.zeros(3), turned)}), rec2411(list(XYZ), [XYZ[n] for n in XYZ], disp_cs=[3, 0, 0, 0])]
    for k in range(3):
        d = rec55(test3d, k, local=local)
        d["r2"][0] = 0.0  # node 1: local y not measured
        sets.append(d)
    with pytest.warns(UFFWarning, match=r"at 1 node\(s\) the displacement coordinate system is turned"):
        load_test_uff(write(tmp_path / "partial.uff", sets), model=standin)
    sets[1] = rec2411(list(XYZ), [XYZ[n] for n in XYZ], disp_cs=[0, 4, 0, 0])
    with pytest.warns(UFFWarning, match="coordinate system 4, which the file does not define"):
        load_test_uff(write(tmp_path / "undefined.uff", sets), model=standin)


def test_unsupported_and_bad_systems_are_one_line_errors(standin, test3d, tmp_path):
    def file(name, cs, disp=(0, 6, 0, 0), defn=(0, 0, 0, 0)):
        sets = [cs, rec2411(list(XYZ), [XYZ[n] for n in XYZ], def_cs=defn, disp_cs=disp)]
        return write(tmp_path / name, sets + [rec55(test3d, k) for k in range(3)])

    cyl = file("cyl.uff", rec2420({6: (np.zeros(3), np.eye(3))}, types=[1]))
    one_line_error(lambda: load_test_uff(cyl, model=standin), "cyl.uff: dataset 2411 record 1: node 2 has its "
                   "displacements in coordinate system 6 (dataset 2420 record 1), which is cylindrical: unsupported")
    sph = file("sph.uff", rec2420({6: (np.zeros(3), np.eye(3))}, types=[2]), disp=(0, 0, 0, 0), defn=(6, 0, 0, 0))
    one_line_error(lambda: load_test_uff(sph, model=standin), "sph.uff: dataset 2411 record 1: node 1 is defined in "
                   "coordinate system 6", "spherical: unsupported")
    skew = file("skew.uff", rec2420({6: (np.zeros(3), np.diag([1.0, 2.0, 1.0]))}))
    one_line_error(lambda: load_test_uff(skew, model=standin), "skew.uff: dataset 2420 record 1: coordinate system 6",
                   "not orthonormal")
    loop = file("loop.uff", rec18({6: (7, np.zeros(3), np.eye(3)), 7: (6, np.zeros(3), np.eye(3))}))
    one_line_error(lambda: load_test_uff(loop, model=standin), "loop.uff: coordinate systems 6 -> 7 -> 6")
    # a damaged dataset 2420: a matrix row cut short
    lines = file("cut.uff", rec2420({6: (np.zeros(3), RX90)})).read_text().splitlines()
    j = next(i for i, s in enumerate(lines) if s.startswith("cs6")) + 2
    lines[j] = lines[j][:50]
    (tmp_path / "cut.uff").write_text("\n".join(lines) + "\n")
    one_line_error(lambda: load_test_uff(tmp_path / "cut.uff"), "cut.uff: dataset 2420 record 1",
                   f"line {j + 1}: 2 values where the y axis (row 2 of the transformation matrix) of coordinate "
                   f"system 6 has 3")


# --------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------
def test_save_writes_uz_rx_ry_in_their_columns_and_round_trips(standin, test3d, tmp_path):
    path = save_test_uff(tmp_path / "t3d.uff", test3d, model=standin)
    sets = pyuff.UFF(str(path)).read_sets()
    assert sets[0]["type"] == 15
    np.testing.assert_allclose(np.column_stack([sets[0][c] for c in "xyz"]), [XYZ[n] for n in XYZ])
    for k, d in enumerate(sets[1:]):
        assert d["type"] == 55 and d["n_data_per_node"] == 6
        for c, dof in enumerate(DOFS):
            want = [shape_of(test3d, n, k)[c] for n in XYZ]
            np.testing.assert_allclose(d[f"r{c + 1}"], want, rtol=RTOL, err_msg=dof)
    close(load_test_uff(path, model=standin), test3d)
    # only out-of-plane sensors: uz and a rotation about x, y
    sub = TestData([(2, "uz"), (3, "rx"), (4, "ry")], test3d.freq, test3d.shapes[[8, 15, 22]])
    back = load_test_uff(save_test_uff(tmp_path / "sub.uff", sub, model=standin), model=standin)
    close(back, sub)
    one_line_error(lambda: save_test_uff(tmp_path / "x.uff", sub, model=replace(standin, dof_coords=None, _cache={},
                                                                               dof_labels=((2, "ux"),) * 24)),
                   "dof 'uz' cannot be saved to UFF for the model 'standin'; choose from ux")


def test_a_2d_model_refuses_to_save_a_z_sensor(cantilever, tmp_path):
    t = TestData([(3, "uz")], [10.0], [[1.0]])
    one_line_error(lambda: save_test_uff(tmp_path / "z.uff", t, model=cantilever),
                   "sensor 1: dof 'uz' cannot be saved to UFF for the model", "choose from ux, uy, rz")


# --------------------------------------------------------------------------
# Frame3D
# --------------------------------------------------------------------------
def test_frame3d_modes_round_trip_with_all_six_components(frame3d, tmp_path):
    sensors = [(n, d) for n in XYZ for d in DOFS]
    t = simulate_test(frame3d, sensors=sensors, n_modes=4)
    assert np.all(np.abs(t.shapes).max(axis=1) > 1e-6 * np.abs(t.shapes).max())  # every component moves
    path = save_test_uff(tmp_path / "frame.uff", t, model=frame3d)
    for model in (frame3d, frame3d.parametric()):
        back = load_test_uff(path, model=model)
        assert back.sensors == t.sensors
        np.testing.assert_allclose(back.shapes, t.shapes, rtol=RTOL)
    # the same modes in turned displacement systems
    axes = {1: RZ90, 2: RX90, 3: rot([1, 1, 0], 45.0), 4: np.eye(3)}
    sets = [rec2420({1: (np.zeros(3), RZ90), 2: (np.zeros(3), RX90), 3: (np.ones(3), axes[3])}),
            rec2411(list(XYZ), [XYZ[n] for n in XYZ], disp_cs=[1, 2, 3, 0])]
    sets += [rec55(t, k, local=axes) for k in range(4)]
    close(load_test_uff(write(tmp_path / "turned.uff", sets), model=frame3d), t)


def test_frame3d_measured_dof_on_its_support(frame3d, tmp_path):
    t = TestData([(0, "rx"), (2, "uz")], [10.0], [[0.1], [1.0]])
    path = save_test_uff(tmp_path / "clamp.uff", t)
    one_line_error(lambda: load_test_uff(path, model=frame3d), "clamp.uff: test node 0 rx: measured (0.1 in",
                   "the model's support fixes that dof")


def test_a_model_that_is_neither_frame_nor_matrix_model(test3d, tmp_path):
    path = global_file(tmp_path / "m.uff", test3d)
    one_line_error(lambda: load_test_uff(path, model=object()), "m.uff: the model to map the test nodes onto must be",
                   "got object")
