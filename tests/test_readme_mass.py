"""What the README says of the space frame's mass defaults holds in the code: rotary inertia
on unless the file says otherwise, the torsional mass from Ip = Iy + Iz unless a section gives
Ip, and the file's switches to OpenSees' mass (no rotary inertia; Ip = J)."""
import json
import pathlib

import numpy as np
import pytest

from cre_nlp.io.models import load_model
from cre_nlp.model.frame3d import local_parts

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _space_frame_paragraph():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start = text.index("**Space frame**")
    return " ".join(text[start:text.index("\n\n", start)].split())


def test_the_readme_states_the_mass_defaults_and_how_to_match_opensees():
    par = _space_frame_paragraph()
    for words in ("`rotary_inertia` is true", "the torsional mass uses Ip = Iy + Iz", "uses ρJ for torsion",
                  "`\"rotary_inertia\": false`", "`Ip` equal to its `J`"):
        assert words in par, words


@pytest.fixture
def frame_file(tmp_path):
    """cases/frame3d.json without its OpenSees switches (rotary_inertia false, Ip = J)."""
    d = json.loads((ROOT / "cases" / "frame3d.json").read_text())
    assert d.pop("rotary_inertia") is False
    for section in d["sections"].values():
        assert section.pop("Ip") == section["J"]
    return d, tmp_path / "frame.json"


def _load(d, path):
    path.write_text(json.dumps(d))
    return load_model(path)[0]


def test_the_defaults_are_rotary_inertia_and_ip_iy_plus_iz(frame_file):
    d, path = frame_file
    frame = _load(d, path)
    assert frame.rotary_inertia is True
    assert all(e.polar_moment == e.Iy + e.Iz for e in frame.elements)
    torsion = frame.element_parts()["m_t"]
    assert np.abs(torsion).max() > 0  # the lumped mass has a torsional part


def test_the_opensees_switches_remove_the_rotary_mass_and_put_j_in_the_torsional_mass(frame_file):
    d, path = frame_file
    lumped = _load({**d, "rotary_inertia": False}, path)
    assert not np.abs(lumped.element_parts()["m_t"]).any()
    for section in d["sections"].values():
        section["Ip"] = section["J"]
    consistent = _load({**d, "mass": "consistent"}, path)
    assert all(e.polar_moment == e.J for e in consistent.elements)
    L, rho_j = 2.0, 7850.0 * 1.2e-6
    m_t = local_parts(np.array([L]), *np.ones((4, 1)), np.ones(1), np.array([rho_j]), mass="consistent")["m_t"][0]
    assert m_t[np.ix_([3, 9], [3, 9])] == pytest.approx(rho_j * L / 6 * np.array([[2, 1], [1, 2]]))
