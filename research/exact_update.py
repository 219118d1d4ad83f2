"""The exact Bayesian update of a Gaussian prior by one step's pixels: a reference for filters.

Exact given the pixels: like the filters, it leaves out what the detections themselves tell
(which markers are in range and in the field of view, and which are not); only a marker behind
the camera has likelihood zero.

A pixel depends on the state only through the pose (x, y, ψ) (eq. 25). Given a Gaussian prior
N(x, P), the posterior of the pose is the prior's pose marginal times the pixels' likelihood — a
three-dimensional density, whose mean and covariance importance sampling gets to any accuracy —
and the rest of the state (vx, vy, ω) follows it through the prior's linear regression on the
pose, exactly: s_rest | pose is Gaussian under the prior and the pixels do not see it. So::

    E[s | z]   = x + B (μ − x_pose),           B = P[:, pose] P[pose, pose]⁻¹
    Cov[s | z] = P − B P[pose, pose] Bᵀ + B Σ Bᵀ

with μ, Σ the pose posterior's mean and covariance. The proposal is a defensive mixture (Hesterberg
1995): half the draws from the prior's pose marginal, half from a guess of the posterior (a filter's,
its pose covariance × 9), each weighted by prior × likelihood / mixture density, so that no region
the prior holds is missed. The likelihood is the sensor's, z ~ N(h(s), R) with h the CasADi
model's own function, and zero where a marker would be behind the camera.

This is the posterior the Gaussian updates of :class:`ExtendedKalmanFilter` approximate. Its NEES
at the first fix shows what the χ² band test can ask at a given scale: E[NEES] = 6 exactly for the
exact posterior's mean and covariance, but not its χ²(6) spread when the posterior is not Gaussian
(docs/localization.md, Consistency).
"""
from __future__ import annotations

import numpy as np

from markeropt.localization.models import DIM_X, MeasurementModel

__all__ = ["exact_update"]

#: the state's pose components (x, y, ψ): all that a marker's pixel depends on
POSE = np.array([0, 1, 4])


def _log_normal(pts: np.ndarray, mu: np.ndarray, L: np.ndarray) -> np.ndarray:
    u = np.linalg.solve(L, (pts - mu).T).T
    return -0.5 * (u**2).sum(axis=1) - np.log(np.diag(L)).sum()


def exact_update(meas: MeasurementModel, x, P, z, markers, R: float, guess, *, draws: int = 200_000,
                 rng: np.random.Generator | None = None):
    """Mean and covariance of the posterior of N(``x``, ``P``) given the pixels ``z`` (n,) of the
    markers at ``markers`` (n, 2), each with noise variance ``R`` (module docstring).

    ``guess``: (mean, covariance) of an approximate posterior (e.g. the filter's), centre of half
    the proposal. Returns (mean (6,), covariance (6, 6), effective sample size of the draws).
    """
    rng = np.random.default_rng() if rng is None else rng
    x, P = np.asarray(x, float), np.asarray(P, float)
    z, X = np.asarray(z, float).reshape(-1), np.asarray(markers, float).reshape(-1, 2)
    m_guess, C_guess = (np.asarray(v, float).copy() for v in guess)
    m_guess[4] = x[4] + np.arctan2(np.sin(m_guess[4] - x[4]), np.cos(m_guess[4] - x[4]))  # the guess's ψ next to the prior's
    P3, x3 = P[np.ix_(POSE, POSE)], x[POSE]
    L_prior, L_guess = np.linalg.cholesky(P3), np.linalg.cholesky(9.0 * C_guess[np.ix_(POSE, POSE)])
    half = draws // 2
    pose = np.vstack([m_guess[POSE] + rng.standard_normal((half, 3)) @ L_guess.T,
                      x3 + rng.standard_normal((draws - half, 3)) @ L_prior.T])
    log_prior = _log_normal(pose, x3, L_prior)
    log_w = log_prior - np.logaddexp(log_prior, _log_normal(pose, m_guess[POSE], L_guess))  # + log 2, a constant
    s = np.zeros((DIM_X, draws))
    s[POSE] = pose.T
    h_all = meas.h.map(draws)
    ahead = np.ones(draws, bool)
    for zi, Xi in zip(z, X):
        h = np.asarray(h_all(s, np.repeat(Xi[:, None], draws, axis=1))).reshape(-1)
        d = Xi - pose[:, :2]
        ahead &= np.cos(pose[:, 2]) * d[:, 0] + np.sin(pose[:, 2]) * d[:, 1] > 0  # z_C > 0
        r = zi - h
        if meas.angular:
            r = np.arctan2(np.sin(r), np.cos(r))
        log_w = log_w - 0.5 * r * r / R
    log_w = np.where(ahead, log_w, -np.inf)
    w = np.exp(log_w - log_w.max())
    w /= w.sum()
    mu = w @ pose
    D = pose - mu  # ψ unwrapped: the draws lie within a few σ of the prior's ψ, as μ does
    sigma = (D * w[:, None]).T @ D
    B = P[:, POSE] @ np.linalg.inv(P3)
    mean = x + B @ (mu - x3)
    cov = P - B @ P3 @ B.T + B @ sigma @ B.T
    return mean, 0.5 * (cov + cov.T), float(1.0 / (w @ w))
