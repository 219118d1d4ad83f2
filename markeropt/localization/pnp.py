"""The camera's planar pose from the corners of one or more markers: planar PnP (docs/localization.md).

One marker's corner measurement z = [u_l, u_r, h_l, h_r] (:func:`~.models.marker_corners`) gives
each vertical edge's depth z_C = f·s/h and lateral offset x_C = u·z_C/f: two points known both in
the camera frame and in the world. The pose (x, y, ψ) that maps one pair onto the other is a 2-D
rigid alignment (Horn 1987, in the plane; closed form):

    ψ = atan2 of the angle from the camera-frame edge vector to the world edge vector (the camera
        frame's axes are the optical axis a = (cos ψ, sin ψ) and the right b = (sin ψ, −cos ψ)),
    p = mean of the world edges − (z̄_C·a + x̄_C·b).

:func:`marker_fix` starts there (from the marker seen largest, and from its mirror image: the
near-frontal ambiguity of a planar target) and refines by Gauss–Newton on the
weighted least-squares cost ½ Σ ‖zᵢ − h(p, ψ; Xᵢ)‖²_{Rᵢ⁻¹} over every marker given — the maximum
likelihood pose, with covariance (Jᵀ R⁻¹ J)⁻¹ at the optimum. Four measurements per marker and three
unknowns: one marker leaves one degree of freedom of residual, a check that the four numbers are
those of one marker (an outlier corner is often seen there).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from markeropt.localization.models import MeasurementModel

__all__ = ["Fix", "closed_form_pose", "marker_fix"]


@dataclass(frozen=True)
class Fix:
    """A planar PnP fix: pose (x, y, ψ), its covariance (3, 3), the weighted residual cost
    Σ ‖r‖²_{R⁻¹} (χ² with 4n − 3 degrees of freedom at the right pose) and its degrees of freedom."""

    pose: np.ndarray
    cov: np.ndarray
    chi2: float
    dof: int
    iterations: int


def closed_form_pose(z, edges, focal_px: float, size_m: float) -> np.ndarray:
    """(x, y, ψ) from one marker's z = [u_l, u_r, h_l, h_r] and its edges (x_l, y_l, x_r, y_r), exactly
    (no noise: the true pose). The 2-D rigid alignment of the two edges' camera-frame points
    (x_C, z_C) = (u·s/h, f·s/h) onto their world points."""
    u_l, u_r, h_l, h_r = np.asarray(z, float).reshape(4)
    e = np.asarray(edges, float).reshape(2, 2)
    zc = focal_px * size_m / np.array([h_l, h_r])
    xc = np.array([u_l, u_r]) * zc / focal_px
    # world = p + z_C·(c, s) + x_C·(s, −c): as complex numbers, w = p + (z_C − i·x_C)·e^{iψ}
    q = zc - 1j * xc
    w = e[:, 0] + 1j * e[:, 1]
    rot = (w[1] - w[0]) / (q[1] - q[0])
    psi = float(np.angle(rot))
    p = w.mean() - np.exp(1j * psi) * q.mean()
    return np.array([p.real, p.imag, psi])


@lru_cache(maxsize=None)
def _pose_functions(meas: MeasurementModel):
    """(pose, X) -> (h, ∂h/∂pose) of one marker, pose = (x, y, ψ) (velocities play no part)."""
    pose = ca.SX.sym("pose", 3)
    s = ca.vertcat(pose[0], pose[1], 0, 0, pose[2], 0)
    X = ca.SX.sym("X", meas.dim_m)
    h = meas.h(s, X)
    return ca.Function("hJ", [pose, X], [h, ca.jacobian(h, pose)])


def marker_fix(meas: MeasurementModel, z, edges, R: float = 1.0, guess=None, max_iter: int = 20,
               tol: float = 1e-10) -> Fix | None:
    """The maximum-likelihood planar pose from the corner measurements of n ≥ 1 markers.

    ``meas``: :func:`~.models.marker_corners`; ``z`` (n, 4); ``edges`` (n, 4) their edge points;
    ``R`` the corners' pixel variance; ``guess`` a starting pose (default: the closed form from the
    marker seen largest). None if no pose explains the measurements (a depth behind the camera).
    """
    z = np.asarray(z, float).reshape(-1, 4)
    edges = np.asarray(edges, float).reshape(-1, 4)
    n = len(z)
    if n == 0 or not np.all(z[:, 2:] > 0):
        return None
    if guess is None:
        # A marker seen nearly frontally has two poses that explain it almost equally well, mirror
        # images through the line of sight (the depth difference of its edges is what tells them
        # apart, and noise can flip its sign): Gauss–Newton from both closed forms, the better kept.
        big = int(np.argmax(z[:, 2:].min(axis=1)))
        f = _focal(meas)
        fixes = [marker_fix(meas, z, edges, R, closed_form_pose(zz, edges[big], f, meas.size_m), max_iter, tol)
                 for zz in (z[big], z[big][[0, 1, 3, 2]])]
        fixes = [x for x in fixes if x is not None]
        return min(fixes, key=lambda x: x.chi2) if fixes else None
    W = np.linalg.inv(meas.noise_block(1, R))
    hJ = _pose_functions(meas)

    def normal_equations(pose):
        A, g, cost = np.zeros((3, 3)), np.zeros(3), 0.0
        for zi, Xi in zip(z, edges):
            h, J = hJ(pose, Xi)
            r = zi - np.array(h).reshape(4)
            J = np.array(J)
            A += J.T @ W @ J
            g += J.T @ W @ r
            cost += r @ W @ r
        return A, g, cost if np.isfinite(cost) else np.inf

    pose = np.array(guess, float)
    A, g, cost = normal_equations(pose)
    it = 0
    for it in range(1, max_iter + 1):  # Gauss–Newton, the step halved while it raises the cost
        try:
            step = np.linalg.solve(A, g)
        except np.linalg.LinAlgError:
            return None
        for _ in range(30):
            A1, g1, c1 = normal_equations(pose + step)
            if c1 <= cost:
                break
            step = 0.5 * step
        else:
            break
        pose, A, g, cost = pose + step, A1, g1, c1
        if np.abs(step).max() < tol:
            break
    if not np.all(np.isfinite(pose)):
        return None
    # the fix must see every marker in front of the camera
    c, si = np.cos(pose[2]), np.sin(pose[2])
    depth = (edges[:, 0::2] - pose[0]) * c + (edges[:, 1::2] - pose[1]) * si
    if not np.all(depth > 0) or not np.isfinite(A).all() or np.linalg.cond(A) > 1e14:
        return None
    pose[2] = float(np.angle(np.exp(1j * pose[2])))
    return Fix(pose, np.linalg.inv(A), float(cost), 4 * n - 3, it)


def _focal(meas: MeasurementModel) -> float:
    """f of a corner model: h = f·s/z_C, so f = h·z_C/s at any point (read off the model)."""
    s = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    h = np.array(meas.h(s, [1.0, 0.0, 1.0, 0.0])).reshape(4)  # both edges 1 m ahead
    return float(h[2] / meas.size_m)
