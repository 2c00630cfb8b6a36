"""The affine parametric model every formulation works on.

    K(p) = K0 + sum_j p_j dK_j,     M(p) = M0 + sum_j p_j dM_j

with p_j the relative change of parameter j (its factor is 1 + p_j).  The
contributions come either from our own frame elements (``Frame2D.parametric``)
or from any FE code as named sparse substructure matrices
(``ParametricModel.from_matrices``).  Error maps are computed per *zone*: a
zone is an element or a substructure, with its own stiffness matrix K_s.

Everything is stored as COO triplets with a parameter (or zone) index, so that
quadratic forms for all parameters at once are one ``np.bincount``.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np
import scipy.sparse as sp

from cre_nlp.errors import InputError
from cre_nlp.hypotheses.kinds import kind_of
from cre_nlp.model import tying
from cre_nlp.model.modes import Modes, factor_stiffness, lowest_modes, singular_error


def coo_from_blocks(dofs, blocks, n):
    """Assemble stacked element blocks (n_el, k, k) with dof indices (-1 = fixed)."""
    rows, cols, vals = _block_triplets(dofs, blocks)
    return sp.csc_matrix((vals, (rows, cols)), shape=(n, n))


def _block_triplets(dofs, blocks, owner=None):
    k = dofs.shape[1]
    r = np.repeat(dofs, k, axis=1).reshape(-1)
    c = np.tile(dofs, (1, k)).reshape(-1)
    v = blocks.reshape(-1)
    keep = (r >= 0) & (c >= 0) & (v != 0)
    if owner is None:
        return r[keep], c[keep], v[keep]
    o = np.repeat(np.asarray(owner), k * k)
    return r[keep], c[keep], v[keep], o[keep]


@dataclass(frozen=True)
class Triplets:
    """COO triplets with an owner index (parameter or zone) per entry."""

    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    owner: np.ndarray
    n_owners: int

    @staticmethod
    def concat(parts, n_owners):
        if not parts:
            z = np.zeros(0, dtype=np.int64)
            return Triplets(z, z, np.zeros(0), z, n_owners)
        return Triplets(*(np.concatenate([p[i] for p in parts]) for i in range(4)), n_owners)

    def quad(self, X, Y=None, weights=None):
        """(n_owners, n_cols): x_i^T A_o y_i for every owner o and column i."""
        X = np.asarray(X)
        one = X.ndim == 1
        X = X.reshape(X.shape[0], -1)
        Y = X if Y is None else np.asarray(Y).reshape(X.shape[0], -1)
        v = self.vals if weights is None else self.vals * weights[self.owner]
        out = np.empty((self.n_owners, X.shape[1]))
        for i in range(X.shape[1]):
            out[:, i] = np.bincount(self.owner, weights=v * X[self.rows, i] * Y[self.cols, i],
                                    minlength=self.n_owners)
        return out[:, 0] if one else out

    def matrix(self, n, weights=None, select=None):
        v = self.vals if weights is None else self.vals * weights[self.owner]
        r, c = self.rows, self.cols
        if select is not None:
            mask = np.isin(self.owner, select)
            r, c, v = r[mask], c[mask], v[mask]
        return sp.csc_matrix((v, (r, c)), shape=(n, n))


@dataclass(frozen=True)
class Parameter:
    """One updatable quantity: factor (1 + p) on dK, dM.

    ``key`` identifies it, e.g. ``(8, "I")`` or ``("K_Conc3",)``; ``zone`` is
    the zone (element/substructure) it belongs to; ``text`` names it in words.
    Either dense local blocks (``dofs``, ``dK``, ``dM``) or sparse matrices
    (``dK_sparse``, ``dM_sparse``) are given.
    """

    key: tuple
    zone: object
    text: str
    dofs: np.ndarray | None = None
    dK: np.ndarray | None = None
    dM: np.ndarray | None = None
    dK_sparse: sp.spmatrix | None = None
    dM_sparse: sp.spmatrix | None = None
    bounds: tuple | None = None  # (low, high) factor bounds; None: the strategy's
    # ``kind``: name of the parameter's kind (cre_nlp.hypotheses.kinds; the kind itself is ``hyp``):
    # "element" | "substructure" | "point_mass" | "support_spring" | "hinge_spring"; ``scale``: kg
    # per unit p (point mass, nominal 0) or the spring's stiffness at p = 0 (N/m or N m/rad);
    # ``rebase``: the strategy may move the nominal value to the screened one before the NLP,
    # so that p stays O(1) (springs span decades)
    kind: str = "element"
    node: object = None
    dof: str | None = None
    element: object = None
    scale: float = 1.0
    rebase: bool = False

    def triplets(self, which):
        if self.dofs is not None:
            blk = self.dK if which == "K" else self.dM
            return _block_triplets(self.dofs[None, :], blk[None, :, :])
        mat = self.dK_sparse if which == "K" else self.dM_sparse
        if mat is None:
            z = np.zeros(0, dtype=np.int64)
            return z, z, np.zeros(0)
        c = sp.coo_matrix(mat)
        keep = c.data != 0
        return c.row[keep].astype(np.int64), c.col[keep].astype(np.int64), c.data[keep]

    @property
    def hyp(self):
        """The parameter's kind (``cre_nlp.hypotheses.kinds``): ``ELEMENT``, ``POINT_MASS``, ..."""
        return kind_of(self)

    def value(self, p):
        """The physical value at p: a factor (element, substructure), kg (point
        mass) or N/m, N m/rad (springs)."""
        return self.hyp.value(self, p)

    @property
    def unit(self):
        return self.hyp.unit(self)

    def describe(self):
        return self.hyp.describe(self)

    def sentence(self, p, std=None):
        """The finding in words, e.g. "a mass of 0.120 kg is missing at node 11"."""
        return self.hyp.sentence(self, p, std)

    def rebased(self, p):
        """This parameter with its nominal moved to p (spring kinds): (new parameter, scale ratio)."""
        f = 1.0 + float(p)
        lo, hi = self.bounds if self.bounds is not None else (None, None)
        new = replace(self, dK=None if self.dK is None else self.dK * f, dM=None if self.dM is None else self.dM * f,
                      dK_sparse=None if self.dK_sparse is None else self.dK_sparse * f,
                      dM_sparse=None if self.dM_sparse is None else self.dM_sparse * f,
                      scale=self.scale * f,
                      bounds=None if lo is None else (lo / f, hi / f))
        return new


class ZoneSet:
    """Zones of the error map: stiffness triplets per zone, plus names."""

    def __init__(self, names, trip):
        self.names = list(names)
        self.trip = trip

    @classmethod
    def from_blocks(cls, names, dofs, blocks, n):
        r, c, v, o = _block_triplets(dofs, blocks, owner=np.arange(len(names)))
        return cls(names, Triplets(r, c, v, o, len(names)))

    @classmethod
    def from_matrices(cls, named):
        parts = []
        for k, (_, mat) in enumerate(named):
            c = sp.coo_matrix(mat)
            keep = c.data != 0
            parts.append((c.row[keep].astype(np.int64), c.col[keep].astype(np.int64), c.data[keep],
                          np.full(keep.sum(), k, dtype=np.int64)))
        return cls([nm for nm, _ in named], Triplets.concat(parts, len(named)))

    def remapped(self, mapping):
        """These zones on another DOF numbering: DOF i becomes ``mapping[i]``; the entries on a
        removed DOF (-1) are dropped."""
        zt = self.trip
        ok = (mapping[zt.rows] >= 0) & (mapping[zt.cols] >= 0)
        return ZoneSet(self.names, Triplets(mapping[zt.rows][ok], mapping[zt.cols][ok], zt.vals[ok],
                                            zt.owner[ok], zt.n_owners))

    def with_extra(self, name, mat):
        c = sp.coo_matrix(mat)
        k = len(self.names)
        t = self.trip
        trip = Triplets(np.concatenate([t.rows, c.row]), np.concatenate([t.cols, c.col]),
                        np.concatenate([t.vals, c.data]),
                        np.concatenate([t.owner, np.full(c.nnz, k, dtype=np.int64)]), k + 1)
        return ZoneSet(self.names + [name], trip)


@dataclass(frozen=True)
class ParametricModel:
    K0: sp.csc_matrix
    M0: sp.csc_matrix
    parameters: tuple
    zones: ZoneSet
    dof_labels: tuple
    name: str = "model"
    source: str = "model"
    dof_coords: np.ndarray | None = None
    frame: object = None
    #: named groups of zones (``{name: zone names}``): group parameters act on them, and the
    #: error map is also summed per group
    groups: dict = field(default_factory=dict, compare=False)
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    #: the Model protocol (``cre_nlp.model.protocol``): FE matrices, no supports or joints known
    is_frame: ClassVar[bool] = False

    def parametric(self, parameters=None):
        """The Model protocol: FE matrices are their own parametric form (their parameters are fixed
        by the matrices given, so ``parameters`` must be None)."""
        if parameters is not None:
            raise InputError(f"{self.source}: FE matrices carry their own parameters; none can be chosen")
        return self

    # ---------------------------------------------------------- building
    @classmethod
    def from_matrices(cls, K0, M0, stiffness_parts, dof_labels=None, mass_parts=(), name="model",
                      source="model", zones=None, bounds=None):
        """Parametric form from any FE code.

        ``K0``, ``M0``: nominal sparse matrices on the free DOFs.
        ``stiffness_parts``: list of (name, dK_j) whose factors are updated.
        ``mass_parts``: list of (name, dM_j) (their parameters act on mass).
        ``zones``: list of (name, K_s) for the error map; default the stiffness parts.
        ``bounds``: optional {name: (low, high)} factor bounds per part.
        """
        bounds = dict(bounds or {})
        for nm, b in bounds.items():
            if len(b) != 2 or not (0 <= b[0] < 1 < b[1]):
                raise InputError(f"{source}: bounds of {nm!r} must be (low, high) factors with 0 <= low < 1 < high, got {b!r}")
        K0 = sp.csc_matrix(K0, dtype=float)
        M0 = sp.csc_matrix(M0, dtype=float)
        n = K0.shape[0]
        if K0.shape != (n, n) or M0.shape != (n, n):
            raise InputError(f"{source}: K0 {K0.shape} and M0 {M0.shape} must be square and the same size")
        for what, mat in (("K0", K0), ("M0", M0)):
            if not np.all(np.isfinite(mat.data)):
                raise InputError(f"{source}: {what} contains NaN or inf")
        params = []
        for nm, dk in stiffness_parts:
            dk = sp.csc_matrix(dk, dtype=float)
            if dk.shape != (n, n):
                raise InputError(f"{source}: stiffness part {nm!r} has shape {dk.shape}, expected {(n, n)}")
            params.append(Parameter(key=(nm,), zone=nm, text=f"substructure {nm}: stiffness", dK_sparse=dk,
                                    bounds=bounds.get(nm)))
        for nm, dm in mass_parts:
            dm = sp.csc_matrix(dm, dtype=float)
            if dm.shape != (n, n):
                raise InputError(f"{source}: mass part {nm!r} has shape {dm.shape}, expected {(n, n)}")
            params.append(Parameter(key=(nm + ":mass",), zone=nm, text=f"substructure {nm}: mass", dM_sparse=dm,
                                    bounds=bounds.get(nm + ":mass")))
        zone_list = zones if zones is not None else list(stiffness_parts)
        zs = ZoneSet.from_matrices(zone_list)
        if dof_labels is None:
            dof_labels = tuple((i, "dof") for i in range(n))
        return cls(K0=K0, M0=M0, parameters=tuple(params), zones=zs, dof_labels=tuple(dof_labels),
                   name=name, source=source)

    def rebased(self, p, indices) -> tuple:
        """Move the nominal of parameters ``indices`` to their values in ``p``: (model, p') with the
        same K(p), M(p) and p'_j = 0 (``cre_nlp.model.tying.rebased``)."""
        return tying.rebased(self, p, indices)

    def rigid_extensions(self, exclude=()) -> list:
        """Indices of spring extensions still at their rigid nominal (not rebased), not in ``exclude``."""
        return tying.rigid_extensions(self, exclude)

    def tie_map(self, rigid) -> tuple:
        """(mapping, keep_dofs) of tying the spring extensions ``rigid`` (``cre_nlp.model.tying.tie_map``)."""
        return tying.tie_map(self, rigid)

    def tied(self, rigid) -> tuple:
        """This model with the rigid spring extensions ``rigid`` made exactly rigid: ``(model,
        keep_params, keep_dofs)`` (``cre_nlp.model.tying.tied``)."""
        return tying.tied(self, rigid)

    # ---------------------------------------------------------- sizes
    @property
    def n_dofs(self):
        return self.K0.shape[0]

    @property
    def n_params(self):
        return len(self.parameters)

    def param_index(self, key):
        idx = self._cache.get("pidx")
        if idx is None:
            idx = {p.key: j for j, p in enumerate(self.parameters)}
            self._cache["pidx"] = idx
        if key not in idx:
            raise InputError(f"{self.source}: {key!r} is not a candidate parameter of this model")
        return idx[key]

    def triplets(self, which):
        """Every parameter's dK ("K") or dM ("M") triplets, in parameter order (made once)."""
        t = self._cache.get(which)
        if t is None:
            t = self._cache[which] = self._all_triplets(which)
        return t

    def _all_triplets(self, which):
        # dense blocks of one size stacked into one call, then back in parameter order (the
        # same arrays as one call per parameter: 17,690 candidates at 10^4 DOFs took 1.8 s so)
        parts, sizes = [], {}
        for j, par in enumerate(self.parameters):
            if par.dofs is not None:
                sizes.setdefault(len(par.dofs), []).append(j)
            else:
                r, c, v = par.triplets(which)
                parts.append((r, c, v, np.full(len(v), j, dtype=np.int64)))
        for js in sizes.values():
            pars = [self.parameters[j] for j in js]
            blocks = np.stack([par.dK if which == "K" else par.dM for par in pars])
            parts.append(_block_triplets(np.stack([par.dofs for par in pars]), blocks,
                                         owner=np.asarray(js, dtype=np.int64)))
        t = Triplets.concat(parts, self.n_params)
        order = np.argsort(t.owner, kind="stable")
        return Triplets(t.rows[order], t.cols[order], t.vals[order], t.owner[order], self.n_params)

    def factor_bounds(self, default):
        """(n_params, 2) factor bounds: each parameter's own, else ``default``."""
        return np.array([p.bounds if p.bounds is not None else default for p in self.parameters], float)

    def param_zones(self):
        """Zone index of every parameter (-1 if its zone is not in the map)."""
        pz = self._cache.get("pzone")
        if pz is None:
            zidx = {nm: k for k, nm in enumerate(self.zones.names)}
            pz = np.array([zidx.get(p.zone, -1) for p in self.parameters], dtype=np.int64)
            self._cache["pzone"] = pz
        return pz

    def param_zone_members(self):
        """Zone indices of every parameter: its zone, or a group parameter's member zones
        (an empty array if none is in the map)."""
        out = self._cache.get("pmembers")
        if out is None:
            zidx = {nm: k for k, nm in enumerate(self.zones.names)}
            pz = self.param_zones()
            out = []
            for j, par in enumerate(self.parameters):
                if pz[j] >= 0:
                    out.append(np.array([pz[j]]))
                elif par.zone in self.groups:
                    out.append(np.array([zidx[z] for z in self.groups[par.zone] if z in zidx], dtype=np.int64))
                else:
                    out.append(np.zeros(0, dtype=np.int64))
            self._cache["pmembers"] = out
        return out

    def group_errors(self, zone_eps):
        """{group: eps^q of the group} from the map's eps^q(s) per zone (the square root of
        the sum of its members' squares)."""
        zidx = {nm: k for k, nm in enumerate(self.zones.names)}
        return {g: float(np.sqrt(sum(zone_eps[zidx[z]] ** 2 for z in members if z in zidx)))
                for g, members in self.groups.items()}

    # ---------------------------------------------------------- matrices
    def _p(self, p):
        if p is None:
            return np.zeros(self.n_params)
        p = np.asarray(p, float)
        if p.shape != (self.n_params,):
            raise InputError(f"parameter vector has shape {p.shape}, expected ({self.n_params},)")
        return p

    def K(self, p=None):
        p = self._p(p)
        if not np.any(p):
            return self.K0
        return (self.K0 + self._weighted("K", p)).tocsc()

    def M(self, p=None):
        p = self._p(p)
        if not np.any(p):
            return self.M0
        return (self.M0 + self._weighted("M", p)).tocsc()

    def _weighted(self, which, w):
        """sum_j w_j dK_j ("K") or dM_j ("M"), sparse: from the triplets of every parameter
        once they are made, else from those of the parameters with w_j != 0 alone (a working
        model with one spring freed among 10^4 candidates needs K(p) long before, or without,
        the others' triplets)."""
        nz = np.flatnonzero(w)
        if which in self._cache or len(nz) > self.n_params // 4:
            return self.triplets(which).matrix(self.n_dofs, weights=w)
        parts = [self.parameters[j].triplets(which) for j in nz]
        rows = np.concatenate([r for r, _, _ in parts] or [np.zeros(0, dtype=np.int64)])
        cols = np.concatenate([c for _, c, _ in parts] or [np.zeros(0, dtype=np.int64)])
        vals = np.concatenate([v * w[j] for j, (_, _, v) in zip(nz, parts)] or [np.zeros(0)])
        return sp.csc_matrix((vals, (rows, cols)), shape=(self.n_dofs, self.n_dofs))

    def zone_energies(self, X, p=None, Y=None):
        """(n_zones, n_cols): x^T K_s(p) y for every zone s."""
        p = self._p(p)
        e = self.zones.trip.quad(X, Y)
        if np.any(p):
            pz = self.param_zones()
            q = self.triplets("K").quad(X, Y, weights=p)  # (n_params, q)
            ok = pz >= 0
            one = q.ndim == 1
            q2 = q.reshape(self.n_params, -1)
            e2 = e.reshape(len(self.zones.names), -1)
            np.add.at(e2, pz[ok], q2[ok])
            e = e2[:, 0] if one else e2
        return e

    # ---------------------------------------------------------- sensors
    def sensor_index(self, sensors, source="test data"):
        index = {lab: i for i, lab in enumerate(self.dof_labels)}
        known_nodes = {n for n, _ in self.dof_labels}
        frame = self.frame
        out = []
        for k, s in enumerate(sensors):
            s = tuple(s)
            if len(s) != 2:
                raise InputError(f"{source}: sensor {k + 1}: must be a (node, dof) pair, got {s!r}")
            if s in index:
                out.append(index[s])
                continue
            node, dof = s
            names = tuple(frame.dof_names) if frame is not None else tuple(dict.fromkeys(d for _, d in self.dof_labels))
            if frame is not None and dof not in names:
                what = "a space frame" if getattr(frame, "dim", 2) == 3 else "a plane frame"
                raise InputError(f"{source}: sensor {k + 1} (node {node}, {dof}): the model is {what}, whose "
                                 f"DOFs are {', '.join(names)}")
            if frame is not None and node in frame.nodes and dof in frame.supports.get(node, ()):
                raise InputError(f"{source}: sensor {k + 1} (node {node}, {dof}) is on a DOF fixed by a support")
            if node not in known_nodes and (frame is None or node not in frame.nodes):
                raise InputError(f"{source}: sensor {k + 1}: node {node} is not in the model")
            raise InputError(f"{source}: sensor {k + 1}: node {node} has no free DOF {dof!r}")
        if len(set(out)) != len(out):
            raise InputError(f"{source}: the same DOF is listed twice among the sensors")
        return np.array(out, dtype=np.int64)

    # ---------------------------------------------------------- eigen
    def modes(self, n_modes: int, p=None) -> Modes:
        """Lowest ``n_modes`` modes of K(p) x = lam M(p) x (M may be singular; ``cre_nlp.model.modes``)."""
        return lowest_modes(self, n_modes, p)

    def _singular_error(self):
        return singular_error(self)

    def forget(self):
        """Drop the derived data cached on this model (factorizations, working models)."""
        self._cache.clear()

    def memo(self, key, make):
        """The value cached under ``key`` on this model, made by ``make()`` on first use
        (derived data only: working models, factorizations, operators)."""
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def factor_K(self, p=None):
        """Sparse LU of K(p) (symmetric ordering), cached; raises InputError for a mechanism."""
        return factor_stiffness(self, p)
