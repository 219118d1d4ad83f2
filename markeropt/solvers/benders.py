"""Branch-and-Benders-cut for the covering model, with HiGHS solving every node LP.

After Cordeau, Furini & Ljubić, "Benders decomposition for very large scale partial set covering and
maximal covering location problems", EJOR 274 (2019) 1–16, doi:10.1016/j.ejor.2018.09.024.

The pose rows are projected out. The master has only the C slot columns x and one θ:

    maximise θ   s.t.  θ ≤ Σ_{r∈H} w_r + Σ_c g^H_c x_c   for cuts H,   Σ x ≤ M,   conflicts,   0 ≤ x ≤ 1,

where a cut H ⊆ rows has g^H = Aᵀ(w·1[r ∉ H]). Every cut is valid: w_r z_r ≤ w_r·min(1, A_r x) is at
most w_r when r ∈ H and at most w_r·A_r x otherwise. At a point x̄ the cut H = {r : A_r x̄ ≥ 1} is
tight, so separating it until θ̄ = Σ_r w_r min(1, A_r x̄) makes the master LP at a node equal the
node's LP relaxation of the full model — with a node LP of C + 1 columns instead of C + R.

HiGHS re-solves each node LP from the previous basis (dual simplex after bound changes and new cut
rows); the tree (best-bound first, diving ties) and the cuts are ours. The bound reported is the
largest node bound still open, so it is proven as soon as the loop stops, whatever stopped it.
"""
from __future__ import annotations

import heapq
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..formulations.cover import CoverModel

__all__ = ["BranchAndCutResult", "branch_and_cut"]


@dataclass(frozen=True)
class BranchAndCutResult:
    columns: np.ndarray
    objective: float  # covered weight of the incumbent
    bound: float  # proven upper bound on covered weight
    status: str  # optimal | time_limit | node_limit | interrupted
    nodes: int
    cuts: int
    lp_solves: int
    root_bound: float
    runtime_s: float


class _Master:
    """The master LP in HiGHS: columns x_0..x_{C−1}, θ; the budget, conflicts and cuts as rows."""

    def __init__(self, model: CoverModel, M: int):
        import highspy

        self.hp = highspy
        self.C = C = model.n_cols
        self.h = h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("presolve", "off")  # every solve is a warm re-solve of a small LP
        inf = highspy.kHighsInf
        h.addCols(C + 1, np.r_[np.zeros(C), 1.0], np.zeros(C + 1), np.r_[np.ones(C), model.total_weight],
                  0, np.array([], np.int32), np.array([], np.int32), np.array([]))
        h.changeObjectiveSense(highspy.ObjSense.kMaximize)
        h.addRow(-inf, float(M), C, np.arange(C, dtype=np.int32), np.ones(C))
        for a, b in model.conflicts:
            h.addRow(-inf, 1.0, 2, np.array([a, b], np.int32), np.ones(2))
        self.n_fixed_rows = h.getNumRow()
        self.idx = np.arange(C + 1, dtype=np.int32)
        self.lo = np.zeros(C)
        self.hi = np.ones(C)
        self.cuts = 0
        self.age: list[int] = []

    def add_cut(self, g: np.ndarray, const: float) -> None:
        # θ − g·x ≤ const
        self.h.addRow(-self.hp.kHighsInf, const, self.C + 1, self.idx, np.r_[-g, 1.0])
        self.cuts += 1
        self.age.append(0)

    def purge(self, max_age: int) -> None:
        """Drop cut rows that have been slack for ``max_age`` solves (they can be separated again)."""
        age = np.asarray(self.age)
        old = np.flatnonzero(age > max_age)
        if len(old) and len(old) < len(age):
            rows = (self.n_fixed_rows + old).astype(np.int32)
            self.h.deleteRows(len(rows), rows)
            self.age = list(age[age <= max_age])

    def _update_ages(self, theta: float, scale: float) -> None:
        act = np.asarray(self.h.getSolution().row_value)[self.n_fixed_rows :]
        up = np.asarray(self.h.getLp().row_upper_)[self.n_fixed_rows :]
        slack = up - act
        self.age = [0 if sl <= 1e-7 * scale else a + 1 for a, sl in zip(self.age, slack)]

    def set_bounds(self, lo: np.ndarray, hi: np.ndarray) -> None:
        changed = np.flatnonzero((lo != self.lo) | (hi != self.hi)).astype(np.int32)
        if len(changed):
            self.h.changeColsBounds(len(changed), changed, lo[changed], hi[changed])
            self.lo, self.hi = lo.copy(), hi.copy()

    def solve(self):
        """(x̄, θ̄) of the current LP, or None when infeasible."""
        self.h.run()
        if self.h.getModelStatus() != self.hp.HighsModelStatus.kOptimal:
            return None
        v = np.asarray(self.h.getSolution().col_value)
        self._update_ages(float(v[self.C]), float(self.h.getLp().col_upper_[self.C]))
        return v[: self.C], float(v[self.C])


def branch_and_cut(
    model: CoverModel,
    M: int,
    *,
    start: np.ndarray,
    time_limit: float | None = None,
    node_limit: int | None = None,
    mip_rel_gap: float = 1e-6,
    progress: Callable[[dict], None] | None = None,
    heuristic: Callable[[np.ndarray], np.ndarray] | None = None,
) -> BranchAndCutResult:
    """Maximise covered weight over layouts of at most M columns; returns the incumbent and proof.

    Parameters
    ----------
    start : columns of a feasible layout (the first incumbent).
    heuristic : maps a fractional x̄ to a layout (columns); called at some nodes.
    """
    t0 = time.perf_counter()
    A = model.matrix().tocsr()
    At = A.T.tocsr()
    w = model.weight
    W = float(w.sum())
    C = model.n_cols
    tol = 1e-9 * max(1.0, W)
    master = _Master(model, M)

    def value(cols) -> float:
        x = np.zeros(C)
        x[np.asarray(cols, dtype=np.int64)] = 1.0
        return float(w[A @ x >= 0.5].sum())

    def lp_value(x):
        return float(w @ np.minimum(1.0, A @ x))

    def cut_at(x, level=1.0):
        H = (A @ x) >= level - 1e-9
        return At @ (w * ~H), float(w[H].sum())

    best_cols = np.asarray(start, dtype=np.int64)
    best = value(best_cols)
    x_best = np.zeros(C)
    x_best[best_cols] = 1.0
    for level in (1.0, 2.0):  # tight at the incumbent, and tight for removing one of its markers
        x0 = np.zeros(C)
        x0[best_cols] = 1.0
        master.add_cut(*cut_at(x0, level))

    lp_solves = 0
    nodes = 0
    counter = 0
    # open nodes: (−bound, −depth, id, lo, hi); best bound first, deeper first among ties
    heap: list = [(-W, 0, 0, np.zeros(C), np.ones(C))]
    root_bound = None
    status = "optimal"
    pruned = best  # largest bound of a node pruned only by the gap tolerance

    def closed(b):
        nonlocal pruned
        if b <= best + max(tol, mip_rel_gap * best):
            pruned = max(pruned, min(b, W)) if b > best + tol else pruned
            return True
        return False

    def open_bound():
        return max([-heap[0][0]] if heap else [best])

    while heap:
        neg_bound, neg_depth, _, lo, hi = heapq.heappop(heap)
        if closed(-neg_bound):
            continue
        if time_limit is not None and time.perf_counter() - t0 > time_limit:
            heapq.heappush(heap, (neg_bound, neg_depth, counter := counter + 1, lo, hi))
            status = "time_limit"
            break
        if node_limit is not None and nodes >= node_limit:
            heapq.heappush(heap, (neg_bound, neg_depth, counter := counter + 1, lo, hi))
            status = "node_limit"
            break
        nodes += 1
        master.set_bounds(lo, hi)
        bound = -neg_bound
        x = None
        x_in = np.clip(x_best, lo, hi)  # in-out stabilisation (Ben-Ameur & Neto 2007): a core point
        for _ in range(500):  # separate until the master is exact at x̄
            if time_limit is not None and time.perf_counter() - t0 > time_limit:
                break  # θ̄ so far is still a valid bound for this node
            sol = master.solve()
            lp_solves += 1
            if sol is None:
                break
            x, theta = sol
            bound = min(bound, theta)
            if bound <= best + tol:
                break
            fx = lp_value(x)
            if theta <= fx + tol:
                break
            x_sep = 0.5 * (x + x_in)
            g, const = cut_at(x_sep)
            if theta > const + g @ x + tol:
                master.add_cut(g, const)
                x_in = x_sep
            else:  # the stabilised cut does not cut x̄ off: separate at x̄ itself
                master.add_cut(*cut_at(x))
        if lp_solves % 25 == 0:
            master.purge(30)
        if sol is None or x is None:
            continue  # infeasible node
        if root_bound is None:
            root_bound = bound
        if closed(bound):
            continue
        frac = np.minimum(x, 1.0 - x)
        if frac.max() <= 1e-6:
            cols = np.flatnonzero(x > 0.5)
            v = value(cols)
            if v > best:
                best, best_cols = v, cols
                x_best = np.round(x)
            master.add_cut(*cut_at(np.round(x), 2.0))
            if v >= bound - tol:
                continue
            # θ̄ overestimated this integer point: the new cut fixes it; look again
            heapq.heappush(heap, (-bound, neg_depth, counter := counter + 1, lo, hi))
            continue
        if heuristic is not None and (nodes <= 20 or nodes % 50 == 0):
            cols = heuristic(x)
            v = value(cols)
            if v > best:
                best, best_cols = v, np.asarray(cols, dtype=np.int64)
                x_best = np.zeros(C)
                x_best[best_cols] = 1.0
        # branch on the most fractional column, weighted by what it covers
        score = frac * (At @ w)
        c = int(np.argmax(score))
        for val in (1.0, 0.0):
            l2, h2 = lo.copy(), hi.copy()
            l2[c] = h2[c] = val
            if val == 1.0 and l2.sum() > M:
                continue
            heapq.heappush(heap, (-bound, neg_depth - 1, counter := counter + 1, l2, h2))
        if progress is not None and nodes % 25 == 0:
            ub = open_bound()
            progress({"incumbent": best, "bound": ub, "gap": (ub - best) / max(best, tol), "nodes": nodes,
                      "time": time.perf_counter() - t0})
    ub = max(best, pruned, open_bound() if heap else best)
    return BranchAndCutResult(
        columns=np.sort(best_cols), objective=best, bound=ub, status=status if heap else "optimal", nodes=nodes,
        cuts=master.cuts, lp_solves=lp_solves, root_bound=root_bound if root_bound is not None else best,
        runtime_s=time.perf_counter() - t0,
    )
