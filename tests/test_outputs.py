"""Output files: refused before the run when they would overwrite an input or each
other or cannot be written; replaced whole or not at all; written one by one."""
import errno
import importlib
import json
import os

import pytest
from conftest import cantilever_files

from cre_nlp.cli import run as cli_run
from cre_nlp.cli.app import main
from cre_nlp.errors import InputError
from cre_nlp.io import outputs


@pytest.fixture
def files(tmp_path, cantilever, sensors):
    return cantilever_files(tmp_path, cantilever, sensors)


@pytest.fixture
def no_solve(monkeypatch):
    """Any solve fails the test: the output checks must come first."""
    def solve(*args, **kw):
        raise AssertionError("a model was solved before the outputs were checked")

    # the package exports a function ``diagnose`` that hides its module of that name
    monkeypatch.setattr(importlib.import_module("cre_nlp.pipeline.update"), "update", solve)
    monkeypatch.setattr(importlib.import_module("cre_nlp.pipeline.diagnose"), "diagnose", solve)
    monkeypatch.setattr(cli_run, "run_case", solve)


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def _one_error_line(capsys):
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), captured.err
    return lines[0]


@pytest.mark.parametrize("command", ["update", "diagnose"])
@pytest.mark.parametrize("options,words", [
    (["--json", "{test}"], "--json {test}: is also the test file; choose another output path"),
    (["--json", "{model}"], "--json {model}: is also the model file"),
    (["--updated-model", "{test}"], "--updated-model {test}: is also the test file"),
    (["--updated-model", "{model}"], "--updated-model {model}: is also the model file"),
    (["--json", "{dir}/out.json", "--updated-model", "{dir}/out.json"],
     "--updated-model {dir}/out.json: is also the --json output"),
    (["--json", "{dir}/sub/../test.json"], "--json {dir}/sub/../test.json: is also the test file"),
    (["--json", "{dir}/alias.json"], "--json {dir}/alias.json: is also the test file"),  # a hard link
    (["--json", "{dir}/link.json"], "--json {dir}/link.json: is also the model file"),  # a symbolic link
    (["--report", "{dir}", "--json", "{dir}/report.json"], "--json {dir}/report.json: is also written by --report"),
])
def test_an_output_on_an_input_or_another_output_is_refused_before_the_run(
        files, tmp_path, capsys, no_solve, command, options, words):
    model, test = files
    (tmp_path / "sub").mkdir()
    os.link(test, tmp_path / "alias.json")
    os.symlink(model, tmp_path / "link.json")
    before = _snapshot(tmp_path)
    names = {"test": test, "model": model, "dir": tmp_path}
    argv = [command, str(model), str(test), "--quiet"] + [o.format(**names) for o in options]
    assert main(argv) == 2
    assert words.format(**names) in _one_error_line(capsys)
    assert _snapshot(tmp_path) == before  # inputs unchanged, nothing written


def test_a_report_folder_that_would_overwrite_an_input_is_refused(files, tmp_path, capsys, no_solve):
    model, _ = files
    rep = tmp_path / "rep"
    rep.mkdir()
    test = rep / "report.json"
    test.write_bytes((tmp_path / "test.json").read_bytes())
    before = test.read_bytes()
    assert main(["update", str(model), str(test), "--report", str(rep), "--quiet"]) == 2
    line = _one_error_line(capsys)
    assert f"--report {rep}: would write {test}, which is the test file" in line
    assert test.read_bytes() == before and sorted(os.listdir(rep)) == ["report.json"]


def test_a_stage_figure_of_the_report_is_an_output_too(files, tmp_path, capsys, no_solve):
    model, test = files
    target = tmp_path / "error_map_stage3.png"
    assert main(["update", str(model), str(test), "--report", str(tmp_path), "--json", str(target)]) == 2
    assert f"--json {target}: is also written by --report {tmp_path}" in _one_error_line(capsys)


def test_run_refuses_to_write_over_its_case_script(tmp_path, capsys, no_solve):
    case = tmp_path / "case.py"
    case.write_text("raise SystemExit('the case script ran')\n")
    assert main(["run", str(case), "--json", str(case)]) == 2
    assert f"--json {case}: is also the case script" in _one_error_line(capsys)
    assert case.read_text() == "raise SystemExit('the case script ran')\n"


@pytest.mark.parametrize("command", ["update", "diagnose"])
@pytest.mark.parametrize("option,path,words", [
    ("--json", "{dir}/missing/out.json", "folder {dir}/missing does not exist"),
    ("--json", "{dir}", "is a folder; give a file path"),
    ("--updated-model", "{dir}/missing/m.json", "folder {dir}/missing does not exist"),
    ("--updated-model", "{dir}/model.json/m.json", "{dir}/model.json is not a folder"),
    ("--updated-model", "{dir}/ro/m.json", "folder {dir}/ro is not writable"),
    ("--report", "{dir}/model.json", "is a file, not a folder"),
    ("--report", "{dir}/ro/rep", "cannot create it: {dir}/ro is not writable"),
    ("--report", "{dir}/ro", "folder is not writable"),
    ("--report", "{dir}/rep", "{dir}/rep/mac.png is a folder"),
])
def test_an_output_path_that_cannot_be_written_is_refused_before_the_run(
        files, tmp_path, capsys, monkeypatch, no_solve, command, option, path, words):
    model, test = files
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    (tmp_path / "rep" / "mac.png").mkdir(parents=True)
    real_access = os.access  # as an ordinary user sees it: root may write anywhere

    def access(p, mode):
        return False if os.path.realpath(p) == os.path.realpath(ro) else real_access(p, mode)

    monkeypatch.setattr(os, "access", access)
    target = path.format(dir=tmp_path)
    try:
        assert main([command, str(model), str(test), option, target, "--quiet"]) == 2
    finally:
        ro.chmod(0o755)
    line = _one_error_line(capsys)
    assert line.startswith(f"error: {option} {target}: ") and words.format(dir=tmp_path) in line
    assert not os.listdir(ro)


# --------------------------------------------------------------------------
# The atomic writer
# --------------------------------------------------------------------------
def test_atomic_write_replaces_the_file_keeps_its_permissions_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    target.chmod(0o640)
    assert outputs.atomic_write_json(target, {"a": [1, 2]}, "the JSON report") == target
    assert json.loads(target.read_text()) == {"a": [1, 2]}
    assert os.stat(target).st_mode & 0o777 == 0o640
    assert os.listdir(tmp_path) == ["out.json"]
    new = tmp_path / "new.md"
    outputs.atomic_write_text(new, "# title\n", "the report")
    umask = os.umask(0)
    os.umask(umask)
    assert new.read_text() == "# title\n" and os.stat(new).st_mode & 0o777 == 0o666 & ~umask


def test_atomic_write_through_a_symbolic_link_writes_the_file_it_points_to(tmp_path):
    real, link = tmp_path / "real.json", tmp_path / "link.json"
    real.write_text("old")
    os.symlink(real, link)
    outputs.atomic_write_text(link, "new", "the JSON report")
    assert link.is_symlink() and real.read_text() == "new"


def test_a_full_disk_names_the_file_keeps_the_old_one_and_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "out.json"
    target.write_text("old report")

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(InputError) as err:
        outputs.atomic_write_json(target, {"a": 1}, "the JSON report")
    assert str(err.value) == f"{target}: cannot write the JSON report: {os.strerror(errno.ENOSPC)}"
    assert target.read_text() == "old report" and os.listdir(tmp_path) == ["out.json"]


def test_a_failing_writer_removes_the_temporary_and_keeps_the_target(tmp_path):
    target = tmp_path / "fig.png"
    target.write_bytes(b"old figure")

    def half(fh):
        fh.write(b"half a figure")
        raise ValueError("cannot draw")

    with pytest.raises(ValueError, match="cannot draw"):
        outputs.atomic_write(target, half, "the figure")
    assert target.read_bytes() == b"old figure" and os.listdir(tmp_path) == ["fig.png"]


def test_a_figure_is_written_whole_or_not_at_all(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    from cre_nlp.report import figures

    plt = figures._plt()
    target = tmp_path / "mac.png"
    figures._save(plt, plt.figure(figsize=(1, 1)), target)
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and os.listdir(tmp_path) == ["mac.png"]
    before = target.read_bytes()

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(InputError, match=r"mac\.png: cannot write the figure: No space left on device"):
        figures._save(plt, plt.figure(figsize=(1, 1)), target)
    assert target.read_bytes() == before and os.listdir(tmp_path) == ["mac.png"]


def test_json_that_cannot_be_serialised_writes_nothing(tmp_path):
    target = tmp_path / "model.json"
    with pytest.raises(InputError, match=r"model\.json: cannot write the updated model: Out of range float"):
        outputs.atomic_write_json(target, {"E": float("nan")}, "the updated model", allow_nan=False)
    assert not os.listdir(tmp_path)


# --------------------------------------------------------------------------
# A real run: each output on its own, the JSON report first
# --------------------------------------------------------------------------
def test_a_model_that_cannot_be_written_costs_neither_the_json_report_nor_the_report(files, tmp_path, capsys,
                                                                                    monkeypatch):
    model, test = files
    out, rep, models = tmp_path / "out.json", tmp_path / "rep", tmp_path / "models"
    models.mkdir()
    upd = models / "updated.json"
    upd.write_text("previous model")
    real_fsync, seen = os.fsync, []

    def fsync(fd):  # the disk is full while the updated model is being written
        if any(name.endswith(".tmp") for name in os.listdir(models)):
            seen.append(sorted(os.listdir(models)))
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_fsync(fd)

    def write_report(result, folder):  # the figures take seconds; test_figures.py draws them
        os.makedirs(folder, exist_ok=True)
        outputs.atomic_write_json(os.path.join(folder, "report.json"), result.to_dict(), "the JSON report")

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(importlib.import_module("cre_nlp.report.write"), "write_report", write_report)
    argv = ["update", str(model), str(test), "--quiet", "--json", str(out), "--updated-model", str(upd),
            "--report", str(rep)]
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines == [(f"error: {upd}: cannot write the updated model: {os.strerror(errno.ENOSPC)} "
                      f"(written: --json {out}, --report {rep})")]
    assert seen and seen[0][0].startswith(".updated.json.")  # it went through a temporary file
    assert upd.read_text() == "previous model" and os.listdir(models) == ["updated.json"]
    d = json.loads(out.read_text())
    assert [(f["element"], f["type"]) for f in d["findings"]] == [(11, "I")]
    assert json.loads((rep / "report.json").read_text()) == d
    assert "element 11: bending stiffness EI is 0.60 times the model's" in captured.out  # the summary still printed
    assert f"JSON report written to {out}" in captured.out and "Updated model written" not in captured.out
