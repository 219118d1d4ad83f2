"""The budgeted covering model: choose marker types and positions together under a budget.

    maximise    Σ_r w_r z_r                                   (eq. 13, rows r = aggregated poses)
    subject to  z_r ≤ Σ_{c ∈ S_r} x_c        for every row r   (eq. 12, c = (slot, type) columns)
                Σ_c cost_c x_c ≤ B                              (the budget replaces Σ x ≤ M)
                Σ_c x_c ≤ M                                     (optional cap on the count)
                x_a + x_b ≤ 1                for conflicting a, b (one marker per slot, min separation)
                x ∈ {0, 1}^C,  z ∈ [0, 1]^R

:func:`reduce_budget` applies exact reductions: columns dearer than the budget go, identical rows are
merged, and a column is dropped when another one dominates it *under costs and conflicts*.
:func:`budget_rows` replaces the budget row by the facets of the integer hull of the type counts —
valid for every layout, and much tighter in the LP than Σ cost x ≤ B (which lets the LP spend the
budget's fractional remainder).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from markeropt.candidates.candidates import Candidates
from markeropt.formulations.cover import CoverModel, _aggregate_rows, _csr_to_runs, reduce_cover

__all__ = ["reduce_budget", "budget_dominated", "budget_rows"]

#: Largest number of integer type-count vectors enumerated for :func:`budget_rows`' hull.
HULL_POINTS = 200_000


def _conflict_graph(conflicts: np.ndarray, n: int) -> sp.csr_matrix:
    a, b = conflicts[:, 0], conflicts[:, 1]
    G = sp.coo_matrix((np.ones(2 * len(a)), (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()
    G.sum_duplicates()
    G.data[:] = 1.0
    return G


def budget_dominated(A: sp.csr_matrix, cost: np.ndarray, conflicts: np.ndarray) -> np.ndarray:
    """Columns c that some column d dominates: every optimum can be turned into one without c.

    d dominates c when (1) rows(c) ⊆ rows(d), (2) cost(d) ≤ cost(c), (3) N(d) \\ {c} ⊆ N(c) for the
    conflict neighbourhoods N, and (4) (|rows(d)|, −cost(d), −d) > (|rows(c)|, −cost(c), −c)
    lexicographically. Proof: in a feasible layout holding c, replace c by d (or, if d is already
    there, drop c): by (3) no conflict appears, by (2) the cost and the count do not grow, by (1) no
    row is lost. The key of (4) strictly grows with each replacement, so chains end, at a column
    that is not dropped. Between the same slot's types (3) always holds: they share neighbours.
    """
    n = A.shape[1]
    At = A.T.tocsr()
    size = np.diff(At.indptr)
    overlap = (At @ At.T).tocoo()  # |rows(c) ∩ rows(d)|
    c, d, k = overlap.row, overlap.col, overlap.data
    ok = (c != d) & (k == size[c]) & (size[c] > 0) & (cost[d] <= cost[c])
    ok &= (size[d] > size[c]) | (cost[d] < cost[c]) | (d < c)
    c, d = c[ok], d[ok]
    if len(conflicts) and len(c):
        G = _conflict_graph(conflicts, n)
        deg = np.diff(G.indptr)
        common = np.asarray((G @ G)[d, c]).ravel()  # |N(d) ∩ N(c)|
        g_dc = np.asarray(G[d, c]).ravel()
        keep = deg[d] - g_dc == common
        c = c[keep]
    dominated = np.zeros(n, dtype=bool)
    dominated[c] = True
    return dominated | (size == 0)  # a column nobody sees is useless


def reduce_budget(cand: Candidates, cost: np.ndarray, budget: float, *, dominance: bool = True) -> tuple[CoverModel, np.ndarray]:
    """The budgeted covering instance of ``cand`` after exact reductions, and each kept column's cost.

    1. rows as :func:`~markeropt.formulations.cover.reduce_cover` makes them (poses that see nothing
       dropped, identical rows merged), without its cost-blind column dominance;
    2. columns whose cost exceeds the budget go, then dominated columns (:func:`budget_dominated`),
       repeated until none is (each round is exact for what the previous one left); rows are merged
       again, and rows left with no column dropped.
    """
    cost = np.asarray(cost, dtype=float)
    base = reduce_cover(cand, dominance=False)
    A = base.matrix()
    columns = np.flatnonzero(cost <= budget)
    conflicts = base.conflicts
    while True:  # dropping columns frees their neighbours, which may let more columns be dominated
        remap = np.full(A.shape[1], -1, dtype=np.int64)
        remap[columns] = np.arange(len(columns))
        sub = remap[conflicts]
        sub = sub[(sub >= 0).all(axis=1)].reshape(-1, 2)
        if not dominance:
            break
        gone = budget_dominated(A[:, columns], cost[columns], sub)
        if not gone.any():
            break
        columns = columns[~gone]
    conflicts = sub
    A = A[:, columns]
    nz = A.getnnz(axis=1) > 0  # rows seeing only dropped columns: too dear to ever count
    A2, w2, group2 = _aggregate_rows(A[nz], base.weight[nz])
    row_map = np.full(base.n_rows, -1, dtype=np.int64)
    row_map[nz] = group2
    row_of_pose = np.where(base.row_of_pose >= 0, row_map[np.maximum(base.row_of_pose, 0)], -1)
    run_row, run_first, run_stop = _csr_to_runs(A2)
    stats = dict(base.stats, columns_over_budget=int((cost > budget).sum()), columns_after_dominance=len(columns),
                 rows=A2.shape[0], nonzeros=int(A2.nnz), runs=len(run_row))
    model = replace(base, weight=w2, run_row=run_row, run_first=run_first, run_stop=run_stop, columns=columns,
                    conflicts=conflicts, row_of_pose=row_of_pose, stats=stats)
    return model, cost[columns]


def budget_rows(type_of: np.ndarray, type_cost: np.ndarray, budget: float, M: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Rows G x ≤ h over the columns: the budget, and the facets of the integer hull of type counts.

    A layout uses n_t = Σ_{c of type t} x_c markers of type t, an integer vector in
    N = {n ∈ ℤ^T, n ≥ 0 : Σ_t cost_t n_t ≤ B, Σ_t n_t ≤ M}. Every facet a·n ≤ b of conv(N) is therefore
    valid for every layout; as rows over x it reads Σ_c a_{type(c)} x_c ≤ b. N is enumerated (types
    that cannot afford one marker have no column left), each facet's right-hand side is recomputed as
    the exact maximum of a·n over N (so rounding in the hull cannot cut a layout off), and facets
    implied by x ≥ 0 are left out. The plain budget row is always included.
    """
    type_of = np.asarray(type_of, dtype=np.int64)
    type_cost = np.asarray(type_cost, dtype=float)
    G = [type_cost[type_of]]
    h = [float(budget)]
    used = np.unique(type_of)
    top = np.floor(budget / type_cost[used] + 1e-9).astype(np.int64)
    if M is not None:
        top = np.minimum(top, M)
    if len(used) and np.prod(top + 1.0) <= HULL_POINTS:
        grid = np.stack(np.meshgrid(*[np.arange(t + 1) for t in top], indexing="ij"), axis=-1).reshape(-1, len(used))
        ok = grid @ type_cost[used] <= budget * (1 + 1e-12)
        if M is not None:
            ok &= grid.sum(axis=1) <= M
        pts = grid[ok].astype(float)
        if len(used) == 1:
            facets = np.array([[1.0]])
        else:
            from scipy.spatial import ConvexHull  # N holds 0 and every unit vector: full-dimensional

            facets = ConvexHull(pts).equations[:, :-1]
            facets = facets[(facets > 1e-9).any(axis=1)]
        for a in np.unique(np.round(facets / np.abs(facets).max(axis=1, keepdims=True), 12), axis=0):
            coef = np.zeros(len(type_cost))
            coef[used] = a
            G.append(coef[type_of])
            h.append(float((pts @ a).max()) + 1e-9)
    return np.array(G), np.array(h)
