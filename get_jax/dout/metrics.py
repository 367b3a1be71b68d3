"""Agreement between the Proposer's list D and the Evaluator's ranked list D* (host, NumPy).

- :func:`cosine_similarity`: the paper's definition (appendix "DoUT Evaluation and Results"):
  the two index sequences are taken as vectors, ``D . D* / (|D| |D*|)``. For N = 11 it is 1 when
  the lists are equal and about 0.43 for a reversed list; the paper reports 0.6-0.9.
- :func:`kendall_tau`: Kendall's tau-a between the rankings (each segment's position in D versus
  in D*), 1 equal, -1 reversed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def cosine_similarity(d: Sequence[int] | np.ndarray, d_star: Sequence[int] | np.ndarray) -> float:
    """Paper Eq.: ``D . D* / (||D|| ||D*||)`` with D, D* the index sequences as vectors."""
    a = np.asarray(d, np.float64)
    b = np.asarray(d_star, np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"D and D* must be 1-D of equal length, got {a.shape} and {b.shape}")
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0:
        return 0.0
    return float(a @ b / (na * nb))


def kendall_tau(d: Sequence[int] | np.ndarray, d_star: Sequence[int] | np.ndarray) -> float:
    """Kendall's tau-a between two permutations given as lists (best first)."""
    a = np.asarray(d, np.int64)
    b = np.asarray(d_star, np.int64)
    n = a.shape[0]
    if a.shape != b.shape or a.ndim != 1 or sorted(a.tolist()) != sorted(b.tolist()):
        raise ValueError("D and D* must be permutations of the same segments")
    if n < 2:
        return 1.0
    pos_b = {int(s): k for k, s in enumerate(b)}
    r = np.array([pos_b[int(s)] for s in a])  # position in D* of D's k-th item
    i, j = np.triu_indices(n, 1)
    s = np.sign(r[j] - r[i])
    return float(s.sum() / (n * (n - 1) / 2))
