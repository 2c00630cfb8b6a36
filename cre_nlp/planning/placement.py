"""Sensor placement: the N candidate DOFs that shrink the worst detectable change.

A hypothesis' detectable change scales with 1 / |d_j(S)|, its whitened
direction's norm at the sensor set S; its change at one set (``relative`` of
``detect``) calibrates that scale, c_j = relative_j |d_j|, so that the worst
detectable change of a set is max_j c_j / |d_j(S)|.  |d_j(S)|^2 adds up over
the sensors once each mode's scale is profiled (A - B^2 / C per mode, with A, B,
C sums over the sensors), so a candidate's effect is a vectorized update.

The search is greedy forward (from none, and from the user's set where it lies
among the candidates), then exchange passes (one sensor out, one in, the best
swap first), under the condition that the target modes stay distinguishable
(largest off-diagonal auto-MAC at most ``sight.MAC_ALIKE``; a set that breaks it
is only ever replaced by one that breaks it less).  The std during the search is
that of the candidates' peak; the chosen set is then assessed at its own.
"""
from __future__ import annotations

import numpy as np

from cre_nlp.planning.sight import MAC_ALIKE, mac_matrix, max_offdiagonal

#: exchange passes at most
PASSES = 6


class Placement:
    """The incremental |d_j(S)|^2 of the hypotheses ``hyps`` (columns of ``sens``) with weights
    ``1 / c_j^2`` (``scale``)."""

    def __init__(self, sens, noise, hyps, scale):
        phi = sens.phi  # (n_pool, n_t)
        w = 1.0 / noise.shape_std(phi)  # the candidates' peak (channel) or per channel
        dphi = np.moveaxis(sens.dphi[:, :, hyps], 0, 1)  # (n_pool, n_t, n_h)
        w2 = (w * w)[:, :, None]
        self.a = w2 * dphi ** 2
        self.b = w2 * phi[:, :, None] * dphi
        self.c = (w * w * phi * phi)  # (n_pool, n_t)
        self.F = np.sum((sens.dfreq[:, hyps] / (noise.freq * sens.freq)[:, None]) ** 2, axis=0)
        self.wt = 1.0 / np.asarray(scale, float) ** 2
        self.phi = phi

    def sums(self, S):
        S = list(S)
        return self.a[S].sum(axis=0), self.b[S].sum(axis=0), self.c[S].sum(axis=0)

    def _score(self, A, B, C):
        """(n_cand,) or scalar: min_j weighted |d_j|^2 plus a tie-break on the mean."""
        Cs = np.where(C > 0, C, np.inf)
        s = (self.F + np.sum(A - B * B / Cs[..., None], axis=-2)) * self.wt
        return np.min(s, axis=-1) + 1e-9 * np.mean(s, axis=-1)

    def score(self, S):
        return float(self._score(*self.sums(S))) if len(S) else float(np.min(self.F * self.wt))

    def worst(self, S):
        """The worst weighted detectable change of the set: max_j c_j / |d_j(S)| (first order)."""
        A, B, C = self.sums(S)
        Cs = np.where(C > 0, C, np.inf)
        s = (self.F + np.sum(A - B * B / Cs[:, None], axis=0)) * self.wt
        return float(1.0 / np.sqrt(max(np.min(s), 1e-300)))

    def mac(self, S):
        return max_offdiagonal(mac_matrix(self.phi[list(S)])) if len(S) > 1 else 1.0

    def forward(self, n, start=()):
        S = list(start)[:n]
        while len(S) < n:
            A, B, C = self.sums(S) if S else (0.0 * self.a[0], 0.0 * self.b[0], 0.0 * self.c[0])
            sc = self._score(A + self.a, B + self.b, C + self.c)
            sc[S] = -np.inf
            S.append(int(np.argmax(sc)))
        return S

    def _key(self, S):
        m = self.mac(S)
        return (1, self.score(S)) if m <= MAC_ALIKE else (0, -m)

    def exchange(self, S):
        """Best-swap exchange passes from ``S`` (see the module)."""
        S = list(S)
        key = self._key(S)
        for _ in range(PASSES):
            best = None
            for pos in range(len(S)):
                rest = S[:pos] + S[pos + 1:]
                A, B, C = self.sums(rest) if rest else (0.0 * self.a[0], 0.0 * self.b[0], 0.0 * self.c[0])
                sc = self._score(A + self.a, B + self.b, C + self.c)
                sc[S] = -np.inf
                for c in np.argsort(sc)[::-1][:8]:  # the best few swaps by score, then the MAC check
                    T = rest[:pos] + [int(c)] + rest[pos:]
                    m = self.mac(T)
                    k = (1, float(sc[c])) if m <= MAC_ALIKE else (0, -m)
                    if k > key and (best is None or k > best[0]):
                        best = (k, T)
                        break
            if best is None:
                break
            key, S = best
        return S


#: the search serves the hardest this many hypotheses (by their first-order change at the set
#: it starts from, or with every candidate); the others are far from the worst
HARDEST = 256


def place(sens, noise, hyps, scale, n, start=None):
    """The chosen set (pool indices) of ``n`` sensors for the hypotheses ``hyps`` (the ``HARDEST``
    of them: the worst detectable change is theirs)."""
    hyps, scale = np.asarray(hyps), np.asarray(scale, float)
    if len(hyps) > HARDEST:
        full = Placement(sens, noise, hyps, scale)
        ref = list(start) if start is not None else list(range(sens.phi.shape[0]))
        A, B, C = full.sums(ref)
        s = (full.F + np.sum(A - B * B / np.where(C > 0, C, np.inf)[:, None], axis=0)) * full.wt
        keep = np.argsort(s)[:HARDEST]
        hyps, scale = hyps[keep], scale[keep]
    pl = Placement(sens, noise, hyps, scale)
    tries = [pl.exchange(pl.forward(n))]
    if start is not None and len(start) == n:
        tries.append(pl.exchange(list(start)))
    return max(tries, key=pl._key)
