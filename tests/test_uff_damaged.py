"""Damaged UFF files (cre_nlp.io.uff): each is refused with one line naming the file, the dataset and the line.

A valid file is written with ``save_test_uff`` (dataset 15, then one dataset 55
per mode), then damaged as files get damaged: cut short, its last -1 line lost,
a field overwritten.  pyuff alone reads most of these without complaint (a file
cut in half as 2 of its 5 modes, a 5,000-digit frequency as 2.2e10 Hz).
"""
import re

import numpy as np
import pytest

pytest.importorskip("pyuff")

from cre_nlp import InputError
from cre_nlp.cli.app import main
from cre_nlp.data.simulate import simulate_test
from cre_nlp.io import models as io
from cre_nlp.io.uff import load_test_uff, save_test_uff
from cre_nlp.io.uff_format import UFFWarning

N_MODES = 5
RTOL = 5e-6  # pyuff's E13.5: 6 significant digits
NAME = "damaged.uff"


@pytest.fixture
def test(cantilever, sensors):
    return simulate_test(cantilever, sensors=sensors, n_modes=N_MODES)


@pytest.fixture
def lines(cantilever, test, tmp_path):
    """The lines of a valid file (with their line ends): dataset 15, then datasets 55 for modes 1 to 5."""
    path = save_test_uff(tmp_path / "valid.uff", test, model=cantilever)
    return path.read_text().splitlines(keepends=True)


def opening(lines, mode):
    """Index of the opening -1 line of mode ``mode``'s dataset 55."""
    starts = [j for j in range(len(lines) - 1) if lines[j].strip() == "-1" and lines[j + 1].split() == ["55"]]
    assert len(starts) == N_MODES
    return starts[mode - 1]


def freq_line(lines, mode):
    return opening(lines, mode) + 9  # records 1-8 after the -1 and dataset-number lines; record 8 holds it


def value_line(lines, mode, node_index=0):
    return opening(lines, mode) + 11 + 2 * node_index  # a node-number line, then its values


def write(tmp_path, text):
    path = tmp_path / NAME
    path.write_text(text)
    return path


def refused(path, *words):
    """Loading ``path`` raises an InputError of one line naming the file, a dataset and a line number."""
    with pytest.raises(InputError) as err:
        load_test_uff(path)
    msg = str(err.value)
    assert "\n" not in msg, msg
    assert msg.startswith(f"{path.name}: "), msg
    assert "dataset" in msg and re.search(r"\bline \d+", msg), msg
    for w in words:
        assert w in msg, msg
    return msg


# --------------------------------------------------------------------------
# the valid file
# --------------------------------------------------------------------------
def test_the_valid_file_loads_with_its_modes(cantilever, test, lines, tmp_path):
    back = load_test_uff(write(tmp_path, "".join(lines)), model=cantilever)
    assert back.sensors == test.sensors and back.n_modes == N_MODES
    np.testing.assert_allclose(back.freq, test.freq, rtol=RTOL, atol=0)
    np.testing.assert_allclose(back.shapes, test.shapes, rtol=RTOL, atol=0)
    # the same file with \r\n line ends, and padded to 80 columns in its -1 lines, reads the same
    crlf = write(tmp_path, "".join(lines).replace("\n", "\r\n"))
    np.testing.assert_array_equal(load_test_uff(crlf).shapes, back.shapes)
    padded = write(tmp_path, "".join(s.rstrip("\n").ljust(80) + "\n" if s.strip() == "-1" else s for s in lines))
    np.testing.assert_array_equal(load_test_uff(padded).freq, back.freq)


# --------------------------------------------------------------------------
# truncated files and lost terminators
# --------------------------------------------------------------------------
def cut_points(lines):
    """(what, text of the cut file, dataset 55 record left open) for cuts at several points."""
    text = "".join(lines)
    mid_number = sum(map(len, lines[:value_line(lines, 3)])) + 19  # inside mode 3's first y value
    return [
        ("in half", text[:len(text) // 2], 3),
        ("before the last terminator", "".join(lines[:-1]), 5),
        ("mid-line before the last terminator", "".join(lines[:-1])[:-1], 5),
        ("mid-record", "".join(lines[:value_line(lines, 2, 3)]), 2),
        ("mid-number", text[:mid_number], 3),
        ("after an opening -1 line", "".join(lines[:opening(lines, 4) + 1]), 4),
        ("after a dataset number", "".join(lines[:opening(lines, 4) + 2]), 4),
        ("mid-way through the last -1 line", text[:-3], 5),
    ]


@pytest.mark.parametrize("k", range(8))
def test_a_file_cut_short_is_refused_at_its_last_line(lines, tmp_path, k):
    what, text, record = cut_points(lines)[k]
    last = len(text.splitlines())
    msg = refused(write(tmp_path, text), f"line {last}:", "file truncated?")
    if what == "after an opening -1 line":
        assert f"dataset {record + 1} in the file" in msg, msg  # its dataset number was cut off too
    else:
        assert f"dataset 55 record {record} (dataset {record + 1} in the file)" in msg, msg


def test_a_file_cut_between_datasets_is_a_shorter_valid_file(test, lines, tmp_path):
    # a cut just after a closing -1 line leaves nothing to detect: the file holds 2 whole modes
    back = load_test_uff(write(tmp_path, "".join(lines[:opening(lines, 3)])))
    np.testing.assert_allclose(back.freq, test.freq[:2], rtol=RTOL)


def test_a_lost_terminator_in_the_middle_is_refused(lines, tmp_path):
    j = opening(lines, 3) - 1  # mode 2's closing -1
    msg = refused(write(tmp_path, "".join(lines[:j] + lines[j + 1:])), f"line {j + 2}:",
                  "outside any dataset, after dataset 55 record 2")
    assert "'55'" in msg  # mode 3's dataset number, now between datasets


def test_a_spare_terminator_is_refused(lines, tmp_path):
    j = opening(lines, 3)
    for extra in (["    -1\n"], ["    -1\n"] * 2):  # the spare -1 and mode 3's opening -1 pair up
        refused(write(tmp_path, "".join(lines[:j] + extra + lines[j:])), "dataset 4 in the file", f"line {j + 1}:",
                "an empty dataset: two -1 lines in a row")
    refused(write(tmp_path, "".join(lines[:j] + ["    -1\n", "mode 3\n"] + lines[j:])), f"line {j + 2}:",
            "'mode 3' is not a dataset number")


# --------------------------------------------------------------------------
# records with fewer lines or values than the header says
# --------------------------------------------------------------------------
def test_a_node_record_without_its_values_is_refused(lines, tmp_path):
    j = value_line(lines, 2, 6)  # mode 2's last node: drop its line of values
    refused(write(tmp_path, "".join(lines[:j] + lines[j + 1:])), "dataset 55 record 2", f"line {j}:",
            "node 15 has no line of values")
    j = value_line(lines, 2, 3)  # a line of values lost in the middle: the next node number takes its place
    refused(write(tmp_path, "".join(lines[:j] + lines[j + 1:])), "dataset 55 record 2", f"line {j + 1}:",
            "the line of node 9 has 1 value where 3 are needed")


def test_an_incomplete_node_record_is_refused(lines, tmp_path):
    j = value_line(lines, 4, 2)
    lines[j] = lines[j][:26] + "\n"  # 2 of the 3 values
    refused(write(tmp_path, "".join(lines)), "dataset 55 record 4", f"line {j + 1}:",
            "the line of node 7 has 2 values where 3 are needed")


def test_a_header_with_fewer_values_than_it_says_is_refused(lines, tmp_path):
    j = freq_line(lines, 2)
    lines[j] = lines[j][:39] + "\n"  # record 7 says 4 real values: frequency, modal mass, 2 damping ratios
    refused(write(tmp_path, "".join(lines)), "dataset 55 record 2", f"line {j + 1}:",
            "record 8 has 3 values where 4 are needed")
    cut = write(tmp_path, "".join(lines[:opening(lines, 1) + 6] + lines[opening(lines, 2) - 1:]))
    refused(cut, "dataset 55 record 1", "the header ends after 4 of its 8 lines")


def test_an_incomplete_node_of_dataset_15_is_refused(lines, tmp_path):
    lines[4] = lines[4][:53] + "\n"  # node 7's line without its y and z
    refused(write(tmp_path, "".join(lines)), "dataset 15 record 1 (dataset 1 in the file)", "line 5:",
            "5 values where a node record's line has 7")


# --------------------------------------------------------------------------
# unreadable numbers
# --------------------------------------------------------------------------
BAD_VALUES = {"5000 digits": "2" * 5000, "abc": "abc", "nan": "nan", "inf": "inf", "-inf": "-inf",
              "1e400": "1.0e+400", "two dots": "1.2.3", "D exponent": "1.0D+00", "underscore": "1_000.5"}
SAYS = {"5000 digits": "characters) is not a number", "abc": "'abc' is not a number",
        "nan": "is NaN", "inf": "is inf", "-inf": "is -inf", "1e400": "'1.0e+400' overflows",
        "two dots": "'1.2.3' is not a number", "D exponent": "'1.0D+00' is not a number",
        "underscore": "'1_000.5' is not a number"}


@pytest.mark.parametrize("aligned", [True, False], ids=["in its field", "replacing the text"])
@pytest.mark.parametrize("bad", list(BAD_VALUES))
@pytest.mark.parametrize("target", ["frequency", "shape value"])
def test_an_unreadable_number_is_refused_at_its_line(lines, tmp_path, target, bad, aligned):
    j = freq_line(lines, 3) if target == "frequency" else value_line(lines, 3, 2)
    col = 0 if target == "frequency" else 13  # the frequency, or the y translation of node 7
    field, new = lines[j][col:col + 13], BAD_VALUES[bad]
    lines[j] = lines[j][:col] + (new.rjust(13) if aligned else "  " + new) + lines[j][col + 13:]
    assert lines[j] != field
    msg = refused(write(tmp_path, "".join(lines)), "dataset 55 record 3", f"line {j + 1}", SAYS[bad])
    if bad in ("nan", "inf", "-inf"):
        what = "frequency" if target == "frequency" else "shape of node 7"
        assert f"(mode 3): {what} is" in msg, msg


def test_a_number_running_over_its_field_is_refused(lines, tmp_path):
    j = value_line(lines, 1, 0)
    lines[j] = "  0.00000e+00  1.0746000000e-01  0.00000e+00\n"  # 6 digits more: the fields no longer line up
    refused(write(tmp_path, "".join(lines)), "dataset 55 record 1", f"line {j + 1}:", "columns 27-39")


def test_touching_negative_numbers_in_full_fields_are_read(test, lines, tmp_path):
    # values below -1e-99 fill all 13 columns of E13.5: "-1.00000e-100-2.00000e-100" is two numbers
    j = value_line(lines, 1, 0)
    lines[j] = "-1.00000e-100-3.00000e-100-2.00000e-100\n"  # node 3, mode 1: ux, uy, uz
    with pytest.warns(UFFWarning, match="z translations are not zero at 1 node"):
        back = load_test_uff(write(tmp_path, "".join(lines)))
    shape = dict(zip(back.sensors, back.shapes[:, 0]))
    assert shape[(3, "ux")] == -1e-100 and shape[(3, "uy")] == -3e-100
    np.testing.assert_allclose(back.freq, test.freq, rtol=RTOL)


def test_an_unreadable_coordinate_is_refused(lines, tmp_path):
    lines[3] = lines[3].replace("6.00000E-01", "        abc")
    refused(write(tmp_path, "".join(lines)), "dataset 15 record 1", "line 4:", "'abc' is not a number",
            "x coordinate of node 5")
    lines[3] = lines[3].replace("        abc", "        nan")
    refused(write(tmp_path, "".join(lines)), "dataset 15 record 1: x coordinate of node 5 is NaN (line 4)")


# --------------------------------------------------------------------------
# garbage, binary data, and files without the datasets needed
# --------------------------------------------------------------------------
def test_garbage_inside_outside_and_instead_of_a_file_is_refused(lines, tmp_path):
    j = value_line(lines, 2, 1)
    binary = "".join(lines[:j]) + "\x00\x01\x02\x0c\x1b\n" + "".join(lines[j + 1:])
    refused(write(tmp_path, binary), "dataset 55 record 2", f"line {j + 1}:", "control character")
    refused(write(tmp_path, "".join(lines) + "\x00\x01garbage\n"), f"line {len(lines) + 1}:", "outside any dataset")
    rng = np.random.default_rng(0)
    noise = tmp_path / "noise.uff"
    noise.write_bytes(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(InputError, match=r"^noise\.uff: not a universal file \(UFF\)") as err:
        load_test_uff(noise)
    assert "\n" not in str(err.value)
    noise.write_bytes(b"\x7fELF\x02\x01" + bytes(200) + b"\n    -1\n" + bytes(range(256)) + b"\n    -1\n")
    with pytest.raises(InputError, match=r"^noise\.uff: not a universal file \(UFF\): line 1: ") as err:
        load_test_uff(noise)
    assert "\n" not in str(err.value)


def test_a_file_without_mode_shapes_is_refused(lines, tmp_path):
    geometry = write(tmp_path, "".join(lines[:opening(lines, 1)]))  # dataset 15 alone
    with pytest.raises(InputError, match=r"^damaged\.uff: no dataset 55 .* it holds dataset 15$"):
        load_test_uff(geometry)


def test_what_pyuff_cannot_read_is_one_line(lines, tmp_path):
    # a line of values padded to 80 columns is well-formed, but pyuff reads its blanks as numbers and fails
    j = value_line(lines, 2, 0)
    lines[j] = lines[j].rstrip("\n").ljust(80) + "\n"
    refused(write(tmp_path, "".join(lines)), "dataset 55 record 2 (dataset 3 in the file)", "pyuff")


# --------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------
def test_cli_update_exits_2_on_a_damaged_file(cantilever, lines, tmp_path, capsys):
    mpath = io.save_model(tmp_path / "model.json", cantilever)
    tpath = write(tmp_path, "".join(lines[:-1]))  # the final -1 lost
    assert main(["update", str(mpath), str(tpath), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"error: {NAME}: dataset 55 record 5") and f"line {len(lines) - 1}:" in err, err
