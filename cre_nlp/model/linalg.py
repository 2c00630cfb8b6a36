"""Sparse LU factorizations of symmetric matrices without pivoting (SuperLU).

The stiffness K and the CRE systems A_i are factorized in a symmetric
fill-reducing order with no row pivoting (K is positive definite; A_i is close
to quasi-definite, ``kkt``).  One call here makes every such factorization,
with one setting of SuperLU's supernode relaxation (``RELAX``).
"""
from __future__ import annotations

import scipy.sparse.linalg as spla

#: SuperLU's supernode relaxation (the ``relax`` of ``scipy.sparse.linalg.splu``): on the
#: building frames several times faster than SuperLU's default for K and about twice for the
#: CRE systems at 10^4 DOFs, equal below 400 DOFs (benchmarks/bench_kkt.py --relax;
#: studies/results/README.md)
RELAX = 2


def symmetric_lu(A, order="MMD_AT_PLUS_A"):
    """SuperLU of the sorted CSC matrix ``A`` in a symmetric ``order`` ("MMD_AT_PLUS_A", or
    "NATURAL" for a matrix already permuted), no pivoting; raises RuntimeError on a zero pivot."""
    return spla.splu(A, permc_spec=order, diag_pivot_thresh=0.0, options={"SymmetricMode": True}, relax=RELAX)
