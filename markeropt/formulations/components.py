"""The independent parts of a covering model: connected components of its rows, columns and conflicts.

Two columns are in one part when some row sees both, or when they conflict (the separation on one
face), transitively; a row is in the part of the columns it sees. Parts share no row and no conflict,
so a layout's covered weight is the sum of its parts' and the covering MILP (paper eqs. 12–13) over
the whole model is the best way to share the M markers among the parts' coverage curves
c_i(m) = the optimum of part i with m markers (:mod:`markeropt.solvers.decompose`).

On a floor plan closed doors and walls separate the rooms, so the parts are rooms, corridors, or
smaller: a stretch of wall no pose sees is a part of its own, worth nothing.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from markeropt.formulations.cover import CoverModel

__all__ = ["Part", "model_parts", "sub_model"]


@dataclass(frozen=True, eq=False)
class Part:
    """One independent part of a :class:`CoverModel`: its rows and columns (indices into the model,
    ascending), their covered weight if every column were chosen (``weight``), and the part's own
    model (:func:`sub_model`)."""

    rows: np.ndarray
    cols: np.ndarray
    weight: float
    model: CoverModel


def _labels(model: CoverModel) -> tuple[int, np.ndarray, np.ndarray]:
    """(n, column labels, row labels) of the components of rows ∪ columns with the model's edges."""
    R, C = model.n_rows, model.n_cols
    A = model.matrix()
    cf = model.conflicts.reshape(-1, 2)
    # one graph on R + C nodes: row–column incidences and column–column conflicts
    Ac = A.tocoo()
    u = np.concatenate([Ac.row, R + cf[:, 0]])
    v = np.concatenate([R + Ac.col, R + cf[:, 1]])
    G = sp.coo_matrix((np.ones(len(u)), (u, v)), shape=(R + C, R + C))
    n, label = connected_components(G, directed=False)
    return n, label[R:], label[:R]


def sub_model(model: CoverModel, rows: np.ndarray, cols: np.ndarray) -> CoverModel:
    """The model restricted to ``rows`` and ``cols``, columns renumbered in order. A row's runs are
    clipped to ``cols`` (the columns of ``cols`` inside one run of consecutive columns are consecutive
    once renumbered); a row left seeing nothing is kept with no run. ``columns`` keeps the original
    candidate indices and ``total_weight`` the whole model's, so values add up across parts."""
    rows, cols = np.asarray(rows, dtype=np.int64), np.sort(np.asarray(cols, dtype=np.int64))
    row_rank = np.full(model.n_rows, -1, dtype=np.int64)
    row_rank[rows] = np.arange(len(rows))
    col_rank = np.full(model.n_cols, -1, dtype=np.int64)
    col_rank[cols] = np.arange(len(cols))
    keep = row_rank[model.run_row] >= 0
    new_first = np.searchsorted(cols, model.run_first[keep])
    new_stop = np.searchsorted(cols, model.run_stop[keep])
    some = new_stop > new_first
    run_row, run_first, run_stop = _merge_runs(row_rank[model.run_row[keep]][some], new_first[some], new_stop[some])
    cf = col_rank[model.conflicts.reshape(-1, 2)]
    cf = cf[(cf >= 0).all(axis=1)]
    pose_row = model.row_of_pose
    row_of_pose = np.where(pose_row >= 0, row_rank[np.maximum(pose_row, 0)], -1)
    return CoverModel(weight=model.weight[rows], run_row=run_row, run_first=run_first,
                      run_stop=run_stop, columns=model.columns[cols], conflicts=cf.reshape(-1, 2),
                      row_of_pose=row_of_pose, total_weight=model.total_weight,
                      stats={"rows": len(rows), "columns": len(cols)})


def _merge_runs(row: np.ndarray, first: np.ndarray, stop: np.ndarray):
    """Runs of one row that touch or overlap once clipped (the columns between them left out) as one
    run: a model's runs are maximal, and the prefix form would otherwise hold a prefix sum twice in
    a row (HiGHS refuses duplicate entries)."""
    if len(row) == 0:
        return row, first, stop
    order = np.lexsort((first, row))
    row, first, stop = row[order], first[order], stop[order]
    new_row = np.r_[True, row[1:] != row[:-1]]
    # the furthest stop so far within each row: a running maximum, the rows offset apart
    offset = (np.cumsum(new_row) - 1) * (int(stop.max()) + 1)
    reach = np.maximum.accumulate(stop + offset) - offset
    new = new_row.copy()
    new[1:] |= first[1:] > reach[:-1]
    starts = np.flatnonzero(new)
    ends = np.r_[starts[1:], len(row)] - 1
    return row[starts], first[starts], reach[ends]


def model_parts(model: CoverModel) -> list[Part]:
    """The independent parts of ``model``, heaviest first (ties by first column). A column no row
    sees is a part of its own, of weight 0, unless a conflict joins it to another."""
    n, col_label, row_label = _labels(model)
    weight = np.bincount(row_label, weights=model.weight, minlength=n)
    has_col = np.bincount(col_label, minlength=n) > 0
    order_c = np.argsort(col_label, kind="stable")
    order_r = np.argsort(row_label, kind="stable")
    cb = np.searchsorted(col_label[order_c], np.arange(n + 1))
    rb = np.searchsorted(row_label[order_r], np.arange(n + 1))
    labels = [k for k in range(n) if has_col[k]]  # a row always sees a column: no column, no part
    first_col = {k: int(order_c[cb[k]]) for k in labels}
    labels.sort(key=lambda k: (-weight[k], first_col[k]))
    parts = []
    for k in labels:
        rows, cols = np.sort(order_r[rb[k]:rb[k + 1]]), np.sort(order_c[cb[k]:cb[k + 1]])
        parts.append(Part(rows, cols, float(weight[k]), sub_model(model, rows, cols)))
    return parts
