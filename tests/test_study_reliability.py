"""Studies under stress: one study per results folder (lock, stale lock), whole-line
run records (torn last line repaired, bad lines named), unique temporary files,
workers that die with a killed study, and bad options as one-line errors."""
import csv
import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from cre_nlp.cli.app import main
from cre_nlp.errors import InputError
from cre_nlp.lab.lock import OutputLock
from cre_nlp.lab.rows import read_rows, write_csv
from cre_nlp.lab.study import Study, execute
from cre_nlp.lab.summary import write_summary

ROOT = pathlib.Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
       "OPENBLAS_NUM_THREADS": "1"}
CALLS = []

# A run that marks its start (with the pid of the process running it) and waits until the test opens the gate.
GATE_SCRIPT = '''
import os, pathlib, time
from cre_nlp.lab.study import Study

GATE = pathlib.Path(__file__).parent / "gate"

def run(a):
    (GATE / f"started-{a}-{os.getpid()}").write_text("")
    t0 = time.time()
    while not (GATE / "open").exists() and time.time() - t0 < 60:
        time.sleep(0.02)
    return {"value": a}

study = Study(name="gate", grid={"a": [0, 1, 2]}, run=run)
'''

# A quick run that leaves a mark for every run it makes.
MARK_SCRIPT = '''
import pathlib
from cre_nlp.lab.study import Study

MARKS = pathlib.Path(__file__).parent / "marks"

def run(a, seed):
    MARKS.mkdir(exist_ok=True)
    (MARKS / f"{a}-{seed}").write_text("")
    return {"value": 10 * a + seed}

study = Study(name="mark", grid={"a": [1, 2], "seed": [0, 1, 2]}, run=run)
'''

# A study whose own summary needs an axis ("formulation") its grid lacks.
LACKING_SCRIPT = '''
from cre_nlp.lab.study import Study

def run(noise, seed):
    return {"hit": noise < 0.3, "value": seed}

def summary(rows, out_dir):
    return ", ".join(sorted({r["formulation"] for r in rows}))

study = Study(name="lacking", grid={"noise": [0.0, 0.5], "seed": [0, 1]}, run=run, summary=SUMMARY)
'''


def square(a, seed):
    CALLS.append((a, seed))
    return {"value": a * a + seed}


def interrupting(a, seed):
    if (a, seed) == (2, 0):
        raise KeyboardInterrupt
    return square(a, seed)


def grid(run=square, a=(1, 2, 3), seeds=(0,)):
    return Study(name="grid", grid={"a": list(a), "seed": list(seeds)}, run=run)


@pytest.fixture(autouse=True)
def _reset():
    CALLS.clear()


# ---------------------------------------------------------------- study scripts, processes and records
def _gate_study(tmp_path):
    (tmp_path / "gate").mkdir()
    script = tmp_path / "gate_study.py"
    script.write_text(GATE_SCRIPT)
    return script, tmp_path / "gate"


def _script(tmp_path, text, name):
    script = tmp_path / name
    script.write_text(text)
    return script


def _started(gate):
    return sorted(gate.glob("started-*"))


def _wait_for(condition, timeout):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if condition():
            return True
        time.sleep(0.02)
    return condition()


def _spawn(script, out, *extra):
    cmd = [sys.executable, "-m", "cre_nlp.cli.app", "study", str(script), "--out", str(out), "--quiet", *extra]
    return subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _record(out):
    """The run record's rows; every line must be a whole JSON object."""
    text = (pathlib.Path(out) / "results.jsonl").read_text()
    assert text.endswith("\n")
    return [json.loads(line) for line in text.splitlines()]


def _one_line(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _alive(pid):
    """A process that exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def _dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait(timeout=30)
    return proc.pid


# ---------------------------------------------------------------- one study per folder
def test_a_second_study_on_a_busy_folder_is_refused_at_once(tmp_path, capsys):
    script, gate = _gate_study(tmp_path)
    out = tmp_path / "out"
    first = _spawn(script, out, "--executor", "serial")
    try:
        assert _wait_for(lambda: _started(gate), 30), first.stderr
        t0 = time.time()
        rc = main(["study", str(script), "--out", str(out), "--executor", "serial", "--quiet"])
        took = time.time() - t0
        line = _one_line(capsys.readouterr().err)
        assert rc == 2 and took < 5
        assert line == (f"error: {out}: another study (pid {first.pid}) is writing here; "
                        f"wait for it or choose another --out")
        assert not [p for p in _started(gate) if p.name.endswith(f"-{os.getpid()}")]  # nothing ran here
    finally:
        (gate / "open").touch()
        first.communicate(timeout=60)
    assert first.returncode == 0
    rows = _record(out)
    assert sorted(r["a"] for r in rows) == [0, 1, 2]  # the grid once
    assert not (out / ".lock").exists()


def test_two_studies_started_together_run_the_grid_once(tmp_path):
    script, gate = _gate_study(tmp_path)
    out = tmp_path / "out"
    procs = [_spawn(script, out, "--executor", "serial") for _ in range(2)]
    try:
        assert _wait_for(lambda: any(p.poll() is not None for p in procs), 30)
    finally:
        (gate / "open").touch()
        results = [p.communicate(timeout=60) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], results
    loser = next(err for p, (_, err) in zip(procs, results) if p.returncode == 2)
    assert "another study (pid " in _one_line(loser) and "is writing here" in loser
    rows = _record(out)
    assert len(rows) == 3 and sorted(r["a"] for r in rows) == [0, 1, 2]
    assert "3 of 3 runs of this grid finished" in (out / "summary.md").read_text()


def test_the_lock_names_its_owner_and_refuses_a_study_of_this_process_too(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with OutputLock(str(out)):
        owner = json.loads((out / ".lock").read_text())
        assert owner["pid"] == os.getpid() and owner["host"] == socket.gethostname()
        with pytest.raises(InputError, match=rf"another study \(pid {os.getpid()}\) is writing here"):
            execute(grid(), str(out), executor="serial", progress=False)
        assert CALLS == [] and (out / ".lock").exists()
    assert not (out / ".lock").exists()


@pytest.mark.parametrize("content", ["dead pid", "garbage"])
def test_a_stale_lock_of_a_dead_study_is_taken_over(tmp_path, capsys, content):
    out = tmp_path / "out"
    out.mkdir()
    pid = _dead_pid()
    text = json.dumps({"pid": pid, "host": socket.gethostname()}) if content == "dead pid" else "\x00\x00 nonsense"
    (out / ".lock").write_text(text)
    rows = execute(grid(), str(out), executor="serial", progress=False)
    line = _one_line(capsys.readouterr().err)
    who = f"pid {pid}" if content == "dead pid" else "pid unknown"
    assert line == f"warning: {out / '.lock'}: left by a study ({who}) that is no longer running; taken over"
    assert len(rows) == 3 and len(CALLS) == 3
    assert not (out / ".lock").exists()


def test_the_lock_is_released_after_an_interrupt_and_after_an_error(tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        execute(grid(interrupting), str(out), executor="serial", progress=False)
    assert not (out / ".lock").exists()
    with pytest.raises(InputError, match="another study"), OutputLock(str(out)):
        execute(grid(), str(out), executor="serial", progress=False)  # refused: the lock is held
    assert not (out / ".lock").exists()  # the holder's exit removed it; the refusal did not disturb it
    rows = execute(grid(), str(out), executor="serial", progress=False)
    assert len(rows) == 3 and capsys.readouterr().err == ""  # no stale lock was left behind


def test_sigterm_releases_the_lock(tmp_path):
    script, gate = _gate_study(tmp_path)
    out = tmp_path / "out"
    proc = _spawn(script, out, "--executor", "serial")
    try:
        assert _wait_for(lambda: _started(gate), 30)
        assert (out / ".lock").exists()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        (gate / "open").touch()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert not (out / ".lock").exists()


def test_kill_9_leaves_no_orphan_workers_and_the_next_study_takes_over(tmp_path, capsys):
    script, gate = _gate_study(tmp_path)
    out = tmp_path / "out"
    proc = _spawn(script, out, "--executor", "process", "--workers", "2")
    workers = []
    try:
        assert _wait_for(lambda: len(_started(gate)) == 2, 30), proc.stderr
        workers = [int(p.name.rsplit("-", 1)[1]) for p in _started(gate)]
        assert proc.pid not in workers and all(_alive(w) for w in workers)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        assert _wait_for(lambda: not any(_alive(w) for w in workers), 5), \
            f"workers still running after their study was killed: {[w for w in workers if _alive(w)]}"
    finally:
        (gate / "open").touch()
        for w in workers:  # the workers this test started through its study, if any survived
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
    assert (out / ".lock").exists()  # kill -9: no chance to remove it
    assert main(["study", str(script), "--out", str(out), "--executor", "serial", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert f"left by a study (pid {proc.pid}) that is no longer running; taken over" in _one_line(err)
    rows = _record(out)
    assert sorted(r["a"] for r in rows) == [0, 1, 2] and not (out / ".lock").exists()


# ---------------------------------------------------------------- the run record
def test_a_torn_last_line_is_cut_off_and_its_run_recomputed(tmp_path, capsys):
    out = tmp_path / "out"
    execute(grid(), str(out), executor="serial", progress=False)
    path = out / "results.jsonl"
    lines = path.read_bytes().splitlines(keepends=True)
    assert len(lines) == 3
    path.write_bytes(lines[0] + lines[1] + lines[2][: len(lines[2]) // 2])  # killed while appending row 3
    assert [r["a"] for r in read_rows(str(out))] == [1, 2]  # a reader skips it and leaves the file alone
    assert path.read_bytes().endswith(lines[2][: len(lines[2]) // 2])
    CALLS.clear()
    rows = execute(grid(), str(out), executor="serial", progress=False)
    line = _one_line(capsys.readouterr().err)
    assert line == (f"warning: {path}: line 3 is incomplete (a run interrupted while writing); "
                    f"it will be recomputed")
    assert CALLS == [(3, 0)] and len(rows) == 3
    assert path.read_bytes().startswith(lines[0] + lines[1])  # finished rows untouched
    record = _record(out)
    assert [r["a"] for r in record] == [1, 2, 3] and len({r["key"] for r in record}) == 3


def test_a_whole_last_row_without_its_newline_is_kept(tmp_path, capsys):
    out = tmp_path / "out"
    execute(grid(), str(out), executor="serial", progress=False, max_runs=2)
    path = out / "results.jsonl"
    path.write_bytes(path.read_bytes().rstrip(b"\n"))
    CALLS.clear()
    execute(grid(), str(out), executor="serial", progress=False)
    assert CALLS == [(3, 0)] and capsys.readouterr().err == ""
    assert [r["a"] for r in _record(out)] == [1, 2, 3]


@pytest.mark.parametrize("bad, line, problem", [
    (b"garbage\n", 2, "is not valid JSON"),                       # in the middle
    (b'{"key": "torn\n', 2, "is not valid JSON"),                  # a torn line that a row followed
    (b"[1, 2]\n", 2, "is an array, not a run's row"),
    (b"42", 3, "is a number, not a run's row"),                    # last, without its newline: not a torn row
    (b'{"a": 1}\n', 2, 'without the run key "key"'),
    (b'{"key": [1]}\n', 2, 'without the run key "key"'),
    (b"\xff\xfe\n", 2, "is not UTF-8 text"),
])
def test_bad_lines_in_the_record_are_errors_naming_the_file_and_line(tmp_path, capsys, bad, line, problem):
    script = _script(tmp_path, MARK_SCRIPT, "mark.py")
    out = tmp_path / "out"
    assert main(["study", str(script), "--out", str(out), "--executor", "serial", "--quiet", "--max-runs", "2"]) == 0
    capsys.readouterr()
    path = out / "results.jsonl"
    first, second = path.read_bytes().splitlines(keepends=True)
    broken = first + bad + second if line == 2 else first + second + bad
    path.write_bytes(broken)
    marks = sorted(os.listdir(tmp_path / "marks"))
    rc = main(["study", str(script), "--out", str(out), "--executor", "serial", "--quiet"])
    msg = _one_line(capsys.readouterr().err)
    assert rc == 2 and msg.startswith(f"error: {path}: line {line} ") and problem in msg
    assert path.read_bytes() == broken  # not cut, not appended to
    assert sorted(os.listdir(tmp_path / "marks")) == marks  # no run started
    assert not (out / ".lock").exists()


def test_duplicate_rows_of_a_key_count_once_and_the_last_is_used(tmp_path):
    import io

    out = tmp_path / "out"
    execute(grid(seeds=(0, 1)), str(out), executor="serial", progress=False)
    path = out / "results.jsonl"
    rows = _record(out)
    later = "".join(json.dumps({**r, "value": r["value"] + 1000}) + "\n" for r in rows)
    with open(path, "a") as fh:  # the same six runs written twice, as two studies on one folder once did
        fh.write(later)
    CALLS.clear()
    buf = io.StringIO()
    result = execute(grid(seeds=(0, 1)), str(out), executor="serial", stream=buf)
    assert CALLS == [] and "6/6 runs" in buf.getvalue() and "12/" not in buf.getvalue()
    assert len(result) == 6 and all(r["value"] >= 1000 for r in result)
    with open(out / "results.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 6 and all(int(r["value"]) >= 1000 for r in table)
    text = (out / "summary.md").read_text()
    assert "6 of 6 runs of this grid finished" in text and "plus" not in text
    all_rows = read_rows(str(out))  # twelve rows, six keys: the table and the summary still count six
    assert len(all_rows) == 12
    write_csv(str(out), all_rows, ["a", "seed"])
    with open(out / "results.csv", newline="") as fh:
        assert sorted(int(r["value"]) for r in csv.DictReader(fh)) == sorted(r["value"] for r in result)
    write_summary(grid(seeds=(0, 1)), all_rows, str(out))
    assert "6 of 6 runs of this grid finished" in (out / "summary.md").read_text()


def test_rows_are_appended_whole_by_one_write_on_an_append_only_file(tmp_path, monkeypatch):
    if not sys.platform.startswith("linux"):
        pytest.skip("reads /proc/self/fd, which only Linux has")
    import fcntl

    real_write, writes = os.write, []

    def spy(fd, data):
        if os.readlink(f"/proc/self/fd/{fd}").endswith("results.jsonl"):
            writes.append((bytes(data), bool(fcntl.fcntl(fd, fcntl.F_GETFL) & os.O_APPEND)))
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", spy)
    execute(grid(seeds=(0, 1)), str(tmp_path), executor="serial", progress=False)
    monkeypatch.undo()
    assert len(writes) == 6 and all(appending for _, appending in writes)
    assert all(data.endswith(b"\n") and data.count(b"\n") == 1 and json.loads(data) for data, _ in writes)
    assert (tmp_path / "results.jsonl").read_bytes() == b"".join(data for data, _ in writes)


# ---------------------------------------------------------------- rewritten files
def test_rewritten_files_go_through_unique_temporary_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for name in ("results.csv.tmp", "summary.md.tmp", "hit_rate_vs_noise.png.tmp"):
        (out / name).mkdir()  # fixed temporary names are taken: a unique name per write avoids them
    (out / ".results.csv.k1ll3d.tmp").write_text("a,key\n")  # left by a study killed while rewriting
    st = Study(name="noise", grid={"noise": [0.0, 0.5], "seed": [0, 1]},
               run=lambda noise, seed: {"hit": noise < 0.3})
    execute(st, str(out), executor="serial", progress=False)
    with open(out / "results.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 4
    assert (out / "summary.md").exists() and (out / "hit_rate_vs_noise.png").stat().st_size > 0
    assert sorted(p.name for p in out.iterdir() if p.name.endswith(".tmp")) == \
        ["hit_rate_vs_noise.png.tmp", "results.csv.tmp", "summary.md.tmp"]  # no temporary file left, old or new
    umask = os.umask(0)
    os.umask(umask)
    assert (out / "results.csv").stat().st_mode & 0o777 == 0o666 & ~umask


def test_concurrent_rewrites_of_the_table_do_not_collide(tmp_path):
    rows = [{"key": str(i), "a": i, "value": i * i} for i in range(200)]
    errors = []

    def writer():
        try:
            for _ in range(25):
                write_csv(str(tmp_path), rows, ["a"])
        except Exception as exc:  # noqa: BLE001 - collected for the assertion
            errors.append(exc)

    threads = [threading.Thread(target=writer) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    with open(tmp_path / "results.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 200
    assert os.listdir(tmp_path) == ["results.csv"]


def test_a_failed_rewrite_keeps_the_old_table(tmp_path, monkeypatch):
    write_csv(str(tmp_path), [{"key": "k1", "a": 1}], ["a"])
    before = (tmp_path / "results.csv").read_bytes()

    class Full(csv.DictWriter):
        def writerow(self, row):
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(csv, "DictWriter", Full)
    with pytest.raises(InputError, match=r"results\.csv: cannot write results\.csv: No space left"):
        write_csv(str(tmp_path), [{"key": "k2", "a": 2}], ["a"])
    assert (tmp_path / "results.csv").read_bytes() == before and os.listdir(tmp_path) == ["results.csv"]


# ---------------------------------------------------------------- bad options
@pytest.mark.parametrize("options, named", [
    (["--where", "seed=a:b"], "--where 'seed=a:b': a seed range is two whole numbers"),
    (["--where", "seed=1:2:3"], "--where 'seed=1:2:3': a seed range is two whole numbers"),
    (["--workers", "-1"], "--workers -1: "),
    (["--workers", "-1", "--executor", "process"], "--workers -1: "),
    (["--workers", "0", "--executor", "thread"], "--workers 0: "),
    (["--max-runs", "-1"], "--max-runs -1: "),
    (["--executor", "process", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler needs the dask executor"),
])
def test_bad_options_are_one_line_errors_before_any_run(tmp_path, capsys, options, named):
    script = _script(tmp_path, MARK_SCRIPT, "mark.py")
    out = tmp_path / "out"
    rc = main(["study", str(script), "--out", str(out), "--executor", "serial", "--quiet", *options])
    assert rc == 2 and named in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "marks").exists() and not (out / "results.jsonl").exists()


@pytest.mark.parametrize("where, problem", [("file", "a file, not a folder"),
                                            ("below a file", "cannot make the folder (Not a directory)")])
def test_out_that_is_a_file_is_a_one_line_error(tmp_path, capsys, where, problem):
    script = _script(tmp_path, MARK_SCRIPT, "mark.py")
    (tmp_path / "taken").write_text("not a folder\n")
    out = tmp_path / "taken" if where == "file" else tmp_path / "taken" / "out"
    rc = main(["study", str(script), "--out", str(out), "--executor", "serial", "--quiet"])
    assert rc == 2 and _one_line(capsys.readouterr().err).startswith(f"error: --out {out}: {problem}")
    assert (tmp_path / "taken").read_text() == "not a folder\n" and not (tmp_path / "marks").exists()


def test_workers_0_with_the_process_executor_does_not_hang(tmp_path):
    script = _script(tmp_path, MARK_SCRIPT, "mark.py")
    proc = _spawn(script, tmp_path / "out", "--executor", "process", "--workers", "0")
    try:
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 2 and "--workers 0: " in _one_line(err)


def test_an_unreachable_scheduler_is_a_one_line_error_naming_it(tmp_path, capsys, monkeypatch):
    from cre_nlp.lab import executors

    assert executors.CONNECT_TIMEOUT <= 10
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT", 1.0)
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    script = _script(tmp_path, MARK_SCRIPT, "mark.py")
    out = tmp_path / "out"
    t0 = time.time()
    rc = main(["study", str(script), "--out", str(out), "--scheduler", address, "--quiet"])
    took = time.time() - t0
    line = _one_line(capsys.readouterr().err)
    assert rc == 2 and took < 8
    assert line.startswith(f"error: --scheduler {address}: no Dask scheduler answered within 1 s")
    assert not (tmp_path / "marks").exists() and read_rows(str(out)) == [] and not (out / ".lock").exists()
    assert main(["study", str(script), "--out", str(out), "--scheduler", "nonsense::", "--quiet"]) == 2
    assert "--scheduler nonsense::: not a scheduler address" in _one_line(capsys.readouterr().err)


def test_a_summary_needing_an_axis_the_grid_lacks_is_a_one_line_error(tmp_path, capsys):
    script = _script(tmp_path, LACKING_SCRIPT.replace("SUMMARY", "summary"), "lacking.py")
    out = tmp_path / "out"
    rc = main(["study", str(script), "--out", str(out), "--executor", "serial", "--quiet"])
    line = _one_line(capsys.readouterr().err)
    assert rc == 2 and line.startswith("error: study lacking: its summary(rows, out_dir) failed: KeyError")
    assert "(lacking.py:" in line and "'formulation' is not an axis of the grid (axes: noise, seed)" in line
    text = (out / "summary.md").read_text()  # the standard part is still written
    assert "4 of 4 runs of this grid finished" in text and "summary failed" in text
    assert len(_record(out)) == 4 and not (out / ".lock").exists()


def test_the_standard_plots_need_no_formulation_or_case_axis(tmp_path, capsys):
    script = _script(tmp_path, LACKING_SCRIPT.replace("SUMMARY", "None"), "plain.py")
    out = tmp_path / "out"
    assert main(["study", str(script), "--out", str(out), "--executor", "serial", "--quiet"]) == 0
    assert "Traceback" not in capsys.readouterr().err
    assert "hit_rate_vs_noise.png" in (out / "summary.md").read_text()
    assert (out / "hit_rate_vs_noise.png").stat().st_size > 0
