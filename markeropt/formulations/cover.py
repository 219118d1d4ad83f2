"""The compact placement model: a maximal covering problem over candidates (paper eqs. 12–13).

    maximise    Σ_r w_r z_r                                   (eq. 13, poses aggregated into rows r)
    subject to  z_r ≤ Σ_{c ∈ S_r} x_c        for every row r   (eq. 12: a pose counts if it sees a marker)
                Σ_c x_c ≤ M                                     (M markers; more never lowers coverage)
                x_a + x_b ≤ 1                for conflicting a, b (min separation on one face)
                x ∈ {0, 1}^C,  z ∈ [0, 1]^R

S_r is a union of *runs* of consecutive candidates on a face (a pose sees intervals of a wall), so
with prefix sums Y_c = Σ_{i<c} x_i a run [a, b) costs two non-zeros: Σ_{a≤i<b} x_i = Y_b − Y_a.

This module holds the reductions (:func:`reduce_cover`) — exact, they never change the optimum — and
two builders of the same model: :func:`build_highs` (arrays straight into highspy) and
:func:`build_pyomo` (readable, named after the paper; slower to translate).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from markeropt.candidates.candidates import Candidates

__all__ = ["CoverModel", "reduce_cover", "build_highs", "build_pyomo", "new_highs"]


def new_highs():
    """A silent ``highspy.Highs``. HiGHS prints a banner on file descriptor 1 when the first instance
    of a process is made; it is sent to stderr so that stdout carries results only."""
    import os
    import sys

    import highspy

    try:
        sys.stdout.flush()
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real stdout (captured): nothing to protect
        fd = None
    saved = os.dup(fd) if fd is not None else None
    try:
        if fd is not None:
            os.dup2(sys.stderr.fileno(), fd)
        h = highspy.Highs()
    finally:
        if saved is not None:
            os.dup2(saved, fd)
            os.close(saved)
    h.setOptionValue("output_flag", False)
    return h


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


def build_highs(model: CoverModel, M: int, *, prefix: bool = False):
    """The model as a ``highspy.Highs`` instance (maximisation), built from arrays in one pass.

    Columns: x_0..x_{C−1} (binary), z_0..z_{R−1} (continuous in [0, 1]), and with ``prefix`` the
    prefix sums Y_0..Y_C (continuous; Y_0 = 0, Y_C ≤ M). Returns (highs, layout) where ``layout``
    gives the column offsets of x, z and Y.
    """
    import highspy

    C, R = model.n_cols, model.n_rows
    nY = C + 1 if prefix else 0
    n = C + R + nY
    x0, z0, y0 = 0, C, C + R
    inf = highspy.kHighsInf
    lb = np.zeros(n)
    ub = np.ones(n)
    ub[y0:] = M
    cost = np.zeros(n)
    cost[z0 : z0 + R] = model.weight
    # Cover rows (eq. 12): z_r − Σ_{c∈S_r} x_c ≤ 0, or z_r − Σ_runs (Y_b − Y_a) ≤ 0
    order = np.argsort(model.run_row, kind="stable")
    rr, ra, rb = model.run_row[order], model.run_first[order], model.run_stop[order]
    if prefix:
        # each row: [z_r, Y_b..., Y_a...] with coefficients [1, −1..., +1...]
        counts = np.bincount(rr, minlength=R)
        per = 1 + 2 * counts
        ptr = np.concatenate([[0], np.cumsum(per)])
        idx = np.empty(ptr[-1], dtype=np.int32)
        val = np.empty(ptr[-1])
        idx[ptr[:-1]] = z0 + np.arange(R)
        val[ptr[:-1]] = 1.0
        run_ptr = np.concatenate([[0], np.cumsum(counts)])
        pos = ptr[rr] + 1 + 2 * (np.arange(len(rr)) - run_ptr[rr])
        idx[pos], val[pos] = y0 + rb, -1.0
        idx[pos + 1], val[pos + 1] = y0 + ra, 1.0
    else:
        A = model.matrix()
        per = 1 + np.diff(A.indptr)
        ptr = np.concatenate([[0], np.cumsum(per)])
        idx = np.empty(ptr[-1], dtype=np.int32)
        val = np.full(ptr[-1], -1.0)
        idx[ptr[:-1]] = z0 + np.arange(R)
        val[ptr[:-1]] = 1.0
        mask = np.ones(ptr[-1], dtype=bool)
        mask[ptr[:-1]] = False
        idx[mask] = x0 + A.indices
    cover_lo = np.full(R, -inf)
    cover_hi = np.zeros(R)
    # Budget Σx ≤ M (or Y_C ≤ M), linking rows Y_{c+1} − Y_c − x_c = 0, conflicts x_a + x_b ≤ 1:
    # appended to the cover rows as one CSR
    all_ptr, all_idx, all_val, lo_parts, hi_parts = [ptr], [idx], [val], [cover_lo], [cover_hi]
    base = ptr[-1]

    def append(rows_idx, rows_val, lo, hi, per_row):
        nonlocal base
        n_rows = len(lo)
        all_ptr.append(base + per_row * np.arange(1, n_rows + 1))
        all_idx.append(np.asarray(rows_idx, dtype=np.int32).ravel())
        all_val.append(np.asarray(rows_val, dtype=float).ravel())
        lo_parts.append(lo)
        hi_parts.append(hi)
        base += per_row * n_rows

    if prefix and C:
        ub[y0] = 0.0  # Y_0 = 0
        c = np.arange(C)
        append(np.column_stack([y0 + c + 1, y0 + c, x0 + c]), np.tile([1.0, -1.0, -1.0], (C, 1)), np.zeros(C), np.zeros(C), 3)
    budget_idx = np.array([y0 + C], dtype=np.int32) if prefix else np.arange(C, dtype=np.int32)
    append(budget_idx, np.ones(len(budget_idx)), np.array([-inf]), np.array([float(M)]), len(budget_idx))
    cf = model.conflicts
    if len(cf):
        append(x0 + cf, np.ones(2 * len(cf)), np.full(len(cf), -inf), np.ones(len(cf)), 2)
    start = np.concatenate(all_ptr)[:-1].astype(np.int32)
    index = np.concatenate(all_idx).astype(np.int32)
    value = np.concatenate(all_val)
    lo_r = np.concatenate(lo_parts)
    hi_r = np.concatenate(hi_parts)

    lp = highspy.HighsLp()
    lp.num_col_ = n
    lp.num_row_ = len(lo_r)
    lp.col_cost_ = cost
    lp.col_lower_ = lb
    lp.col_upper_ = ub
    lp.row_lower_ = lo_r
    lp.row_upper_ = hi_r
    lp.sense_ = highspy.ObjSense.kMaximize
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_ = np.append(start, len(index)).astype(np.int32)
    lp.a_matrix_.index_ = index
    lp.a_matrix_.value_ = value
    integrality = [highspy.HighsVarType.kContinuous] * n
    for c in range(C):
        integrality[x0 + c] = highspy.HighsVarType.kInteger
    lp.integrality_ = integrality
    h = new_highs()
    h.passModel(lp)
    return h, {"x": x0, "z": z0, "Y": y0 if prefix else None, "n_cols": n, "n_rows": len(lo_r)}


def build_pyomo(model: CoverModel, M: int):
    """The same model in Pyomo, with the paper's names: readable, and a cross-check of the arrays.

    Components: ``x[c]`` marker at candidate c (the slot form of G_ij, λ_i), ``z[r]`` (eq. 12),
    ``cover[r]`` (eq. 12), ``budget`` (eq. 2 summed over markers), ``separation[p]``, ``coverage``
    (eq. 13).
    """
    import pyomo.environ as pyo

    A = model.matrix().tocsr()
    m = pyo.ConcreteModel(name="marker placement (paper eqs. 12-13 over candidates)")
    m.C = pyo.RangeSet(0, model.n_cols - 1)
    m.R = pyo.RangeSet(0, model.n_rows - 1)
    m.P = pyo.RangeSet(0, len(model.conflicts) - 1)
    m.x = pyo.Var(m.C, domain=pyo.Binary, doc="1 if a marker is placed at candidate c")
    m.z = pyo.Var(m.R, bounds=(0, 1), doc="eq. 12: 1 if the poses of row r see a marker")

    @m.Objective(sense=pyo.maximize, doc="eq. 13: covered pose weight")
    def coverage(m):
        return sum(float(model.weight[r]) * m.z[r] for r in m.R)

    @m.Constraint(m.R, doc="eq. 12: a row counts only if one of its candidates holds a marker")
    def cover(m, r):
        cols = A.indices[A.indptr[r] : A.indptr[r + 1]]
        return m.z[r] <= sum(m.x[int(c)] for c in cols)

    @m.Constraint(doc="M markers (eq. 2 summed over i); placing fewer never covers more")
    def budget(m):
        return sum(m.x[c] for c in m.C) <= M

    @m.Constraint(m.P, doc="min separation: two candidates too close on one face")
    def separation(m, p):
        a, b = model.conflicts[p]
        return m.x[int(a)] + m.x[int(b)] <= 1

    return m
