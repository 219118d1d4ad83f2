"""``solve_placement``: the front door. Validates the request, runs one method, returns a Placement.

    maximise  coverage(X_1..X_M) = Σ_k w_k z_k / Σ_k w_k     (paper eq. 13)
    over      M marker positions on mountable wall faces (eqs. 2–3), at least the minimum
              separation apart on one face, with z_k = 1 when pose k sees a marker (eqs. 4–12).

Methods: ``"milp"`` (exact over the slots or the exact continuous candidates, with a proven bound;
or, ``candidates="refine"``, a continuous layout with a proven continuous bound),
``"sa"`` (the paper's simulated annealing, heuristic), ``"greedy"`` (greedy + swap, heuristic).
"""
from __future__ import annotations

import functools
import time
import warnings
from typing import Callable

import numpy as np

from .arrangement import exact_candidates
from .candidates import Candidates, slot_candidates
from .coverage import evaluate_coverage
from .errors import SolverError
from .formulations.cover import CoverModel, reduce_cover
from .limits import check_limits
from .result import Placement
from .scenario import Scenario
from .solvers.benders import branch_and_cut
from .solvers.greedy import greedy_swap, swap_search
from .solvers.highs import solve_cover_highs
from .solvers.sa import solve_sa

__all__ = ["solve_placement", "METHODS"]


def _validate(sc: Scenario, M, method: str, time_limit, threads) -> int:
    if not isinstance(sc, Scenario):
        raise SolverError(f"`scenario` must be a Scenario (from load_scenario), not {type(sc).__name__}")
    if isinstance(M, bool) or not isinstance(M, (int, np.integer)) or M < 1:
        raise SolverError(f"`M` must be a whole number ≥ 1, not {M!r}", key="M")
    if method not in METHODS:
        raise SolverError(f"`method` must be one of {', '.join(map(repr, METHODS))}, not {method!r}", key="method")
    check_limits(time_limit, threads)
    n = len(sc.slots)
    if M > n:
        raise SolverError(
            f"M = {M} is larger than the number of placeable positions ({n} slots on {len(sc.faces)} mountable faces)",
            path=sc.source,
            key="M",
        )
    return int(M)


def _placement(sc, cand: Candidates, model: CoverModel, cols, M, **fields) -> Placement:
    """Assemble a Placement, re-evaluating the layout independently of the model that chose it."""
    markers = layout_markers(sc, cand, model, cols, M)
    ev = evaluate_coverage(sc, markers, detail=True)
    return Placement(
        markers=markers,
        coverage=ev.coverage,
        covered_weight=ev.covered_weight,
        total_weight=ev.total_weight,
        scenario=sc.name,
        M=M,
        **fields,
    )


def layout_markers(sc, cand: Candidates, model: CoverModel, cols, M) -> tuple:
    """The markers at the model columns ``cols``, topped up to M from the candidates the reduced model
    dropped (useless ones), away from conflicts."""
    cols = np.asarray(cols, dtype=np.int64)
    cand_idx = model.columns[cols] if len(model.columns) else cols
    markers = tuple(cand.marker(sc, int(c)) for c in cand_idx)
    if len(markers) < M:
        # the reduced model dropped useless columns: top up from all candidates, away from conflicts
        partners: dict[int, set] = {}
        for a, b in cand.conflicts:
            partners.setdefault(int(a), set()).add(int(b))
            partners.setdefault(int(b), set()).add(int(a))
        used = set(map(int, cand_idx))
        blocked = used.union(*(partners.get(c, set()) for c in used))
        extra = []
        for c in range(len(cand)):
            if len(markers) + len(extra) == M:
                break
            if c not in blocked:
                extra.append(c)
                blocked |= {c} | partners.get(c, set())
        markers += tuple(cand.marker(sc, c) for c in extra)
    return markers


def _solve_model(model: CoverModel, M, start, *, solver, time_limit, threads, mip_rel_gap, progress, n_groups,
                 highs_options):
    """Solve a covering model exactly: (columns, objective, bound, status, nodes, message, info)."""
    info = {}
    if solver == "branch-and-cut":
        # node LPs of C + G columns, solved by HiGHS; the tree and the Benders cuts are ours
        bc = branch_and_cut(model, M, start=start, time_limit=time_limit, mip_rel_gap=mip_rel_gap, progress=progress,
                            n_groups=n_groups, heuristic=lambda x: swap_search(model, np.argsort(-x)[:M], max_rounds=20))
        cols, objective, bound, status, nodes = bc.columns, bc.objective, bc.bound, bc.status, bc.nodes
        message = f"branch-and-Benders-cut: {bc.nodes} nodes, {bc.cuts} cuts, {bc.lp_solves} HiGHS LP solves"
        info.update(cuts=bc.cuts, lp_solves=bc.lp_solves, root_bound=bc.root_bound / model.total_weight)
    else:
        # HiGHS's own branch-and-cut on the full (reduced) model, started from greedy + swap
        out = solve_cover_highs(model, M, start=start, time_limit=time_limit, threads=threads, mip_rel_gap=mip_rel_gap,
                                progress=progress, options=highs_options)
        cols, objective, bound, status, nodes = out.columns, out.objective, out.bound, out.status, out.nodes
        message = out.message
        if not len(cols):
            cols, objective = start, model.covered_weight(start)
    return cols, objective, bound, status, nodes, message, info


def _solve_milp(sc, M, *, time_limit, threads, progress, mip_rel_gap=1e-6, solver="branch-and-cut", highs_options=None,
                formulation="compact", n_groups=512, candidates="slots", **opts):
    if formulation == "literal":
        from .solvers.literal import solve_literal  # the paper's eqs. 2–13, linearised (big-M)

        return solve_literal(sc, M, time_limit=time_limit, threads=threads, progress=progress, mip_rel_gap=mip_rel_gap,
                             highs_options=highs_options, **opts)
    if formulation != "compact":
        raise SolverError(f"`formulation` must be 'compact' or 'literal', not {formulation!r}", key="formulation")
    if solver not in ("branch-and-cut", "highs"):
        raise SolverError(f"`solver` must be 'branch-and-cut' or 'highs', not {solver!r}", key="solver")
    if candidates not in ("slots", "exact", "refine"):
        raise SolverError(f"`candidates` must be 'slots', 'exact' or 'refine', not {candidates!r}", key="candidates")
    solve = functools.partial(_solve_model, solver=solver, threads=threads, n_groups=n_groups, highs_options=highs_options)
    if candidates == "refine":  # a certified continuous gap by refining fattened slots (docs/exact.md)
        from .refine import solve_refined

        return solve_refined(sc, M, solve_model=solve, time_limit=time_limit, mip_rel_gap=mip_rel_gap,
                             progress=progress, **opts)
    t0 = time.perf_counter()
    cand = slot_candidates(sc) if candidates == "slots" else exact_candidates(sc)  # exact: docs/exact.md
    model = reduce_cover(cand)
    start = greedy_swap(model, M)
    info = {"model": dict(model.stats), "greedy_start": float(model.covered_weight(start) / model.total_weight),
            "tolerance": mip_rel_gap, "solver": solver,
            "candidates": {"kind": cand.kind, "count": len(cand), "conflicts": len(cand.conflicts),
                           # exact over continuous positions only when no two candidates conflict (docs/exact.md)
                           "continuous_exact": cand.kind == "exact" and (M == 1 or not len(cand.conflicts))}}
    # what `bound` bounds: the continuous problem, or only layouts on these candidates
    info["guarantee"] = "continuous" if info["candidates"]["continuous_exact"] else cand.kind
    if time_limit is not None:  # the time already spent on visibility, reductions and the start counts
        time_limit = max(0.05, time_limit - (time.perf_counter() - t0))
    cols, objective, bound, status, nodes, message, extra = solve(model, M, start, time_limit=time_limit,
                                                                  mip_rel_gap=mip_rel_gap, progress=progress)
    info.update(extra)
    gap = max(0.0, (bound - objective) / max(objective, 1e-12))
    res = _placement(
        sc, cand, model, cols, M,
        bound=min(1.0, bound / model.total_weight), gap=gap, status=status, method="milp",
        runtime_s=time.perf_counter() - t0, message=message, nodes=nodes, info=info,
    )
    # The model and the independent evaluation must agree on the layout the solver returned.
    if abs(res.covered_weight - objective) > 1e-6 * max(1.0, res.total_weight):
        raise RuntimeError(f"internal error: the model counts {objective} covered weight, evaluation {res.covered_weight}")
    return res


def _solve_greedy(sc, M, **_):
    t0 = time.perf_counter()
    cand = slot_candidates(sc)
    model = reduce_cover(cand)
    cols = greedy_swap(model, M)
    return _placement(
        sc, cand, model, cols, M, bound=None, gap=None, status="heuristic", method="greedy",
        runtime_s=time.perf_counter() - t0, message="greedy + 1-swap local search",
    )


METHODS: dict[str, Callable[..., Placement]] = {"milp": _solve_milp, "greedy": _solve_greedy, "sa": solve_sa}


def solve_placement(
    scenario: Scenario,
    M: int | None = None,
    *,
    min_views: int = 1,
    objective: str = "coverage",
    target_coverage: float | None = None,
    budget: float | None = None,
    method: str = "milp",
    time_limit: float | None = None,
    threads: int | None = None,
    seed: int | None = None,
    progress: Callable[[dict], None] | None = None,
    **options,
) -> Placement:
    """Place M markers on the walls of ``scenario`` to maximise coverage (paper eq. 13).

    Parameters
    ----------
    scenario : Scenario
        From :func:`markeropt.load_scenario`.
    M : int
        Number of markers, 1 ≤ M ≤ number of slots. Omitted with ``target_coverage``; with ``budget``, an
        optional cap on their count.
    min_views : int, default 1
        Maximise the weight of the poses that see at least this many markers (docs/objectives.md).
    objective : {"coverage", "weighted", "lexicographic"}
        With ``min_views=q ≥ 2``: ``"weighted"`` maximises coverage + λ·coverage_q (λ =
        ``redundancy_weight`` option, default 1); ``"lexicographic"`` first certifies the optimal
        1-coverage C*, then maximises coverage_q among layouts with 1-coverage ≥ C*.
    target_coverage : float, optional
        No M: the fewest markers whose coverage (by ≥ ``min_views`` markers) reaches this share
        (set-cover form); ``status`` "optimal" proves that one marker fewer cannot reach it.
    budget : float, optional
        Choose marker types (the scenario's ``[[marker_type]]``, each with a range and a cost) and
        positions together so that the costs add up to at most ``budget`` (docs/marker_types.md;
        methods "milp" and "greedy"). Each marker of the result records its ``type``. Not combined
        with ``min_views``, ``objective`` or ``target_coverage``.
    method : {"milp", "sa", "greedy"}
        ``"milp"`` solves the covering MILP over the slots (or, with ``candidates="exact"``, over the
        maximal cells of the seen-interval arrangement) exactly, by branch-and-Benders-cut with every
        node LP solved by HiGHS (``solver="branch-and-cut"``, default) or by HiGHS's MIP solver on the
        whole reduced model (``solver="highs"``); the bound is proven either way. ``"sa"`` is the
        paper's simulated annealing over continuous positions (best of ``restarts`` runs) and
        ``"greedy"`` greedy + swap local search; both carry no bound.
    time_limit : float, optional
        Seconds; the best layout found so far is returned with its bound and status ``time_limit``.
    threads : int, optional
        Solver threads.
    seed : int, optional
        Seed of randomised methods.
    progress : callable, optional
        Called with a dict {"incumbent", "bound", "gap", "nodes", "time"} during a MILP solve.
    **options
        Method options: ``mip_rel_gap`` (default 1e-6), ``solver``, ``n_groups`` (θ's of the
        multi-cut master, default 512), ``highs_options`` (dict of HiGHS options, with
        ``solver="highs"``), ``formulation`` ("compact" or "literal"), ``candidates`` ("slots", default,
        "exact": the maximal cells of the interval arrangement, or "refine": a layout over continuous
        positions with a proven continuous bound from refined fattened slots, docs/exact.md;
        ``info["guarantee"]`` says which problem ``bound`` bounds), ``refine_iterations`` (default 50),
        ``executor`` (a :class:`concurrent.futures.Executor`, e.g. Dask's: the visibility kernel's
        blocks and SA's restarts run as tasks, same result; docs/scaling.md). Unknown options warn.

    Returns
    -------
    Placement
        ``status`` is "optimal" (the bound is proven within ``mip_rel_gap``), "time_limit" or
        "interrupted" (best layout found, bound proven), "heuristic" (no bound), or "infeasible"
        (must-cover zones or the target cannot be met; ``message`` says which). ``objective`` says
        what ``coverage`` and ``bound`` measure.

    Raises
    ------
    SolverError
        M out of range, unknown method, bad option value.
    """
    executor = options.pop("executor", None)
    if executor is not None and isinstance(scenario, Scenario):
        # the kernel's blocks as tasks; the intervals are cached on the scenario for every path below
        from .visibility import ensure_visibility

        ensure_visibility(scenario, executor)
    if budget is not None:
        if target_coverage is not None or min_views != 1 or objective != "coverage":
            raise SolverError("`budget` maximises plain coverage: it is not combined with `min_views`, `objective` "
                              "or `target_coverage`", key="budget")
        from .budget import solve_budget  # typed markers under a budget

        return solve_budget(scenario, budget, M=M, method=method, time_limit=time_limit, threads=threads, seed=seed,
                            progress=progress, **options)
    if target_coverage is not None or min_views != 1 or objective != "coverage" or _must_cover(scenario):
        return _solve_objective(scenario, M, method, min_views=min_views, objective=objective,
                                target_coverage=target_coverage, time_limit=time_limit, threads=threads, seed=seed,
                                progress=progress, **options)
    M = _validate(scenario, M, method, time_limit, threads)
    if executor is not None and method == "sa":
        options["executor"] = executor  # SA's restarts as tasks
    known = {"mip_rel_gap", "solver", "n_groups", "highs_options", "formulation", "candidates",  # milp
             "refine_iterations",  # milp, candidates="refine"
             "strength", "symmetry",  # milp, formulation="literal"
             "restarts", "schedule", "iterations", "positions", "step", "jump", "executor"}  # sa
    for k in options:
        if k not in known:
            warnings.warn(f"solve_placement: unknown option {k!r} ignored", stacklevel=2)
    return METHODS[method](scenario, M, time_limit=time_limit, threads=threads, seed=seed, progress=progress, **options)


def _must_cover(sc) -> bool:
    return any(z.kind == "must_cover" for z in getattr(sc, "zones", ()))


def _solve_objective(sc, M, method, *, time_limit, threads, seed, **kw) -> Placement:
    """Redundancy, weighted, lexicographic, fewest markers, must-cover zones: markeropt/objectives.py."""
    from .objectives import solve_objective

    if M is not None or kw.get("target_coverage") is None:
        M = _validate(sc, M, method, time_limit, threads)
    else:
        _validate(sc, 1, method, time_limit, threads)
    if method != "milp":
        raise SolverError(f"min_views, objective, target_coverage and must-cover zones are solved by method='milp' only, "
                          f"not {method!r}", key="method")
    if kw.get("formulation", "compact") != "compact":
        raise SolverError("formulation='literal' models the paper's eq. 13 only; min_views, objective, target_coverage "
                          "and must-cover zones use the compact model", key="formulation")
    kw.pop("formulation", None)
    known = {"mip_rel_gap", "highs_options", "candidates", "solver", "redundancy_weight"}
    for k in list(kw):
        if k not in known | {"min_views", "objective", "target_coverage", "progress"}:
            warnings.warn(f"solve_placement: unknown option {k!r} ignored", stacklevel=3)
            kw.pop(k)
    return solve_objective(sc, M, time_limit=time_limit, threads=threads, **kw)
