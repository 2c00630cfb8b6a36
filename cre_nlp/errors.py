"""The package's two error types, and the one message of a missing optional extra.

``InputError`` is raised for anything wrong in what the user gave us (a model,
test data, a setting); its message is one line naming the file or item and the
problem.  ``SolverError`` is raised when IPOPT (or a linear solve) fails and
carries the solver's return status.  ``require`` imports an optional module or
raises the ``InputError`` naming the extra that installs it.
"""
from __future__ import annotations

import sys
from types import ModuleType


class CreError(Exception):
    """Base class of every error cre_nlp raises on purpose."""


class InputError(CreError, ValueError):
    """Bad user input: the message names the item and the problem."""


class SolverError(CreError, RuntimeError):
    """A numerical solve failed; ``status`` is the solver's return status."""

    def __init__(self, message, status=None):
        super().__init__(message if status is None else f"{message} (solver status: {status})")
        self.status = status


#: the package each optional extra installs, as messages name it
EXTRAS = {"uff": "pyuff", "report": "matplotlib", "study": "dask", "oma": "pyOMA2", "frf": "sdypy-EMA",
          "posterior": "emcee", "op4": "pyNastran"}
#: the install command of an optional dependency no extra of the package can carry: pyNastran 1.4
#: pins numpy < 2, so it is installed without its dependencies
_INSTALL = {"op4": "pip install --no-deps pyNastran cpylog (pyNastran 1.4 pins numpy < 2)"}


def install_command(extra: str) -> str:
    """The command that installs the optional extra ``extra`` (a key of ``EXTRAS``)."""
    return _INSTALL.get(extra, f"pip install 'cre_nlp[{extra}]'")


def require(module: str, extra: str, what: str = "this") -> ModuleType:
    """The optional module ``module`` (a dotted name), imported; if it cannot be imported,
    the one-line ``InputError`` "``what`` needs PACKAGE: pip install 'cre_nlp[extra]'".

    ``extra``: the extra of the package that installs it (a key of ``EXTRAS``); ``what``:
    what needs it, e.g. "reading or writing UFF files" (prefixed with a file name where
    one is read)."""
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; choose from {', '.join(EXTRAS)}")
    try:
        __import__(module)  # through builtins.__import__, as an ``import`` statement
    except ImportError:
        raise InputError(f"{what} needs {EXTRAS[extra]}: {install_command(extra)}") from None
    return sys.modules[module]
