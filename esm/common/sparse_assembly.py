"""Sparse assembly of an NLP from per-interval pieces (CasADi).

A transcription whose every interval contributes the same small constraint
block, as a function of its own variables, evaluates one interval's SX
function, Jacobian and Hessian mapped over the intervals and places the
values in the global sparse matrices with constant index maps, instead of
differentiating the whole NLP. These two helpers build those maps; the OCP
(:mod:`ocp.transcription`) and the planner's refinement
(:mod:`planner.refine`) both assemble their NLPs with them.
"""
from __future__ import annotations

import casadi as ca
import numpy as np


def ccs_union(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray) -> tuple[ca.Sparsity, np.ndarray, np.ndarray]:
    """Sparsity of the union of the triplets, and the position in its
    nonzeros of every triplet (duplicates share one). Returns
    ``(sparsity, position, n_nonzeros)``."""
    key = cols.astype(np.int64) * n_rows + rows.astype(np.int64)
    uniq, pos = np.unique(key, return_inverse=True)
    u_cols = uniq // n_rows
    u_rows = uniq % n_rows
    colind = np.concatenate([[0], np.cumsum(np.bincount(u_cols, minlength=n_cols))])
    sp = ca.Sparsity(int(n_rows), int(n_cols), colind.astype(int).tolist(), u_rows.astype(int).tolist())
    return sp, pos, len(uniq)


def scatter_matrix(pos: np.ndarray, n_out: int) -> ca.DM:
    """Sparse 0/1 matrix (n_out, len(pos)) adding input ``i`` into output ``pos[i]``."""
    n_in = len(pos)
    return ca.DM(ca.Sparsity(int(n_out), int(n_in), list(range(n_in + 1)), pos.astype(int).tolist()),
                 np.ones(n_in))
