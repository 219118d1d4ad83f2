"""The covering MILP of a model that splits into independent parts, solved exactly part by part.

A floor plan's pose–candidate incidence falls apart into parts (rooms behind closed doors, corridors,
stretches of wall no pose sees: :func:`~markeropt.formulations.components.model_parts`). Parts share
no pose and no conflict, so with c_i(m) the optimum of part i with m markers (paper eqs. 12–13 on the
part), the floor's optimum is

    max Σ_i c_i(m_i)   s.t.  Σ_i m_i ≤ M,  m_i ∈ {0, 1, ...}

— a multiple-choice knapsack over the parts' curves, solved exactly by dynamic programming
(:func:`allocate`). The c_i(m) are not all needed: each part keeps a lower curve (the best layout
known for each m: greedy's prefixes, then the engine's) and an upper curve (proven bounds), the DP
over the upper curves bounds the floor and the DP over the lower curves gives its layout, and only
the (part, m) pairs the upper allocation uses and that are still open go to the engine. The upper
curve is valid for every m from what is proven anywhere on it:

* ``hi(m) ≤ Σ`` of the m heaviest columns (a union covers at most the sum), ``≤`` the part's weight;
* without conflicts, ``hi(m) ≤ greedy(m) / (1 − (1 − 1/m)^m)`` (Nemhauser, Wolsey & Fisher 1978;
  with conflicts greedy has no such guarantee and this bound is not used);
* ``c(m) ≤ c(m + 1)`` (one marker more never lowers it), ``c(j + k) ≤ c(j) + c(k)`` (split a
  layout in two), ``c(m′) ≤ c(m)·m′/m`` for m′ > m (the best m of m′ markers keep at least m/m′ of
  their coverage: averaging over the m-subsets of a coverage function).

Coverage by at least q markers (``q ≥ 2``, ``min_views``) is separable over the parts too, but it
is not a coverage function: one marker sees no row q times, so subadditivity and the ratio bound
fail (c(2) > c(1) + c(1) = 0), and so does Nemhauser–Wolsey. What holds: ``hi(m) = 0`` for m < q;
``hi(m) ≤`` (the m heaviest columns) / q (a row counted needs q of the chosen columns); ``≤`` the
weight of the rows that see at least q columns; and monotonicity. The LP of q·y_r ≤ Σ x is no
tighter than the heaviest columns / q until rows saturate (on three 3 × 3 m rooms it equals it), so
no LP is spent on it. The rest comes from the engine.

The floor is ``optimal`` when the two DPs meet within the tolerance; otherwise its bound is the upper
DP's. Parts may also overlap (a part split by the poses seen from both sides,
:mod:`markeropt.formulations.split`): the upper DP still bounds the floor, the lower DP's layout is
then evaluated on the whole model (a row two parts cover counts once), and when every pair the upper
allocation uses is proven the rest of the gap is the split's own ("node_limit"). The sub-solves are tasks for an executor (:mod:`markeropt.parallel`): the parts of one round
run side by side, and the result is the serial one.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from markeropt.formulations.components import Part, model_parts
from markeropt.formulations.cover import CoverModel
from markeropt.formulations.multicover import views_per_row
from markeropt.formulations.split import double_counted, split_parts
from markeropt.parallel import map_ordered
from markeropt.solvers.benders import integral_weights, integrality_margin
from markeropt.solvers.greedy import greedy, greedy_swap, swap_search
from markeropt.solvers.lagrangian import lagrangian_bound, lp_duals
from markeropt.solvers.outcome import SolveOutcome

__all__ = ["allocate", "solve_decomposed", "Curve", "weighted_parts", "whole_first_budget", "better_of", "WHOLE_FIRST_S"]

#: ``decompose=None``: the whole model is tried first for this long (seconds), or this share of the
#: time limit if less; a floor it certifies needs no parts (benchmarks/floor.json, "growth": on 4
#: and 16 like rooms the whole model certifies before the parts, which must each be proven at two or
#: three m), one it does not is split.
WHOLE_FIRST_S, WHOLE_FIRST_SHARE = 60.0, 0.25
#: Seconds at most for each part's LP (:meth:`Curve.lagrangian`).
LP_S = 10.0
#: Swap rounds on the whole model for the layout of overlapping parts.
SPLIT_SWAP_ROUNDS = 20


def whole_first_budget(time_limit: float | None) -> float:
    """Seconds for the whole model before a floor is split (:data:`WHOLE_FIRST_S`)."""
    return WHOLE_FIRST_S if time_limit is None else max(0.05, min(WHOLE_FIRST_S, WHOLE_FIRST_SHARE * time_limit))



def better_of(split: SolveOutcome, whole: SolveOutcome, floor: float) -> SolveOutcome:
    """Two solves of one model, part by part (``split``) and the whole model first (``whole``): both
    bounds hold for every layout, so the lesser of them (not below ``floor``, a value some layout
    reaches), and the better of the two layouts."""
    out = replace(split, bound=max(min(float(split.bound), float(whole.bound)), floor))
    if whole.columns is not None and len(whole.columns) and (out.columns is None or whole.objective > out.objective):
        out = replace(out, columns=whole.columns, objective=whole.objective, bound=max(out.bound, whole.objective))
    return out


def allocate(curves: list[np.ndarray], M: int) -> tuple[float, np.ndarray]:
    """The exact best sharing of M markers among parts with values ``curves[i][m]`` (m = 0..len − 1,
    nondecreasing): (value, m_i). Dynamic programming over the parts, O(parts · M · max m)."""
    n = len(curves)
    best = np.zeros(M + 1)  # best[k]: the best value of the parts so far with at most k markers
    choice = np.zeros((n, M + 1), dtype=np.int64)
    k = np.arange(M + 1)
    for i, f in enumerate(curves):
        f = np.asarray(f, dtype=float)[: M + 1]
        j = np.arange(len(f))
        # cand[k, j] = best[k − j] + f[j] for j ≤ k
        cand = np.where(j[None, :] <= k[:, None], best[np.maximum(k[:, None] - j[None, :], 0)] + f[None, :], -np.inf)
        choice[i] = np.argmax(cand, axis=1)  # ties: the fewest markers
        best = cand[k, choice[i]]
    m = np.zeros(n, dtype=np.int64)
    left = M
    for i in range(n - 1, -1, -1):
        m[i] = choice[i, left]
        left -= m[i]
    return float(best[M]), m


@dataclass(eq=False)
class Curve:
    """What is known of one part's coverage curve, for m = 0..cap (cap = the most markers that can
    help: its columns, or M): ``lo[m]`` the best layout known (``cols[m]``), ``hi[m]`` a proven bound,
    ``solved[m]`` how often the engine has run at m."""

    lo: np.ndarray
    hi: np.ndarray
    cols: list
    solved: np.ndarray
    conflicts: bool
    status: dict = field(default_factory=dict)
    model: CoverModel | None = None
    q: int = 1

    #: Seconds the engine gets at a pair the first time; each rerun of a pair still open gets 4×.
    FIRST_S = 2.0

    @classmethod
    def start(cls, model: CoverModel, M: int, q: int = 1) -> "Curve":
        """Greedy's prefixes as the lower curve and the closed-form bounds as the upper one (for
        coverage by at least ``q`` markers)."""
        cap = min(M, model.n_cols)
        A = model.matrix()
        order = greedy(model, cap, A=A, q=q)
        # greedy(m) = the first m columns of one greedy run: each row counts from its q-th column in the order
        at = np.full(model.n_cols, cap + 1, dtype=np.int64)
        at[order] = np.arange(1, len(order) + 1)
        lo = np.bincount(np.minimum(_qth(A, at, q, cap + 1), cap + 1), weights=model.weight,
                         minlength=cap + 2)[: cap + 1].cumsum()
        cols = [np.asarray(order[:m], dtype=np.int64) for m in range(cap + 1)]
        for m in range(len(order) + 1, cap + 1):  # greedy stopped (conflicts block the rest): its layout stands
            cols[m] = cols[len(order)]
        colw = np.sort(np.asarray(A.T @ model.weight).ravel())[::-1]
        seen_q = float(model.weight[np.diff(A.indptr) >= q].sum())  # rows that can reach q views at all
        hi = np.minimum(np.r_[0.0, np.cumsum(colw)][: cap + 1] / q, seen_q)
        conflicts = len(model.conflicts) > 0
        if q == 1:
            if not conflicts:
                m = np.arange(1, cap + 1)
                hi[1:] = np.minimum(hi[1:], lo[1:] / (1.0 - (1.0 - 1.0 / m) ** m))
            if cap >= 1:
                hi[1] = colw[0] if len(colw) else 0.0  # one marker: the heaviest column, exactly
        else:
            hi[:q] = 0.0  # fewer than q markers: no row sees q of them
        c = cls(lo, np.maximum(hi, lo), cols, np.zeros(cap + 1, dtype=np.int64), conflicts, model=model, q=q)
        c.tighten()
        return c

    @property
    def cap(self) -> int:
        return len(self.lo) - 1

    def lagrangian(self, m: int, time_limit: float | None = None) -> None:
        """Bound the whole upper curve by one LP: with the cover rows' duals u at ``m`` (clipped to
        [0, w]), D_k(u) = Σ_r (w_r − u_r) + (the k largest entries of Aᵀu) bounds the part at every
        k (the Lagrangian dual function of the cover rows, conflicts relaxed; exact for any u)."""
        if self.model is None or self.cap < 2 or self.q > 1:  # q > 1: module docstring
            return
        u = lp_duals(self.model, max(1, min(m, self.cap)), time_limit=time_limit, threads=1)
        _, g = lagrangian_bound(self.model, self.cap, u)
        top = np.sort(np.maximum(g, 0.0))[::-1][: self.cap]
        d = float((self.model.weight - u).sum()) + np.r_[0.0, np.cumsum(top)]
        self.hi[1:] = np.minimum(self.hi[1:], d[1: self.cap + 1])
        self.tighten()

    def value(self, which: str, M: int) -> np.ndarray:
        """The lower or upper curve for m = 0..min(M, cap) (beyond cap nothing more is gained)."""
        return (self.lo if which == "lo" else self.hi)[: M + 1]

    def budget(self, m: int) -> float:
        """The engine's time at m: FIRST_S, four times more for each earlier run left open."""
        return self.FIRST_S * 4.0 ** int(self.solved[m])

    def start_at(self, m: int) -> np.ndarray:
        """The engine's start at m: the best layout known there, greedy + swap if it has fewer than m."""
        cols = self.cols[m]
        return cols if len(cols) == m else greedy_swap(self.model, m, q=self.q)

    def record(self, m: int, out: SolveOutcome) -> None:
        """The engine's result at m: its layout if better, its bound."""
        self.solved[m] += 1
        self.status[m] = out.status
        if out.objective > self.lo[m] and out.columns is not None and len(out.columns):
            self.lo[m] = float(out.objective)
            self.cols[m] = np.asarray(out.columns, dtype=np.int64)
        if out.bound is not None:
            self.hi[m] = min(self.hi[m], float(out.bound))
        self.tighten()

    def tighten(self) -> None:
        """Propagate along the curve (module docstring): monotone lower curve, and the upper curve by
        monotonicity, subadditivity and the ratio bound."""
        lo, hi = self.lo, self.hi
        for m in range(1, len(lo)):
            if lo[m - 1] > lo[m]:  # the layout for m − 1 is one for m too
                lo[m], self.cols[m] = lo[m - 1], self.cols[m - 1]
        n = len(hi)
        if self.q > 1:  # q-coverage: monotone only (module docstring)
            hi[:] = np.minimum.accumulate(hi[::-1])[::-1]
            np.maximum(hi, lo, out=hi)
            return
        for _ in range(2):
            for m in range(2, n):
                hi[m] = min(hi[m], min(hi[j] + hi[m - j] for j in range(1, m // 2 + 1)))
            ratio = np.array([min(hi[j] * m / j for j in range(1, m + 1)) for m in range(1, n)])
            hi[1:] = np.minimum(hi[1:], ratio)
            hi[:] = np.minimum.accumulate(hi[::-1])[::-1]  # hi(m) ≤ hi(m + 1)
        np.maximum(hi, lo, out=hi)


def _qth(A, at: np.ndarray, q: int, none: int) -> np.ndarray:
    """For each row of ``A``, the q-th smallest ``at`` of its columns (``none`` if it has fewer)."""
    Ac = A.tocoo()
    order = np.lexsort((at[Ac.col], Ac.row))
    rows, pos = Ac.row[order], at[Ac.col][order]
    start = np.searchsorted(rows, np.arange(A.shape[0]))
    count = np.bincount(rows, minlength=A.shape[0])
    out = np.full(A.shape[0], none, dtype=np.int64)
    ok = count >= q
    out[ok] = pos[start[ok] + q - 1]
    return out


def _value(model: CoverModel, cols, q: int) -> float:
    """The weight of the rows of ``model`` that see at least q of ``cols``."""
    if q == 1:
        return float(model.covered_weight(cols))
    return float(model.weight[views_per_row(model, cols) >= q].sum())


def _columns(parts: list[Part], curves: list["Curve"], alloc: np.ndarray) -> np.ndarray:
    """The model columns of the layout that takes ``alloc[i]`` markers from part i's lower curve."""
    return np.concatenate([p.cols[c.cols[m]] for p, c, m in zip(parts, curves, alloc) if m > 0]
                          or [np.empty(0, dtype=np.int64)]).astype(np.int64)


def weighted_parts(model: CoverModel, split_cols: int | None = None, blocks: np.ndarray | None = None) -> list[Part]:
    """The parts of ``model`` some pose sees (the others are worth nothing), heaviest first; with
    ``split_cols``, each part of more columns split by the poses seen from both sides, each block
    kept whole (``blocks``: a label per column, :func:`~markeropt.formulations.split.wall_blocks`;
    :func:`~markeropt.formulations.split.split_parts`: overlapping parts, a valid bound)."""
    parts = [p for p in model_parts(model) if p.weight > 0]
    return parts if split_cols is None else split_parts(parts, split_cols, blocks=blocks)


def _floor_proven(ub: float, lb: float, W: float, integral: bool, mip_rel_gap: float) -> bool:
    if integral and math.floor(ub + integrality_margin(W)) <= round(lb):
        return True
    return ub <= lb + max(1e-9 * max(1.0, W), mip_rel_gap * lb)


def _solve_part(solve_part: Callable, model: CoverModel, m: int, start, budget, deadline, mip_rel_gap: float, faces,
                q: int = 1):
    """One (part, m) task: the engine for ``budget`` seconds, but not past ``deadline`` (wall-clock
    epoch seconds, so that tasks queued behind others on a busy executor keep the command's limit)."""
    limit = budget
    if deadline is not None:
        limit = min(budget, deadline - time.time())
        if limit <= 0.05:  # the floor's time is up: the start stands, nothing proven
            return SolveOutcome(columns=np.asarray(start, dtype=np.int64), objective=_value(model, start, q),
                                bound=None, status="time_limit", message="not run: the time limit was reached")
    return solve_part(model, m, start, time_limit=limit, mip_rel_gap=mip_rel_gap, progress=None, faces=faces)


def solve_decomposed(model: CoverModel, M: int, solve_part: Callable, *, time_limit: float | None = None,
                     mip_rel_gap: float = 1e-6, faces: np.ndarray | None = None, executor=None,
                     progress: Callable | None = None, parts: list[Part] | None = None,
                     target: float | None = None, q: int = 1) -> SolveOutcome:
    """The covering MILP of ``model`` with M markers, part by part (module docstring): a
    :class:`SolveOutcome` in covered weight, its columns those of ``model``.

    ``solve_part(sub_model, m, start, *, time_limit, mip_rel_gap, progress, faces)`` is the engine
    for one part (as :func:`markeropt.placement.milp.solve_model`, bound to its solver; it must
    pickle to run on ``executor``); ``faces``: each model column's face, for engines that use them.
    ``info["parts"]`` lists each weighted part: its columns, weight, markers and values. ``target``:
    a covered weight known to be reachable (a layout found elsewhere): the search also stops, "optimal",
    once the upper allocation proves nothing beats it. ``q``: maximise the weight of the rows seeing
    at least q markers (the engine must optimise the same; independent parts only)."""
    t0 = time.perf_counter()
    parts = weighted_parts(model) if parts is None else parts
    W = model.total_weight
    integral = integral_weights(model.weight)
    curves = [Curve.start(p.model, M, q) for p in parts]
    # one LP per part bounds its whole curve, at the markers its weight would get (few engine runs then)
    total = sum(p.weight for p in parts) or 1.0
    for p, c in zip(parts, curves):
        left = None if time_limit is None else time_limit - (time.perf_counter() - t0)
        if left is not None and left < 1.0:
            break
        c.lagrangian(int(round(M * p.weight / total)), time_limit=None if left is None else min(left / 4, LP_S))
    rounds, solves, nodes, status = 0, 0, 0, "optimal"
    tol = 1e-9 * max(1.0, W)
    overlap = double_counted(parts) > 0
    if overlap and q > 1:
        raise ValueError("parts split by the poses seen from both sides bound 1-coverage only")
    while True:
        lb, lo_alloc = allocate([c.value("lo", M) for c in curves], M)
        if overlap:  # the parts' values add up to more than the layout covers: evaluate it whole
            lb = model.covered_weight(_columns(parts, curves, lo_alloc))
        ub, hi_alloc = allocate([c.value("hi", M) for c in curves], M)
        if progress is not None:
            progress({"incumbent": lb, "bound": ub, "gap": (ub - lb) / max(lb, 1e-12), "nodes": nodes,
                      "time": time.perf_counter() - t0, "phase": "parts"})
        if _floor_proven(ub, max(lb, target or 0.0), W, integral, mip_rel_gap):
            status = "optimal"
            break
        todo = [(i, int(m)) for i, m in enumerate(hi_alloc) if m > 0 and curves[i].hi[m] > curves[i].lo[m] + tol]
        left = None if time_limit is None else time_limit - (time.perf_counter() - t0)
        if left is not None and left <= 0.05:
            status = "time_limit"
            break
        if not todo:  # independent parts: cannot happen (the DPs meet); split parts: the split's own gap
            status = "node_limit"
            break
        # the pairs of a round run side by side; a pair left open runs again with four times the time
        deadline = None if left is None else time.time() + left
        tasks = [(solve_part, parts[i].model, m, curves[i].start_at(m), None if left is None else curves[i].budget(m),
                  deadline, mip_rel_gap, None if faces is None else faces[parts[i].cols], q) for i, m in todo]
        for (i, m), out in zip(todo, map_ordered(_solve_part, tasks, executor)):
            curves[i].record(m, out)
            nodes += int(out.nodes or 0)
            if out.status == "interrupted":
                status = "interrupted"
        rounds += 1
        solves += len(todo)
        if status == "interrupted":
            break
    lb, lo_alloc = allocate([c.value("lo", M) for c in curves], M)
    columns = _columns(parts, curves, lo_alloc)
    if len(columns) < min(M, model.n_cols):  # markers the allocation does not need: anywhere they fit
        columns = greedy(model, M, start=columns, q=q)
    if overlap:  # the layout evaluated whole, improved by swaps on the whole model
        columns = swap_search(model, columns, max_rounds=SPLIT_SWAP_ROUNDS,
                              deadline=None if time_limit is None else t0 + time_limit)
        lb = model.covered_weight(columns)
        if status == "optimal" and not _floor_proven(ub, max(lb, target or 0.0), W, integral, mip_rel_gap):
            status = "node_limit"
    ub = max(ub, lb)
    if status == "optimal" and integral and math.floor(ub + integrality_margin(W)) <= round(lb):
        ub = lb
    info = {"parts": [{"columns": len(p.cols), "rows": len(p.rows), "weight": p.weight, "markers": int(m),
                       "covered": float(c.lo[m]), "bound": float(c.hi[m]), "engine_runs": int(c.solved.sum())}
                      for p, c, m in zip(parts, curves, lo_alloc)],
            "rounds": rounds, "part_solves": solves}
    kind = "parts split by the poses seen from both sides" if overlap else "independent parts"
    msg = (f"{len(parts)} {kind}; {solves} part solves in {rounds} rounds; "
           f"allocation {'proven' if status == 'optimal' else 'open'}")
    if overlap:
        info["double_counted"] = double_counted(parts)
    return SolveOutcome(columns=columns, objective=_value(model, columns, q) if len(columns) else 0.0,
                        bound=float(ub), status=status, nodes=nodes, message=msg, info=info,
                        gap=max(0.0, (ub - lb) / max(lb, 1e-12)), runtime_s=time.perf_counter() - t0)
