"""The compact placement model: a maximal covering problem over candidates (paper eqs. 12–13).

    maximise    Σ_r w_r z_r                                   (eq. 13, poses aggregated into rows r)
    subject to  z_r ≤ Σ_{c ∈ S_r} x_c        for every row r   (eq. 12: a pose counts if it sees a marker)
                Σ_c x_c ≤ M                                     (M markers; more never lowers coverage)
                x_a + x_b ≤ 1                for conflicting a, b (min separation on one face)
                x ∈ {0, 1}^C,  z ∈ [0, 1]^R

S_r is a union of *runs* of consecutive candidates on a face (a pose sees intervals of a wall), so
with prefix sums Y_c = Σ_{i<c} x_i a run [a, b) costs two non-zeros: Σ_{a≤i<b} x_i = Y_b − Y_a.

This module holds the model data (:class:`CoverModel`) and its reductions (:func:`reduce_cover`) —
exact, they never change the optimum. The solver objects are built in :mod:`markeropt.solvers.highs_model`
(:func:`~markeropt.solvers.highs_model.build_highs`, arrays straight into highspy, and
:func:`~markeropt.solvers.highs_model.build_pyomo`, readable, named after the paper).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from markeropt.candidates.candidates import Candidates

__all__ = ["CoverModel", "reduce_cover", "restrict_columns"]


@dataclass(frozen=True, eq=False)
class CoverModel:
    """A covering instance: rows (aggregated poses) × columns (kept candidates), as runs.

    Attributes
    ----------
    weight : (R,) row weights (sum of the weights of the poses merged into the row).
    run_row, run_first, run_stop : row r sees columns ``run_first[i] ≤ c < run_stop[i]`` for runs i of r.
    columns : (C,) index of each column in the original candidate set.
    conflicts : (n, 2) column pairs that cannot both take a marker.
    row_of_pose : (K,) row of each original pose, −1 for poses that see no candidate.
    stats : what the reductions did.
    """

    weight: np.ndarray
    run_row: np.ndarray
    run_first: np.ndarray
    run_stop: np.ndarray
    columns: np.ndarray
    conflicts: np.ndarray
    row_of_pose: np.ndarray
    total_weight: float
    stats: dict = field(default_factory=dict)

    @property
    def n_rows(self) -> int:
        return len(self.weight)

    @property
    def n_cols(self) -> int:
        return len(self.columns)

    def matrix(self) -> sp.csr_matrix:
        """R × C 0/1 incidence."""
        return _runs_to_csr(self.run_row, self.run_first, self.run_stop, self.n_rows, self.n_cols)

    def covered_weight(self, cols) -> float:
        """Σ w_r over rows that see at least one of the columns ``cols``."""
        x = np.zeros(self.n_cols)
        x[np.asarray(cols, dtype=np.int64)] = 1
        return float(self.weight[self.matrix() @ x > 0.5].sum())


def _runs_to_csr(row, first, stop, n_rows, n_cols) -> sp.csr_matrix:
    length = stop - first
    rows = np.repeat(row, length)
    cols = np.repeat(first - (np.cumsum(length) - length), length) + np.arange(int(length.sum()))
    A = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_rows, n_cols))
    A.sum_duplicates()
    A.data[:] = 1.0
    return A


def _csr_to_runs(A: sp.csr_matrix):
    """Maximal runs of consecutive column indices in each row of a 0/1 CSR matrix."""
    A = A.tocsr()
    A.sort_indices()
    row = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
    col = A.indices.astype(np.int64)
    start = np.ones(len(col), dtype=bool)
    start[1:] = (row[1:] != row[:-1]) | (col[1:] != col[:-1] + 1)
    s = np.flatnonzero(start)
    e = np.append(s[1:], len(col))
    if not len(col):  # no entry at all (no candidate, or none seen)
        return row[:0], col[:0], col[:0]
    return row[s], col[s], col[e - 1] + 1


def _aggregate_rows(A: sp.csr_matrix, w: np.ndarray):
    """Merge identical rows, adding their weights. Exact: hash, then verify every merge."""
    rng = np.random.default_rng(12345)
    keys = np.column_stack([A @ rng.standard_normal(A.shape[1]), A @ rng.standard_normal(A.shape[1]), np.diff(A.indptr)])
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    rep = first[inverse]  # representative of each row
    diff = A - A[rep]
    bad = np.flatnonzero(diff.getnnz(axis=1) > 0)  # hash collisions (never seen): keep them apart
    group = inverse.copy()
    if len(bad):
        group[bad] = len(first) + np.arange(len(bad))
        first = np.concatenate([first, bad])
    weight = np.bincount(group, weights=w, minlength=len(first))
    return A[first], weight, group


def _dominated_columns(A: sp.csr_matrix, w: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Columns c whose rows are a subset of another column d's rows (both without conflicts).

    Replacing c by d in any layout covers at least as much, so some optimum never uses c. Among
    identical columns the lowest index is kept.
    """
    At = A.T.tocsr()
    size = np.diff(At.indptr)
    overlap = (At @ At.T).tocoo()  # |rows(c) ∩ rows(d)|
    c, d, n = overlap.row, overlap.col, overlap.data
    sub = (c != d) & (n == size[c]) & free[c] & free[d] & (size[c] > 0)
    strict = sub & ((size[d] > size[c]) | (d < c))
    dominated = np.zeros(A.shape[1], dtype=bool)
    dominated[c[strict]] = True
    dominated |= size == 0  # a column nobody sees is useless
    # Keep any column that dominates (chains are fine: the top of each chain survives).
    return dominated


def reduce_cover(cand: Candidates, *, aggregate: bool = True, dominance: bool = True) -> CoverModel:
    """The covering instance of ``cand`` after exact reductions.

    1. poses that see no candidate are dropped (they can never count);
    2. identical rows are merged, their weights added;
    3. dominated columns (seen by a subset of another's poses; no conflicts) are dropped, then rows
       are merged again.
    The optimum (in covered weight) is unchanged; :attr:`CoverModel.stats` counts what went.
    """
    A = cand.matrix().astype(np.float64)
    w = cand.weight.astype(float)
    K, C = A.shape
    seen = np.flatnonzero(A.getnnz(axis=1) > 0)
    row_of_pose = np.full(K, -1, dtype=np.int64)
    A, wr = A[seen], w[seen]
    group = np.arange(len(seen))
    stats = {"poses": K, "candidates": C, "poses_seeing_nothing": K - len(seen)}
    if aggregate:
        A, wr, group = _aggregate_rows(A, wr)
    stats["rows_after_aggregation"] = A.shape[0]
    columns = np.arange(C)
    conflicts = cand.conflicts
    if dominance:
        free = np.ones(C, dtype=bool)
        free[conflicts.ravel()] = False
        keep = ~_dominated_columns(A, wr, free)
        columns = np.flatnonzero(keep)
        remap = np.full(C, -1, dtype=np.int64)
        remap[columns] = np.arange(len(columns))
        A = A[:, columns]
        conflicts = remap[conflicts]
        conflicts = conflicts[(conflicts >= 0).all(axis=1)]
        if aggregate:
            nz = A.getnnz(axis=1) > 0  # cannot happen (a row's columns have a dominating survivor)
            A, wr2, group2 = _aggregate_rows(A[nz], wr[nz])
            group = group2[np.cumsum(nz) - 1][group]
            wr = wr2
    stats["columns_after_dominance"] = len(columns)
    stats["rows"] = A.shape[0]
    row_of_pose[seen] = group
    run_row, run_first, run_stop = _csr_to_runs(A)
    stats["nonzeros"] = int(A.nnz)
    stats["runs"] = len(run_row)
    return CoverModel(
        weight=wr,
        run_row=run_row,
        run_first=run_first,
        run_stop=run_stop,
        columns=columns,
        conflicts=conflicts.reshape(-1, 2),
        row_of_pose=row_of_pose,
        total_weight=float(w.sum()),
        stats=stats,
    )


def restrict_columns(model: CoverModel, keep: np.ndarray) -> CoverModel:
    """``model`` with only the columns ``keep`` (a boolean mask), in order: rows that see none of them
    dropped, identical rows merged again. ``columns`` maps to the original candidates, as before;
    the optimum over the kept columns is unchanged."""
    keep = np.asarray(keep, dtype=bool)
    A = model.matrix()[:, np.flatnonzero(keep)]
    seen = np.flatnonzero(A.getnnz(axis=1) > 0)
    A, w, group = _aggregate_rows(A[seen], model.weight[seen])
    row = np.full(model.n_rows, -1, dtype=np.int64)
    row[seen] = group
    row_of_pose = np.where(model.row_of_pose >= 0, row[np.maximum(model.row_of_pose, 0)], -1)
    rank = np.cumsum(keep) - 1
    cf = model.conflicts.reshape(-1, 2)
    cf = rank[cf[keep[cf].all(axis=1)]] if len(cf) else cf
    run_row, run_first, run_stop = _csr_to_runs(A)
    return CoverModel(weight=w, run_row=run_row, run_first=run_first, run_stop=run_stop,
                      columns=model.columns[keep], conflicts=np.asarray(cf, dtype=np.int64).reshape(-1, 2),
                      row_of_pose=row_of_pose, total_weight=model.total_weight,
                      stats={"rows": A.shape[0], "columns": int(keep.sum()), "nonzeros": int(A.nnz)})
