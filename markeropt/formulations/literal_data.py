"""The numbers of the paper's literal model (eqs. 2–13) at every slot: the data :mod:`markeropt.formulations.literal` indexes.

Every marker i chooses one slot, ``y[i, s] ∈ {0, 1}``, Σ_s y[i, s] = 1. Then the paper's G_ij
(eq. 2), λ_i and X_i (eq. 3) and the weights γA, γB (eq. 6), γP, γW (eq. 8) are *linear* in the
slot binaries, because each is a fixed number at each slot. Those numbers are computed here once,
in numpy (:func:`literal_data`), with the kernel's conventions of :func:`markeropt.site.visibility.sees`;
the Pyomo model (:func:`build_literal`) only indexes them.

The big-M constants (:func:`big_m`) are the largest violation any slot can produce for each row;
how the model uses them: :mod:`markeropt.formulations.literal` and docs/formulation.md.

The literal model is the paper's, a marker being a point: it is built only for a scenario under the
paper's point model (:func:`require_point_model`, docs/marker_model.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from markeropt.errors import SolverError
from markeropt.model.geometry import TOL, cross2
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["GAMMA_P_CLIP", "LiteralData", "literal_data", "sight_flags", "big_m", "require_point_model"]

#: γP is clipped to [−1, 2] and γW to [−1 − ε/W, 2 + ε/W]: only the side of 0, 1 (γP) and of
#: −ε/W, 1 + ε/W (γW) matters to eq. 9, and near-parallel sight lines would otherwise give huge big-Ms.
GAMMA_P_CLIP = (-1.0, 2.0)


@dataclass(frozen=True, eq=False)
class LiteralData:
    """The paper's quantities evaluated at every slot s, pose k and wall j.

    Attributes
    ----------
    A, B : (K, 2) corners of the visibility triangles (eqs. 4–5; R = 1 when the range is infinite).
    gamma_a, gamma_b : (S, K) the weights of eq. 6 at each slot.
    front : (S, K) docs/reference/visibility.md rule 1 (front face, incidence limit), which the paper leaves implicit.
    in_range : (S, K) |X − P| ≤ R, used by flag c only when ``range_kind == "disc"``.
    gamma_p, gamma_w : (S, L, K) the weights of eq. 8, snapped to the thresholds of eq. 9 within the
        kernel's TOL and clipped (see :data:`GAMMA_P_CLIP`); γP = 1 on the marker's own wall and for
        parallel lines, where eq. 8 has no unique solution and the wall does not block.
    raw_gamma_p, raw_gamma_w : (S, L, K) the same before snapping and clipping (NaN when parallel).
    parallel, own : (S, L, K) bool.
    dist : (S, K) |X − P|.
    range_kind : "triangle", "disc" or "inf" (flag c: γA + γB ≤ 1, |X − P| ≤ R, or none).
    Rg : the R of eq. 5 (1 when the range is infinite; the wedge of eq. 6 does not depend on it).
    """

    P: np.ndarray
    weight: np.ndarray
    A: np.ndarray
    B: np.ndarray
    slot_xy: np.ndarray
    slot_wall: np.ndarray
    lam: np.ndarray
    wall_start: np.ndarray
    wall_end: np.ndarray
    wall_length: np.ndarray
    eps: float
    range_kind: str
    Rg: float
    gamma_a: np.ndarray
    gamma_b: np.ndarray
    front: np.ndarray
    in_range: np.ndarray
    dist: np.ndarray
    gamma_p: np.ndarray
    gamma_w: np.ndarray
    raw_gamma_p: np.ndarray
    raw_gamma_w: np.ndarray
    parallel: np.ndarray
    own: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        """(S, L, K): slots, walls, poses."""
        return self.gamma_p.shape


def require_point_model(sc: "Scenario") -> None:
    """Raise :class:`~markeropt.errors.SolverError` (key "formulation") unless ``sc`` is under the
    paper's point model (``[markers] visibility = "point"``, ``install_tolerance_m = 0``): the literal
    formulation's γ-constraints (eqs. 4–12) test one point per marker, so on any other marker model
    its optimum and the evaluation of its layout would answer different questions."""
    mk = sc.markers
    if mk.visibility == "point" and mk.install_tolerance_m == 0:
        return
    raise SolverError(
        "the literal formulation (the paper's eqs. 2–13) models a marker as a point, but this scenario's "
        f"marker model is visibility = {mk.visibility!r}, install_tolerance_m = {mk.install_tolerance_m:g}: "
        'solve it under the paper\'s point model — [markers] visibility = "point" and install_tolerance_m = 0 '
        "in the scenario file, or mo.paper_model(sc) in Python (docs/marker_model.md)",
        key="formulation",
    )


def literal_data(sc: "Scenario", slots=None, poses=None) -> LiteralData:
    """Evaluate eqs. 4–10 at every (slot, wall, pose), vectorised; the same arithmetic as ``sees()``.

    ``slots`` (an object with ``xy, normal, wall, offset``) and ``poses`` default to the scenario's.
    Memory is O(S·L·K). ``sc`` must be under the paper's point model (:func:`require_point_model`).
    """
    require_point_model(sc)
    slots = site_of(sc).slots if slots is None else slots
    poses = site_of(sc).poses if poses is None else poses
    cam, walls, eps = sc.camera, site_of(sc).walls, float(sc.los.corner_clearance_m)
    P, psi = poses.xy, poses.yaw
    R = cam.range_m
    finite = bool(np.isfinite(R))
    Rg = R if finite else 1.0
    t = cam.half_fov_tan
    c, s = np.cos(psi), np.sin(psi)
    # eqs. 4–5: V1 = (R, R tan FOV/2), V2 = (R, −R tan FOV/2), rotated by ψ and moved to P
    A = P + np.column_stack([Rg * c - Rg * t * s, Rg * s + Rg * t * c])
    B = P + np.column_stack([Rg * c + Rg * t * s, Rg * s - Rg * t * c])
    X = np.asarray(slots.xy, dtype=float).reshape(-1, 2)
    normal = np.asarray(slots.normal, dtype=float).reshape(-1, 2)
    D = X[:, None, :] - P[None, :, :]  # X − P, (S, K, 2)
    dist = np.hypot(D[..., 0], D[..., 1])
    # eq. 6 by Cramer's rule: X − P = γA (A − P) + γB (B − P)
    a, b = A - P, B - P
    det = cross2(a, b)
    gamma_a = cross2(D, b[None]) / det
    gamma_b = cross2(a[None], D) / det
    # docs/reference/visibility.md rule 1: (P − X)·n > 0, and (P − X)·n ≥ |P − X| cos θ under an incidence limit
    h = -np.einsum("skd,sd->sk", D, normal)
    front = h > TOL
    if cam.max_incidence_deg < 90.0:
        front &= h >= dist * np.cos(np.radians(cam.max_incidence_deg)) - TOL
    in_range = dist <= R + TOL
    range_kind = "inf" if not finite else cam.range_model
    # eq. 8: P + γP (X − P) = I_j + γW (T_j − I_j), every (slot, wall, pose) at once
    I, T = walls.start, walls.end
    E = T - I
    W = walls.length
    Dj = D[:, None, :, :]  # (S, 1, K, 2)
    Ej = E[None, :, None, :]  # (1, L, 1, 2)
    rel = I[None, :, None, :] - P[None, None, :, :]  # I_j − P_k, (1, L, K, 2)
    den = cross2(Dj, Ej)  # (S, L, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        raw_p = cross2(rel, Ej) / den
        raw_w = cross2(rel, Dj) / den
    parallel = np.abs(den) <= TOL * W[None, :, None] * np.maximum(dist, TOL)[:, None, :]
    wall_of = np.asarray(slots.wall)
    own = np.broadcast_to((wall_of[:, None] == np.arange(len(W))[None, :])[:, :, None], den.shape)
    raw_p = np.where(parallel, np.nan, raw_p)
    raw_w = np.where(parallel, np.nan, raw_w)
    lam = np.asarray(slots.offset, dtype=float) / W[wall_of]
    fl = _los_flags(raw_p, raw_w, dist[:, None, :], W[None, :, None], eps, parallel | own)
    # snap onto the thresholds of eq. 9 what the kernel's TOL already counts as "not blocking"
    Wb = W[None, :, None]
    gp = np.where(fl["t"], np.minimum(raw_p, 0.0), raw_p)
    gp = np.where(fl["u"], np.maximum(gp, 1.0), gp)
    gp = np.where(parallel | own, 1.0, gp)  # the marker's own wall and parallel lines: γP = 1
    gw = np.where(fl["r"], np.minimum(raw_w, -eps / Wb), raw_w)
    gw = np.where(fl["s"], np.maximum(gw, 1.0 + eps / Wb), gw)
    gw = np.where(own, lam[:, None, None], np.where(parallel, 0.5, gw))  # own wall: γW = λ
    gp = np.clip(gp, *GAMMA_P_CLIP)
    gw = np.clip(gw, -1.0 - eps / Wb, 2.0 + eps / Wb)
    return LiteralData(
        P=P, weight=poses.weight, A=A, B=B, slot_xy=X, slot_wall=wall_of, lam=lam,
        wall_start=I, wall_end=T, wall_length=W, eps=eps, range_kind=range_kind, Rg=float(Rg),
        gamma_a=gamma_a, gamma_b=gamma_b, front=front, in_range=in_range, dist=dist,
        gamma_p=gp, gamma_w=gw, raw_gamma_p=raw_p, raw_gamma_w=raw_w, parallel=parallel, own=np.array(own),
    )


def _los_flags(gp, gw, dist, W, eps, free):
    """The largest feasible r, s, t, u of eq. 9, with the kernel's TOL in favour of "not blocked"."""
    along = gw * W
    with np.errstate(invalid="ignore"):
        r = (along <= -eps + TOL) & ~free
        s = (along >= W + eps - TOL) & ~free
        t = (gp * dist <= TOL) & ~free
        u = ((1.0 - gp) * dist <= TOL) | free
    return {"r": r, "s": s, "t": t, "u": u}


def sight_flags(data: LiteralData) -> dict:
    """The flag values the maximiser of eq. 13 can take at each slot (Table 1 of the paper).

    Returns a dict of arrays: ``r, s, t, u, term`` (S, L, K) with term = r + s + t + u − (r+s)(t+u)
    (eq. 11's summand, 1 when wall j does not block), ``v`` (S, K) (eq. 11: all L terms are 1),
    ``a, b, c, front`` (S, K) (eq. 7, docs/reference/visibility.md rule 1) and ``seen`` (S, K) = a·b·c·front·v (eq. 12).
    """
    S, L, K = data.shape
    fl = _los_flags(data.raw_gamma_p, data.raw_gamma_w, data.dist[:, None, :], data.wall_length[None, :, None],
                    data.eps, data.parallel | data.own)
    r, s, t, u = (fl[k].astype(np.int8) for k in "rstu")
    term = r + s + t + u - (r + s) * (t + u)
    v = term.sum(axis=1) >= L  # eq. 11: v ≤ (1/L) Σ_j term
    Rg = data.Rg
    a = data.gamma_a >= -TOL / Rg
    b = data.gamma_b >= -TOL / Rg
    if data.range_kind == "triangle":
        c = data.gamma_a + data.gamma_b <= 1.0 + TOL / Rg
    elif data.range_kind == "disc":
        c = data.in_range.copy()
    else:
        c = np.ones_like(a)
    seen = a & b & c & data.front & v
    return {"r": r, "s": s, "t": t, "u": u, "term": term, "v": v, "a": a, "b": b, "c": c,
            "front": data.front, "seen": seen}


def big_m(data: LiteralData) -> dict:
    """The tightest constant of each big-M row: the largest violation any slot can produce there.

    Keys (arrays over k, or (L, K) over (j, k)): ``a`` (−min_s γA), ``b`` (−min_s γB), ``c``
    (max_s γA + γB − 1), ``r`` (max_s W γW + ε), ``s`` (max_s W + ε − W γW), ``t`` (max_s γP),
    ``u`` (max_s 1 − γP); each floored at 0 (a row that no slot can violate needs no M).
    """
    W = data.wall_length[:, None]
    return {
        "a": np.maximum(0.0, -data.gamma_a.min(axis=0)),
        "b": np.maximum(0.0, -data.gamma_b.min(axis=0)),
        "c": np.maximum(0.0, (data.gamma_a + data.gamma_b).max(axis=0) - 1.0),
        "r": np.maximum(0.0, (W * data.gamma_w + data.eps).max(axis=0)),
        "s": np.maximum(0.0, (W + data.eps - W * data.gamma_w).max(axis=0)),
        "t": np.maximum(0.0, data.gamma_p.max(axis=0)),
        "u": np.maximum(0.0, (1.0 - data.gamma_p).max(axis=0)),
    }
