"""What CI runs (.ci/run) and what it says it skipped: the README's test command, the
skip reasons listed, and a run without the shared data refused instead of skipping."""
import os
import re
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT


def _readme_test_command():
    block = re.search(r"```bash\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), re.DOTALL).group(1)
    return [line for line in block.splitlines() if "pytest" in line]


def test_ci_runs_the_readme_test_command_and_lists_the_skips():
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line and not line.startswith("#")]
    assert _readme_test_command() == ["python -m pytest -q"]
    assert ci[-1] == "python -m pytest -q"
    addopts = re.search(r'^addopts = "(.*?)"', (ROOT / "pyproject.toml").read_text(), re.MULTILINE).group(1)
    assert "-rs" in addopts.split()


def test_ci_without_the_shared_data_fails_before_any_install(tmp_path):
    checkout = tmp_path / "checkout"
    (checkout / ".ci").mkdir(parents=True)
    shutil.copy(ROOT / ".ci" / "run", checkout / ".ci" / "run")
    run = subprocess.run(["bash", str(checkout / ".ci" / "run")], check=False, capture_output=True, text=True, timeout=60)
    assert run.returncode != 0
    assert run.stderr.strip().splitlines() == [
        "error: ../shared/data is missing beside the checkout (the tests that read it would be skipped)"]
    assert run.stdout == ""  # nothing installed, nothing run


@pytest.fixture
def suite(tmp_path):
    """A small suite with this conftest: one test that passes, one that skips for want of the
    shared data, one module skipped for want of it and one skip for another reason."""
    shutil.copy(ROOT / "tests" / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "pytest.ini").write_text("[pytest]\naddopts = -rs\n")
    (tmp_path / "test_a.py").write_text(
        "import pytest\n\n"
        "def test_passes():\n    pass\n\n"
        "def test_needs_data():\n    pytest.skip('../shared/data is not beside the checkout')\n\n"
        "def test_other_skip():\n    pytest.skip('no Chromium on this machine')\n")
    (tmp_path / "test_b.py").write_text(
        "import pytest\n"
        "pytest.skip('SMU footbridge data not found in x (set CRE_NLP_SMU_DATA)', allow_module_level=True)\n")
    return tmp_path


def _pytest(folder, require):
    env = {k: v for k, v in os.environ.items() if k != "CRE_NLP_REQUIRE_DATA"}
    if require:
        env["CRE_NLP_REQUIRE_DATA"] = "1"
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"], check=False, cwd=folder,
                          env=env, capture_output=True, text=True, timeout=300)


def test_without_the_requirement_data_skips_are_listed_with_their_reasons(suite):
    run = _pytest(suite, require=False)
    assert run.returncode == 0, run.stdout
    assert "../shared/data is not beside the checkout" in run.stdout
    assert "(set CRE_NLP_SMU_DATA)" in run.stdout
    assert "no Chromium on this machine" in run.stdout
    assert "error:" not in run.stdout


def test_with_the_requirement_a_data_skip_fails_the_run_in_one_line(suite):
    run = _pytest(suite, require=True)
    assert run.returncode == 1, run.stdout
    errors = [line for line in run.stdout.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, run.stdout
    assert "CRE_NLP_REQUIRE_DATA=1 and 2 tests skipped for want of the shared data" in errors[0]
    assert "test_a.py::test_needs_data" in errors[0] and "test_b.py" in errors[0]
    assert "test_other_skip" not in errors[0]


def test_with_the_requirement_and_no_data_skip_the_run_passes(suite):
    (suite / "test_b.py").unlink()
    (suite / "test_a.py").write_text("def test_passes():\n    pass\n")
    run = _pytest(suite, require=True)
    assert run.returncode == 0, run.stdout
