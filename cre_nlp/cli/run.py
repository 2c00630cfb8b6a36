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


def run_case(path: str, progress: Callable[[str], None] | None = None) -> Any:
    """The UpdateResult of the case script ``path``: its ``run(progress)``, or
    ``update(model, test, strategy)`` of the names it defines."""
    from cre_nlp.pipeline.update import update

    module = load_case(path)
    if hasattr(module, "run"):
        return module.run(progress=progress)
    if hasattr(module, "model") and hasattr(module, "test"):
        return update(module.model, module.test, getattr(module, "strategy", None), progress=progress)
    raise InputError(f"{path}: a case script must define run(progress=None), or model and test")


def run_from_args(args: argparse.Namespace, progress: Callable[[str], None] | None = None) -> tuple:
    """(result, None): ``cre-nlp run`` writes no updated model."""
    return run_case(args.case, progress), None
