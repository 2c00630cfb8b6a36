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

import math
from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from cre_nlp.errors import InputError, SolverError
from cre_nlp.hypotheses.kinds import kind_of
from cre_nlp.model.linalg import EIGEN_DENSE_LIMIT, symmetric_lu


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

    def with_extra(self, name, mat):
        c = sp.coo_matrix(mat)
        k = len(self.names)
        t = self.trip
        trip = Triplets(np.concatenate([t.rows, c.row]), np.concatenate([t.cols, c.col]),
                        np.concatenate([t.vals, c.data]),
                        np.concatenate([t.owner, np.full(c.nnz, k, dtype=np.int64)]), k + 1)
        return ZoneSet(self.names + [name], trip)


@dataclass(frozen=True)
class Modes:
    """Eigen-solution of a model: ``lam`` (rad/s)^2, ``freq`` Hz, ``phi`` (n_dofs, n_modes), M-normalised."""

    lam: np.ndarray
    phi: np.ndarray

    @property
    def freq(self):
        return np.sqrt(np.maximum(self.lam, 0.0)) / (2 * math.pi)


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

    def rebased(self, p, indices):
        """Move the nominal of parameters ``indices`` to their values in ``p``.

        Returns (model, p') with the same K(p), M(p): K0 gains p_j dK_j, the
        parameter's dK_j, scale and bounds are multiplied by its factor 1 + p_j,
        and p'_j = 0.  Used for springs, whose stiffness spans decades."""
        p = self._p(p).copy()
        indices = [int(j) for j in indices if p[j] != 0.0]
        if not indices:
            return self, p
        w = np.zeros(self.n_params)
        w[indices] = p[indices]
        K0 = (self.K0 + self._weighted("K", w)).tocsc()
        M0 = (self.M0 + self._weighted("M", w)).tocsc()
        params = list(self.parameters)
        for j in indices:
            params[j] = params[j].rebased(p[j])
            p[j] = 0.0
        new = replace(self, K0=K0, M0=M0, parameters=tuple(params), _cache={})
        return new, p

    def rigid_extensions(self, exclude=()):
        """Indices of spring extensions still at their rigid nominal (not rebased), not in ``exclude``."""
        ex = {int(j) for j in exclude}
        return [j for j, par in enumerate(self.parameters)
                if j not in ex and par.hyp.is_spring
                and par.bounds is not None and par.bounds[1] <= 1.0]

    def tie_map(self, rigid):
        """(mapping, keep_dofs) of tying the spring extensions ``rigid`` (see ``tied``):
        ``mapping[i]`` is the tied model's DOF of this model's DOF i (-1: removed)."""
        n = self.n_dofs
        target = np.arange(n)  # DOF -> DOF it is merged into (-1: removed)
        for j in rigid:
            par = self.parameters[j]
            par.hyp.tie(par, target)
        # resolve chains (b -> a where a is itself merged or removed)
        for _ in range(n):
            nxt = np.where(target >= 0, target[np.maximum(target, 0)], -1)
            if np.array_equal(nxt, target):
                break
            target = nxt
        keep_dofs = np.flatnonzero(target == np.arange(n))
        new_index = np.full(n, -1, dtype=np.int64)
        new_index[keep_dofs] = np.arange(len(keep_dofs))
        return np.where(target >= 0, new_index[np.maximum(target, 0)], -1), keep_dofs

    def tied(self, rigid):
        """This model with the rigid spring extensions ``rigid`` made exactly rigid.

        A support spring's DOF is removed (fixed again); a hinge's element-end
        rotation is tied to the node's rotation.  The stiff nominal springs
        then vanish from K (their energy is zero on the tied DOFs), which keeps
        the joint NLP well conditioned.  Returns ``(model, keep_params,
        keep_dofs)``: the new model's parameter j is this model's
        ``keep_params[j]``; its DOF i was DOF ``keep_dofs[i]`` here
        (``tie_map`` gives the whole DOF map).
        """
        rigid = sorted({int(j) for j in rigid})
        if not rigid:
            return self, np.arange(self.n_params), np.arange(self.n_dofs)
        n = self.n_dofs
        mapping, keep_dofs = self.tie_map(rigid)
        m = len(keep_dofs)
        rows = np.flatnonzero(mapping >= 0)
        T = sp.csc_matrix((np.ones(len(rows)), (rows, mapping[rows])), shape=(n, m))

        drop = set(rigid)
        params = []
        for j, par in enumerate(self.parameters):
            if j in drop:
                continue
            if par.dofs is not None:
                params.append(replace(par, dofs=mapping[par.dofs]))
            else:
                params.append(replace(par, dK_sparse=None if par.dK_sparse is None else (T.T @ par.dK_sparse @ T).tocsc(),
                                      dM_sparse=None if par.dM_sparse is None else (T.T @ par.dM_sparse @ T).tocsc()))
        # remove the rigid springs' own stiffness before tying (their energy is zero once tied)
        w = np.zeros(self.n_params)
        w[rigid] = 1.0
        K0 = (T.T @ (self.K0 - self._weighted("K", w)) @ T).tocsc()
        M0 = (T.T @ self.M0 @ T).tocsc()
        K0.eliminate_zeros()
        zt = self.zones.trip
        ok = (mapping[zt.rows] >= 0) & (mapping[zt.cols] >= 0)
        zones = ZoneSet(self.zones.names, Triplets(mapping[zt.rows][ok], mapping[zt.cols][ok], zt.vals[ok],
                                                   zt.owner[ok], zt.n_owners))
        labels = tuple(self.dof_labels[i] for i in keep_dofs)
        coords = None if self.dof_coords is None else self.dof_coords[keep_dofs]
        keep_params = np.array([j for j in range(self.n_params) if j not in drop], dtype=np.int64)
        new = replace(self, K0=K0, M0=M0, parameters=tuple(params), zones=zones, dof_labels=labels,
                      dof_coords=coords, frame=None, _cache={})
        return new, keep_params, keep_dofs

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
    def modes(self, n_modes, p=None):
        """Lowest ``n_modes`` modes of K(p) x = lam M(p) x (M may be singular)."""
        if not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
            raise InputError(f"{self.source}: the number of modes must be a positive integer, got {n_modes!r}")
        K, M = self.K(p), self.M(p)
        n = self.n_dofs
        n_mass = int(np.count_nonzero(abs(M).sum(axis=0)))
        if n_modes > n_mass:
            raise InputError(f"{self.source}: asked for {n_modes} modes but the model has only "
                             f"{n_mass} DOFs with mass")
        if n <= EIGEN_DENSE_LIMIT:
            Kd, Md = K.toarray(), M.toarray()
            try:
                # M x = mu K x with K positive definite; lam = 1/mu.  Works for singular M.
                c = sla.cholesky(Kd, lower=True)
            except sla.LinAlgError:
                raise self._singular_error() from None
            dk = np.diag(Kd)
            # each pivot against its own diagonal (stiff springs of model extensions make the
            # largest diagonal entry a poor yardstick)
            if np.min(np.abs(np.diag(c)) ** 2 / np.maximum(np.abs(dk), 1e-300)) < 1e-12:
                raise self._singular_error()
            mu, y = sla.eigh(Md, Kd, subset_by_index=[n - n_modes, n - 1], driver="gvx")
            mu, y = mu[::-1], y[:, ::-1]
            lam = 1.0 / mu
        else:
            lu = self.factor_K(p)
            # shift-invert about sigma = 0 with our own factorization of K: ARPACK's mode 3
            # keeps the problem symmetric in the M inner product (M may be semi-definite)
            opinv = spla.LinearOperator((n, n), matvec=lambda x: lu.solve(np.asarray(x, float).ravel()),
                                        dtype=float)
            try:
                lam, y = spla.eigsh(K, k=n_modes, M=M, sigma=0.0, which="LM", OPinv=opinv, tol=1e-12)
            except spla.ArpackError as exc:
                raise SolverError(f"{self.source}: eigen-solution failed: {exc}") from None
            order = np.argsort(lam)
            lam, y = lam[order], y[:, order]
        # M-normalise and fix the sign (largest component positive)
        mnorm = np.sqrt(np.einsum("ij,ij->j", y, M @ y))
        y = y / mnorm
        big = np.argmax(np.abs(y), axis=0)
        y = y * np.sign(y[big, np.arange(y.shape[1])])
        return Modes(lam=lam, phi=y)

    def _singular_error(self):
        """The InputError of a K that failed its pivot check: a mechanism or, for a frame,
        possibly stiffness values out of range (``Frame2D.singular_stiffness_message``)."""
        if self.frame is not None:
            return InputError(self.frame.singular_stiffness_message())
        return InputError(f"{self.source}: the stiffness matrix is singular: the structure is a "
                          f"mechanism (add supports or check connectivity)")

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
        """Sparse LU of K(p) (symmetric ordering); raises InputError for a mechanism."""
        key = ("luK", None if p is None else np.asarray(p).tobytes())
        lu = self._cache.get(key)
        if lu is None:
            K = self.K(p)
            K.sort_indices()
            try:
                lu = symmetric_lu(K)
            except RuntimeError:
                raise self._singular_error() from None
            # pivot j belongs to column argsort(perm_c)[j] of K (SuperLU: Pr K Pc = L U, Pc[i, perm_c[i]] = 1)
            d = np.abs(lu.U.diagonal()) / np.maximum(np.abs(K.diagonal()[np.argsort(lu.perm_c)]), 1e-300)
            if d.min() < 1e-13:
                raise self._singular_error()
            for old in [k for k in list(self._cache) if isinstance(k, tuple)][:-2]:
                self._cache.pop(old, None)  # keep the last few factorizations only (safe across threads)
            self._cache[key] = lu
        return lu
