"""The first fix as a batch: Gauss–Newton on the MAP cost of the first W steps (beyond the paper).

The EKF linearises each bearing once, at the estimate of its own step; with the paper's P0 (20 cm)
against a 1 px sensor and one marker in view those estimates are still far off, and the errors of
the first linearisations stay in P (docs/localization.md, Consistency). Over the first W steps the
filter here instead solves, at every step k < W, the whole MAP problem of steps 0 … k again::

    min over s₀, w₁ … w_k    ½‖s₀ − x₀‖²_{P₀⁻¹} + ½ Σ_j ‖w_j‖² + ½ Σ_j ‖z_j − h(s_j)‖²_{R⁻¹}
    with s_j = f(s_{j−1}, u_{j−1}) + L_j w_j,  L_j L_jᵀ = G U Gᵀ + Q (the prediction's noise, eq. 19)

by Gauss–Newton — every measurement of the window re-linearised at the current iterate of its own
state, Jacobians from the models' CasADi functions — and reports s_k with its covariance
D (JᵀJ)⁻¹ Dᵀ at the final iterate (D = ∂s_k/∂θ). This is a causal estimate: step k uses the data
of steps 0 … k only. With W = 1 it is the iterated EKF's first update.
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from markeropt.localization.models import DIM_X, MeasurementModel, ProcessModel

__all__ = ["batch_fix"]


def _noise_factor(C: np.ndarray) -> np.ndarray:
    """L with L Lᵀ = C for a positive semi-definite C, keeping only its nonzero directions."""
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    keep = w > 1e-12 * max(w.max(), 1e-300)
    return V[:, keep] * np.sqrt(w[keep])


def batch_fix(process: ProcessModel, meas: MeasurementModel, x0, P0, Q, U, R: float, inputs, zs, markers,
              guess=None, max_iter: int = 30, tol: float = 1e-10):
    """MAP estimate of steps 0 … k given the prior (x0, P0) of step 0 and the measurements of every step.

    ``inputs``: k inputs u_j (step j → j+1; empty arrays for the constant-velocity model).
    ``U``: the inputs' noise covariance, one matrix for all steps or a sequence of k (None entries
    or None: no input noise).
    ``zs``, ``markers``: k + 1 arrays, the measurements (n_j,) and marker points (n_j, 2) of each
    step (n_j may be 0). ``guess``: a previous solution's parameter vector θ = (s₀, w₁, …) to start
    from (shorter ones are padded with zero noise).

    Returns (s (k+1, 6), P_k (6, 6), θ): the states of the window at the MAP, the covariance of the
    last one, and θ.
    """
    x0, P0, Q = np.asarray(x0, float), np.asarray(P0, float), np.asarray(Q, float)
    k = len(zs) - 1
    Lp = np.linalg.cholesky(P0)
    # the noise factors L_j are taken along the noise-free path from the starting s₀ (G depends on
    # ψ in IMU mode) and held over the iterations, so that the cost they define does not move
    theta = x0.copy() if guess is None else np.asarray(guess, float).copy()
    s = theta[:DIM_X].copy()
    Ls, r_noise = [], []
    for j in range(k):
        u = np.asarray(inputs[j], float)
        U_j = U[j] if isinstance(U, (list, tuple)) else U
        G = np.array(process.G(s, u)).reshape(DIM_X, process.n_u)
        Ls.append(_noise_factor(G @ U_j @ G.T + Q if process.n_u and U_j is not None else Q))
        r_noise.append(Ls[-1].shape[1])
        s = np.array(process.f(s, u)).reshape(DIM_X)
    dim = DIM_X + sum(r_noise)
    if len(theta) < dim:
        theta = np.concatenate([theta, np.zeros(dim - len(theta))])
    cols = np.cumsum([DIM_X] + r_noise)  # θ's slice of w_j starts at cols[j − 1]
    sigma = np.sqrt(R)
    data = (x0, Lp, Ls, cols, inputs, zs, markers, sigma)
    states, D_k, res, J = _residuals(process, meas, theta, *data)
    for _ in range(max_iter):
        step = np.linalg.lstsq(J, -res, rcond=None)[0]  # the Gauss–Newton step, J δ ≈ −r
        cost = res @ res
        for _ in range(20):  # backtracking: a full step can overshoot (a bearing is far from linear)
            trial = _residuals(process, meas, theta + step, *data)
            if trial[2] @ trial[2] <= cost:
                break
            step = 0.5 * step
        else:  # no decrease along the Gauss–Newton direction: at the minimum, to rounding
            break
        theta = theta + step
        states, D_k, res, J = trial
        if np.linalg.norm(step) <= tol * (1.0 + np.linalg.norm(theta)) or cost - res @ res <= 1e-14 * cost:
            break
    JtJ_inv = np.linalg.inv(J.T @ J)
    P_k = D_k @ JtJ_inv @ D_k.T
    return states, 0.5 * (P_k + P_k.T), theta


@lru_cache(maxsize=None)
def _h_and_H(meas: MeasurementModel, n: int) -> ca.Function:
    """(s, X[2, n]) -> (h (n,), H (n, 6)) of n markers, one CasADi call."""
    s, X = ca.SX.sym("s", DIM_X), ca.SX.sym("X", 2, n)
    return ca.Function("hH", [s, X], [ca.vertcat(*[meas.h(s, X[:, i]) for i in range(n)]),
                                      ca.vertcat(*[meas.H(s, X[:, i]) for i in range(n)])])


def _residuals(process, meas, theta, x0, Lp, Ls, cols, inputs, zs, markers, sigma):
    """Whitened residuals of the MAP cost at θ, their Jacobian J, the states and D_k = ∂s_k/∂θ."""
    dim = len(theta)
    k = len(zs) - 1
    s = theta[:DIM_X].copy()
    D = np.zeros((DIM_X, dim))
    D[:, :DIM_X] = np.eye(DIM_X)
    rows, jac = [np.linalg.solve(Lp, s - x0)], [np.linalg.solve(Lp, D)]
    if k:
        rows.append(theta[DIM_X:])  # the standardised process noise w₁ … w_k
        jac.append(np.eye(dim)[DIM_X:])
    states = np.empty((k + 1, DIM_X))
    for j in range(k + 1):
        if j:
            u = np.asarray(inputs[j - 1], float)
            F = np.array(process.F(s, u))
            a, b = cols[j - 1], cols[j]
            s = np.array(process.f(s, u)).reshape(DIM_X) + Ls[j - 1] @ theta[a:b]
            D = F @ D
            D[:, a:b] += Ls[j - 1]
        states[j] = s
        X = np.asarray(markers[j], float).reshape(-1, 2)
        if len(X):
            hx, H = _h_and_H(meas, len(X))(s, X.T)
            hx, H = np.array(hx).reshape(-1), np.array(H)
            r = np.asarray(zs[j], float) - hx
            if meas.angular:
                r = np.arctan2(np.sin(r), np.cos(r))
            rows.append(-r / sigma)
            jac.append(H @ D / sigma)
    return states, D, np.concatenate(rows), np.vstack(jac)
