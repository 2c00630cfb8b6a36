"""The noise tests: one object per rule, with the interface every caller uses.

A finding must beat what the stated measurement noise alone produces on the
(exact) model, measured on null draws (``data.draws.null_draws``) and
summed up in a ``NoiseFloor``.  How the draws decide is the rule, parsed from
the user's settings in one place (``noise_test``):

* ``ShareRule("max")`` (``update``'s default): a candidate must remove more
  of the CRE than the best candidate removes from the largest of the N noise
  draws (``noise.upper``); ``ShareRule("z99")``: more than their mean + 2.33
  std, never below the largest;
* ``LevelRule(level)`` (``diagnose``'s): two exact Monte Carlo tests at half
  the stated level each (Bonferroni) -- the model's chi2 in the stated std
  (is the model adequate?) and its best candidates' likelihood ratio (is
  there a finding? ``decide.likelihood``) -- drawn sequentially until decided
  (``draws.sequential_draws``); a stage's candidate then passes the
  likelihood-ratio test (``decide.gate``) instead of a share of the CRE.

Callers ask the test what the rule means (``tests_data``, ``level``,
``alpha``, ``need``, ``threshold``, ``within``, the texts), never which rule
it is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cre_nlp.decide.draws import sequential_draws
from cre_nlp.decide.noise import (
    LEVEL,
    REACH,
    draws_for,
    sequential_p,
    sequential_threshold,
    upper,
)
from cre_nlp.errors import InputError
from cre_nlp.parallel import map_draws

#: the rules a ``Staged(floor_rule=...)`` may name
RULES = ("max", "z99", "level")


def check_level(level: object, what: str = "level") -> float:
    """``level`` as a probability between 0 and 0.5, or an ``InputError`` naming ``what``."""
    if not (isinstance(level, (int, float)) and not isinstance(level, bool) and math.isfinite(level)
            and 0 < level < 0.5):
        raise InputError(f"{what}: a probability between 0 and 0.5 (e.g. 0.01), got {level!r}")
    return float(level)


def level_settings(level: float) -> dict:
    """The ``Staged`` settings of the noise test at ``level`` (rule "level", with the fewest
    draws that can reject at ``level`` / 2, ``noise.draws_for``)."""
    return {"floor_rule": "level", "level": level, "noise_floor_draws": draws_for(level / 2)}


class NoiseTest:
    """The interface of a noise test (a rule); ``ShareRule`` and ``LevelRule`` implement it."""

    rule: str = ""
    #: the test's stated level (the chance that an exact model is judged anything but adequate), or None
    level: float | None = None
    #: whether the test's own statistics (the model's chi2, its best candidates' likelihood
    #: ratio) are tested against those of the draws
    tests_data: bool = False
    #: the ``noise.upper`` rule of the thresholds of eps^q and of the share removed
    upper_rule: str = "z99"

    @property
    def alpha(self) -> float | None:
        """The level of each of the rule's Monte Carlo tests, or None."""
        return None

    def check_draws(self, n: int, what: str = "Staged") -> None:
        """An ``InputError`` if ``n`` draws (> 0) are too few for the test."""

    def draw(self, one, draws, n, data=None, meanwhile=None) -> list:
        """``one`` of the ``draws`` (``n`` planned): all of them (``parallel.map_draws``)."""
        return map_draws(one, draws, meanwhile=meanwhile)

    def need(self, floor: NoiseFloor, eps: float, min_gain: float) -> float:
        """The share of a stage's CRE (at eps^q = ``eps``) a candidate must remove.

        Within the noise (``eps`` at most ``floor.eps_threshold``, the eps^q noise alone
        rarely exceeds) a candidate must beat the best candidate on noise alone both as a
        share (``removal``) and as a size (``drop``): a stage whose CRE is below the typical
        noise CRE must not "find" what noise alone gives.  Above it, the share -- unless
        the share is out of reach (``removal`` above ``REACH``: noise alone gives shares
        near 100 % where one parameter absorbs one mode's frequency noise); then the
        size.  Never below ``min_gain``."""
        size = floor.drop / (eps * eps) if eps > 0 and np.isfinite(floor.drop) else floor.removal
        if eps <= floor.eps_threshold:
            return max(min_gain, floor.removal, size)
        if floor.removal > REACH:
            return max(min_gain, size)
        return max(min_gain, floor.removal)

    def stage_need(self, floor: NoiseFloor, eps: float, need: float, min_gain: float, floor_test: str) -> float:
        """The share a stage's candidate must remove at eps^q = ``eps``: ``need`` (the share
        rule's, fixed at the start), or with ``floor_test`` "size" ``need`` at this eps^q."""
        return min(self.need(floor, eps, min_gain), 1.0) if floor_test == "size" else need

    def threshold(self, floor: NoiseFloor, eps_first: float | None, min_gain: float) -> float:
        """The share a candidate of the first stage (eps^q ``eps_first``, None without stages)
        had to remove: what the best candidate removes from noise alone, at least ``min_gain``."""
        return max(min_gain, floor.removal)

    def p_candidate(self, floor: NoiseFloor, statistic: float) -> float:
        """The p-value of a candidate's likelihood ratio against noise alone (nan: not tested)."""
        return float("nan")

    def p_model(self, floor: NoiseFloor) -> float:
        """The p-value of the model's chi2 against noise alone (nan: not tested)."""
        return float("nan")

    def within(self, floor: NoiseFloor, eps: float) -> bool:
        """Whether the model (eps^q = ``eps``) is within the noise."""
        return bool(eps <= floor.eps_threshold)

    def at_text(self) -> str:
        """The level the threshold of eps^q is at, in words."""
        return "its 99 % level"

    def adequate_text(self, floor: NoiseFloor, source: str, eps: float) -> str:
        """Why the model (eps^q = ``eps``) is adequate within the ``source`` noise."""
        return (f"The model is adequate within the {source} noise: eps^q = {eps:.3g}, while noise alone "
                f"gives {floor.eps:.3g} (median; {floor.eps_threshold:.3g} at {self.at_text()})")

    def progress_text(self, floor: NoiseFloor, stated: str, planned: int, data) -> str:
        """The progress line of the draws on the nominal model (``data``: a function giving
        the test's own statistics, or None)."""
        return (f"noise floor ({planned} draws of the {stated} noise on the nominal model): "
                f"eps^q = {floor.eps:.3g}; the best single parameter removes up to {100 * floor.removal:.1f}% "
                f"from noise alone")


class ShareRule(NoiseTest):
    """A candidate must remove more of the CRE than the best candidate removes from noise
    alone: the largest of the draws (rule "max") or their mean + 2.33 std, never below the
    largest (rule "z99"; ``noise.upper``)."""

    def __init__(self, rule: str = "max"):
        self.rule = rule
        self.upper_rule = rule

    def __repr__(self):
        return f"ShareRule({self.rule!r})"

    def __eq__(self, other):
        return isinstance(other, ShareRule) and other.rule == self.rule

    def __hash__(self):
        return hash(("share", self.rule))


class LevelRule(NoiseTest):
    """The Monte Carlo tests at a stated ``level``: the model's chi2 (adequate?) and its best
    candidates' likelihood ratio (a finding?), at ``level`` / 2 each (Bonferroni), so that the
    exact model is judged anything but adequate with probability at most ``level``."""

    rule = "level"
    tests_data = True
    upper_rule = "z99"  # eps^q's threshold, for information: the test is on chi2

    def __init__(self, level: float = LEVEL):
        self.level = float(level)

    def __repr__(self):
        return f"LevelRule({self.level!r})"

    def __eq__(self, other):
        return isinstance(other, LevelRule) and other.level == self.level

    def __hash__(self):
        return hash(("level", self.level))

    @property
    def alpha(self) -> float:
        return 0.5 * self.level

    def check_draws(self, n: int, what: str = "Staged") -> None:
        if 0 < n < draws_for(self.alpha):
            raise InputError(f"{what}: the noise test at level {self.level:g} needs noise_floor_draws >= "
                             f"{draws_for(self.alpha)} (two tests at {self.alpha:g}), got {n}")

    def draw(self, one, draws, n, data=None, meanwhile=None) -> list:
        """Sequentially (``draws.sequential_draws``) when the test's statistics ``data`` are given."""
        if data is None:
            return map_draws(one, draws, meanwhile=meanwhile)
        return sequential_draws(one, draws, n, data, self.alpha, meanwhile)

    def need(self, floor: NoiseFloor, eps: float, min_gain: float) -> float:
        """None of the CRE: the likelihood ratio decides (it must exceed ``floor.lr_threshold``),
        the CRE only ranks the candidates.  A share of the CRE on top (``min_gain``) blocked
        effects whose ratio passed the test (near the detectable change a right candidate may
        remove only a few % of a noisy CRE).  ``min_gain`` remains the bar of rule "max"."""
        return 0.0

    def stage_need(self, floor: NoiseFloor, eps: float, need: float, min_gain: float, floor_test: str) -> float:
        return min(self.need(floor, eps, min_gain), 1.0)

    def threshold(self, floor: NoiseFloor, eps_first: float | None, min_gain: float) -> float:
        if eps_first is None:
            return super().threshold(floor, eps_first, min_gain)
        return self.need(floor, eps_first, min_gain)

    def p_candidate(self, floor: NoiseFloor, statistic: float) -> float:
        return floor.p_lr(statistic) if math.isfinite(statistic) else float("nan")

    def p_model(self, floor: NoiseFloor) -> float:
        return floor.p_model if floor.data else float("nan")

    def within(self, floor: NoiseFloor, eps: float) -> bool:
        if floor.data:
            return not floor.model_rejected
        return super().within(floor, eps)

    def at_text(self) -> str:
        return f"the test's level {self.alpha:.2g}"

    def adequate_text(self, floor: NoiseFloor, source: str, eps: float) -> str:
        if not floor.data:
            return super().adequate_text(floor, source, eps)
        return (f"The model is adequate within the {source} noise at level {self.level:g}: its chi2 in the "
                f"std is {floor.data[0]:.4g} (p = {floor.p_model:.3g}); eps^q = {eps:.3g}, noise alone "
                f"gives {floor.eps:.3g} (median)")

    def progress_text(self, floor: NoiseFloor, stated: str, planned: int, data) -> str:
        chi2, lr = data()
        return (f"noise test at level {self.level:g} ({len(floor.eps_draws)} of at most {planned} "
                f"draws of the {stated} noise on the nominal model): the model's chi2 = {chi2:.4g}, p = "
                f"{floor.p_model:.3g}; the best candidates' likelihood ratio {lr:.4g}, p = {floor.p_lr(lr):.3g}")


#: ``update``'s default noise test: the largest of the draws
MAX_DRAW = ShareRule("max")


def noise_test(rule: str = "max", level: float = LEVEL, what: str = "Staged") -> NoiseTest:
    """The noise test of the settings' ``floor_rule`` (one of ``RULES``) and ``level``; an
    ``InputError`` naming ``what`` for an unknown rule."""
    if rule == "level":
        return LevelRule(level)
    if rule in ("max", "z99"):
        return ShareRule(rule)
    raise InputError(f"{what}: floor_rule must be 'max', 'z99' or 'level', got {rule!r}")


@dataclass(frozen=True)
class NoiseFloor:
    """What the stated measurement noise alone produces on the (exact) model.

    ``eps``: median eps^q over the draws; ``removal``: the share of the CRE
    that the best single candidate removes from pure noise (by the rule's
    ``upper_rule``) -- the threshold a real finding must beat.  ``test``: the
    noise test that reads the draws (``ShareRule``, ``LevelRule``); under a
    test that tests the data's own statistics (``tests_data``: the Monte Carlo
    tests at ``level`` of the model's chi2 and of its best candidates'
    likelihood ratio, ``decide.likelihood``) also ``alpha``, ``p_model``,
    ``model_rejected``, ``chi2_threshold``, ``lr_threshold`` and ``p_lr``.
    """

    eps: float
    eps_draws: tuple
    removal: float
    removal_draws: tuple
    test: NoiseTest = MAX_DRAW
    planned: int = 0  # the draws planned (fewer when a sequential test was decided earlier)
    chi2_draws: tuple = ()  # per draw, chi2 of the model (``tests_data``)
    lr_draws: tuple = ()  # per draw, the largest likelihood ratio of its best candidates (``tests_data``)
    data: tuple | None = None  # (chi2, largest LR) of the test itself (``tests_data``), or None

    @property
    def level(self):
        """The noise test's stated level (the two tests together), or None."""
        return self.test.level

    @property
    def alpha(self):
        """The level of each of the test's two Monte Carlo tests (``LevelRule.alpha``), or None."""
        return self.test.alpha

    @property
    def complete(self):
        """Every planned draw was made (no sequential stop)."""
        return len(self.eps_draws) >= self.planned

    @property
    def eps_threshold(self):
        """eps^q that noise alone exceeds rarely (``noise.upper`` by the test's ``upper_rule``;
        under ``LevelRule`` for information -- its test is on chi2)."""
        return upper(self.eps_draws, self.test.upper_rule)

    @property
    def p_model(self):
        """The p-value of the model's chi2 against the draws (``tests_data``)."""
        return sequential_p(self.data[0], self.chi2_draws, self.complete)

    @property
    def model_rejected(self):
        """The model is not consistent with the data at ``alpha`` (``tests_data``)."""
        return bool(self.data[0] > self.chi2_threshold)

    @property
    def chi2_threshold(self):
        """The chi2 of a model consistent with the data at ``alpha`` is at most this (``tests_data``)."""
        return sequential_threshold(self.chi2_draws, self.alpha, self.complete)

    @property
    def lr_threshold(self):
        """The likelihood ratio a candidate must exceed (``tests_data``)."""
        return sequential_threshold(self.lr_draws, self.alpha, self.complete)

    def p_lr(self, lr):
        """The p-value of a candidate of likelihood ratio ``lr`` against the best candidates'
        on noise alone."""
        return sequential_p(lr, self.lr_draws, self.complete)

    @property
    def drop(self):
        """The size of the error the best single candidate removes from noise alone, in
        eps^q^2: its share ``removal`` of the typical (median) noise CRE ``eps``^2."""
        return self.removal * self.eps * self.eps

    def need(self, eps, min_gain):
        """The share of a stage's CRE (at eps^q = ``eps``) a candidate must remove (``NoiseTest.need``)."""
        return self.test.need(self, eps, min_gain)
