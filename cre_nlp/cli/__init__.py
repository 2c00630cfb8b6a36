"""The command line ``cre-nlp`` (also ``python -m cre_nlp.cli``).

Offers ``main`` (``main(argv=None)`` runs ``cre-nlp`` on ``argv``: the exit status),
``load_case`` (``load_case(path)`` imports a case script) and ``run_case``
(``run_case(path, progress=None)``: its update result).

Modules: ``app`` (``main``: the dispatch and the exit statuses), ``parser``
(the arguments of every subcommand), one module per subcommand -- ``run``,
``update``, ``diagnose``, ``identify``, ``study`` -- and what they share:
``options`` (the solver options), ``outputs`` (outputs checked before a run and
written after it), ``scripts`` (the one loader of case and study scripts).

The names are imported when first asked for, so that ``python -m
cre_nlp.cli.app`` finds its module not yet imported.
"""

from cre_nlp._lazy import lazy_face

__getattr__, __dir__, __all__ = lazy_face(__name__, {
    "cre_nlp.cli.app": ("main",),
    "cre_nlp.cli.run": ("load_case", "run_case",),
})
