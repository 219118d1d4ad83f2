"""Solving the covering MILP with HiGHS; what HiGHS proves comes back as a :class:`~markeropt.solvers.outcome.SolveOutcome`.

HiGHS gets the model as arrays (:func:`markeropt.solvers.highs_model.build_highs`), a greedy + swap
start, a time limit, and callbacks for progress and Ctrl-C. The result carries the incumbent and
HiGHS's dual bound, converted to coverage; ``status`` is "optimal" only when HiGHS proved the gap
within ``mip_rel_gap``.
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from markeropt.formulations.cover import CoverModel
from markeropt.solvers.highs_model import build_highs
from markeropt.solvers.outcome import SolveOutcome

__all__ = ["HighsOutcome", "solve_cover_highs", "map_status", "attach_progress", "configure_highs", "run_highs", "highs_solution"]


#: The outcome of a HiGHS run (covered weight, not yet coverage): the one outcome type of every back end.
HighsOutcome = SolveOutcome


def map_status(model_status_name: str, gap: float, tol: float) -> str:
    """The one place where HiGHS's model status becomes a markeropt status."""
    name = model_status_name.lower()
    if name == "optimal":
        return "optimal" if gap <= tol + 1e-12 else "time_limit"
    if "time limit" in name:
        return "time_limit"
    if "interrupt" in name:
        return "interrupted"
    if "limit" in name:
        return "node_limit"
    if "infeasible" in name:
        return "infeasible"
    return "error"


def solve_cover_highs(
    model: CoverModel,
    M: int,
    *,
    start: np.ndarray | None = None,
    time_limit: float | None = None,
    threads: int | None = None,
    mip_rel_gap: float = 1e-6,
    progress: Callable[[dict], None] | None = None,
    options: dict | None = None,
    side_rows: tuple[np.ndarray, np.ndarray] | None = None,
) -> SolveOutcome:
    """Solve max Σ w z s.t. the covering rows, with HiGHS; returns the incumbent and the proven bound.

    Parameters
    ----------
    start : model columns of a feasible layout, handed to HiGHS as its first incumbent.
    time_limit : seconds; None for no limit.
    threads : HiGHS worker threads; None lets HiGHS choose.
    mip_rel_gap : relative gap at which HiGHS may stop and call the incumbent optimal.
    progress : called with {"incumbent", "bound", "gap", "nodes", "time"} (covered weight) as HiGHS
        improves its solution or bound.
    options : further HiGHS options by name.
    side_rows : (G, h), dense G of shape (n, C): adds the rows G x ≤ h — the budget and its hull
        facets (:func:`markeropt.formulations.budget.budget_rows`).
    """
    t0 = time.perf_counter()
    h, layout = build_highs(model, M, prefix=False)
    if side_rows is not None:
        from highspy import kHighsInf

        cols = np.arange(layout["x"], layout["x"] + model.n_cols, dtype=np.int32)
        for g, hi in zip(*side_rows):
            h.addRow(-kHighsInf, float(hi), model.n_cols, cols, np.asarray(g, dtype=float))
    configure_highs(h, time_limit=time_limit, threads=threads, mip_rel_gap=mip_rel_gap, options=options)
    x0, C = layout["x"], model.n_cols
    if start is not None and len(start):
        sol = np.zeros(layout["n_cols"])
        sol[x0 + np.asarray(start)] = 1.0
        views = model.matrix() @ sol[x0 : x0 + C]
        sol[layout["z"] : layout["z"] + model.n_rows] = np.minimum(1.0, views)
        if layout["Y"] is not None:
            sol[layout["Y"] : layout["Y"] + C + 1] = np.concatenate([[0.0], np.cumsum(sol[x0 : x0 + C])])
        h.setSolution(highs_solution(sol))
    return run_highs(h, x0, C, mip_rel_gap=mip_rel_gap, progress=progress, t0=t0)


def configure_highs(h, *, time_limit=None, threads=None, mip_rel_gap=1e-6, mip_abs_gap=1e-9, options=None) -> None:
    """Gap tolerances, time limit, threads and further options of a HiGHS MIP solve."""
    import highspy

    h.setOptionValue("mip_rel_gap", float(mip_rel_gap))
    h.setOptionValue("mip_abs_gap", float(mip_abs_gap))
    if time_limit is not None:
        h.setOptionValue("time_limit", float(time_limit))
    if threads is not None:
        # HiGHS keeps one thread pool per process; a pool sized by an earlier solve would refuse
        # another count ("Not Set"), so start a fresh one
        highspy.Highs.resetGlobalScheduler(True)
        h.setOptionValue("threads", int(threads))
    for k, v in (options or {}).items():
        h.setOptionValue(k, v)


def run_highs(h, x0: int, C: int, *, mip_rel_gap: float, progress=None, t0: float | None = None) -> SolveOutcome:
    """Solve the configured model ``h``; the chosen columns are those of x_{x0}..x_{x0+C−1}."""
    t0 = time.perf_counter() if t0 is None else t0
    if progress is not None:
        attach_progress(h, progress, t0)
    h.HandleKeyboardInterrupt = True  # Ctrl-C stops HiGHS through its interrupt callback
    h.solve()
    info = h.getInfo()
    status_name = h.modelStatusToString(h.getModelStatus())
    x = np.asarray(h.getSolution().col_value)[x0 : x0 + C] if info.primal_solution_status else np.zeros(C)
    cols = np.flatnonzero(x > 0.5)
    obj = float(info.objective_function_value) if info.primal_solution_status else 0.0
    bound = float(info.mip_dual_bound)
    gap = float(info.mip_gap) if np.isfinite(info.mip_gap) else float("inf")
    return SolveOutcome(
        columns=cols,
        objective=obj,
        bound=bound,
        gap=gap,
        status=map_status(status_name, gap, mip_rel_gap),
        message=f"HiGHS: {status_name}",
        nodes=int(info.mip_node_count),
        runtime_s=time.perf_counter() - t0,
    )


def attach_progress(h, progress: Callable[[dict], None], t0: float) -> None:
    """Report HiGHS's incumbent, bound, gap and nodes to ``progress`` (at most every 0.5 s, and at
    every improving solution) through its MIP callbacks."""
    import highspy

    last = [0.0]

    def report(e):
        now = time.perf_counter()
        if now - last[0] < 0.5 and e.callback_type != highspy.cb.HighsCallbackType.kCallbackMipImprovingSolution:
            return
        last[0] = now
        out = e.data_out
        progress({"incumbent": float(out.mip_primal_bound), "bound": float(out.mip_dual_bound),
                  "gap": float(out.mip_gap), "nodes": int(out.mip_node_count), "time": now - t0})

    h.cbMipImprovingSolution.subscribe(report)
    h.cbMipInterrupt.subscribe(report)


def highs_solution(values):
    """A ``highspy.HighsSolution`` holding the column values ``values`` (a MIP start)."""
    import highspy

    s = highspy.HighsSolution()
    s.col_value = list(map(float, values))
    s.value_valid = True
    return s
