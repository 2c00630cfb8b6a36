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
"""
