"""Turning the models of :mod:`markeropt.formulations` into solver objects: ``highspy.Highs`` instances
built from arrays and the readable Pyomo form of the covering model.

The formulations hold the model data (:class:`~markeropt.formulations.cover.CoverModel`, the floors
of :mod:`~markeropt.formulations.multicover`) and the exact reductions; this module is the plumbing
that hands them to a solver.

The covering model (paper eqs. 12–13; :mod:`markeropt.formulations.cover`):

    maximise    Σ_r w_r z_r
    subject to  z_r ≤ Σ_{c ∈ S_r} x_c   for every row r,   Σ_c x_c ≤ M,   x_a + x_b ≤ 1 for conflicts.

Two builders of it: :func:`build_highs` (arrays straight into highspy) and :func:`build_pyomo`
(readable, named after the paper; slower to translate).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from markeropt.formulations.cover import CoverModel
from markeropt.formulations.multicover import Floor

__all__ = ["new_highs", "pass_model", "build_highs", "build_pyomo", "build_multicover_highs"]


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
    ptr, idx, val = _cover_rows_prefix(model, z0, y0) if prefix else _cover_rows(model, x0, z0)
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

    integer = np.zeros(n, dtype=bool)
    integer[x0 : x0 + C] = True
    h = pass_model(cost, lb, ub, np.append(start, len(index)), index, value, lo_r, hi_r, maximise=True,
                   integer=integer)
    return h, {"x": x0, "z": z0, "Y": y0 if prefix else None, "n_cols": n, "n_rows": len(lo_r)}


def _cover_rows_prefix(model: CoverModel, z0: int, y0: int):
    """Rows z_r − Σ_runs (Y_b − Y_a) ≤ 0 as CSR parts (ptr, idx, val): [z_r, Y_b..., Y_a...], [1, −1..., +1...]."""
    R = model.n_rows
    order = np.argsort(model.run_row, kind="stable")
    rr, ra, rb = model.run_row[order], model.run_first[order], model.run_stop[order]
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
    return ptr, idx, val


def _cover_rows(model: CoverModel, x0: int, z0: int):
    """Rows z_r − Σ_{c∈S_r} x_c ≤ 0 as CSR parts (ptr, idx, val)."""
    R = model.n_rows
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
    return ptr, idx, val


def pass_model(cost, col_lower, col_upper, starts, index, value, row_lower, row_upper, *, maximise: bool, integer):
    """A silent ``highspy.Highs`` holding the MIP given row-wise: ``starts`` (with the final entry),
    ``index``, ``value``; ``integer`` marks the integer columns."""
    import highspy

    lp = highspy.HighsLp()
    lp.num_col_ = len(cost)
    lp.num_row_ = len(row_lower)
    lp.col_cost_ = cost
    lp.col_lower_ = col_lower
    lp.col_upper_ = col_upper
    lp.row_lower_ = row_lower
    lp.row_upper_ = row_upper
    lp.sense_ = highspy.ObjSense.kMaximize if maximise else highspy.ObjSense.kMinimize
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_ = np.asarray(starts).astype(np.int32)
    lp.a_matrix_.index_ = np.asarray(index).astype(np.int32)
    lp.a_matrix_.value_ = np.asarray(value).astype(float)
    lp.integrality_ = [highspy.HighsVarType.kInteger if b else highspy.HighsVarType.kContinuous for b in integer]
    h = new_highs()
    h.passModel(lp)
    return h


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


def build_multicover_highs(model: CoverModel, *, objective: dict[int, float] | None, M: int | None,
                           floors: tuple[Floor, ...] = ()):
    """The multi-cover model (:mod:`markeropt.formulations.multicover`) as a ``highspy.Highs`` instance, from arrays.

    ``objective`` maps q → α_q (maximise Σ α_q Σ w y^q); None minimises the number of markers.
    Returns (highs, layout): ``layout["x"]`` is the first x column, ``layout["y"][q]`` the pair
    (first y^q column, the model rows that have one).
    """
    import highspy

    A = model.matrix().tocsr()
    C = model.n_cols
    size = np.diff(A.indptr)
    levels = sorted(set(objective or {}) | {f.q for f in floors})
    ys, n = {}, C
    for q in levels:
        # a row seeing fewer than q candidates, or any row when fewer than q markers are allowed, never counts
        rows = np.flatnonzero(size >= q) if M is None or q <= M else np.zeros(0, dtype=np.int64)
        ys[q] = (n, rows)
        n += len(rows)
    inf = highspy.kHighsInf
    cost = np.zeros(n)
    integer = np.zeros(n, dtype=bool)
    integer[:C] = True
    if objective is None:
        cost[:C] = 1.0
    for q, (y0, rows) in ys.items():
        if objective:
            cost[y0 : y0 + len(rows)] = objective.get(q, 0.0) * model.weight[rows]
        integer[y0 : y0 + len(rows)] = q >= 2
    blocks, lo, hi = [], [], []
    if levels:
        # one cover row per row r: Σ_i (l_i − l_{i−1})·y^{l_i}_r − Σ_{S_r} x ≤ 0, and y^{l_i} ≤ y^{l_{i−1}}
        base = ys[levels[0]][1]
        at = np.full(model.n_rows, -1)
        at[base] = np.arange(len(base))
        r_idx, c_idx, val = [], [], []
        chain_r, chain_c, chain_v, n_chain = [], [], [], 0
        prev = 0
        for i, q in enumerate(levels):
            y0, rows = ys[q]
            r_idx.append(at[rows])
            c_idx.append(y0 + np.arange(len(rows)))
            val.append(np.full(len(rows), float(q - prev)))
            if i:
                p0, prows = ys[levels[i - 1]]
                where = np.full(model.n_rows, -1)
                where[prows] = np.arange(len(prows))
                k = np.arange(len(rows))
                chain_r += [n_chain + k, n_chain + k]
                chain_c += [y0 + k, p0 + where[rows]]
                chain_v += [np.ones(len(rows)), -np.ones(len(rows))]
                n_chain += len(rows)
            prev = q
        Y = sp.csr_matrix((np.concatenate(val), (np.concatenate(r_idx), np.concatenate(c_idx))), shape=(len(base), n))
        blocks.append(Y - sp.hstack([A[base], sp.csr_matrix((len(base), n - C))], format="csr"))
        lo.append(np.full(len(base), -inf))
        hi.append(np.zeros(len(base)))
        if n_chain:
            blocks.append(sp.csr_matrix((np.concatenate(chain_v), (np.concatenate(chain_r), np.concatenate(chain_c))),
                                        shape=(n_chain, n)))
            lo.append(np.full(n_chain, -inf))
            hi.append(np.zeros(n_chain))
    if M is not None:
        blocks.append(sp.csr_matrix((np.ones(C), (np.zeros(C, int), np.arange(C))), shape=(1, n)))
        lo.append([-inf])
        hi.append([float(M)])
    cf = model.conflicts
    if len(cf):
        r = np.repeat(np.arange(len(cf)), 2)
        blocks.append(sp.csr_matrix((np.ones(2 * len(cf)), (r, cf.ravel())), shape=(len(cf), n)))
        lo.append(np.full(len(cf), -inf))
        hi.append(np.ones(len(cf)))
    for f in floors:
        y0, rows = ys[f.q]
        row = np.zeros(n)
        row[y0 : y0 + len(rows)] = f.weight[rows]
        blocks.append(sp.csr_matrix(row[None, :]))
        lo.append([float(f.required)])
        hi.append([inf])
    Mat = sp.vstack(blocks, format="csr") if blocks else sp.csr_matrix((0, n))
    Mat.sort_indices()

    row_lo = np.concatenate([np.asarray(v, float) for v in lo]) if lo else np.zeros(0)
    row_hi = np.concatenate([np.asarray(v, float) for v in hi]) if hi else np.zeros(0)
    h = pass_model(cost, np.zeros(n), np.ones(n), Mat.indptr, Mat.indices, Mat.data, row_lo, row_hi,
                   maximise=objective is not None, integer=integer)
    return h, {"x": 0, "y": ys, "n_cols": n, "n_rows": Mat.shape[0]}
