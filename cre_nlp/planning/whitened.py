"""The modal data's whitened residual at a sensor set: its directions, its degrees of freedom.

The std is stated as a test states it (``data.simulate.simulate_test``): the
frequency std ``freq`` x f, and for the shapes either ``"channel"`` (additive,
one std per mode: ``shape`` x the mode's largest |value| at the sensors) or
``"multiplicative"`` (``shape`` x |value| per channel, floored as the noise test
floors it, ``decide.likelihood.FLOOR``).  Each mode's shape enters with its
scale fitted (the noise test fits the model's shape to the measured one by
weighted least squares), so a change along the mode's own shape is no change:
its direction is projected out.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cre_nlp.decide.likelihood import FLOOR
from cre_nlp.errors import InputError

#: the shapes' noise models, as ``simulate_test`` names them
NOISE_MODELS = ("channel", "multiplicative")


@dataclass(frozen=True)
class Noise:
    """Relative std as a test would state it: ``freq`` (of f), ``shape`` (see the module), ``model``."""

    freq: float
    shape: float
    model: str = "channel"

    def __post_init__(self):
        for name in ("freq", "shape"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InputError(f"plan: the {name} std must be a relative std > 0 (e.g. "
                                 f"{0.005 if name == 'freq' else 0.03}), got {v!r}")
        if self.model not in NOISE_MODELS:
            raise InputError(f"plan: the noise model must be one of {', '.join(NOISE_MODELS)}, got {self.model!r}")

    def shape_std(self, y: np.ndarray) -> np.ndarray:
        """The stated std of the sensor shapes ``y`` (n_s, n_modes)."""
        return self.shape_std_batch(y[None])[0]

    def shape_std_batch(self, y: np.ndarray) -> np.ndarray:
        """The stated std of the sensor shapes ``y`` (..., n_s, n_modes)."""
        peak = np.abs(y).max(axis=-2, keepdims=True)
        if self.model == "channel":
            return self.shape * peak * np.ones_like(y)
        return self.shape * np.maximum(np.abs(y), FLOOR * peak)


def dof(n_modes: int, n_sensors: int) -> int:
    """Degrees of freedom of the whitened residual: the frequencies and n_s - 1 per shape."""
    return n_modes + n_modes * max(n_sensors - 1, 0)


def directions(sens, S, noise: Noise) -> np.ndarray:
    """The whitened directions (rows: residual, columns: hypotheses) of the data's change per
    unit p_j at the sensors ``S`` (indices into ``sens.pool``), each mode's own shape projected out."""
    S = np.asarray(S, dtype=np.int64)
    f = sens.freq
    rows = [sens.dfreq / (noise.freq * f)[:, None]]
    for i in range(len(f)):
        m = sens.phi[S, i]
        w = 1.0 / noise.shape_std(m[:, None])[:, 0]
        W = w[:, None] * sens.dphi[i][S]
        u = w * m
        nu = np.linalg.norm(u)
        if nu > 0:
            u = u / nu
            W = W - np.outer(u, u @ W)
        rows.append(W)
    return np.vstack(rows)
