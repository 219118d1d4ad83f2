"""Solving the redundancy, weighted, floor-constrained and set-cover models with HiGHS's MIP.

The custom branch-and-Benders-cut (:mod:`.benders`) is specialised to 1-coverage under a marker
budget; these models (binary y^q, coverage floors, a count objective) go to HiGHS as arrays
(:func:`markeropt.solvers.highs_model.build_multicover_highs`), with the same status mapping
and the same proven dual bound as :func:`.highs.solve_cover_highs`.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

from markeropt.formulations.cover import CoverModel
from markeropt.formulations.multicover import Floor, start_values
from markeropt.solvers.highs_model import build_multicover_highs
from markeropt.solvers.highs import configure_highs, highs_solution, run_highs
from markeropt.solvers.outcome import SolveOutcome

__all__ = ["solve_multicover_highs"]


def solve_multicover_highs(
    model: CoverModel,
    *,
    objective: dict[int, float] | None,
    M: int | None,
    floors: tuple[Floor, ...] = (),
    start=None,
    time_limit: float | None = None,
    threads: int | None = None,
    mip_rel_gap: float = 1e-6,
    progress=None,
    options: dict | None = None,
) -> SolveOutcome:
    """Solve one model of :mod:`markeropt.formulations.multicover`; objective and bound in its units
    (weight, or number of markers when ``objective`` is None).

    With ``objective=None`` (fewest markers) the count is a whole number, so HiGHS may stop once
    incumbent − bound < 1: the incumbent's count is then proven minimal, and ``status`` is "optimal"
    exactly when ⌈bound⌉ equals it.
    """
    t0 = time.perf_counter()
    h, layout = build_multicover_highs(model, objective=objective, M=M, floors=floors)
    count = objective is None
    # HiGHS's interior point for the MIP's LPs: on room 1 its dual simplex had not solved the root LP
    # of the weighted model (17,490 rows) after 40 s; the IPM solved it in 18 s (docs/objectives.md)
    configure_highs(h, time_limit=time_limit, threads=threads, mip_rel_gap=0.0 if count else mip_rel_gap,
                    mip_abs_gap=1.0 - 1e-6 if count else 1e-9, options={"mip_lp_solver": "ipm", **(options or {})})
    if start is not None and len(start):
        h.setSolution(highs_solution(start_values(model, layout, start)))
    out = run_highs(h, layout["x"], model.n_cols, mip_rel_gap=mip_rel_gap, progress=progress, t0=t0)
    if not count or out.status in ("infeasible", "error") or not len(out.columns):
        return out
    n = len(out.columns)
    # zero markers cover nothing, so at least one is needed whatever HiGHS proved so far
    proven = max(1, math.ceil(out.bound - 1e-6)) if math.isfinite(out.bound) else 1
    status = "optimal" if proven >= n else ("time_limit" if out.status == "optimal" else out.status)
    return replace(out, objective=float(n), bound=float(proven), gap=(n - proven) / n, status=status)
