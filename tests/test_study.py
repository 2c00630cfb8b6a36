"""Studies: grid, resumable CSV, executors (in-process Dask cluster, serial, fork), summary."""
import csv
import json
import os
import pathlib
import threading

import pytest

from cre_nlp.cli.app import main
from cre_nlp.cli.study import load_study
from cre_nlp.lab.rows import read_rows, run_key
from cre_nlp.lab.study import Study, execute, restrict

ROOT = pathlib.Path(__file__).resolve().parents[1]
CALLS = []
LOCK = threading.Lock()


def square(a, seed):
    with LOCK:
        CALLS.append((a, seed))
    return {"value": a * a + seed, "hit": a > 1, "iterations": a}


def interrupting(a, seed):
    if (a, seed) == (2, 1):
        raise KeyboardInterrupt
    return square(a, seed)


def failing(a, seed):
    if a == 2:
        raise ValueError("bad point")
    return square(a, seed)


def tiny(run=square):
    return Study(name="tiny", grid={"a": [1, 2, 3], "seed": [0, 1]}, run=run)


@pytest.fixture(autouse=True)
def _reset():
    CALLS.clear()


def _csv(out):
    with open(os.path.join(out, "results.csv"), newline="") as fh:
        return list(csv.DictReader(fh))


def test_tiny_study_on_an_in_process_dask_cluster(tmp_path):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address="127.0.0.1:0",
                      worker_dashboard_address="127.0.0.1:0") as cluster, \
            Client(cluster) as client:
        rows = execute(tiny(), str(tmp_path), executor=client.get_executor(), workers=2, progress=False)
    assert sorted((r["a"], r["seed"]) for r in rows) == [(a, s) for a in (1, 2, 3) for s in (0, 1)]
    assert all(r["status"] == "ok" and r["wall_seconds"] >= 0 and r["peak_rss_mb"] > 0 for r in rows)
    table = _csv(tmp_path)
    assert len(table) == 6 and list(table[0])[:2] == ["a", "seed"]
    assert {int(r["value"]) for r in table} == {1, 2, 4, 5, 9, 10}
    text = (tmp_path / "summary.md").read_text()
    assert "6 of 6 runs of this grid finished" in text and "| a | runs |" in text


def test_default_executor_is_a_local_dask_cluster(tmp_path):
    rows = execute(tiny(), str(tmp_path), workers=1, progress=False)  # executor=None: LocalCluster(processes=False)
    assert len(rows) == 6 and len(CALLS) == 6


def test_interrupted_study_resumes_without_recomputing_finished_runs(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        execute(tiny(interrupting), str(tmp_path), executor="serial", progress=False)
    first = read_rows(str(tmp_path))
    assert sorted((r["a"], r["seed"]) for r in first) == [(1, 0), (1, 1), (2, 0)]  # finished before the interrupt
    assert len(_csv(tmp_path)) == 3 and (tmp_path / "summary.md").exists()
    CALLS.clear()
    rows = execute(tiny(), str(tmp_path), executor="serial", progress=False)
    assert CALLS == [(2, 1), (3, 0), (3, 1)]  # only the runs that had not finished
    assert len(rows) == 6 and len({r["key"] for r in rows}) == 6
    stamps = {r["key"]: r["finished"] for r in first}
    assert all(r["finished"] == stamps[r["key"]] for r in rows if r["key"] in stamps)  # old rows untouched
    CALLS.clear()
    execute(tiny(), str(tmp_path), executor="serial", progress=False)
    assert CALLS == []  # everything done: nothing recomputed


def test_max_runs_then_resume_on_dask(tmp_path):
    execute(tiny(), str(tmp_path), max_runs=2, progress=False)
    assert len(CALLS) == 2 and len(read_rows(str(tmp_path))) == 2
    execute(tiny(), str(tmp_path), progress=False)
    assert len(CALLS) == 6 and len(set(CALLS)) == 6


def test_a_torn_last_line_is_ignored_on_resume(tmp_path):
    execute(tiny(), str(tmp_path), executor="serial", max_runs=1, progress=False)
    with open(tmp_path / "results.jsonl", "a") as fh:
        fh.write('{"key": "half a li')
    assert len(read_rows(str(tmp_path))) == 1
    execute(tiny(), str(tmp_path), executor="serial", progress=False)
    assert len(CALLS) == 6


def test_errors_become_rows_and_are_retried_only_when_asked(tmp_path):
    rows = execute(tiny(failing), str(tmp_path), executor="serial", progress=False)
    bad = [r for r in rows if r["status"].startswith("error")]
    assert len(bad) == 2 and "ValueError: bad point" in bad[0]["status"]
    CALLS.clear()
    execute(tiny(failing), str(tmp_path), executor="serial", progress=False)
    assert CALLS == []
    rows = execute(tiny(), str(tmp_path), executor="serial", progress=False, retry_errors=True)
    assert CALLS == [(2, 0), (2, 1)] and all(r["status"] == "ok" for r in rows)


def test_fork_executor_runs_each_point_in_its_own_process(tmp_path):
    rows = execute(tiny(), str(tmp_path), executor="process", workers=2, progress=False)
    assert len(rows) == 6 and len({r["worker"] for r in rows}) == 6  # one process per run
    assert CALLS == []  # ran in children


def test_progress_line_shows_done_total_and_eta(tmp_path):
    import io

    buf = io.StringIO()
    execute(tiny(), str(tmp_path), executor="serial", stream=buf)
    out = buf.getvalue()
    assert "6/6 runs" in out and "ETA" in out


def test_keys_and_restrict():
    st = tiny()
    assert run_key({"seed": 1, "a": 2}) == run_key({"a": 2, "seed": 1})
    assert [p["seed"] for p in restrict(st, ["seed=1"]).points()] == [1, 1, 1]
    assert len(restrict(st, ["seed=0:2", "a=3"]).points()) == 2
    from cre_nlp import InputError

    with pytest.raises(InputError, match="no axis 'b'"):
        restrict(st, ["b=1"])


STUDY_SCRIPT = '''
from cre_nlp.lab.study import Study

def run(a, seed):
    return {"value": a + seed, "hit": a > 1, "noise": 0.1 * a}

study = Study(name="cli", grid={"case": ["x"], "formulation": ["f1", "f2"], "noise": [0.0, 0.5], "seed": [0, 1]},
              run=lambda case, formulation, noise, seed: {"hit": noise < 0.3, "value": seed})
'''


def test_cli_study_command_writes_table_summary_and_plot(tmp_path, capsys):
    script = tmp_path / "s.py"
    script.write_text(STUDY_SCRIPT)
    out = tmp_path / "out"
    assert main(["study", str(script), "--out", str(out), "--executor", "serial", "--quiet"]) == 0
    assert "8 runs" in capsys.readouterr().out
    assert len(_csv(out)) == 8
    text = (out / "summary.md").read_text()
    assert "hit_rate_vs_noise.png" in text and (out / "hit_rate_vs_noise.png").exists()
    assert main(["study", str(tmp_path / "missing.py")]) == 2


def test_shipped_noise_study_smoke_on_dask(tmp_path):
    """studies/noise.py, cantilever, exact data and one noisy seed, two formulations, on the local Dask cluster."""
    module, st = load_study(str(ROOT / "studies" / "noise.py"))
    st = restrict(st, ["case=cantilever", "formulation=cre_joint,cre_eliminated", "noise=0.0,0.25", "seed=0"])
    rows = execute(st, str(tmp_path), progress=False, module=module)
    assert len(rows) == 4 and all(r["status"] != "error" and not r["status"].startswith("error") for r in rows)
    exact = [r for r in rows if r["noise"] == 0.0]
    assert all(r["hit"] and r["param_error"] < 5e-3 for r in exact)
    assert {"heldout_error_pct", "iterations", "freq_error_pct", "map_hit_fraction"} <= set(exact[0])
    assert "Hit rate" in (tmp_path / "summary.md").read_text()
    json.dumps(rows)  # rows are plain data


SLOW_SCRIPT = '''
import time
from cre_nlp.lab.study import Study

def run(a):
    time.sleep(0.4)
    return {"value": a}

study = Study(name="slow", grid={"a": list(range(8))}, run=run)
'''


def test_cli_study_stopped_by_sigterm_keeps_finished_runs_and_resumes(tmp_path):
    """A real signal, as a batch system sends it: the process stops, what finished stays, a rerun completes."""
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "slow.py"
    script.write_text(SLOW_SCRIPT)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "cre_nlp.cli.app", "study", str(script), "--out", str(out), "--executor", "serial",
           "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t0 = time.time()
    while len(read_rows(str(out))) < 2 and time.time() - t0 < 60:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    kept = read_rows(str(out))
    assert 2 <= len(kept) < 8
    done = subprocess.run(cmd, check=False, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    rows = read_rows(str(out))
    assert sorted(r["a"] for r in rows) == list(range(8))  # each run exactly once
    assert all(r["finished"] == next(k for k in kept if k["key"] == r["key"])["finished"]
               for r in rows if r["key"] in {k["key"] for k in kept})


REMOTE_SCRIPT = '''
import os
from cre_nlp.lab.study import Study

def helper(a):
    return a * 10

def run(a, seed):
    return {"value": helper(a) + seed, "pid": os.getpid()}

study = Study(name="remote", grid={"a": [1, 2], "seed": [0, 1]}, run=run)
'''


def test_cli_study_on_an_existing_dask_cluster_via_scheduler_address(tmp_path):
    """--scheduler: a real TCP scheduler with a worker process; the study script (not importable
    there) travels by value."""
    from distributed import LocalCluster

    script = tmp_path / "remote_study.py"
    script.write_text(REMOTE_SCRIPT)
    out = tmp_path / "out"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                      worker_dashboard_address="127.0.0.1:0") as cluster:
        rc = main(["study", str(script), "--out", str(out), "--scheduler", cluster.scheduler_address, "--quiet"])
    assert rc == 0
    rows = read_rows(str(out))
    assert sorted((r["a"], r["seed"], r["value"]) for r in rows) == [(1, 0, 10), (1, 1, 11), (2, 0, 20), (2, 1, 21)]
    assert all(r["status"] == "ok" and r["pid"] != os.getpid() for r in rows)  # ran in the worker process


def test_a_table_without_its_run_record_is_not_overwritten(tmp_path):
    """results.csv alone (e.g. copied from elsewhere): the study refuses instead of rewriting it."""
    from cre_nlp.errors import InputError
    from cre_nlp.lab.study import Study, execute

    (tmp_path / "results.csv").write_text("a,key\n1,x\n")
    st = Study(name="t", grid={"a": [1, 2]}, run=lambda a: {"b": a})
    with pytest.raises(InputError, match="results.csv: a results table without its run record"):
        execute(st, str(tmp_path), executor="serial", progress=False)
    assert (tmp_path / "results.csv").read_text() == "a,key\n1,x\n"
