"""Beyond eq. 13: redundancy (poses seeing ≥ q markers), fewest markers for a target, coverage floors.

Over the rows r (aggregated poses) and columns c (candidates) of a :class:`CoverModel`, with one
indicator family y^q per view level q in use:

    y^1_r ≤ Σ_{c ∈ S_r} x_c,       y^1_r ∈ [0, 1]      (eq. 12; continuous is exact, see below)
    q·y^q_r ≤ Σ_{c ∈ S_r} x_c,     y^q_r ∈ {0, 1}      (q ≥ 2: row r sees at least q markers)

With several levels l_1 < l_2 < ... in use, their cover rows are chained into one per row,

    Σ_i (l_i − l_{i−1})·y^{l_i}_r ≤ Σ_{c ∈ S_r} x_c,    y^{l_i}_r ≤ y^{l_{i−1}}_r    (l_0 = 0),

exact at integral x (the y's of a row are then 1 up to the largest l_i ≤ Σ x, and the binary
y^{l_i} = 1 forces every lower one to 1, so Σ x ≥ l_i), half the non-zeros of separate rows, and
tighter: with one marker in view, y^1 + y^2 ≤ 1 where separate rows allow y^1 = 1, y^2 = ½.
    Σ_r v_r y^q_r ≥ b               for every floor (q, v, b)   (target coverage, must-cover zones)
    Σ_c x_c ≤ M                     (when M is given)
    x_a + x_b ≤ 1                   for conflicting a, b (min separation)

and the objective either  max Σ_q α_q Σ_r w_r y^q_r  (α = {q: 1}: q-coverage; {1: 1, q: λ}: weighted)
or  min Σ_c x_c  (set-cover form: the fewest markers that meet every floor).

Why y^1 may stay continuous and y^q (q ≥ 2) may not: at an integral x, Σ_{S_r} x is a whole number,
so y^1 ≤ min(1, Σ x) allows exactly the 0/1 indicator; and every objective and floor above rewards
large y, so an optimum sets y^1 to it. For q ≥ 2, q·y ≤ Σ x allows y = 1/q, 2/q, ... with fewer
than q markers: y^q must be declared binary.

Exact reductions (:func:`multicover_model`): identical rows merge (their indicators are equal at
every x; floor weights add up like the objective's); rows seeing fewer than q columns get no y^q
(they can never see q markers), and with M < q no row does; columns seen by nobody go. Column
dominance (drop c when another conflict-free column d sees a superset of its rows) is kept only when
every level in use is q = 1: replacing c by d can then only add covered rows. For q ≥ 2 it is not valid — an optimum may need
both c and d on the same rows (two views), and d cannot stand in for c when d is already chosen.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from markeropt.candidates.candidates import Candidates
from markeropt.formulations.cover import CoverModel, new_highs, reduce_cover

__all__ = ["Floor", "multicover_model", "floor_weights", "build_multicover_highs", "views_per_row", "start_values"]


@dataclass(frozen=True, eq=False)
class Floor:
    """A coverage floor: Σ_r weight_r · [row r sees ≥ q markers] ≥ required."""

    q: int
    weight: np.ndarray  # (R,) per model row
    required: float
    label: str


def multicover_model(cand: Candidates, levels) -> CoverModel:
    """The reduced covering instance for the view levels ``levels`` (dominance only if all are 1)."""
    return reduce_cover(cand, dominance=set(levels) <= {1})


def floor_weights(model: CoverModel, pose_weight: np.ndarray) -> np.ndarray:
    """A per-pose weight vector summed onto the model's rows (poses that see nothing drop out)."""
    seen = model.row_of_pose >= 0
    return np.bincount(model.row_of_pose[seen], weights=np.asarray(pose_weight, float)[seen], minlength=model.n_rows)


def views_per_row(model: CoverModel, cols) -> np.ndarray:
    """(R,) how many of the columns ``cols`` each row sees."""
    x = np.zeros(model.n_cols)
    x[np.asarray(cols, dtype=np.int64)] = 1.0
    return model.matrix() @ x


def build_multicover_highs(model: CoverModel, *, objective: dict[int, float] | None, M: int | None,
                           floors: tuple[Floor, ...] = ()):
    """The model above as a ``highspy.Highs`` instance, from arrays.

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

    lp = highspy.HighsLp()
    lp.num_col_ = n
    lp.num_row_ = Mat.shape[0]
    lp.col_cost_ = cost
    lp.col_lower_ = np.zeros(n)
    lp.col_upper_ = np.ones(n)
    lp.row_lower_ = np.concatenate([np.asarray(v, float) for v in lo]) if lo else np.zeros(0)
    lp.row_upper_ = np.concatenate([np.asarray(v, float) for v in hi]) if hi else np.zeros(0)
    lp.sense_ = highspy.ObjSense.kMinimize if objective is None else highspy.ObjSense.kMaximize
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_ = Mat.indptr.astype(np.int32)
    lp.a_matrix_.index_ = Mat.indices.astype(np.int32)
    lp.a_matrix_.value_ = Mat.data.astype(float)
    lp.integrality_ = [highspy.HighsVarType.kInteger if b else highspy.HighsVarType.kContinuous for b in integer]
    h = new_highs()
    h.passModel(lp)
    return h, {"x": 0, "y": ys, "n_cols": n, "n_rows": Mat.shape[0]}


def start_values(model: CoverModel, layout: dict, cols) -> np.ndarray:
    """The full column vector (x and every y^q) of the layout ``cols``, for a HiGHS start."""
    sol = np.zeros(layout["n_cols"])
    sol[np.asarray(cols, dtype=np.int64)] = 1.0
    views = views_per_row(model, cols)
    for q, (y0, rows) in layout["y"].items():
        sol[y0 : y0 + len(rows)] = views[rows] >= q
    return sol
