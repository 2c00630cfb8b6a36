"""The package's two error types.

``InputError`` is raised for anything wrong in what the user gave us (a model,
test data, a setting); its message is one line naming the file or item and the
problem.  ``SolverError`` is raised when IPOPT (or a linear solve) fails and
carries the solver's return status.
"""


class CreError(Exception):
    """Base class of every error cre_nlp raises on purpose."""


class InputError(CreError, ValueError):
    """Bad user input: the message names the item and the problem."""


class SolverError(CreError, RuntimeError):
    """A numerical solve failed; ``status`` is the solver's return status."""

    def __init__(self, message, status=None):
        super().__init__(message if status is None else f"{message} (solver status: {status})")
        self.status = status
