"""An independent second formulation of the covering model in cvxpy (solved by HiGHS via cvxpy).

    maximise  w·z   s.t.  z ≤ A x,  Σ x ≤ M,  x_a + x_b ≤ 1 (conflicts),  0 ≤ z ≤ 1,  x ∈ {0,1}^C

It is assembled from the incidence matrix, not from the runs that :mod:`.cover` uses, so tests can
cross-check the two model assemblies. Its LP relaxation also prices the slots: with λ_r ≥ 0 the dual
of z_r ≤ A_r x, the value (Aᵀλ)_c is what one marker at c is worth at the LP optimum — drawn along the
walls as a map of where markers pay (``markeropt solve --plot-value``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from markeropt.formulations.cover import CoverModel

__all__ = ["solve_cover_cvxpy", "slot_values", "SlotValues"]


def _problem(model: CoverModel, M: int, boolean: bool):
    import cvxpy as cp

    A = model.matrix()
    x = cp.Variable(model.n_cols, boolean=boolean, name="x")
    z = cp.Variable(model.n_rows, name="z")
    cover = z <= A @ x
    cons = [cover, cp.sum(x) <= M, z >= 0, z <= 1]
    if not boolean:
        cons += [x >= 0, x <= 1]
    if len(model.conflicts):
        cons.append(x[model.conflicts[:, 0]] + x[model.conflicts[:, 1]] <= 1)
    return cp.Problem(cp.Maximize(model.weight @ z), cons), x, z, cover


def solve_cover_cvxpy(model: CoverModel, M: int, *, time_limit: float | None = None) -> tuple[np.ndarray, float, str]:
    """Solve the MILP with cvxpy + HiGHS: (chosen columns, covered weight, cvxpy status)."""
    import cvxpy as cp

    prob, x, _, _ = _problem(model, M, boolean=True)
    opts = {"time_limit": float(time_limit)} if time_limit else {}
    prob.solve(solver=cp.HIGHS, **opts)
    cols = np.flatnonzero(np.asarray(x.value) > 0.5) if x.value is not None else np.empty(0, dtype=np.int64)
    return cols, float(prob.value) if prob.value is not None else float("nan"), prob.status


@dataclass(frozen=True)
class SlotValues:
    """LP prices of the model's columns: ``value[c]`` = (Aᵀλ)_c, and the LP bound (covered weight)."""

    value: np.ndarray
    lp_bound: float
    x_lp: np.ndarray


def slot_values(model: CoverModel, M: int) -> SlotValues:
    """Solve the LP relaxation with cvxpy and return each column's marginal value Aᵀλ."""
    import cvxpy as cp

    prob, x, _, cover = _problem(model, M, boolean=False)
    prob.solve(solver=cp.HIGHS)
    lam = np.clip(np.asarray(cover.dual_value, dtype=float), 0.0, None)
    return SlotValues(value=np.asarray(model.matrix().T @ lam).ravel(), lp_bound=float(prob.value), x_lp=np.asarray(x.value))
