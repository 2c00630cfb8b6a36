"""The plan's results: per sensor set its assessment, per hypothesis its detectable change."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cre_nlp.hypotheses.kinds import kind_of
from cre_nlp.planning.detect import change_of, relative

#: blind spots and twins listed in the summary
LISTED = 8
#: two target modes closer than this (relative) in frequency are taken as repeated
REPEATED = 1e-3


@dataclass(frozen=True)
class HypothesisRow:
    """One hypothesis at one sensor set: ``where`` (``Kind.describe``), ``p`` and ``p_down`` (its
    parameter at the detectable change and, for a factor, decrease; None: not detectable),
    ``p_linear`` (the first-order estimate), ``unit``."""

    label: str
    where: dict
    unit: str
    p: float | None
    p_down: float | None
    p_linear: float
    detectable_change: float | None
    detectable_decrease: float | None
    relative: float

    @staticmethod
    def label_of(par) -> str:
        k = kind_of(par)
        return k.label(k.describe(par))

    @classmethod
    def of(cls, par, p, p_down, p_lin):
        k = kind_of(par)
        unit = k.unit(par)
        return cls(label=cls.label_of(par), where=dict(k.describe(par)), unit="relative" if k.is_factor else unit,
                   p=p, p_down=p_down, p_linear=float(p_lin), detectable_change=change_of(par, p),
                   detectable_decrease=None if p_down is None else -float(p_down),
                   relative=min(relative(par, p), relative(par, p_down)))

    def words(self) -> str:
        if self.detectable_change is None:
            return f"{self.label}: not detectable"
        if self.unit == "relative":
            down = (f", a decrease to {1 - self.detectable_decrease:.3g}" if self.detectable_decrease is not None
                    else ", no decrease")
            return f"{self.label}: a factor of {1 + self.detectable_change:.3g}{down}"
        if self.where.get("kind") in ("support_spring", "hinge_spring"):
            return f"{self.label}: softened to {self.detectable_change:.3g} {self.unit} or below"
        return f"{self.label}: {self.detectable_change:.3g} {self.unit}"

    def to_dict(self) -> dict:
        out = dict(self.where)
        out["detectable_change"] = self.detectable_change
        out["unit"] = self.unit
        if self.unit == "relative":
            out["detectable_decrease"] = self.detectable_decrease
        out["relative"] = None if not math.isfinite(self.relative) else self.relative
        out["label"] = self.label
        return out


@dataclass(frozen=True)
class Assessment:
    """A sensor set assessed: its thresholds (the noise test's, at the level), the
    noncentrality detected at the power, every hypothesis' row, the auto-MAC of the target
    modes, their observability, the groups of modes alike (with the extra sensor that best
    separates them), the twins."""

    label: str
    sensors: tuple
    dof: int
    chi2_threshold: float
    lr_threshold: float
    noncentrality: float
    hypotheses: tuple
    mac: np.ndarray
    observability: np.ndarray
    groups: tuple
    twins: tuple
    norms: np.ndarray

    def worst(self, named) -> float:
        """The largest ``relative`` detectable change over the hypothesis columns ``named``."""
        return max(self.hypotheses[c].relative for c in named)

    def blind_spots(self, n=LISTED) -> list:
        return sorted(self.hypotheses, key=lambda r: -r.relative)[:n]

    def summary_lines(self, freq) -> list:
        L = [f"{self.label} sensors ({len(self.sensors)}): "
             + ", ".join(f"{n} {d}" for n, d in self.sensors[:24]) + (" ..." if len(self.sensors) > 24 else ""),
             (f"  noise test: chi2 threshold {self.chi2_threshold:.4g} ({self.dof} degrees of freedom), likelihood-"
              f"ratio threshold {self.lr_threshold:.3g}; detected at noncentrality {self.noncentrality:.3g}"),
             "  observability (largest amplitude at the sensors / the mode's largest translation): "
             + ", ".join(f"mode {i + 1} {v:.2f}" for i, v in enumerate(self.observability))]
        off = self.mac - np.diag(np.diag(self.mac))
        L.append(f"  auto-MAC at the sensors: largest off-diagonal {off.max() if off.size > 1 else 0:.3f}")
        for g, sep, m in self.groups:
            names = ", ".join(f"mode {i + 1} ({freq[i]:.4g} Hz)" for i in g)
            fix = (f"a sensor at node {sep[0]} {sep[1]} lowers their MAC to {m:.2f}" if sep is not None
                   else "no single candidate sensor separates them")
            L.append(f"  cannot be told apart: {names}; {fix}; diagnose refuses a test of them at these sensors")
        det = [r for r in self.hypotheses if r.detectable_change is not None]
        L.append(f"  detectable: {len(det)} of {len(self.hypotheses)} hypotheses; per kind, the median "
                 f"detectable change (best, worst):")
        for kd in dict.fromkeys(r.where.get("kind") for r in self.hypotheses):
            rs = sorted((r for r in det if r.where.get("kind") == kd), key=lambda r: r.relative)
            n_all = sum(r.where.get("kind") == kd for r in self.hypotheses)
            if not rs:
                L.append(f"    {kd}: none of {n_all} detectable")
                continue
            med = rs[len(rs) // 2]
            val = (f"{med.relative:.3g} (the smaller of up and down)" if med.unit == "relative"
                   else f"{med.detectable_change:.3g} {med.unit}")
            L.append(f"    {kd} ({len(rs)} of {n_all} detectable): {val} "
                     f"(best {rs[0].label}, worst {rs[-1].label})")
        L.append("  blind spots (hardest first):")
        L += [f"    {r.words()}" for r in self.blind_spots()]
        best = sorted(self.hypotheses, key=lambda r: r.relative)[:4]
        L.append("  easiest: " + "; ".join(r.words() for r in best))
        if self.twins:
            L.append(f"  twins (|cos| > 0.99, the data cannot tell them apart): {len(self.twins)} pairs, e.g. "
                     + "; ".join(f"{a} ~ {b} ({c:.4f})" for a, b, c in self.twins[:4]))
        return L

    def to_dict(self) -> dict:
        return {"sensors": [list(s) for s in self.sensors], "degrees_of_freedom": self.dof,
                "chi2_threshold": self.chi2_threshold, "lr_threshold": self.lr_threshold,
                "noncentrality": self.noncentrality, "observability": self.observability.tolist(),
                "auto_mac": self.mac.tolist(),
                "groups": [{"modes": [i + 1 for i in g], "separator": None if s is None else list(s), "mac": m}
                           for g, s, m in self.groups],
                "twins": [{"a": a, "b": b, "cos": c} for a, b, c in self.twins],
                "hypotheses": [r.to_dict() for r in self.hypotheses]}


@dataclass(frozen=True)
class Plan:
    """What a test of ``n_modes`` modes at the stated ``noise`` can detect (``plan.plan``):
    ``planned`` (the user's sensors, or None), ``proposed`` (the placed set, or None), ``named``
    (the hypothesis columns the placement served)."""

    model_name: str
    n_modes: int
    freq: np.ndarray
    noise: object
    level: float
    power: float
    kinds: tuple
    planned: Assessment | None
    proposed: Assessment | None
    named: tuple
    seconds: float
    seconds_sensitivities: float
    gain_bound: float | None = None  # first order: the planned set's worst over that of every candidate at once

    @property
    def repeated(self) -> list:
        """Pairs of target modes (1-based) within ``REPEATED`` of each other in frequency: their
        sensitivities (a simple eigenvalue's) are not defined, their numbers not to be trusted."""
        f = self.freq
        return [(i + 1, j + 1) for i in range(len(f)) for j in range(i + 1, len(f))
                if abs(f[j] - f[i]) <= REPEATED * max(abs(f[i]), 1e-300)]

    @property
    def gain(self) -> float | None:
        """The worst detectable change over the named hypotheses, planned over proposed."""
        if self.planned is None or self.proposed is None:
            return None
        cols = self.compared
        if not cols:
            return None
        return self.planned.worst(cols) / self.proposed.worst(cols)

    @property
    def compared(self) -> tuple:
        """The named hypotheses the gain compares: those detectable at both sets (``only``: at one)."""
        if self.planned is None or self.proposed is None:
            return ()
        return tuple(c for c in self.named if math.isfinite(self.planned.hypotheses[c].relative)
                     and math.isfinite(self.proposed.hypotheses[c].relative))

    @property
    def only(self) -> tuple:
        """(named hypotheses detectable at the planned set only, at the proposed set only)."""
        if self.planned is None or self.proposed is None:
            return (), ()
        fin = [(math.isfinite(self.planned.hypotheses[c].relative), math.isfinite(self.proposed.hypotheses[c].relative))
               for c in self.named]
        return (tuple(c for c, (a, b) in zip(self.named, fin) if a and not b),
                tuple(c for c, (a, b) in zip(self.named, fin) if b and not a))

    def summary(self) -> str:
        nz = self.noise
        L = [f"Test plan for {self.model_name}: {self.n_modes} target modes ("
             + ", ".join(f"{f:.4g}" for f in self.freq) + " Hz)",
             (f"noise as the test will state it: frequencies {100 * nz.freq:.3g} %, shapes {100 * nz.shape:.3g} % "
              f"({nz.model}); noise test at level {self.level:g}; a change is detectable when its noise test "
              f"rejects the model with probability {self.power:g}")]
        if self.repeated:
            L.append("warning: repeated target modes " + ", ".join(f"{i} and {j}" for i, j in self.repeated)
                     + ": their sensitivities are not defined (a symmetric structure?); what depends on them is "
                       "not to be trusted, and a test may pair them either way")
        for a in (self.planned, self.proposed):
            if a is not None:
                L += a.summary_lines(self.freq)
        if self.gain is not None:
            mine, theirs = self.only
            L.append(f"worst detectable change over {len(self.compared)} hypotheses (detectable at both sets; "
                     f"{len(mine)} at the planned set only, {len(theirs)} at the proposed set only): planned {self.planned.worst(self.compared):.3g}, proposed "
                     f"{self.proposed.worst(self.compared):.3g} "
                     f"({self.gain:.3g} x smaller); relative scale: a factor's change, a mass over the "
                     f"structure's, a spring's DOF stiffness over the spring's")
            L.append(f"  every candidate DOF at once would make it {self.gain_bound:.3g} x smaller (first order): "
                     f"the most any set of these candidates can gain")
        L.append(f"({self.seconds:.2f} s)")
        return "\n".join(L)

    def to_dict(self) -> dict:
        return {"model": self.model_name, "n_modes": self.n_modes, "frequencies_hz": self.freq.tolist(),
                "noise": {"frequency": self.noise.freq, "shape": self.noise.shape, "model": self.noise.model},
                "level": self.level, "power": self.power, "kinds": list(self.kinds),
                "repeated_modes": [list(p) for p in self.repeated],
                "planned": None if self.planned is None else self.planned.to_dict(),
                "proposed": None if self.proposed is None else self.proposed.to_dict(),
                "named": [self._any().hypotheses[c].label for c in self.named] if self._any() else [],
                "gain": self.gain, "gain_bound": self.gain_bound,
                "detectable_only_planned": len(self.only[0]), "detectable_only_proposed": len(self.only[1]), "seconds": self.seconds}

    def _any(self):
        return self.planned or self.proposed
