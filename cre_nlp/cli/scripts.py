"""The one loader of Python scripts run by the command line: case scripts
(``cre-nlp run CASE.py``) and study scripts (``cre-nlp study STUDY.py``)."""
from __future__ import annotations

import importlib.util
import os
import sys
from types import ModuleType

from cre_nlp.errors import InputError


def load_script(path: str, what: str, prefix: str, register: bool = False) -> ModuleType:
    """Import the Python file ``path`` as the module ``prefix`` + its base name.

    ``what`` names the script in the errors ("case script", "study script"):
    a missing file, a file Python cannot load and a syntax error are one-line
    InputErrors.  With ``register`` the module is put in ``sys.modules`` before
    it runs (a study's workers find its functions by name)."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: {what} not found")
    name = prefix + os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise InputError(f"{path}: not a Python script")
    module = importlib.util.module_from_spec(spec)
    if register:
        sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except SyntaxError as exc:
        raise InputError(f"{path}: line {exc.lineno}: syntax error: {exc.msg}") from None
    return module
