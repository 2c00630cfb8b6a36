"""CasADi helpers shared by the NLP formulations.

* ``nonzero_map``: K(p) = K_base + sum_j p_j dK_j as one CasADi matrix on the
  union pattern of |K_base| and every |dK_j| (never a numeric sum, where
  couplings can cancel), built as ``X(pattern, base_nz + B p)``: a
  ``K += p_j K_j`` loop grows quadratically with the model.
* ``Blocks``: the NLP's variable (or parameter) vector as named blocks,
  packed and unpacked by name (column-major, as ``casadi.vec``).
* ``ipopt_stats``: IPOPT's return status through one table, as a
  ``formulations.Stats``; ``IPOPT_DEFAULTS``, ``SEVERAL_FREE``, ``WARM_OPTIONS``:
  the joint NLPs' IPOPT options.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import scipy.sparse as sp

from . import Stats

#: IPOPT return statuses counted as a solution
SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

#: IPOPT's options of the joint NLPs (cre_joint, cre_reduced), before the user's
IPOPT_DEFAULTS = {
    "linear_solver": "mumps",
    "tol": 1e-9,
    "acceptable_tol": 1e-6,
    "max_iter": 500,
    "print_level": 0,
    "sb": "yes",
    "mu_strategy": "monotone",
    # MUMPS ordering: METIS (nested dissection): faster than QAMD per IPOPT iteration on every model
    # measured, and far faster than "auto" and PORD (see studies/results/README.md)
    "mumps_pivot_order": 5,
}


#: the barrier strategy of an NLP with several free parameters (one NLP over every parameter, or
#: a stage that frees several): IPOPT's adaptive barrier took 33 iterations for the footbridge's
#: four corrections where the monotone one took 47 (the same values).  With one free parameter the
#: start is the screener's exact 1-D optimum, and the monotone barrier from mu_init converges in
#: 3 iterations where the adaptive one took 4-5 (the 10^4-DOF frame; studies/results/README.md).
SEVERAL_FREE = {"mu_strategy": "adaptive"}

#: IPOPT options of a dual warm start (the multipliers of the previous stage's solution)
WARM_OPTIONS = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-8, "warm_start_slack_bound_push": 1e-8,
                "warm_start_mult_bound_push": 1e-8, "mu_init": 1e-6}


def sparse_keys(mat):
    """Column-major keys (col * n_rows + row) and values of a sparse matrix's nonzeros."""
    c = sp.coo_matrix(mat)
    return c.col.astype(np.int64) * mat.shape[0] + c.row.astype(np.int64), c.data


def dm_sparse(B):
    """A scipy sparse matrix as a casadi DM with the same pattern (indices sorted)."""
    B = sp.csc_matrix(B)
    B.sort_indices()
    s = ca.Sparsity(B.shape[0], B.shape[1], B.indptr.astype(np.int64).tolist(), B.indices.astype(np.int64).tolist())
    return ca.DM(s, B.data)


def nonzero_map(base, parts):
    """Union pattern (casadi Sparsity), base nonzeros, B (nnz x n_parts) and the union's keys."""
    n = base.shape[0]
    kb, vb = sparse_keys(base)
    union = np.unique(np.concatenate([kb] + [sparse_keys(d)[0] for d in parts]))
    base_nz = np.zeros(len(union))
    np.add.at(base_nz, np.searchsorted(union, kb), vb)
    rows, cols, vals = [], [], []
    for j, d in enumerate(parts):
        k, v = sparse_keys(d)
        rows.append(np.searchsorted(union, k))
        cols.append(np.full(len(k), j))
        vals.append(v)
    B = sp.csc_matrix((np.concatenate(vals) if vals else [],
                       (np.concatenate(rows) if rows else [], np.concatenate(cols) if cols else [])),
                      shape=(len(union), len(parts)))
    col, row = union // n, union % n
    indptr = np.searchsorted(col, np.arange(n + 1))
    spars = ca.Sparsity(n, n, indptr.astype(np.int64).tolist(), row.astype(np.int64).tolist())
    return spars, base_nz, B, union


def affine_matrix(X, base, parts, p):
    """The symbolic base + sum_j p_j parts_j (X = casadi.MX or SX) on the union pattern;
    returns (matrix, union keys)."""
    spars, base_nz, B, keys = nonzero_map(base, parts)
    return X(spars, ca.DM(base_nz) + ca.mtimes(dm_sparse(B), p)), spars, keys


class Blocks:
    """Named blocks of one vector: ``Blocks([("U", (n, q)), ("p", (na,)), ...])``."""

    def __init__(self, spec):
        self.shapes, self.slices = {}, {}
        k = 0
        for name, shape in spec:
            shape = tuple(shape) if isinstance(shape, (tuple, list)) else (int(shape),)
            size = math.prod(shape)
            self.shapes[name], self.slices[name] = shape, slice(k, k + size)
            k += size
        self.size = k

    def pack(self, values, fill=0.0):
        """One vector from {name: array}; blocks not given are ``fill``."""
        x = np.full(self.size, fill, dtype=float)
        for name, v in values.items():
            x[self.slices[name]] = np.broadcast_to(np.asarray(v, float), self.shapes[name]).reshape(-1, order="F")
        return x

    def unpack(self, x, name):
        """Block ``name`` of x in its shape."""
        return np.asarray(x, float).ravel()[self.slices[name]].reshape(self.shapes[name], order="F")

    def __contains__(self, name):
        return name in self.slices


def ipopt_stats(solver, f_value, scale, wall, build_seconds):
    """``Stats`` of the last solve of a casadi IPOPT solver."""
    st = solver.stats()
    status = str(st.get("return_status", "unknown"))
    return Stats(status=status, success=bool(st.get("success", False)) or status in SUCCESS,
                 iterations=int(st.get("iter_count", -1)), seconds=float(st.get("t_wall_total", wall)),
                 build_seconds=build_seconds, objective=float(f_value) * scale)


def ipopt_solver(name, problem, opts):
    """``casadi.nlpsol(name, "ipopt", problem, opts)``; options IPOPT or CasADi reject (an
    unknown name, a value of the wrong type) are an ``InputError`` naming them."""
    from cre_nlp.errors import InputError

    try:
        return ca.nlpsol(name, "ipopt", problem, opts)
    except RuntimeError as exc:
        lines = [s.strip() for s in str(exc).splitlines() if s.strip()]
        why = lines[-1] if lines else "rejected"
        why = why.split(": ", 1)[-1] if ".cpp:" in why else why
        raise InputError(f"--ipopt: IPOPT rejected the options: {why}") from None


def check_ipopt_options(options):
    """Raise ``InputError`` now, not after the localization, when IPOPT or CasADi
    reject ``options`` ({name: value}, IPOPT's own names): they are tried on a
    one-variable problem (a few milliseconds)."""
    if not options:
        return
    x = ca.MX.sym("x")
    quiet = {**options, "print_level": 0, "sb": "yes"}
    solver = ipopt_solver("check_options", {"x": x, "f": (x - 1) ** 2}, {"ipopt": quiet, "print_time": False,
                                                                          "error_on_fail": False})
    solver(x0=0.0)
    check_status(str(solver.stats().get("return_status", "")), options)


def check_status(status, options):
    """An IPOPT status that means the options themselves were invalid -> ``InputError``."""
    from cre_nlp.errors import InputError

    if status in ("Invalid_Option", "Invalid_Problem_Definition") and options:
        given = ", ".join(f"{k}={v}" for k, v in sorted(options.items()))
        raise InputError(f"--ipopt {given}: IPOPT rejected the options ({status}); see IPOPT's option list")
