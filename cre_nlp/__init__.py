"""cre_nlp: finite-element model updating from modal tests by the error in constitutive
relation (Ladeveze, Nedjar & Reynier, AIAA J. 32(7), 1994), the correction written as one
joint CasADi/IPOPT NLP.

The pipeline, one folder per stage::

    model + test ──► localize ──► select ──► correct ──► decide ──► report
      (model/,        (localize/:   (select/:   (formulations/:  (decide/:     (report/:
       data/,          the CRE      which       the joint NLP    a noise test  text, Markdown,
       hypotheses/)    error map,   parameters  on the selected  at a stated   figures, JSON)
                       eqs. 10-16)  a stage     parameters)      level; the
                                    frees)           │           verdict)
                          ▲                          │
                          └──────── relocalize ◄─────┘          (pipeline/: the loops)

``update`` runs the staged cycle on the model's own parameters; ``diagnose`` extends the
model with hypotheses (missing masses, flexible supports and joints), runs the cycle on
them and says what the simulation gets wrong, at the test's stated noise, with the gain
on held-out modes.

    from cre_nlp import Frame2D, simulate_test, update, diagnose

Models
    ``Frame2D``, ``Element`` (plane frames), ``Frame3D``, ``Element3D`` (space frames),
    ``ParametricModel`` (K(p), M(p) of any FE code's matrices), ``Model`` (the protocol
    the pipeline needs of a model).
Data
    ``TestData`` (measured modes and their stated std), ``simulate_test`` (a simulated
    test, ``PAPER_NOISE``, ``MODERATE_NOISE``), ``mac``, ``pair_modes``, ``PairingWarning``.
Update and diagnose
    ``Staged`` (the settings), ``update``, ``diagnose``.
Plan a test
    ``plan`` (before the test: what a sensor set can detect at the stated noise, its blind
    spots, the modes it cannot tell apart, and a better set), returning a ``Plan``.
Identify
    ``read_records``, ``read_sensors``, ``identify_from_frf`` (FRFs; time records by SSI:
    ``cre_nlp.identify.identify``), ``simulate_ambient``, ``simulate_frf``.
Results
    ``UpdateResult``, ``Stage``, ``Diagnosis``, ``Hypothesis``, ``Identification``: each
    with ``summary()`` and ``to_dict()``.
Files
    ``load_model``, ``save_model``, ``load_test``, ``save_test``, ``load_test_uff``,
    ``save_test_uff``, ``write_records``.
Errors
    ``CreError``, ``InputError`` (bad input: one line naming the file, the item and the
    problem), ``SolverError`` (IPOPT's status and a hint).

Finer parts have their own documented faces: ``cre_nlp.model``, ``cre_nlp.data``,
``cre_nlp.hypotheses``, ``cre_nlp.localize``, ``cre_nlp.select``, ``cre_nlp.decide``,
``cre_nlp.pipeline``, ``cre_nlp.planning``, ``cre_nlp.identify``, ``cre_nlp.io``, ``cre_nlp.report``,
``cre_nlp.cli``, ``cre_nlp.lab`` (benchmark structures and the study runner); the
corrections are the ``formulations`` package.  Names load when first used.
"""
from cre_nlp._lazy import lazy_face

__version__ = "0.1.0"

__getattr__, __dir__, __all__ = lazy_face(__name__, {
    "cre_nlp.model.frame2d": ("Element", "Frame2D"),
    "cre_nlp.model.frame3d": ("Element3D", "Frame3D"),
    "cre_nlp.model.parametric": ("ParametricModel",),
    "cre_nlp.model.protocol": ("Model",),
    "cre_nlp.data.testdata": ("PairingWarning", "TestData", "mac", "pair_modes"),
    "cre_nlp.data.simulate": ("MODERATE_NOISE", "PAPER_NOISE", "simulate_ambient", "simulate_frf", "simulate_test"),
    "cre_nlp.pipeline.settings": ("Staged",),
    "cre_nlp.pipeline.update": ("update",),
    "cre_nlp.pipeline.diagnose": ("diagnose",),
    "cre_nlp.pipeline.results": ("Diagnosis", "Hypothesis", "Stage", "UpdateResult"),
    "cre_nlp.planning.planner": ("plan",),
    "cre_nlp.planning.result": ("Plan",),
    "cre_nlp.identify.ssi": ("Identification",),
    "cre_nlp.identify.frf": ("identify_from_frf",),
    "cre_nlp.io.records": ("read_records", "write_records"),
    "cre_nlp.io.sensors": ("read_sensors",),
    "cre_nlp.io.models": ("load_model", "save_model"),
    "cre_nlp.io.testfiles": ("load_test", "save_test"),
    "cre_nlp.io.uff": ("load_test_uff", "save_test_uff"),
    "cre_nlp.errors": ("CreError", "InputError", "SolverError"),
})
