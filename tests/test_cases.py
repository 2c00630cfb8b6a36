"""Every case script is imported; the quick ones run end to end."""
import dataclasses
import pathlib

import pytest

from cre_nlp.cli.run import load_case
from cre_nlp.pipeline.update import update

ROOT = pathlib.Path(__file__).resolve().parents[1]
CASES = sorted((ROOT / "cases").glob("*.py"))
SHARED = ROOT.parent / "shared" / "data"


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_case_imports_and_defines_run(path):
    if path.stem in ("garteur_truss", "footbridge") and not SHARED.is_dir():
        pytest.skip("../shared/data is not beside the checkout")
    module = load_case(str(path))
    assert callable(module.run)
    assert module.__doc__ and len(module.__doc__) > 100  # says what it is


def test_cantilever_case_runs_end_to_end():
    res = load_case(str(ROOT / "cases" / "cantilever.py")).run()
    assert [(f["element"], f["type"]) for f in res.findings()] == [(8, "I")]


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/data is not beside the checkout")
def test_truss_first_stage_points_at_the_modified_zone():
    """Full staged run is a study (minutes); here one stage of the hypothetical truss:
    the first parameter picked is one Table 1 modified, and the stage removes most of eps^q."""
    case = load_case(str(ROOT / "cases" / "garteur_truss.py"))
    res = update(case.model, case.test, dataclasses.replace(case.strategy, max_stages=1))
    first = res.stages[0].selected[0].key
    assert first in case.TABLE_1
    assert res.global_error_final < 0.5 * res.global_error_initial
