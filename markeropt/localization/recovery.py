"""The χ² gate on each marker's innovation and the re-initialisation of a lost filter from the markers' planar PnP fix.

Per step of a flight (docs/localization.md): :func:`gate_markers` keeps the markers whose innovation
passes the gate and, when every marker in view fails it (or the filter's position is too uncertain
for its linearisation to hold), re-initialises from their fix; after the update,
:func:`check_update` replaces an update that fails the gate on the very markers it fused by the fix.
"""
from __future__ import annotations

import math

import numpy as np

from markeropt.localization.pnp import marker_fix
from markeropt.localization.settings import FilterSettings

__all__ = ["gate_threshold", "gate_markers", "check_update", "recover"]


def gate_threshold(gate_prob: float, dim_z: int) -> float:
    """The gate's bound on yᵢᵀSᵢ⁻¹yᵢ: the ``gate_prob`` quantile of χ² with ``dim_z`` degrees of freedom."""
    from scipy.stats import chi2

    return float(chi2.ppf(gate_prob, dim_z))


def gate_markers(ekf, meas, z, X, settings: FilterSettings, gate: float):
    """Gate the readings ``z`` of the markers ``X`` in view: (z, X) of those the filter then fuses, how
    many the gate rejected, and whether the filter re-initialised from their fix instead (then
    nothing is left to fuse) — when all fail the gate or the prior position standard deviation
    exceeds ``recovery_sigma_m``, and ``settings.recovering``."""
    keep = ekf.gate_distances(z, X) <= gate
    rejected = int((~keep).sum())
    lost = not keep.any()
    if settings.recovering and not lost:
        P = ekf.P
        lost = not P[0, 0] + P[1, 1] <= settings.recovery_sigma_m ** 2  # NaN: lost too
    if lost and settings.recovering and recover(ekf, meas, z, X, settings.R_px2, settings):
        return z[:0], X[:0], rejected, True
    return z[keep], X[keep], rejected, False


def check_update(ekf, meas, z, X, settings: FilterSettings, gate: float) -> bool:
    """After the update that fused (z, X): when it does not explain what it fused (its linearisation
    failed: a marker fails the gate against the updated estimate), re-initialise from the fix
    instead; whether it did (``settings.recovering`` only)."""
    if settings.recovering and not (ekf.gate_distances(z, X) <= gate).all():
        return recover(ekf, meas, z, X, settings.R_px2, settings)
    return False


def recover(ekf, meas, z, X, R: float, settings: FilterSettings) -> bool:
    """Re-initialise a lost filter from the planar PnP fix of the markers in view: position and yaw
    (and their covariance) from the fix, velocity and yaw rate kept with their variances (the
    velocity's at least ``recovery_velocity_var``), no cross-covariance. Refused (False) when no
    pose explains the readings: the fix's residual beyond the gate's χ² quantile, or none found."""
    from scipy.stats import chi2

    fix = marker_fix(meas, z, X, R)
    if fix is None or fix.chi2 > chi2.ppf(settings.gate_prob, fix.dof):
        return False
    x, P = ekf.x.copy(), ekf.P.copy()
    x[[0, 1, 4]] = fix.pose
    x[4] = x[4] + 2 * math.pi * round((ekf.x[4] - fix.pose[2]) / (2 * math.pi))  # ψ stays continuous
    Pn = np.zeros((6, 6))
    Pn[np.ix_([0, 1, 4], [0, 1, 4])] = fix.cov
    v_ok = np.isfinite(x[2:4]).all() and np.isfinite(P[2:4, 2:4]).all() and P[2, 2] <= 1.0 and P[3, 3] <= 1.0
    if v_ok:
        Pn[2:4, 2:4] = P[2:4, 2:4]
        for i in (2, 3):
            Pn[i, i] = max(P[i, i], settings.recovery_velocity_var)
    else:  # the lost filter's velocity means nothing: start again from rest
        x[2:4] = 0.0
        Pn[2, 2] = Pn[3, 3] = settings.recovery_velocity_var
    P0_w = settings.P0[5, 5]
    if np.isfinite(x[5]) and np.isfinite(P[5, 5]) and P[5, 5] <= 1.0:
        Pn[5, 5] = max(P[5, 5], P0_w)
    else:
        x[5], Pn[5, 5] = 0.0, max(P0_w, 0.25)
    ekf.reset(x, Pn)
    return True
