"""The settings of the staged update: ``Staged``, in named blocks, each constraint declared once.

Blocks (``BLOCKS``), as a stage uses them:

* **stages** -- ``r`` (confidence per stage, the last value repeats; None: 0.1,
  the paper's value with the Guyan norm, for data without stated std, and 0.5,
  its "current value", with std weighting, where the measurement norm already
  carries the noise level), ``max_stages``, ``eps_tol`` (stop when eps^q is
  below it; None: 1e-3 times the initial eps^q, i.e. 99.9999 % of E^2
  explained, the accuracy the NLP tolerance supports), ``weighting`` (the norm
  on measured DOFs: "auto" -- shape std if the test states it, else the Guyan
  stiffness --, "guyan" or "std");
* **selection** -- ``selection`` ("auto", "greedy" or "sparse";
  ``pipeline.stage.resolve_selection``), ``max_per_stage`` (parameters added
  per stage), ``min_gain`` (under the share rules "max"/"z99", a candidate must remove at
  least this share of the stage's objective; under rule "level" its likelihood ratio decides), ``screen`` (how many candidates get the exact 1-D
  removal score; the others are ranked by the map and the gradient);
* **correction** -- ``bounds``: factor bounds (1 + p) of every parameter;
* **noise test** -- ``floor_rule`` (``decide.rules.noise_test``: "level", the
  default of ``update`` and ``diagnose``, the exact Monte Carlo tests at
  ``level`` of the model's chi2 and of its best candidates' likelihood ratio,
  ``noise_floor_draws`` then the most drawn; "max", a candidate must beat the
  largest of the draws, and "z99", their mean + 2.33 std: uncalibrated rules
  kept by name), ``level``, ``noise_floor_draws``, ``seed`` (of the noise
  draws; None: from the model and the test, ``data_seed``), ``floor_test`` (a share
  rule's test of a stage: "share", the share of the stage's CRE removed must
  beat the noise's, or "size", the size of the CRE removed must:
  ``NoiseFloor.need``), ``assumed_noise`` ((frequency, shape) relative std of
  the noise floor of data without std).
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

from cre_nlp.data.testdata import TestData
from cre_nlp.decide.noise import LEVEL, draws_for
from cre_nlp.decide.rules import NoiseTest, check_level, noise_test
from cre_nlp.errors import InputError
from cre_nlp.localize.error_map import check_r

#: relative (frequency, shape) std assumed when the test states none: 0.5 % and 3 %
DEFAULT_NOISE = (0.005, 0.03)
def check_noise(noise) -> tuple:
    """``noise`` as two relative std values >= 0 (frequency, shape), or an ``InputError``."""
    used = tuple(noise)
    if len(used) != 2 or not all(isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
                                 and v >= 0 for v in used):
        raise InputError(f"noise must be two relative std values >= 0 (frequency, shape), got {noise!r}")
    return tuple(float(v) for v in used)


#: the selection methods: "auto" resolves to one of the others (``pipeline.stage.resolve_selection``)
SELECTIONS = ("auto", "greedy", "sparse")
#: the norms on the measured DOFs
WEIGHTINGS = ("auto", "guyan", "std")
#: a share rule's test of a stage
FLOOR_TESTS = ("share", "size")

#: the blocks of settings, by name
BLOCKS = {
    "stages": ("r", "max_stages", "eps_tol", "weighting"),
    "selection": ("selection", "max_per_stage", "min_gain", "screen"),
    "correction": ("bounds",),
    "noise test": ("floor_rule", "level", "noise_floor_draws", "seed", "floor_test", "assumed_noise"),
}


def _r(s):
    if s.r is None:
        return
    if not s.r:
        raise InputError("Staged: r needs at least one value")
    for v in s.r:
        check_r(v)


def _bounds(s):
    lo, hi = s.bounds
    if not (0 <= lo < 1 < hi):
        raise InputError(f"Staged: factor bounds must satisfy 0 <= low < 1 < high (0: a member that may vanish), "
                         f"got {s.bounds}")


def _counts(s):
    if s.max_stages < 1 or s.max_per_stage < 1:
        raise InputError("Staged: max_stages and max_per_stage must be >= 1")


def _choice(name, choices, text):
    def check(s):
        value = getattr(s, name)
        if value not in choices:
            raise InputError(f"Staged: {name} must be {text}, got {value!r}")
    return check


def _noise_test(s):
    check_level(s.level, "Staged: level")
    s.noise_test.check_draws(s.noise_floor_draws)


#: every constraint, declared once: (the settings it reads, its check raising ``InputError``)
CONSTRAINTS = (
    (("r",), _r),
    (("bounds",), _bounds),
    (("max_stages", "max_per_stage"), _counts),
    (("selection",), _choice("selection", SELECTIONS, f"one of {', '.join(SELECTIONS)}")),
    (("floor_test",), _choice("floor_test", FLOOR_TESTS, "'share' or 'size'")),
    (("floor_rule",), lambda s: noise_test(s.floor_rule, s.level)),
    (("level", "noise_floor_draws"), _noise_test),
    (("weighting",), _choice("weighting", WEIGHTINGS, "'auto', 'guyan' or 'std'")),
)


@dataclass(frozen=True)
class Staged:
    """Settings of the staged strategy, in the blocks ``BLOCKS`` (see the module's text);
    each is checked once, by ``CONSTRAINTS``, when the settings are made."""

    r: tuple | float | None = None
    max_stages: int = 6
    max_per_stage: int = 1
    min_gain: float = 0.05
    eps_tol: float | None = None
    bounds: tuple = (0.05, 10.0)
    screen: int = 80
    noise_floor_draws: int = draws_for(LEVEL / 2)
    seed: int | None = None
    weighting: str = "auto"
    assumed_noise: tuple | None = None
    floor_rule: str = "level"
    level: float = LEVEL
    floor_test: str = "share"
    selection: str = "auto"

    def __post_init__(self):
        if self.r is not None:
            object.__setattr__(self, "r", (self.r,) if isinstance(self.r, (int, float)) else tuple(self.r))
        for _, check in CONSTRAINTS:
            check(self)

    @property
    def noise_test(self) -> NoiseTest:
        """The noise test of ``floor_rule`` at ``level`` (``decide.rules.noise_test``)."""
        return noise_test(self.floor_rule, self.level)

    def resolved(self, test: TestData) -> Staged:
        """These settings with r = None replaced by the default for ``test``."""
        if self.r is not None:
            return self
        uses_std = self.weighting == "std" or (self.weighting == "auto" and test.shape_std is not None)
        return dataclasses.replace(self, r=(0.5,) if uses_std else (0.1,))

    def r_at(self, stage: int) -> float:
        """The confidence r of stage ``stage`` (0-based; the last value repeats)."""
        if self.r is None:
            raise InputError("Staged.r is unresolved; call resolved(test) first")
        return self.r[min(stage, len(self.r) - 1)]
