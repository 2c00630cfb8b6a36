"""The result types of ``update`` and ``diagnose``: frozen, documented, with ``to_dict`` and ``summary``.

* ``Stage``: one stage of the staged update (its localization, scores, picks,
  correction and, if reverted, why);
* ``UpdateResult``: what ``update`` returns -- the stages, the parameters, the
  final localization, the modes and pairings before and after, the noise floor;
* ``Hypothesis``: one candidate of ``diagnose``, accepted or not, in numbers
  and words;
* ``Diagnosis``: what ``diagnose`` returns -- the verdict, the hypotheses,
  the gain, the corrected and extended model.

The readable reports are ``cre_nlp.report.text``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cre_nlp.data.testdata import TestData
from cre_nlp.decide.draws import noise_draws_text
from cre_nlp.decide.rules import NoiseFloor
from cre_nlp.hypotheses.kinds import kind
from cre_nlp.localize.working import working
from cre_nlp.pipeline.settings import Staged


def json_number(x) -> float | None:
    """``x`` as a float for JSON, None if not a finite number."""
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class Stage:
    """One stage of the staged update: the localization at the stage's start (``r``), the
    screened candidates (``scores``, best first) and those ``selected``, the parameters free
    in its correction (``active``), the parameters before and after, the solver's statistics
    and residuals; ``rejected``: why the correction was reverted (then ``p_after`` is
    ``p_before``), or None."""

    number: int
    r: float
    localization: object
    scores: tuple  # Selection records of the screened candidates, best first
    selected: tuple  # Selection records
    active: tuple  # parameter indices free in this stage's correction
    p_before: np.ndarray
    p_after: np.ndarray
    solver: object  # formulations.Stats or None
    equilibrium_residual: float
    orthogonality_residual: float
    rejected: str | None = None  # why the correction was reverted (then p_after is p_before), or None


@dataclass(frozen=True)
class UpdateResult:
    """What ``update`` returns: the model and test, the settings, the ``Stage`` records, the
    final parameters ``p`` and localization, the modes and pairings of the initial and the
    updated model, the noise floor (``decide.rules.NoiseFloor``) and why the loop stopped.
    ``summary()`` is the readable report, ``to_dict()`` the JSON report
    (``cre_nlp.report.text``)."""

    model: object  # ParametricModel
    test: TestData
    settings: Staged
    stages: tuple
    p: np.ndarray
    final: object  # Localization at the final parameters (last stage's r)
    initial_modes: object
    updated_modes: object
    initial_pairing: object
    updated_pairing: object
    noise_floor: NoiseFloor | None
    stop_reason: str
    seconds: float
    initial_sensor_idx: np.ndarray | None = None  # sensors in initial_modes (None: final.sensor_idx)
    active: tuple = ()  # parameters free in the last correction
    refs: dict = field(default_factory=dict)  # spring nominals of the last working model (localize.working)
    formulation: str = "cre_joint"
    selection: str = "greedy"  # the selection the stages ran ("auto" resolved)
    mismatch: str | None = None  # why the test does not belong to the model (nothing fitted), or None
    #: per test mode, the updated model's residuals in the stated (or assumed) std
    #: (``uncertainty.mode_consistency``: freq_z, shape_chi2, dof, shape_ratio, p_value, beyond); () without std
    mode_consistency: tuple = ()
    noise_scale: float = float("nan")  # sqrt(chi2 / degrees of freedom) of those residuals

    # ------------------------------------------------------------ numbers
    @property
    def global_error_initial(self):
        return self.stages[0].localization.eps if self.stages else self.final.eps

    @property
    def global_error_final(self):
        return self.final.eps

    def frequencies(self) -> tuple:
        """(measured, initial model's, updated model's) frequencies, paired."""
        f_init = self.initial_modes.freq[self.initial_pairing.fe]
        f_upd = self.updated_modes.freq[self.updated_pairing.fe]
        return self.test.freq, f_init, f_upd

    def corrections(self) -> list:
        """Parameters changed by the update: list of (index, key, factor)."""
        out = []
        for j in self.changed():
            out.append((int(j), self.model.parameters[j].key, 1.0 + float(self.p[j])))
        return out

    def changed(self) -> list:
        """Indices of the parameters the update moved."""
        return [int(j) for j in np.flatnonzero(self.p)]

    def working(self, free=None):
        """The working model of the final parameters with ``free`` (default: the changed ones) free."""
        free = self.changed() if free is None else list(free)
        refs = {j: self.refs.get(j, 1.0 + float(self.p[j])) for j in free if self.model.parameters[j].hyp.is_spring}
        return working(self.model, free, refs)

    def findings(self, threshold: float = 0.01) -> list:
        """Corrections in words: element/substructure factors that moved by more
        than ``threshold`` (relative), and every model extension the update took."""
        out = []
        for j, key, fac in self.corrections():
            par = self.model.parameters[j]
            if par.hyp.is_factor:
                if abs(fac - 1.0) < threshold:
                    continue
                out.append({**par.describe(), "factor": fac, "text": f"{par.text} is {fac:.2f} times the model's"})
            else:
                out.append({**par.describe(), "value": par.value(self.p[j]), "unit": par.unit,
                            "text": par.sentence(self.p[j])})
        return out

    def summary(self) -> str:
        """The readable report (``report.text.summary_text``)."""
        from cre_nlp.report.text import summary_text
        return summary_text(self)

    def to_dict(self) -> dict:
        """The JSON report (``report.text.result_dict``)."""
        from cre_nlp.report.text import result_dict
        return result_dict(self)


@dataclass(frozen=True)
class Hypothesis:
    """One candidate of ``diagnose``: its kind and key, its value (factor, kg, N/m or N m/rad)
    with its std (resampling ``std``, Laplace ``std_fisher``, Cramer-Rao ``crb``), the share of
    the CRE it removed, whether it is accepted and why (``text``), its likelihood ratio and
    p-value under the noise test of a stated level, and the candidates the data cannot tell
    from it."""

    kind: str  # the name of a cre_nlp.hypotheses.kinds kind
    key: tuple
    value: float  # factor (element), kg, N/m or N m/rad
    unit: str
    std: float  # from noise resampling (nan if not estimated)
    error_removed: float  # share of the CRE removed when freed (at the stage it was tested)
    accepted: bool
    text: str
    location: dict  # element/type or node/dof (describe())
    test_statistic: float = float("nan")  # its likelihood ratio (decide.likelihood), if tested
    p_value: float = float("nan")  # against the best candidates' on noise alone, if tested
    std_fisher: float = float("nan")  # Laplace std of the estimate (uncertainty.result_uncertainties)
    crb: float = float("nan")  # Cramer-Rao bound of the modal data (uncertainty.crb)
    #: the candidates the data cannot tell from it (``select.greedy.choose``): dicts with their
    #: location, kind, value, unit, the chi2 of their fit above this one's and a sentence
    alternatives: tuple = ()
    #: a factor at one of its bounds: "lower" or "upper" (None inside them, or not a factor)
    at_bound: str | None = None

    @property
    def kind_type(self):
        """The hypothesis kind (``hypotheses.kinds``)."""
        return kind(self.kind)

    def to_dict(self) -> dict:
        """The hypothesis as JSON values."""
        d = {**self.location, "kind": self.kind, "value": json_number(self.value), "unit": self.unit,
             "std": json_number(self.std), "std_fisher": json_number(self.std_fisher), "crb": json_number(self.crb),
             "error_removed": json_number(self.error_removed), "test_statistic": json_number(self.test_statistic),
             "p_value": json_number(self.p_value), "accepted": self.accepted, "text": self.text,
             "alternatives": [dict(a) for a in self.alternatives], "at_bound": self.at_bound}
        return d


@dataclass(frozen=True)
class Diagnosis:
    """What ``diagnose`` returns: the verdict (``"adequate"``, ``"parameter error"``,
    ``"model-form error"``, ``"noise statement optimistic"`` or ``"no match"``) and its words,
    the ``Hypothesis`` records, the gain (before / after, held-out modes), the corrected and
    extended model, the update it ran (``result``), the noise and its floor, and the
    per-mode residuals.  ``summary()`` is the readable report (``report.text``),
    ``to_dict()`` the JSON report."""

    model: object  # the user's Frame2D (or ParametricModel)
    test: TestData
    result: object  # UpdateResult of the staged update on the extended model
    noise: tuple  # (frequency, shape) relative std used for the floor
    noise_source: str  # "stated" | "assumed" | "none"
    noise_floor: object  # NoiseFloor or None
    verdict: str
    verdict_text: str
    hypotheses: tuple
    gain: dict
    updated_model: object  # Frame2D with the accepted corrections and extensions, or None
    seconds: float
    level: float | None = None  # the noise test's stated level, or None (a share rule)
    p_model: float = float("nan")  # p-value of the model's chi2 in stated std against noise alone
    mode_consistency: tuple = ()  # per mode, at the corrected model (uncertainty.mode_consistency)
    noise_scale: float = float("nan")  # estimated from the corrected model's residuals
    noise_scale_used: float = 1.0  # the factor applied to the stated (or assumed) std
    chi2: dict | None = None  # {"before", "after"}: the model's chi2 in the std, its dof and p (``verdict.chi2_of``)
    posterior: object = None  # posterior.Posterior of the accepted parameters (diagnose(posterior=N)), or None

    @property
    def accepted(self) -> list:
        """The accepted hypotheses."""
        return [h for h in self.hypotheses if h.accepted]

    def findings(self) -> list:
        """The accepted hypotheses as JSON values."""
        return [h.to_dict() for h in self.accepted]

    def to_dict(self) -> dict:
        """The JSON report: the update's, with the diagnosis' entries."""
        d = self.result.to_dict()
        d.update({
            "noise_floor": None if self.noise_floor is None else float(self.noise_floor.eps),
            "noise_floor_max": None if self.noise_floor is None else float(self.noise_floor.eps_threshold),
            "noise": {"frequency": self.noise[0], "shape": self.noise[1], "source": self.noise_source,
                      "draws": noise_draws_text(self.test)},
            "verdict": self.verdict,
            "verdict_text": self.verdict_text,
            "hypotheses": [h.to_dict() for h in self.hypotheses],
            "gain": self.gain,
            "findings": self.findings(),
            "level": self.level,
            "model_p_value": json_number(self.p_model),
            "chi2": None if self.chi2 is None else {
                k: None if v is None else {q: json_number(x) if isinstance(x, float) else x for q, x in v.items()}
                for k, v in self.chi2.items()},
            "seed": getattr(self.result.settings, "seed", None),
            "mode_consistency": [{k: (json_number(v) if isinstance(v, float) else v) for k, v in row.items()}
                                 for row in self.mode_consistency],
            "noise_scale": json_number(self.noise_scale),
            "noise_scale_used": json_number(self.noise_scale_used),
            "posterior": None if self.posterior is None else self.posterior.to_dict(),
            "seconds": self.seconds,
        })
        return d

    def summary(self) -> str:
        """The readable report (``report.text.diagnosis_text``)."""
        from cre_nlp.report.text import diagnosis_text
        return diagnosis_text(self)
