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

When every row weight is integral (within 1e-9), so is the value of every layout: a node of bound b
cannot improve the incumbent v when b < v + 1 (up to a margin for the LP tolerances), and an open
bound below v + 1 proves v optimal (docs/placement.md, "Objective integrality").
"""
from __future__ import annotations

import heapq
import time
from typing import Callable

import numpy as np

from markeropt.formulations.cover import CoverModel
from markeropt.solvers.cut_pool import CutPool
from markeropt.solvers.master import Master
from markeropt.solvers.outcome import SolveOutcome

__all__ = ["BranchAndCutResult", "CutPool", "branch_and_cut"]


#: What :func:`branch_and_cut` returns; ``info`` holds ``cuts``, ``lp_solves`` and ``root_bound`` (covered weight).
BranchAndCutResult = SolveOutcome


def integral_weights(w: np.ndarray) -> bool:
    """Whether every row weight is an integer (within 1e-9): then every layout covers an integer weight."""
    return bool(len(w) == 0 or np.all(np.abs(w - np.round(w)) <= 1e-9 * np.maximum(1.0, np.abs(w))))


def integrality_margin(W: float) -> float:
    """The margin of the integrality prune and proof, ⌊b + margin⌋ ≤ best: a bound may sit below its
    exact value by the LP tolerances; far below one weight unit, far above the LPs' tolerances."""
    return 1e-6 * max(1.0, W)


def _row_groups(model: CoverModel, n_groups: int) -> np.ndarray:
    """Group rows by the columns they see (rows of one group share most columns): the first column
    of each row, cut into ``n_groups`` contiguous ranges of equal weight along the walls."""
    first = np.full(model.n_rows, model.n_cols, dtype=np.int64)
    np.minimum.at(first, model.run_row, model.run_first)
    order = np.argsort(first, kind="stable")
    cum = np.cumsum(model.weight[order])
    g = np.minimum((cum / cum[-1] * n_groups).astype(np.int64), n_groups - 1)
    group = np.empty(model.n_rows, dtype=np.int64)
    group[order] = g
    return np.unique(group, return_inverse=True)[1].reshape(-1)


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
    n_groups: int = 512,
    purge_age: int = 5,
    rc_fixing: bool = True,
    side_rows: tuple[np.ndarray, np.ndarray] | None = None,
    integral: bool | None = None,
    threads: int | None = None,
    pool: CutPool | None = None,
) -> SolveOutcome:
    """Maximise covered weight over layouts of at most M columns; returns the incumbent and proof.

    Parameters
    ----------
    start : columns of a feasible layout (the first incumbent).
    heuristic : maps a fractional x̄ to a layout (columns); called at some nodes.
    n_groups : number of θ's (row groups) of the multi-cut master.
    purge_age : cuts slack for this many LP solves are dropped (checked every 10 nodes).
    rc_fixing : fix columns by their LP reduced costs in the subtree of each node.
    side_rows : (G, h), dense G of shape (n, C): the master gets the rows G x ≤ h as well (a budget).
    integral : use that every layout's value is an integer (prune b < incumbent + 1); None: when
        every row weight is integral within 1e-9, False: the relative gap only.
    threads : HiGHS's ``threads`` option for the node LPs (None lets HiGHS choose).
    pool : a :class:`CutPool`: the master starts with the cuts earlier solves of this model left in it,
        and the cuts this solve separates are added to it (valid for every M, not with ``side_rows``).
    """
    t0 = time.perf_counter()
    if pool is not None and side_rows is not None:
        pool = None  # a budget's solves share nothing with the plain model's; keep the pool clean
    tree = _Search(model, M, start, mip_rel_gap=mip_rel_gap, n_groups=n_groups, side_rows=side_rows,
                   integral=integral, threads=threads, pool=pool)
    deadline = None if time_limit is None else (t0, time_limit)
    status = "optimal"
    current = None
    try:
        while tree.heap:
            current = heapq.heappop(tree.heap)
            neg_bound, neg_depth, _, lo, hi = current
            if tree.closed(-neg_bound):
                continue
            if _out_of_time(deadline) or (node_limit is not None and tree.nodes >= node_limit):
                tree.push(-neg_bound, neg_depth, lo, hi)
                status = "time_limit" if _out_of_time(deadline) else "node_limit"
                break
            tree.nodes += 1
            sol, bound, solved = tree.separate(lo, hi, -neg_bound, deadline, purge_age)
            if not solved:  # out of time before the node's first LP: it stays open, its bound counts
                tree.nodes -= 1
                tree.push(-neg_bound, neg_depth, lo, hi)
                status = "time_limit"
                break
            if sol is None:
                continue  # infeasible node
            if tree.root_bound is None:
                tree.root_bound = bound
            if tree.closed(bound):
                continue
            x, theta = sol
            frac = np.minimum(x, 1.0 - x)
            if frac.max() <= 1e-6:
                tree.integer_point(x, theta, bound, neg_depth, lo, hi)
                continue
            if heuristic is not None and (tree.nodes <= 20 or tree.nodes % 50 == 0):
                tree.offer(np.asarray(heuristic(x), dtype=np.int64))
            if rc_fixing:
                # the LP's own value: duality bounds the LP with a column moved by it (not a parent's bound)
                lo, hi = tree.fix_by_reduced_costs(max(bound, float(theta.sum())), lo, hi)
            tree.branch(frac, bound, neg_depth, lo, hi)
            if progress is not None and (tree.nodes == 1 or tree.nodes % 25 == 0):
                tree.report(progress, t0)
    except KeyboardInterrupt:
        # Ctrl-C: keep the node being worked on open, so that the bound stays proven
        if current is not None:
            heapq.heappush(tree.heap, current)
        status = "interrupted"
    return tree.outcome(status, t0)


def _out_of_time(deadline) -> bool:
    return deadline is not None and time.perf_counter() - deadline[0] > deadline[1]


class _Search:
    """The state of one branch-and-Benders-cut: the master LP, the incumbent, the open nodes
    (a heap of (−bound, −depth, id, lo, hi), best bound first, deepest among ties) and the counts."""

    def __init__(self, model: CoverModel, M: int, start, *, mip_rel_gap: float, n_groups: int, side_rows,
                 integral=None, threads=None, pool: CutPool | None = None):
        import scipy.sparse as sp

        self.M, self.side_rows, self.mip_rel_gap = M, side_rows, mip_rel_gap
        self.A = model.matrix().tocsr()
        self.At = self.A.T.tocsr()
        self.w = w = model.weight
        self.W = W = float(w.sum())
        self.C = C = model.n_cols
        self.tol = 1e-9 * max(1.0, W)
        self.integral = integral_weights(w) if integral is None else bool(integral)
        # prune a node's bound b only when b + margin < v + 1
        self.int_margin = integrality_margin(W)
        self.conflicts = np.asarray(model.conflicts, dtype=np.int64).reshape(-1, 2)
        group = _row_groups(model, max(1, min(n_groups, model.n_rows)))
        self.G = G = int(group.max()) + 1 if len(group) else 1
        self.S = sp.csr_matrix((np.ones(len(group)), (group, np.arange(len(group)))), shape=(G, len(group)))  # G × R
        self.master = Master(model, M, np.bincount(group, weights=w, minlength=G), side_rows, threads)
        self.best_cols = np.asarray(start, dtype=np.int64)
        self.best = self.value(self.best_cols)
        self.x_best = np.zeros(C)
        self.x_best[self.best_cols] = 1.0
        all_groups = np.arange(G)
        for level in (1.0, 2.0):  # tight at the incumbent, and tight for removing one of its markers
            self.master.add_cuts(all_groups, *self.cuts_at(self.x_best, level))
        self.pool, self.pool_cuts = pool, 0
        if pool is not None:
            pool.attach(model, n_groups)
            kept = pool.rows()
            if kept is not None:  # the cuts of earlier M: valid here too (see CutPool)
                groups, coef, const = kept
                self.master.add_cut_rows(groups, coef, const)
                self.pool_cuts = len(groups)
                pool.reused += len(groups)
        self.lp_solves = self.nodes = self.counter = 0
        self.heap: list = [(-W, 0, 0, np.zeros(C), np.ones(C))]
        self.root_bound = None
        self.pruned = self.best  # largest bound of a node closed only by the gap tolerance

    def value(self, cols) -> float:
        """Covered weight of the layout ``cols``."""
        x = np.zeros(self.C)
        x[np.asarray(cols, dtype=np.int64)] = 1.0
        return float(self.w[self.A @ x >= 0.5].sum())

    def cuts_at(self, x, level=1.0):
        """Per group g: θ_g ≤ Σ_{r∈g} (w_r − λ_r) + Σ_{r∈g} λ_r A_r x with λ_r = w_r·1[A_r x < level]."""
        lam = self.w * ((self.A @ x) < level - 1e-9)
        return (self.S.multiply(lam[None, :]) @ self.A).tocsr(), self.S @ (self.w - lam)

    def add_violated(self, x, theta, level=1.0) -> int:
        coef, const = self.cuts_at(x, level)
        viol = np.flatnonzero(theta > const + coef @ x + self.tol / self.G)
        self.master.add_cuts(viol, coef, const)
        if self.pool is not None:
            self.pool.record(viol, coef, const)
        return len(viol)

    def int_closed(self, b) -> bool:
        """Integral weights: no layout of value ≤ b beats the incumbent (its value is an integer ≤ ⌊b⌋)."""
        return self.integral and np.floor(b + self.int_margin) <= np.round(self.best)

    def closed(self, b) -> bool:
        """Can a node of bound ``b`` be closed (proven by integrality, or within the gap tolerance
        of the incumbent)? Only the gap-tolerance closures raise the reported bound (``pruned``)."""
        if self.int_closed(b):
            return True
        if b <= self.best + max(self.tol, self.mip_rel_gap * self.best):
            if b > self.best + self.tol:
                self.pruned = max(self.pruned, min(b, self.W))
            return True
        return False

    def push(self, bound, neg_depth, lo, hi) -> None:
        self.counter += 1
        heapq.heappush(self.heap, (-bound, neg_depth, self.counter, lo, hi))

    def separate(self, lo, hi, bound, deadline, purge_age):
        """Solve the node's master LP, adding violated cuts until it is exact at x̄: ((x̄, θ̄) or None, bound)."""
        self.master.set_bounds(lo, hi)
        sol, solved = None, False
        for _ in range(200):
            if _out_of_time(deadline):
                break  # θ̄ so far is still a valid bound for this node
            sol = self.master.solve()
            self.lp_solves += 1
            solved = True
            if sol is None:
                break
            x, theta = sol
            bound = min(bound, float(theta.sum()))
            if bound <= self.best + self.tol or self.int_closed(bound):
                break
            if self.add_violated(x, theta) == 0:
                break
        if self.nodes % 10 == 0:
            self.master.purge(purge_age)
        return sol, bound, solved

    def integer_point(self, x, theta, bound, neg_depth, lo, hi) -> None:
        """An integral x̄: a layout (maybe a new incumbent); reopen the node if θ̄ overestimated it."""
        xr = np.round(x)
        cols = np.flatnonzero(xr > 0.5)
        v = self.value(cols)
        if v > self.best:
            self.best, self.best_cols, self.x_best = v, cols, xr
        self.add_violated(xr, theta, 2.0)
        if v < bound - self.tol:  # θ̄ overestimated this integer point: the cuts now fix it; look again
            self.push(bound, neg_depth, lo, hi)

    def offer(self, cols) -> None:
        """A heuristic's layout: the incumbent if it covers more."""
        if not self.feasible(cols):
            return
        v = self.value(cols)
        if v > self.best:
            self.best, self.best_cols = v, cols
            self.x_best = np.zeros(self.C)
            self.x_best[cols] = 1.0

    def feasible(self, cols) -> bool:
        """At most M distinct columns, no conflicting pair, the side rows met (a heuristic may round
        two conflicting halves of x̄ into one layout)."""
        cols = np.asarray(cols, dtype=np.int64)
        if len(np.unique(cols)) != len(cols) or len(cols) > self.M:
            return False
        x = np.zeros(self.C)
        x[cols] = 1.0
        if len(self.conflicts) and np.any(x[self.conflicts].sum(axis=1) > 1.5):
            return False
        return self.side_rows is None or bool(np.all(self.side_rows[0] @ x <= self.side_rows[1] + 1e-9))

    def fix_by_reduced_costs(self, bound, lo, hi):
        """A column at 0 whose reduced cost exceeds bound − best can take no marker anywhere below
        this node (and one at 1 must keep it): LP duality."""
        d, at_lower, at_upper = self.master.reduced_costs()
        slack = bound - self.best + 1e-7 * self.W  # a margin for the LP tolerances: fix only when clearly out
        if self.integral:  # integral weights: a better layout must reach v + 1
            slack = bound - (np.round(self.best) + 1.0) + self.int_margin
        free = lo < hi
        lo, hi = lo.copy(), hi.copy()
        hi[free & at_lower & (d > slack)] = 0.0
        lo[free & at_upper & (d > slack)] = 1.0
        return lo, hi

    def branch(self, frac, bound, neg_depth, lo, hi) -> None:
        """Branch on the most fractional column, weighted by what it covers."""
        c = int(np.argmax(frac * (self.At @ self.w)))
        side = self.side_rows
        for val in (1.0, 0.0):
            l2, h2 = lo.copy(), hi.copy()
            l2[c] = h2[c] = val
            if val == 1.0 and (l2.sum() > self.M or (side is not None and np.any(side[0] @ l2 > side[1]))):
                continue
            self.push(bound, neg_depth - 1, l2, h2)

    def report(self, progress, t0) -> None:
        ub = max(self.best, -self.heap[0][0]) if self.heap else self.best
        progress({"incumbent": self.best, "bound": ub, "gap": (ub - self.best) / max(self.best, self.tol),
                  "nodes": self.nodes, "time": time.perf_counter() - t0})

    def outcome(self, status: str, t0: float) -> SolveOutcome:
        best, heap = self.best, self.heap
        if heap and self.int_closed(-heap[0][0]):
            heap = []  # the largest open bound rounds down to the incumbent: proven optimal
        ub = max(best, self.pruned, -heap[0][0] if heap else best)
        cuts = self.master.cuts
        return SolveOutcome(
            columns=np.sort(self.best_cols), objective=best, bound=ub, status=status if heap else "optimal",
            nodes=self.nodes, message=f"branch-and-Benders-cut: {self.nodes} nodes, {cuts} cuts, {self.lp_solves} HiGHS LP solves",
            info={"cuts": cuts, "lp_solves": self.lp_solves, "pool_cuts": self.pool_cuts,
                  "root_bound": self.root_bound if self.root_bound is not None else best},
            runtime_s=time.perf_counter() - t0,
        )
