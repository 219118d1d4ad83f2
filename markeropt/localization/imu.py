"""The IMU of the IMU-driven prediction (beyond the paper): readings, noise and preintegration.

A flight controller's IMU samples acceleration and yaw rate at 100 Hz – 1 kHz, far faster than the
camera's Δt = 1 s. Between two camera steps its n readings (every δ = Δt/n) are integrated in the
body frame of the step's start — *preintegration* (Lupton & Sukkarieh 2012; Forster et al. 2017,
here in the plane) — into u = [Δp (2), Δv (2), Δψ, g] for
:func:`~markeropt.localization.models.imu_driven`, with the covariance U of u that the readings'
white noise implies, propagated through the same recursion. Per reading i (midpoint rule)::

    θ_m = θ + ½ g_i δ          C = Rot(θ_m) a_i
    Δp ← Δp + Δv δ + ½ C δ²    Δv ← Δv + C δ    θ ← θ + g_i δ

Noise is given as spectral densities (m/s²/√Hz, rad/s/√Hz), as IMU datasheets state it: one
reading's noise then has variance density²/δ, and the step's integrated noise does not depend on
the IMU rate. The yaw rate of the state, ω' = g, is the last reading (its noise, large for a single
reading, is in U with its correlation to Δψ).

References: T. Lupton, S. Sukkarieh, "Visual-inertial-aided navigation for high-dynamic motion in
built environments without initial conditions", IEEE T-RO 28(1), 2012; C. Forster, L. Carlone,
F. Dellaert, D. Scaramuzza, "On-manifold preintegration for real-time visual-inertial odometry",
IEEE T-RO 33(1), 2017.
"""
from __future__ import annotations

import numpy as np

__all__ = ["read_imu", "preintegrate"]


def read_imu(acc, gyro, dt: float, acc_density: float, gyro_density: float, rng: np.random.Generator):
    """Noisy readings: the true ``acc`` (K, n, 2) and ``gyro`` (K, n) plus white noise of the given
    spectral densities (variance density²/δ per reading, δ = dt/n). Draws one (K, n, 3) array."""
    acc, gyro = np.asarray(acc, float), np.asarray(gyro, float)
    K, n = gyro.shape
    scale = np.sqrt(n / dt)  # 1/√δ
    w = rng.standard_normal((K, n, 3))
    return acc + acc_density * scale * w[..., :2], gyro + gyro_density * scale * w[..., 2]


def preintegrate(acc, gyro, dt: float, acc_density: float, gyro_density: float):
    """u (K, 6) and its covariance U (K, 6, 6) of K steps, each of n readings ``acc`` (K, n, 2)
    (body frame, m/s²) and ``gyro`` (K, n) (rad/s) taken every δ = dt/n (see the module docstring).

    Vectorised over the steps; the loop runs over the n readings of a step.
    """
    acc, gyro = np.asarray(acc, float), np.asarray(gyro, float)
    K, n = gyro.shape
    d = dt / n
    dp, dv, th = np.zeros((K, 2)), np.zeros((K, 2)), np.zeros(K)
    S = np.zeros((K, 5, 5))  # covariance of [Δp, Δv, θ]
    N = np.diag([acc_density**2, acc_density**2, gyro_density**2]) / d  # one reading's noise
    A = np.broadcast_to(np.eye(5), (K, 5, 5)).copy()
    A[:, 0, 2] = A[:, 1, 3] = d
    B = np.zeros((K, 5, 3))
    B[:, 4, 2] = d
    for i in range(n):
        g, a = gyro[:, i], acc[:, i]
        tm = th + 0.5 * g * d
        c, s = np.cos(tm), np.sin(tm)
        C = np.column_stack([c * a[:, 0] - s * a[:, 1], s * a[:, 0] + c * a[:, 1]])
        Cp = np.column_stack([-C[:, 1], C[:, 0]])  # ∂C/∂θ_m
        # linearised recursion of [Δp, Δv, θ] in its old value (A) and this reading's noise (B)
        A[:, 0:2, 4] = 0.5 * d * d * Cp
        A[:, 2:4, 4] = d * Cp
        B[:, 0, 0], B[:, 0, 1], B[:, 1, 0], B[:, 1, 1] = 0.5 * d * d * c, -0.5 * d * d * s, 0.5 * d * d * s, 0.5 * d * d * c
        B[:, 2, 0], B[:, 2, 1], B[:, 3, 0], B[:, 3, 1] = d * c, -d * s, d * s, d * c
        B[:, 0:2, 2] = 0.25 * d**3 * Cp
        B[:, 2:4, 2] = 0.5 * d * d * Cp
        S = A @ S @ A.transpose(0, 2, 1) + B @ N @ B.transpose(0, 2, 1)
        dp = dp + dv * d + 0.5 * d * d * C
        dv = dv + d * C
        th = th + g * d
    u = np.column_stack([dp, dv, th, gyro[:, -1]])
    U = np.zeros((K, 6, 6))
    U[:, :5, :5] = S
    cross = B[:, :, 2] * N[2, 2]  # the last reading's gyro noise: in θ, Δv, Δp through B, and in g itself
    U[:, :5, 5] = U[:, 5, :5] = cross
    U[:, 5, 5] = N[2, 2]
    return u, 0.5 * (U + U.transpose(0, 2, 1))
