"""``cre-nlp run CASE.py``: run a case script and report its update."""
from __future__ import annotations

import argparse
from collections.abc import Callable
from types import ModuleType
from typing import Any

from cre_nlp.cli.scripts import load_script
from cre_nlp.errors import InputError


def load_case(path: str) -> ModuleType:
    """Import a case script; it must define ``run(progress=None)`` returning an
    UpdateResult, or the names ``model`` and ``test`` (and optionally ``strategy``)."""
    return load_script(path, "case script", "cre_case_")


def _describe(value: Any) -> str:
    """What a case's ``run()`` returned, in words: None, or the type's name."""
    return "None" if value is None else f"a {type(value).__name__}"


def run_case(path: str, progress: Callable[[str], None] | None = None) -> Any:
    """The UpdateResult (or Diagnosis) of the case script ``path``: its ``run(progress)``, or
    ``update(model, test, strategy)`` of the names it defines.  A ``run()`` that returns
    anything else is a one-line InputError naming the script."""
    from cre_nlp.pipeline.results import Diagnosis, UpdateResult
    from cre_nlp.pipeline.update import update

    module = load_case(path)
    if hasattr(module, "run"):
        if not callable(module.run):
            raise InputError(f"{path}: run must be a function run(progress=None), got {_describe(module.run)}")
        result = module.run(progress=progress)
        if not isinstance(result, (UpdateResult, Diagnosis)):
            raise InputError(f"{path}: run() returned {_describe(result)}; it must return the result of "
                             f"update() or diagnose() (is a return statement missing?)")
        return result
    if hasattr(module, "model") and hasattr(module, "test"):
        return update(module.model, module.test, getattr(module, "strategy", None), progress=progress)
    raise InputError(f"{path}: a case script must define run(progress=None), or model and test")


def run_from_args(args: argparse.Namespace, progress: Callable[[str], None] | None = None) -> tuple:
    """(result, None): ``cre-nlp run`` writes no updated model."""
    return run_case(args.case, progress), None
