"""What a sensor set sees of the target modes: observability, auto-MAC, modes it cannot tell apart.

Pairing test modes with model modes rests on their shapes at the sensors: two
target modes whose sensor shapes have a MAC above ``MAC_ALIKE`` look alike, and
a test of them may pair wrongly (the frequencies then decide, or nothing).
``groups`` names such modes; ``separator`` the one extra candidate sensor that
best tells a group apart.
"""
from __future__ import annotations

import numpy as np

#: two target modes whose MAC at the sensors is above this cannot be told apart by their shapes
MAC_ALIKE = 0.9


def mac_matrix(Y: np.ndarray) -> np.ndarray:
    """The MAC of the columns of ``Y`` (sensor shapes, n_s x n_modes) with each other."""
    G = Y.T @ Y
    d = np.sqrt(np.maximum(np.diag(G), 1e-300))
    return (G / np.outer(d, d)) ** 2


def max_offdiagonal(mac: np.ndarray) -> float:
    """The largest MAC between two different modes (0 for one mode)."""
    if mac.shape[0] < 2:
        return 0.0
    return float(np.max(mac - np.eye(mac.shape[0]) * np.diag(mac)))


def groups(mac: np.ndarray, alike: float = MAC_ALIKE) -> list:
    """The groups (lists of 0-based modes, two or more) linked by a MAC above ``alike``."""
    n = mac.shape[0]
    seen, out = set(), []
    for i in range(n):
        if i in seen:
            continue
        todo, grp = [i], set()
        while todo:
            a = todo.pop()
            if a in grp:
                continue
            grp.add(a)
            todo.extend(b for b in range(n) if b != a and mac[a, b] > alike and b not in grp)
        seen |= grp
        if len(grp) > 1:
            out.append(sorted(grp))
    return out


def observability(phi_sensors: np.ndarray, phi_translations: np.ndarray) -> np.ndarray:
    """Per mode, its largest |value| at the sensors over its largest translation anywhere
    (1: the sensors see the mode's peak, 0: they do not see it)."""
    top = np.abs(phi_translations).max(axis=0)
    return np.abs(phi_sensors).max(axis=0) / np.where(top > 0, top, 1.0)


def separator(phi_pool: np.ndarray, S, group) -> tuple:
    """(pool index, the group's largest MAC with it) of the one extra pool DOF that lowers the
    largest MAC within ``group`` most; (None, current) when no DOF lowers it."""
    S = list(S)
    cur = max_offdiagonal(mac_matrix(phi_pool[np.ix_(S, group)]))
    best, best_mac = None, cur
    for c in range(phi_pool.shape[0]):
        if c in S:
            continue
        m = max_offdiagonal(mac_matrix(phi_pool[np.ix_(S + [c], group)]))
        if m < best_mac - 1e-12:
            best, best_mac = c, m
    return best, best_mac
