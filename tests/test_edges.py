"""Edges of the command line: an output on a full device (a file option or the standard
output) is one error line and exit status 2, a device or named pipe is written in place and
never replaced; a case script whose run() returns no result and a study grid value that is
not JSON are one error line naming the script and the item, exit status 2."""
import json
import os
import stat
import subprocess
import sys
import threading

import pytest
from conftest import cantilever_files

from cre_nlp.cli.app import main
from cre_nlp.errors import InputError
from cre_nlp.io import outputs
from cre_nlp.lab.study import Study, execute

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NO_SPACE = os.strerror(28)  # ENOSPC: "No space left on device"


@pytest.fixture
def files(tmp_path, cantilever, sensors):
    return cantilever_files(tmp_path, cantilever, sensors)


def _device(folder, name, minor):
    """A character device of the memory driver (major 1: 3 null, 7 full) made in ``folder``,
    or None where the system refuses it (not root, a folder mounted nodev)."""
    path = folder / name
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, minor))
        with open(path, "rb"):
            pass
    except (OSError, AttributeError):
        return None
    return path


def _is_device(path):
    return stat.S_ISCHR(os.stat(path).st_mode)


@pytest.fixture
def full(tmp_path):
    """A full device: our own where the system lets us make one (a regression then replaces
    no system file), else /dev/full."""
    path = _device(tmp_path, "full", 7) or "/dev/full"
    if not (os.path.exists(path) and _is_device(path)):
        pytest.skip("no full device (/dev/full) on this system")
    yield str(path)
    assert _is_device(path), f"{path} was replaced by a regular file"


def _one_error_line(capsys):
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


@pytest.mark.parametrize("argv,what", [
    (["update", "{model}", "{test}", "--json", "{out}"], "the JSON report"),
    (["update", "{model}", "{test}", "--updated-model", "{out}"], "the updated model"),
    (["diagnose", "{model}", "{test}", "--json", "{out}"], "the JSON report"),
    (["diagnose", "{model}", "{test}", "--updated-model", "{out}"], "the updated model"),
    (["run", os.path.join(ROOT, "cases", "cantilever.py"), "--json", "{out}"], "the JSON report"),
    (["plan", "{model}", "--modes", "3", "--noise", "0.005", "0.03", "--candidate-dofs", "uy", "--n-sensors", "3",
      "--json", "{out}"], "the plan (JSON)"),
], ids=["update-json", "update-model", "diagnose-json", "diagnose-model", "run-json", "plan-json"])
def test_an_output_on_a_full_device_is_one_error_line_and_status_2(files, full, capsys, argv, what):
    model, test = files
    args = [a.format(model=model, test=test, out=full) for a in argv] + ["--quiet"]
    assert main(args) == 2
    line = _one_error_line(capsys)
    assert f"{full}: cannot write {what}: {NO_SPACE}" in line


def test_a_full_standard_output_is_one_error_line_and_status_2(files, full):
    model, test = files
    with open(full, "wb") as stdout:
        run = subprocess.run([sys.executable, "-m", "cre_nlp.cli", "update", str(model), str(test), "--quiet"],
                             stdout=stdout, stderr=subprocess.PIPE, text=True, check=False, timeout=300,
                             env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().splitlines() == [
        f"error: the standard output: cannot write the summary: {NO_SPACE}"]


def test_a_device_is_written_in_place_not_replaced(tmp_path):
    null = _device(tmp_path, "null", 3)
    if null is None:
        pytest.skip("this system does not let the test make a device node (os.mknod)")
    outputs.check_outputs([], [("--json", str(null))])
    outputs.atomic_write_json(null, {"a": 1}, "the JSON report")
    assert _is_device(null)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["null"]  # no temporary file left


def test_a_named_pipe_is_written_in_place(files, tmp_path, capsys):
    if not hasattr(os, "mkfifo"):
        pytest.skip("named pipes (os.mkfifo) need a POSIX system")
    model, test = files
    pipe = tmp_path / "report.pipe"
    os.mkfifo(pipe)
    got = []
    reader = threading.Thread(target=lambda: got.append(pipe.read_bytes()), daemon=True)
    reader.start()
    assert main(["update", str(model), str(test), "--json", str(pipe), "--quiet"]) == 0
    reader.join(timeout=60)
    assert json.loads(got[0])["findings"][0]["element"] == 11
    assert stat.S_ISFIFO(os.stat(pipe).st_mode)
    assert f"JSON report written to {pipe}" in capsys.readouterr().out


# --------------------------------------------------------------------------- case scripts
@pytest.mark.parametrize("body,words", [
    ("def run(progress=None):\n    pass\n", "run() returned None; it must return the result of update() or diagnose()"),
    ("def run(progress=None):\n    return {'hit': True}\n", "run() returned a dict; it must return the result of"),
    ("run = 3\n", "run must be a function run(progress=None), got a int"),
], ids=["none", "dict", "not-callable"])
def test_a_case_script_whose_run_returns_no_result_is_one_error_line(tmp_path, capsys, body, words):
    script = tmp_path / "case.py"
    script.write_text('"""A case script."""\n' + body)
    assert main(["run", str(script), "--quiet"]) == 2
    line = _one_error_line(capsys)
    assert line.startswith(f"error: {script}: ") and words in line


# --------------------------------------------------------------------------- study grids
@pytest.mark.parametrize("grid,words", [
    ('{"shape": [object()], "seed": [0]}', "grid shape=<object object at"),
    ('{"shape": [np.array([1.0, 2.0])], "seed": [0]}', "grid shape=array([1., 2.]): not a JSON value"),
    ('{"shape": [[np.int64(1)]], "seed": [0]}', "not a JSON value (Object of type int64 is not JSON serializable)"),
    ('{"seed": 5}', "grid axis 'seed': give a list of values, got 5"),
    ('{("a", "b"): [1]}', "grid axis ('a', 'b'): an axis name must be a string"),
], ids=["object", "array", "numpy-in-list", "not-a-list", "axis-name"])
def test_a_study_grid_value_that_is_not_json_is_one_error_line(tmp_path, capsys, grid, words):
    script = tmp_path / "grid_study.py"
    script.write_text("import numpy as np\nfrom cre_nlp.lab.study import Study\n\n"
                      f"study = Study(name='grid', grid={grid}, run=lambda **point: {{'hit': True}})\n")
    out = tmp_path / "out"
    assert main(["study", str(script), "--out", str(out), "--executor", "serial", "--quiet"]) == 2
    line = _one_error_line(capsys)
    assert line.startswith(f"error: {script}: ") and words in line, line
    assert not out.exists()  # refused before any run


def test_execute_refuses_a_grid_value_that_is_not_json(tmp_path):
    st = Study(name="grid", grid={"shape": [object()]}, run=lambda shape: {"hit": True})
    with pytest.raises(InputError, match=r"^study grid: grid shape=<object object at .*: not a JSON value"):
        execute(st, str(tmp_path / "out"), executor="serial", progress=False)
    assert not (tmp_path / "out").exists()
