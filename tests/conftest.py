import os
import pathlib
import sys

import pytest
from threadpoolctl import threadpool_limits

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from cre_nlp import Frame2D


def pytest_configure(config):
    """The suite's models are small: one BLAS thread (on a shared 2-core machine the
    multi-threaded dense LAPACK calls were many times slower, studies/results/README.md)."""
    threadpool_limits(limits=1, user_api="blas")


# The tests that read the shared data (../shared/data beside the checkout, or $CRE_NLP_SMU_DATA)
# skip without it, with a reason naming one of these.  With CRE_NLP_REQUIRE_DATA=1 (.ci/run) such a
# skip is reported as a failure instead: the run fails, and the summary names the tests that had no data.
REQUIRE_DATA = "CRE_NLP_REQUIRE_DATA"
DATA_REASONS = ("../shared/data", "CRE_NLP_SMU_DATA")
_data_skips = []


def _note_data_skip(report):
    if report.skipped and any(word in str(report.longrepr) for word in DATA_REASONS):
        _data_skips.append(report.nodeid)
        if os.environ.get(REQUIRE_DATA) == "1":
            report.outcome = "failed"
            report.longrepr = f"{REQUIRE_DATA}=1: skipped for want of the shared data: {report.longrepr}"


def pytest_runtest_logreport(report):
    _note_data_skip(report)


def pytest_collectreport(report):
    _note_data_skip(report)


def pytest_terminal_summary(terminalreporter):
    if os.environ.get(REQUIRE_DATA) == "1" and _data_skips:
        terminalreporter.write_line(f"error: {REQUIRE_DATA}=1 and {len(_data_skips)} tests skipped for want of the "
                                    f"shared data (../shared/data or $CRE_NLP_SMU_DATA): {', '.join(_data_skips)}",
                                    red=True)


# The paper's Fig. 1 cantilever (Ladeveze, Nedjar & Reynier 1994)
L_BEAM, N_EL, E, A, I, RHO = 1.80, 15, 2e11, 1e-4, 8.33e-10, 7800.0
SENSORS = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]


@pytest.fixture
def cantilever():
    return Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, clamp=0)


@pytest.fixture
def sensors():
    return list(SENSORS)


def cantilever_files(tmp_path, cantilever, sensors):
    """(model file, test file) of the cantilever and a test of it with element 11's I at 0.6 (exact)."""
    from cre_nlp.data.simulate import simulate_test
    from cre_nlp.io import models as io
    from cre_nlp.io import testfiles

    model, test = tmp_path / "model.json", tmp_path / "test.json"
    io.save_model(model, cantilever)
    testfiles.save_test(test, simulate_test(cantilever.with_factors({(11, "I"): 0.6}), sensors, 5))
    return model, test
