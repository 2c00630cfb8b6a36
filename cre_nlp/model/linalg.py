"""The symmetric factorizations and the size policy of every linear solve.

**Factorizations.**  The stiffness K and the CRE systems A_i are factorized in
a symmetric fill-reducing order with no row pivoting (K is positive definite;
A_i is close to quasi-definite, ``cre_nlp.localize.kkt``).  One call here makes
every such factorization, with one setting of SuperLU's supernode relaxation
(``RELAX``).

**Size policy.**  Whether a solve is dense, sparse direct or iterative
(Krylov) is decided by the number of DOFs n of the model, against the
thresholds below and nowhere else.  Each solve is dense up to its own limit
(``n <= limit``), because dense kernels beat sparse ones by a different margin
in each use:

=========================  ======  =============================================
threshold                  DOFs    what is dense below it (sparse above)
=========================  ======  =============================================
``KKT_DENSE_LIMIT``         120    the explicit inverse of each CRE system A_i
``SENSITIVITY_DENSE_LIMIT`` 300    Nelson's system K - lam M of a mode derivative
``EIGEN_DENSE_LIMIT``       400    the generalized eigenproblem K x = lam M x
``MODAL_LIMIT``             400    the eliminated CRE's solves in the modal basis
``INVERSE_LIMIT``          1500    the screener's inverses of Z_i = K - lam_i M
``SYMMETRIC_LIMIT``        3000    the symmetric screener (dense inverses) at all
``KKT_DIRECT_LIMIT``      50000    sparse direct A_i; deflated PCG (Krylov) above
=========================  ======  =============================================

and ``DENSE_NORM_SENSORS``: a dense norm G on more sensors than this sends the
CRE pairs to PCG at any size (the factorization's last block would be too big).
"""
from __future__ import annotations

import scipy.sparse.linalg as spla

#: SuperLU's supernode relaxation (the ``relax`` of ``scipy.sparse.linalg.splu``): on the
#: building frames several times faster than SuperLU's default for K and about twice for the
#: CRE systems at 10^4 DOFs, equal below 400 DOFs (benchmarks/bench_kkt.py --relax;
#: studies/results/README.md)
RELAX = 2

#: DOFs up to which the KKT systems A_i are solved by their explicit inverse (candidate scoring
#: then costs matrix products; ``cre_nlp.localize.kkt.choose_method``)
KKT_DENSE_LIMIT = 120
#: DOFs up to which the admissible pairs are solved by the sparse factorization of A_i
#: (deflated PCG, a Krylov method, above; ``cre_nlp.localize.kkt``)
KKT_DIRECT_LIMIT = 50000
#: a dense norm G on more sensors than this makes the factorization's last block too big: PCG pairs
DENSE_NORM_SENSORS = 300
#: DOFs up to which K - lam M of a mode derivative is solved densely (``cre_nlp.model.sensitivity``)
SENSITIVITY_DENSE_LIMIT = 300
#: DOFs up to which eigenproblems are solved densely; above, by shift-invert Lanczos on the
#: sparse LU of K (a 946-DOF model's 9 lowest modes: 0.16 s against 0.95 s dense, one thread)
EIGEN_DENSE_LIMIT = 400
#: DOFs up to which the eliminated CRE solves its KKT systems in the model's modal basis (sparse
#: LU above; ``cre_nlp.localize.eliminated``)
MODAL_LIMIT = 400
#: DOFs up to which the symmetric screener forms Z_i^-1 densely (sparse LU of Z_i above;
#: ``cre_nlp.select.symmetric``)
INVERSE_LIMIT = 1500
#: DOFs up to which the symmetric screener (dense inverses of K - lam_i M) is used at all (the
#: Woodbury screener above; ``cre_nlp.select.greedy``)
SYMMETRIC_LIMIT = 3000


def symmetric_lu(A, order="MMD_AT_PLUS_A"):
    """SuperLU of the sorted CSC matrix ``A`` in a symmetric ``order`` ("MMD_AT_PLUS_A", or
    "NATURAL" for a matrix already permuted), no pivoting; raises RuntimeError on a zero pivot."""
    return spla.splu(A, permc_spec=order, diag_pivot_thresh=0.0, options={"SymmetricMode": True}, relax=RELAX)
