"""``solve_placement``: the front door. Validates the request, runs one method, returns a Placement.

    maximise  coverage(X_1..X_M) = Σ_k w_k z_k / Σ_k w_k     (paper eq. 13)
    over      M marker positions on mountable wall faces (eqs. 2–3), at least the minimum
              separation apart on one face, with z_k = 1 when pose k sees a marker (eqs. 4–12).

Methods: ``"milp"`` (exact over the slots, the layout then polished along the walls with a proven
bound over continuous positions),
``"sa"`` (the paper's simulated annealing, heuristic), ``"greedy"`` (greedy + swap, heuristic).
"""
from __future__ import annotations

import time
from typing import Callable


from markeropt.candidates.candidates import slot_candidates
from markeropt.candidates.exact import robust_layout
from markeropt.errors import SolverError
from markeropt.formulations.cover import reduce_cover
from markeropt.placement.assemble import assemble, assemble_columns, evaluate_layout, outcome_markers
from markeropt.placement.milp import solve_milp
from markeropt.placement.options import check_limits, check_options, check_whole, milp_path
from markeropt.placement.result import Placement
from markeropt.model.scenario import Scenario
from markeropt.solvers.greedy import greedy_swap, heuristic_outcome
from markeropt.solvers.sa import solve_sa
from markeropt.site.site import site_of

__all__ = ["solve_placement", "request_path", "METHODS"]


def _validate(sc: Scenario, M, method: str, time_limit, threads) -> int:
    if not isinstance(sc, Scenario):
        raise SolverError(f"`scenario` must be a Scenario (from load_scenario), not {type(sc).__name__}")
    check_whole(M, "M", 1)
    if method not in METHODS:
        raise SolverError(f"`method` must be one of {', '.join(map(repr, METHODS))}, not {method!r}", key="method")
    check_limits(time_limit, threads)
    n = len(site_of(sc).slots)
    if M > n:
        raise SolverError(
            f"M = {M} is larger than the number of placeable positions ({n} slots on {len(site_of(sc).faces)} mountable faces)",
            path=sc.source,
            key="M",
        )
    return int(M)


def _solve_greedy(sc, M, **_):
    t0 = time.perf_counter()
    cand = slot_candidates(sc)
    model = reduce_cover(cand)
    out = heuristic_outcome(model, greedy_swap(model, M), "greedy + 1-swap local search")
    return assemble_columns(
        sc, cand, model, out.columns, M, claimed=out.objective, bound=None, gap=None, status=out.status,
        method="greedy", runtime_s=time.perf_counter() - t0, message=out.message, guarantee=None,
    )


def _solve_sa(sc, M, *, time_limit=None, threads=None, seed=None, progress=None, **opts):
    """The best of the annealing runs (:func:`markeropt.solvers.sa.solve_sa`), re-evaluated: the
    incremental count and the evaluation must agree. ``threads`` is unused."""
    t0 = time.perf_counter()
    out = solve_sa(sc, M, time_limit=time_limit, seed=seed, progress=progress, **opts)
    markers = outcome_markers(sc, out)
    ev = evaluate_layout(sc, markers)
    info = {k: ([w / ev.total_weight for w in v] if k == "run_covered_weight" else v) for k, v in out.info.items()}
    info = {("run_coverage" if k == "run_covered_weight" else k): v for k, v in info.items()}
    fields = dict(M=M, bound=None, gap=None, status=out.status, method="sa", message=out.message, guarantee=None)
    # the incremental count and the evaluation must agree on the layout the annealing ended with
    res = assemble(sc, markers, evaluation=ev, claimed=out.objective, tol=1e-9, runtime_s=time.perf_counter() - t0,
                   info=info, **fields)
    if opts.get("positions", "continuous") == "slots":
        return res
    # annealing over continuous positions places markers anywhere, even on the end of a seen
    # interval: written at robust points (docs/marker_model.md)
    return assemble(sc, robust_layout(sc, markers), runtime_s=time.perf_counter() - t0,
                    info={**info, "sa_coverage": res.coverage}, **fields)

METHODS: dict[str, Callable[..., Placement]] = {"milp": solve_milp, "greedy": _solve_greedy, "sa": _solve_sa}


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
        maximal cells of the seen-interval arrangement) exactly, by branch-and-Benders-cut: the group
        Benders cuts in SCIP's tree (``solver="scip"``, the default for a fixed M, plain coverage and
        the budget; the other objectives default to ``"branch-and-cut"``), our own tree with every
        node LP solved by HiGHS (``solver="branch-and-cut"``) or HiGHS's MIP solver on the whole
        reduced model (``solver="highs"``); the bound is proven either way. ``"sa"`` is the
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
        multi-cut master, default 512 for branch-and-cut, 32 for SCIP), ``highs_options`` (dict of
        HiGHS options, with ``solver="highs"``), ``formulation`` ("compact" or "literal": the paper's
        point model only), ``candidates`` ("slots", default, or "exact": the maximal cells of the
        interval arrangement, docs/exact.md), ``polish`` (default True: the certified layout polished
        along the walls and bounded over continuous positions; False: the layout on the candidates
        with its bound over them),
        ``executor`` (a :class:`concurrent.futures.Executor`, e.g. Dask's: the visibility kernel's
        blocks and SA's restarts run as tasks, same result; docs/scaling.md). An option the chosen method
        does not use raises :class:`SolverError` naming it (markeropt/placement/options.py).

    Returns
    -------
    Placement
        ``status`` is "optimal" (the bound is proven within ``mip_rel_gap``, over the problem
        ``bound_scope`` names), "time_limit" or "interrupted" (best layout found, bound proven),
        "heuristic" (no bound), or "infeasible" (must-cover zones or the target cannot be met;
        ``message`` says which). ``bound_scope`` is "slots" (the bound covers layouts on the slots)
        or "continuous" (any positions on the walls); it always contains the layout printed, so
        ``bound ≥ coverage``. The default MILP layout is the slot optimum polished along the walls,
        with a bound over continuous positions (``polish=False``: the slot layout itself, with its
        slot bound); ``info["slot_coverage"]``, ``info["slot_bound"]`` and ``info["slot_status"]``
        are the slot certificate's. ``objective`` says what ``coverage`` and ``bound`` measure.

    Raises
    ------
    SolverError
        M out of range, unknown method, bad option value, an option the method does not use.
    """
    executor = options.pop("executor", None)
    if executor is not None and isinstance(scenario, Scenario):
        # the kernel's blocks as tasks; the intervals stay with the scenario's site for every path below
        site_of(scenario).ensure_visibility(executor)
    if budget is not None:
        if target_coverage is not None or min_views != 1 or objective != "coverage":
            raise SolverError("`budget` maximises plain coverage: it is not combined with `min_views`, `objective` "
                              "or `target_coverage`", key="budget")
        from markeropt.placement.budget import solve_budget  # typed markers under a budget

        if method in ("milp", "greedy"):  # any other method: solve_budget says which it takes
            check_options(f"budget {method}", method, options)
        return solve_budget(scenario, budget, M=M, method=method, time_limit=time_limit, threads=threads, seed=seed,
                            progress=progress, **options)
    if request_path(scenario, method, min_views=min_views, objective=objective, target_coverage=target_coverage) \
            == "objectives":
        return _solve_objective(scenario, M, method, min_views=min_views, objective=objective,
                                target_coverage=target_coverage, time_limit=time_limit, threads=threads, seed=seed,
                                progress=progress, executor=executor, **options)
    M = _validate(scenario, M, method, time_limit, threads)
    if executor is not None and (method == "sa" or milp_path(options) == "milp" and method == "milp"):
        options["executor"] = executor  # SA's restarts, or the parts of a floor, as tasks
    check_options(milp_path(options) if method == "milp" else method, method, options)
    return METHODS[method](scenario, M, time_limit=time_limit, threads=threads, seed=seed, progress=progress, **options)


def _must_cover(sc) -> bool:
    return any(z.kind == "must_cover" for z in getattr(sc, "zones", ()))


def request_path(sc, method: str = "milp", *, budget=None, min_views: int = 1, objective: str = "coverage",
                 target_coverage=None, **options) -> str:
    """Which path of :data:`~markeropt.placement.options.PATHS` a :func:`solve_placement` request runs:
    "budget milp" / "budget greedy", "objectives" (min_views, objective, target_coverage or must-cover
    zones), "milp", "milp literal", "sa" or "greedy" — the one dispatch rule, for the
    sweeps that adapt their options to it."""
    if budget is not None:
        return f"budget {method}"
    if target_coverage is not None or min_views != 1 or objective != "coverage" or _must_cover(sc):
        return "objectives"
    return milp_path(options) if method == "milp" else method


def _solve_objective(sc, M, method, *, time_limit, threads, seed, **kw) -> Placement:
    """Redundancy, weighted, lexicographic, fewest markers, must-cover zones: markeropt/placement/objectives.py."""
    from markeropt.placement.objectives import solve_objective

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
    check_options("objectives", method, [k for k in kw if k not in ("min_views", "objective", "target_coverage",
                                                                     "progress", "executor")])
    kw.pop("formulation", None)
    return solve_objective(sc, M, time_limit=time_limit, threads=threads, **kw)
