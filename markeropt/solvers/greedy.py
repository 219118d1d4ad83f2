"""Greedy placement with swap local search, over the columns of a covering model.

Greedy adds, M times, the candidate that covers the most uncovered weight; on a monotone submodular
objective it is within (1 − 1/e) of the optimum (Nemhauser, Wolsey & Fisher 1978). Swap local
search then exchanges one chosen candidate for one unchosen while that covers more. Both run on
the sparse incidence: one sparse product per step, no loop over poses.

With ``q`` ≥ 2 (poses that see at least q markers, docs/objectives.md) greedy maximises the
submodular surrogate Σ w·min(views, q) — a pose counts a share of each of its first q markers —
and swap search the true objective Σ w·[views ≥ q]: a start for the MILP, no guarantee.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from markeropt.formulations.cover import CoverModel
from markeropt.solvers.outcome import SolveOutcome

__all__ = ["greedy", "swap_search", "greedy_swap", "multi_start_swap", "MULTI_STARTS", "budget_greedy", "budget_rounding", "heuristic_outcome"]


def _conflict_matrix(model: CoverModel) -> sp.csr_matrix:
    cf = model.conflicts
    n = model.n_cols
    B = sp.coo_matrix((np.ones(2 * len(cf)), (np.r_[cf[:, 0], cf[:, 1]], np.r_[cf[:, 1], cf[:, 0]])), shape=(n, n))
    return B.tocsr()


def greedy(model: CoverModel, M: int, *, A: sp.csr_matrix | None = None, start=(), q: int = 1) -> np.ndarray:
    """Column indices of the greedy layout (ties to the lowest index), extending ``start``."""
    A = model.matrix() if A is None else A
    At = A.T.tocsr()
    B = _conflict_matrix(model)
    chosen = list(start)
    views = np.asarray(A[:, chosen].sum(axis=1)).ravel() if chosen else np.zeros(model.n_rows)
    blocked = np.zeros(model.n_cols, dtype=bool)
    for c in chosen:
        blocked[c] = True
        blocked[B.indices[B.indptr[c] : B.indptr[c + 1]]] = True
    w = np.asarray(model.weight, dtype=float)
    gain = At @ (w * (views < q))
    tol = 1e-12 * max(1.0, float(w.sum()))
    while len(chosen) < min(M, model.n_cols):
        g = np.where(blocked, -1.0, gain)
        best = g.max() if len(g) else -1.0
        if best < 0:
            break  # every remaining candidate conflicts with a chosen one
        # ties to the lowest index, within the rounding of the gains' updates
        c = int(np.flatnonzero(g >= best - tol)[0])
        chosen.append(c)
        blocked[c] = True
        blocked[B.indices[B.indptr[c] : B.indptr[c + 1]]] = True
        rows, added = _add_views(views, At, c)
        after = views[rows]
        done = rows[(after >= q) & (after - added < q)]  # rows that reach q views no longer count for anyone
        if len(done):
            gain -= A[done].T @ w[done]
    return np.array(chosen, dtype=np.int64)


def _add_views(views: np.ndarray, At: sp.csr_matrix, c: int) -> tuple[np.ndarray, np.ndarray]:
    """Add column c's entries to ``views``, read from the transposed matrix (a CSR column slice
    reads every row); return the rows and what each got."""
    lo, hi = At.indptr[c], At.indptr[c + 1]
    rows, added = At.indices[lo:hi], At.data[lo:hi]
    views[rows] += added
    return rows, added


def swap_search(model: CoverModel, chosen, *, A: sp.csr_matrix | None = None, max_rounds: int = 10_000,
                q: int = 1, deadline: float | None = None) -> np.ndarray:
    """Best-improvement 1-swap local search from ``chosen`` on Σ w·[views ≥ q]; stops at a 1-swap
    local optimum, after ``max_rounds`` swaps, or at ``deadline`` (``time.perf_counter()`` seconds).

    For chosen o and unchosen i: Δ(o, i) = gain(i) − loss(o) + Σ_{rows seen by both, views = q} w
    − Σ_{rows seen by both, views = q − 1} w (gain(i) counts rows at q − 1 views, loss(o) rows at q),
    all M × C values from one sparse product per round.
    """
    A = model.matrix() if A is None else A
    At = A.T.tocsr()
    B = _conflict_matrix(model)
    chosen = np.array(chosen, dtype=np.int64)
    w = model.weight
    for _ in range(max_rounds):
        if len(chosen) == 0 or (deadline is not None and time.perf_counter() >= deadline):
            break
        views = np.asarray(A[:, chosen].sum(axis=1)).ravel()
        gain = At @ (w * (views == q - 1))  # (C,)
        single = w * (views == q)
        loss = At[chosen] @ single  # (M,)
        overlap = (At[chosen].multiply(single[None, :]) @ A).toarray()  # (M, C)
        if q > 1:  # a row at q − 1 views that o also sees drops to q − 2 when o goes: i no longer lifts it
            overlap -= (At[chosen].multiply((w * (views == q - 1))[None, :]) @ A).toarray()
        delta = gain[None, :] - loss[:, None] + overlap
        delta[:, chosen] = -np.inf
        if len(model.conflicts):
            # a swap in must not conflict with the chosen candidates that stay
            hits = B[:, chosen].toarray() > 0  # (C, M): candidate conflicts with chosen j
            n_hits = hits.sum(axis=1)
            for o in range(len(chosen)):
                bad = (n_hits - hits[:, o]) > 0
                delta[o, bad] = -np.inf
        o, i = np.unravel_index(int(np.argmax(delta)), delta.shape)
        if not delta[o, i] > 1e-9 * max(1.0, float(w.sum())):
            break
        chosen = chosen.copy()
        chosen[o] = i
    return np.sort(chosen)


def greedy_swap(model: CoverModel, M: int, q: int = 1) -> np.ndarray:
    """Greedy, then swap local search: a strong start for the MILP and the ``greedy`` method."""
    A = model.matrix()
    return swap_search(model, greedy(model, M, A=A, q=q), A=A, q=q)


#: seeded random starts of swap search offered with greedy + swap as a MILP's first incumbent
MULTI_STARTS = 24


def multi_start_swap(model: CoverModel, M: int, *, starts: int = MULTI_STARTS, seed: int = 0, start=None,
                     A: sp.csr_matrix | None = None, deadline: float | None = None) -> np.ndarray:
    """The best of ``start`` (default :func:`greedy_swap`) and ``starts`` swap searches from random
    conflict-free layouts of M columns (seeded: deterministic unless ``deadline``, a
    ``time.perf_counter()`` time, stops them first); ties keep the earlier layout."""
    A = model.matrix() if A is None else A
    best = greedy_swap(model, M) if start is None else np.sort(np.asarray(start, dtype=np.int64))
    best_v = model.covered_weight(best)
    if M < 2 or model.n_cols <= M:
        return best
    B = _conflict_matrix(model)
    rng = np.random.default_rng(seed)
    for _ in range(starts):
        if deadline is not None and time.perf_counter() >= deadline:
            break
        chosen, blocked = [], np.zeros(model.n_cols, dtype=bool)
        for c in rng.permutation(model.n_cols):
            if len(chosen) == M:
                break
            if not blocked[c]:
                chosen.append(int(c))
                _block(blocked, B, int(c))
        cols = swap_search(model, chosen, A=A, deadline=deadline)
        v = model.covered_weight(cols)
        if v > best_v:
            best, best_v = cols, v
    return best


def _block(blocked: np.ndarray, B: sp.csr_matrix, c: int) -> None:
    """Mark column c and every column in conflict with it as taken."""
    blocked[c] = True
    blocked[B.indices[B.indptr[c] : B.indptr[c + 1]]] = True


def budget_greedy(model: CoverModel, cost: np.ndarray, budget: float, M: int | None = None, *, start=()) -> np.ndarray:
    """Cost-effective greedy under a budget: add the affordable, conflict-free column of largest
    uncovered weight per unit cost until none gains; return it or the best single column, whichever
    covers more (Khuller, Moss & Naor 1999: within (1 − 1/e)/2 of the optimum). With ``start`` (a
    feasible layout) the greedy only extends it."""
    A = model.matrix()
    At = A.T.tocsr()
    B = _conflict_matrix(model)
    cost = np.asarray(cost, dtype=float)
    cap = model.n_cols if M is None else M
    chosen = [int(c) for c in start]
    left = float(budget) - float(cost[chosen].sum())
    views = np.asarray(A[:, chosen].sum(axis=1)).ravel() if chosen else np.zeros(model.n_rows)
    blocked = np.zeros(model.n_cols, dtype=bool)
    for c in chosen:
        _block(blocked, B, c)
    while len(chosen) < cap:
        gain = At @ (model.weight * (views == 0))
        ratio = np.where(blocked | (cost > left) | (gain <= 0), -1.0, gain / cost)
        c = int(np.argmax(ratio)) if len(ratio) else 0
        if not len(ratio) or ratio[c] < 0:
            break
        chosen.append(c)
        left -= cost[c]
        _block(blocked, B, c)
        _add_views(views, At, c)
    if model.n_cols and not len(start):
        single = np.where(cost <= budget, At @ model.weight, -1.0)
        best = int(np.argmax(single))
        if single[best] > (model.covered_weight(chosen) if chosen else 0.0):
            return np.array([best], dtype=np.int64)
    return np.array(sorted(chosen), dtype=np.int64)


def budget_rounding(model: CoverModel, cost: np.ndarray, budget: float, M: int | None, x: np.ndarray) -> np.ndarray:
    """A layout from a fractional x̄: columns by decreasing x̄ while affordable and conflict-free,
    then extended by :func:`budget_greedy` (the branch-and-cut's primal heuristic under a budget)."""
    B = _conflict_matrix(model)
    cap = model.n_cols if M is None else M
    chosen, left = [], float(budget)
    blocked = np.zeros(model.n_cols, dtype=bool)
    for c in np.argsort(-x, kind="stable"):
        if x[c] <= 1e-6 or len(chosen) == cap:
            break
        if not blocked[c] and cost[c] <= left:
            chosen.append(int(c))
            left -= cost[c]
            _block(blocked, B, c)
    return budget_greedy(model, cost, budget, M, start=chosen)


def heuristic_outcome(model: CoverModel, cols, message: str) -> SolveOutcome:
    """A heuristic's layout (columns of ``model``, e.g. :func:`greedy_swap` or :func:`budget_greedy`) as
    a :class:`~markeropt.solvers.outcome.SolveOutcome`: its covered weight, no bound, status "heuristic"."""
    cols = np.asarray(cols, dtype=np.int64)
    return SolveOutcome(columns=cols, objective=model.covered_weight(cols), bound=None, status="heuristic",
                        message=message)
