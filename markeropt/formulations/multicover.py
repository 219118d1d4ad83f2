"""Beyond eq. 13: redundancy (poses seeing ≥ q markers), fewest markers for a target, coverage floors.

Over the rows r (aggregated poses) and columns c (candidates) of a :class:`CoverModel`, with one
indicator family y^q per view level q in use:

    y^1_r ≤ Σ_{c ∈ S_r} x_c,       y^1_r ∈ [0, 1]      (eq. 12; continuous is exact, see below)
    q·y^q_r ≤ Σ_{c ∈ S_r} x_c,     y^q_r ∈ {0, 1}      (q ≥ 2: row r sees at least q markers)

With several levels l_1 < l_2 < ... in use, their cover rows are chained into one per row,

    Σ_i (l_i − l_{i−1})·y^{l_i}_r ≤ Σ_{c ∈ S_r} x_c,    y^{l_i}_r ≤ y^{l_{i−1}}_r    (l_0 = 0),

exact at integral x (the y's of a row are then 1 up to the largest l_i ≤ Σ x, and the binary
y^{l_i} = 1 forces every lower one to 1, so Σ x ≥ l_i), half the non-zeros of separate rows, and
tighter: with one marker in view, y^1 + y^2 ≤ 1 where separate rows allow y^1 = 1, y^2 = ½.
    Σ_r v_r y^q_r ≥ b               for every floor (q, v, b)   (target coverage, must-cover zones)
    Σ_c x_c ≤ M                     (when M is given)
    x_a + x_b ≤ 1                   for conflicting a, b (min separation)

and the objective either  max Σ_q α_q Σ_r w_r y^q_r  (α = {q: 1}: q-coverage; {1: 1, q: λ}: weighted)
or  min Σ_c x_c  (set-cover form: the fewest markers that meet every floor).

Why y^1 may stay continuous and y^q (q ≥ 2) may not: at an integral x, Σ_{S_r} x is a whole number,
so y^1 ≤ min(1, Σ x) allows exactly the 0/1 indicator; and every objective and floor above rewards
large y, so an optimum sets y^1 to it. For q ≥ 2, q·y ≤ Σ x allows y = 1/q, 2/q, ... with fewer
than q markers: y^q must be declared binary.

Exact reductions (:func:`multicover_model`): identical rows merge (their indicators are equal at
every x; floor weights add up like the objective's); rows seeing fewer than q columns get no y^q
(they can never see q markers), and with M < q no row does; columns seen by nobody go. Column
dominance (drop c when another conflict-free column d sees a superset of its rows) is kept only when
every level in use is q = 1: replacing c by d can then only add covered rows. For q ≥ 2 it is not valid — an optimum may need
both c and d on the same rows (two views), and d cannot stand in for c when d is already chosen.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from markeropt.candidates.candidates import Candidates
from markeropt.formulations.cover import CoverModel, reduce_cover

__all__ = ["Floor", "multicover_model", "floor_weights", "views_per_row", "start_values"]


@dataclass(frozen=True, eq=False)
class Floor:
    """A coverage floor: Σ_r weight_r · [row r sees ≥ q markers] ≥ required."""

    q: int
    weight: np.ndarray  # (R,) per model row
    required: float
    label: str


def multicover_model(cand: Candidates, levels) -> CoverModel:
    """The reduced covering instance for the view levels ``levels`` (dominance only if all are 1)."""
    return reduce_cover(cand, dominance=set(levels) <= {1})


def floor_weights(model: CoverModel, pose_weight: np.ndarray) -> np.ndarray:
    """A per-pose weight vector summed onto the model's rows (poses that see nothing drop out)."""
    seen = model.row_of_pose >= 0
    return np.bincount(model.row_of_pose[seen], weights=np.asarray(pose_weight, float)[seen], minlength=model.n_rows)


def views_per_row(model: CoverModel, cols) -> np.ndarray:
    """(R,) how many of the columns ``cols`` each row sees."""
    x = np.zeros(model.n_cols)
    x[np.asarray(cols, dtype=np.int64)] = 1.0
    return model.matrix() @ x


def start_values(model: CoverModel, layout: dict, cols) -> np.ndarray:
    """The full column vector (x and every y^q) of the layout ``cols``, for a HiGHS start."""
    sol = np.zeros(layout["n_cols"])
    sol[np.asarray(cols, dtype=np.int64)] = 1.0
    views = views_per_row(model, cols)
    for q, (y0, rows) in layout["y"].items():
        sol[y0 : y0 + len(rows)] = views[rows] >= q
    return sol
