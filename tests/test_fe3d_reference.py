"""The 3D frame element against a peer code (OpenSeesPy) and against theory.

References: ``studies/results/fe3d_reference.json``, written once by
``studies/fe3d_reference.py`` (OpenSeesPy is not a dependency: the numbers
are committed).  OpenSees ``elasticBeamColumn``: lumped mass rho A L / 2 on
the translations only (ours: ``mass="lumped", rotary_inertia=False``);
``-cMass`` consistent mass with torsional mass rho J (ours: ``"consistent"``,
hence Ip = J in every section of ``cases/frame3d.json``).
"""
import dataclasses
import importlib.util
import json
import pathlib

import numpy as np
import pytest

fe3d = pytest.importorskip("cre_nlp.model.frame3d", reason="cre_nlp.model.frame3d (the 3D frame element) is not importable yet")
io3d = pytest.importorskip("cre_nlp.io.models", reason="cre_nlp.io.models (the model file reader) is not importable yet")

ROOT = pathlib.Path(__file__).resolve().parents[1]
REF = json.loads((ROOT / "studies" / "results" / "fe3d_reference.json").read_text())
CASE = json.loads((ROOT / REF["frame"]["file"]).read_text())
N_CHECKED = REF["frame"]["n_modes_checked"]  # 12
PEER_TOLERANCE = REF["frame"]["tolerance_rel"]  # 1e-6 relative
THEORY_TOLERANCE = 1e-3  # 0.1 % with 40 elements

_spec = importlib.util.spec_from_file_location("fe3d_reference", ROOT / "studies" / "fe3d_reference.py")
study = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(study)  # mode classification and nodal masses; openseespy is imported by its main()

MASS_CHOICES = {"lumped": {"mass": "lumped", "rotary_inertia": False},
                "consistent": {"mass": "consistent", "rotary_inertia": True}}


@pytest.fixture(scope="module")
def frame_modes():
    """{mass choice: (frame, modes, dof labels)} of cases/frame3d.json, solved once."""
    frame, _ = io3d.model_from_dict(CASE)
    out = {}
    for name, choice in MASS_CHOICES.items():
        f = dataclasses.replace(frame, **choice)
        model = f.parametric()
        out[name] = (f, model.modes(N_CHECKED), list(model.dof_labels))
    return out


def floor_shares_of(frame, modes, labels):
    """The study's rigid-floor shares (x, y, torsion, other) of our mode shapes."""
    index = {lab: i for i, lab in enumerate(labels)}
    free = [n for n in frame.nodes if (n, "ux") in index]
    xyz = np.array([frame.nodes[n] for n in free], float)
    nodal = study.lumped_nodal_mass(CASE)
    mass = np.array([nodal[n] for n in free])
    U = np.stack([modes.phi[[index[(n, d)] for d in ("ux", "uy", "uz")], :] for n in free])
    return study.floor_shares(xyz, mass, U, study.floor_heights(CASE))


@pytest.mark.parametrize("choice", list(MASS_CHOICES))
def test_frame_frequencies_match_opensees(frame_modes, choice):
    _, modes, _ = frame_modes[choice]
    ours = modes.freq[:N_CHECKED]
    peer = np.array(REF["frame"][choice]["freq_hz"][:N_CHECKED])
    rel = np.abs(ours / peer - 1)
    assert rel.max() < PEER_TOLERANCE, (
        f"{choice} mass: largest relative difference {rel.max():.2e} at mode {int(rel.argmax()) + 1} "
        f"({ours[rel.argmax()]:.8f} Hz against OpenSeesPy's {peer[rel.argmax()]:.8f} Hz)")


@pytest.mark.parametrize("choice", list(MASS_CHOICES))
def test_frame_has_a_torsion_mode_and_the_peer_mode_types(frame_modes, choice):
    """A floor-torsion mode among the first three (rigid rotation about the vertical
    axis carries most of the floors' kinetic energy), and every mode of the first
    12 dominated by the same floor motion as OpenSeesPy's."""
    shares = floor_shares_of(*frame_modes[choice])
    first = shares["torsion"][:3]
    assert first.max() > 0.6, f"{choice} mass: largest floor-torsion share of modes 1-3 is {first.max():.2f}"
    assert study.mode_labels(shares)[int(first.argmax())] == "torsion"
    assert study.mode_labels(shares) == REF["frame"][choice]["mode_type"][:N_CHECKED]


def cantilever(kind):
    """The reference's clamped-free member, 40 consistent-mass elements: along x with
    ``Frame3D.beam`` (local y = Y), or along the skewed direction of the reference with
    its orientation vector.  Returns (frame, local axes R: rows local x, y, z)."""
    c, s = REF["cantilever"], REF["cantilever"]["section"]
    props = {"E": c["E"], "G": c["G"], "A": s["A"], "Iy": s["Iy"], "Iz": s["Iz"], "J": s["J"], "rho": c["rho"]}
    n, L = c["n_elements"], c["length"]
    if kind == "beam":
        frame = fe3d.Frame3D.beam(L, n, **props, clamp=0, mass="consistent", Ip=s["Ip"])
        return frame, np.eye(3)
    d = np.array(c["direction"], float) / np.linalg.norm(c["direction"])
    nodes = {i: tuple(L * i / n * d) for i in range(n + 1)}
    elements = tuple(fe3d.Element3D(k, (k - 1, k), **props, vecxz=tuple(c["orientation"]), Ip=s["Ip"])
                     for k in range(1, n + 1))
    frame = fe3d.Frame3D(nodes=nodes, elements=elements, supports={0: ("ux", "uy", "uz", "rx", "ry", "rz")},
                         mass="consistent")
    y = np.cross(c["orientation"], d)
    y /= np.linalg.norm(y)
    return frame, np.array([d, y, np.cross(d, y)])


@pytest.mark.parametrize("kind", ["beam", "skewed"])
def test_cantilever_matches_theory(kind):
    """First bending frequencies in both planes, torsion and axial within 0.1 %; each
    mode named by its dominant motion in local axes, not by its place in the order."""
    frame, R = cantilever(kind)
    model = frame.parametric()
    modes = model.modes(30)  # up to the second axial mode (1940 Hz)
    index = {lab: i for i, lab in enumerate(model.dof_labels)}
    free = [n for n in frame.nodes if (n, "ux") in index]

    def rows(dofs):
        return np.stack([modes.phi[[index[(n, d)] for d in dofs], :] for n in free])  # (n_nodes, 3, n_modes)

    t = np.einsum("ij,njm->nim", R, rows(("ux", "uy", "uz")))
    r = np.einsum("ij,njm->nim", R, rows(("rx", "ry", "rz")))
    s = REF["cantilever"]["section"]
    size = np.vstack([np.linalg.norm(t[:, 0], axis=0), np.linalg.norm(t[:, 1], axis=0),
                      np.linalg.norm(t[:, 2], axis=0), np.linalg.norm(r[:, 0], axis=0) * np.sqrt(s["Ip"] / s["A"])])
    kinds = np.array(["axial", "bending_xy", "bending_xz", "torsion"])[np.argmax(size, axis=0)]
    for name, expected in REF["cantilever"]["freq_hz"].items():
        ours = modes.freq[kinds == name][:len(expected)]
        assert len(ours) == len(expected), f"{kind}: found {len(ours)} {name} modes, expected {len(expected)}"
        rel = np.abs(ours / np.array(expected) - 1)
        assert rel.max() < THEORY_TOLERANCE, f"{kind}: {name}: {ours} Hz against {expected} Hz"
