"""Sparse LU factorizations of symmetric matrices without pivoting (SuperLU).

The stiffness K and the CRE systems A_i are factorized in a symmetric
fill-reducing order with no row pivoting (K is positive definite; A_i is close
to quasi-definite, ``kkt``).  One call here makes every such factorization,
with one setting of SuperLU's supernode relaxation (``RELAX``).
"""
from __future__ import annotations

import scipy.sparse.linalg as spla

#: SuperLU's supernode relaxation (the ``relax`` of ``scipy.sparse.linalg.splu``).  Measured
#: on the building frames (one thread, median of 3): K of 9,990 DOFs 97 ms with SuperLU's
#: default, 25 ms with 2; the CRE system of that frame (28,800 unknowns) 0.62 s vs 0.27 s;
#: K of 3,000 DOFs 12.8 vs 5.4 ms; equal below 400 DOFs (benchmarks/bench_kkt.py --relax)
RELAX = 2


def symmetric_lu(A, order="MMD_AT_PLUS_A"):
    """SuperLU of the sorted CSC matrix ``A`` in a symmetric ``order`` ("MMD_AT_PLUS_A", or
    "NATURAL" for a matrix already permuted), no pivoting; raises RuntimeError on a zero pivot."""
    return spla.splu(A, permc_spec=order, diag_pivot_thresh=0.0, options={"SymmetricMode": True}, relax=RELAX)
