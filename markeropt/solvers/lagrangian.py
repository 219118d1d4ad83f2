"""A bound on the covering problem from any multipliers of its cover rows, and the columns it rules out.

The covering model (paper eqs. 12–13 over candidates) is

    max Σ_r w_r z_r   s.t.  z_r ≤ Σ_c A_rc x_c,  z_r ≤ 1,  Σ_c x_c ≤ M,  x ∈ {0, 1}.

Relaxing the cover rows with multipliers u ∈ [0, w] (docs/exact.md, "The continuous bound"):

    D(u) = Σ_r (w_r − u_r) + (sum of the M largest entries of g = Aᵀu)

is an upper bound on the optimum for *every* such u — it is the Lagrangian dual function, and needs
no property of the u it is given. Good multipliers come from the LP relaxation's duals (HiGHS's
interior point method on the prefix form: the runs of a cover row are differences of prefix sums,
so the matrix has two entries per run however long the run), but D(u) is evaluated here, exactly,
so an inaccurate LP costs bound quality, never validity.

Forcing x_c = 1 gives D_c(u) = D(u) − g_(M) + g_c for a column outside the top M (g_(M) the M-th
largest): a column with D_c(u) at or below what the incumbent already has cannot be in a better
layout, and is fixed to 0 (reduced-cost fixing).
"""
from __future__ import annotations

import numpy as np

from markeropt.formulations.cover import CoverModel

__all__ = ["lagrangian_bound", "column_bounds", "lp_duals"]


def lagrangian_bound(model: CoverModel, M: int, u: np.ndarray) -> tuple[float, np.ndarray]:
    """(D(u), g = Aᵀu) for multipliers ``u`` of the cover rows, clipped to [0, w]."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, model.weight)
    g = model.matrix().T @ u
    top = np.sort(g)[::-1][: min(M, len(g))]
    return float((model.weight - u).sum() + top.sum()), g


def column_bounds(bound: float, g: np.ndarray, M: int) -> np.ndarray:
    """D_c(u): the Lagrangian bound with column c forced into the layout, for every column."""
    if len(g) <= M:
        return np.full(len(g), bound)
    gM = np.partition(g, len(g) - M)[len(g) - M]  # the M-th largest
    return np.where(g >= gM, bound, bound - gM + g)


def lp_duals(model: CoverModel, M: int, *, time_limit: float | None = None, threads: int | None = None) -> np.ndarray:
    """Multipliers of the cover rows from the LP relaxation (interior point, prefix form), in [0, w].

    Without crossover: the duals need only be good, not exact (D(u) is exact for any u)."""
    from markeropt.solvers.highs_model import build_highs

    h, layout = build_highs(model, M, prefix=True)
    h.setOptionValue("solve_relaxation", True)
    h.setOptionValue("solver", "ipm")
    h.setOptionValue("run_crossover", "off")
    h.setOptionValue("presolve", "off")  # presolve's postsolve needs crossover's basis for the duals
    if time_limit is not None:
        h.setOptionValue("time_limit", max(0.1, float(time_limit)))
    if threads is not None:
        h.setOptionValue("threads", int(threads))
    h.run()
    sol = h.getSolution()
    if not sol.dual_valid:
        return np.zeros(model.n_rows)
    dual = np.nan_to_num(np.asarray(sol.row_dual[: model.n_rows], dtype=float))  # an unconverged IPM: 0 is valid
    # a maximisation's ≤ row has a dual of one sign; its magnitude is the multiplier
    return np.clip(np.abs(dual), 0.0, model.weight)
