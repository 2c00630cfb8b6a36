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


# The paper's Fig. 1 cantilever (Ladeveze, Nedjar & Reynier 1994)
L_BEAM, N_EL, E, A, I, RHO = 1.80, 15, 2e11, 1e-4, 8.33e-10, 7800.0
SENSORS = [(n, "uy") for n in (3, 5, 7, 9, 11, 13, 15)]


@pytest.fixture
def cantilever():
    return Frame2D.beam(L_BEAM, N_EL, E, A, I, RHO, clamp=0)


@pytest.fixture
def sensors():
    return list(SENSORS)
