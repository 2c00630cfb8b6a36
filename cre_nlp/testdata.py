"""Measured modal data: frequencies (Hz) and mode shapes at sensor DOFs.

Shapes are arrays ``(n_sensors, n_modes)`` in any scale and sign.  MAC,
frequency errors and the pairing of test modes to FE modes live here too, as
does ``simulate_test`` (the "measured" modes of a simulated real structure,
with the paper's multiplicative noise).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .errors import InputError

#: The paper's noise (Ladeveze et al. 1994, "Examples"): 2% on frequencies,
#: 10% on mode-shape components.  We read it as Gaussian, multiplicative,
#: standard deviations 0.02 and 0.10, independent per frequency / component.
PAPER_NOISE = (0.02, 0.10)
MODERATE_NOISE = (0.005, 0.03)


class PairingWarning(UserWarning):
    """Test modes and FE modes pair ambiguously or out of order."""


@dataclass(frozen=True)
class TestData:
    """Measured modes: ``sensors`` list of (node, dof); ``freq`` (n_modes,) Hz;
    ``shapes`` (n_sensors, n_modes); optional ``freq_std`` (Hz) and
    ``shape_std`` (same shape as ``shapes``, same units)."""

    __test__ = False  # not a pytest class

    sensors: tuple
    freq: np.ndarray
    shapes: np.ndarray
    freq_std: np.ndarray | None = None
    shape_std: np.ndarray | None = None
    source: str = "test data"

    def __post_init__(self):
        src = self.source
        freq = np.asarray(self.freq, float).reshape(-1)
        shapes = np.asarray(self.shapes, float)
        if shapes.ndim == 1:
            shapes = shapes[:, None]
        object.__setattr__(self, "freq", freq)
        object.__setattr__(self, "shapes", shapes)
        object.__setattr__(self, "sensors", tuple(tuple(s) for s in self.sensors))
        if len(freq) == 0:
            raise InputError(f"{src}: no modes given")
        if len(self.sensors) == 0:
            raise InputError(f"{src}: no sensors given")
        for k, s in enumerate(self.sensors):
            if len(s) != 2 or not isinstance(s[1], str):
                raise InputError(f"{src}: sensor {k + 1}: must be a (node, dof name) pair, got {s!r}")
        if shapes.shape != (len(self.sensors), len(freq)):
            raise InputError(f"{src}: shapes have shape {shapes.shape}, expected (n_sensors, n_modes) = "
                             f"({len(self.sensors)}, {len(freq)})")
        for i, f in enumerate(freq):
            if not math.isfinite(f):
                raise InputError(f"{src}: mode {i + 1}: frequency is {f} (NaN or inf)")
            if f <= 0:
                raise InputError(f"{src}: mode {i + 1}: frequency must be > 0 Hz, got {f}")
        bad = ~np.isfinite(shapes)
        if bad.any():
            s, m = np.argwhere(bad)[0]
            raise InputError(f"{src}: mode {m + 1}, sensor {s + 1}: shape component is NaN or inf")
        for i in range(len(freq)):
            if not np.any(shapes[:, i]):
                raise InputError(f"{src}: mode {i + 1}: shape is all zeros")
        if self.freq_std is not None:
            fs = np.asarray(self.freq_std, float).reshape(-1)
            if fs.shape != freq.shape or not np.all(np.isfinite(fs)) or np.any(fs < 0):
                raise InputError(f"{src}: frequency_std must be one finite value >= 0 per mode")
            object.__setattr__(self, "freq_std", fs)
        if self.shape_std is not None:
            ss = np.asarray(self.shape_std, float)
            if ss.ndim == 1:
                ss = ss[:, None]
            if ss.shape != shapes.shape or not np.all(np.isfinite(ss)) or np.any(ss < 0):
                raise InputError(f"{src}: shape_std must be finite, >= 0 and shaped like the shapes")
            object.__setattr__(self, "shape_std", ss)

    @property
    def n_modes(self):
        return len(self.freq)

    @property
    def lam(self):
        """Measured eigenvalues (2 pi f)^2, (rad/s)^2."""
        return (2 * math.pi * self.freq) ** 2

    def subset(self, modes):
        modes = list(modes)
        return TestData(self.sensors, self.freq[modes], self.shapes[:, modes],
                        None if self.freq_std is None else self.freq_std[modes],
                        None if self.shape_std is None else self.shape_std[:, modes], self.source)


def mac(a, b):
    """Modal assurance criterion matrix between columns of a and b."""
    a = np.asarray(a, float).reshape(np.shape(a)[0], -1)
    b = np.asarray(b, float).reshape(np.shape(b)[0], -1)
    num = np.abs(a.T @ b) ** 2
    den = np.outer(np.einsum("ij,ij->j", a, a), np.einsum("ij,ij->j", b, b))
    return num / den


@dataclass(frozen=True)
class Pairing:
    """Test mode i pairs with FE mode ``fe[i]``; ``mac`` the paired MAC values."""

    fe: np.ndarray
    mac: np.ndarray
    mac_matrix: np.ndarray
    messages: tuple

    @property
    def swapped(self):
        return bool(np.any(self.fe != np.sort(self.fe)))


def pair_modes(test_shapes, fe_shapes, ambiguous_gap=0.1, low_mac=0.5, warn=True):
    """Pair test modes to FE modes by maximum total MAC (Hungarian assignment).

    Warns (``PairingWarning``) when a pair's MAC is below ``low_mac``, when
    the best and second-best FE candidate of a test mode differ by less than
    ``ambiguous_gap``, or when the pairing is out of order (swapped modes).
    """
    m = mac(test_shapes, fe_shapes)
    rows, cols = linear_sum_assignment(-m)
    fe = np.empty(m.shape[0], dtype=int)
    fe[rows] = cols
    paired = m[np.arange(m.shape[0]), fe]
    msgs = []
    for i in range(m.shape[0]):
        others = np.delete(m[i], fe[i])
        if paired[i] < low_mac:
            msgs.append(f"test mode {i + 1} pairs with FE mode {fe[i] + 1} at a low MAC of {paired[i]:.2f}")
        elif others.size and paired[i] - others.max() < ambiguous_gap:
            j = int(np.argsort(-m[i])[1] if np.argmax(m[i]) == fe[i] else np.argmax(m[i]))
            msgs.append(f"test mode {i + 1}: pairing is ambiguous (MAC {paired[i]:.2f} with FE mode "
                        f"{fe[i] + 1}, {m[i, j]:.2f} with FE mode {j + 1})")
    if np.any(fe != np.arange(len(fe))) and np.any(fe != np.sort(fe)):
        swaps = [f"test {i + 1} <-> FE {fe[i] + 1}" for i in range(len(fe)) if fe[i] != i]
        msgs.append("test and FE modes are out of order: " + ", ".join(swaps))
    if warn:
        for s in msgs:
            warnings.warn(s, PairingWarning, stacklevel=2)
    return Pairing(fe=fe, mac=paired, mac_matrix=m, messages=tuple(msgs))


def simulate_test(model, sensors, n_modes, noise=(0.0, 0.0), seed=0, p=None, mode_list=None):
    """"Measured" modes of a simulated real structure.

    ``model``: a ``Frame2D`` (the real structure) or a ``ParametricModel``
    (then ``p`` selects the real parameter values).  ``noise`` = (frequency,
    shape) relative standard deviations, Gaussian and multiplicative as in
    the paper's examples; ``seed`` makes it reproducible.  The stated noise
    is recorded as ``freq_std`` / ``shape_std``.
    """
    pm = model.parametric() if hasattr(model, "parametric") else model
    idx = pm.sensor_index(sensors, source="simulate_test")
    n_need = n_modes if mode_list is None else max(mode_list) + 1
    modes = pm.modes(n_need, p=p)
    sel = list(range(n_modes)) if mode_list is None else list(mode_list)
    freq = modes.freq[sel].copy()
    shapes = modes.phi[np.ix_(idx, sel)].copy()
    rng = np.random.default_rng(seed)
    sf, ss = noise
    freq_std = shape_std = None
    if sf > 0:
        freq = freq * (1 + sf * rng.standard_normal(freq.shape))
        freq_std = sf * np.abs(freq)
    if ss > 0:
        shapes = shapes * (1 + ss * rng.standard_normal(shapes.shape))
        shape_std = ss * np.abs(shapes)
    return TestData(tuple(tuple(s) for s in sensors), freq, shapes, freq_std, shape_std, source="simulated test")
