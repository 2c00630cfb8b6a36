"""The loops that run the stages: localize -> select -> correct -> decide.

* ``settings``: ``Staged``, the settings in named blocks with their constraints
  declared once;
* ``stage``: ``Localizer``, one entry point per stage (the error map, the scored
  candidates, the selection's plan, the noise floor's draws);
* ``update``: the staged update loop (``update``);
* ``diagnose``: the orchestrator of a diagnosis (``diagnose``);
* ``findings``, ``gain``: a diagnosis' hypotheses and its gain;
* ``results``: the result types ``Stage``, ``UpdateResult``, ``Hypothesis``,
  ``Diagnosis`` (frozen, documented, ``to_dict``, ``summary``).

The public names, loaded from their modules when first asked for: ``Staged``,
``Localizer``, ``Stage``, ``UpdateResult``, ``Hypothesis``, ``Diagnosis`` (the functions
``update`` and ``diagnose`` are on the package's face, ``cre_nlp``).
"""

from cre_nlp._lazy import lazy_face

__getattr__, __dir__, __all__ = lazy_face(__name__, {
    "cre_nlp.pipeline.settings": ("Staged",),
    "cre_nlp.pipeline.stage": ("Localizer",),
    "cre_nlp.pipeline.results": ("Diagnosis", "Hypothesis", "Stage", "UpdateResult",),
})
