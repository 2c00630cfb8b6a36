"""The command line ``cre-nlp`` (also ``python -m cre_nlp.cli``).

Offers ``main(argv=None)`` (run ``cre-nlp`` on ``argv``; the exit status),
``load_case(path)`` (import a case script) and ``run_case(path, progress=None)``
(its update result).

Modules: ``app`` (``main``: the dispatch and the exit statuses), ``parser``
(the arguments of every subcommand), one module per subcommand -- ``run``,
``update``, ``diagnose``, ``identify``, ``study`` -- and what they share:
``options`` (the solver options), ``outputs`` (outputs checked before a run and
written after it), ``scripts`` (the one loader of case and study scripts).

The names are imported when first asked for, so that ``python -m
cre_nlp.cli.app`` finds its module not yet imported.
"""
import importlib

#: name -> the module that defines it
_OFFERED = {"main": "cre_nlp.cli.app", "load_case": "cre_nlp.cli.run", "run_case": "cre_nlp.cli.run"}

__all__ = sorted(_OFFERED)


def __getattr__(name):
    if name not in _OFFERED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_OFFERED[name]), name)
