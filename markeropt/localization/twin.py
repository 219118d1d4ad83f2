"""The linear-Gaussian twin of a flight: what a consistent filter's NEES and NIS would be along it.

The 95 % χ² band holds the run-averaged NEES of *one* step with probability 0.95 when the filter is
consistent (Bar-Shalom, Li & Kirubarajan 2001, §5.4). A flight's steps are not independent —
consecutive errors share most of their history — so the *share* of a flight's steps inside the
band scatters around 0.95 by more than a binomial would, and by how much depends on the flight:
how long the filter remembers, how often markers come and go. "Inside the band at 92 % of the
steps" is therefore neither a pass nor a fail until it is compared with what a consistent filter
scores on the same flights. The twin gives that reference.

Along a recorded flight the filter's own linearisation — at each prediction F_k and the noise Q_k
it adds, at each update the gain K_k, the Jacobian H_k and the noise R_k = S_k − H_k P⁻_k H_kᵀ the
update counted (for the second-order and implicit updates: all of their extra terms) — defines a
linear-Gaussian system whose Kalman filter has exactly the flight's covariances P_k and S_k.
Its errors, drawn as::

    e⁻_k = F_k e_{k−1} + w_k,  w_k ~ N(0, Q_k)      (e⁻_0 ~ N(0, P0))
    y_k  = H_k e⁻_k + v_k,     v_k ~ N(0, R_k)
    e_k  = e⁻_k − K_k y_k

are those of a filter that is consistent by construction: e_k ~ N(0, P_k) and y_k ~ N(0, S_k)
exactly (the Joseph form P_k = (I − K_k H_k) P⁻_k (I − K_k H_k)ᵀ + K_k R_k K_kᵀ is the covariance
of that recursion), with the flight's correlation from step to step. Its NEES e_kᵀP_k⁻¹e_k and NIS
y_kᵀS_k⁻¹y_k, summed over the same runs and banded the same way
(:func:`~markeropt.localization.study.consistency_bands`), give the distribution of the in-band
share under the hypothesis "the filter is consistent" — and a one-sided p-value for the share the
real filter scores (``LayoutRuns.consistency_test``).

This is a parametric bootstrap of the test statistic with the filter's own gains: it asks whether
the errors are the size P says, not whether the gains are optimal.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Linearization", "twin_covariances", "twin_draws"]


@dataclass(frozen=True, eq=False)
class Linearization:
    """The filter's linearisation along one flight of N steps, as the twin needs it.

    Attributes
    ----------
    P0 : (6, 6) the first step's prior covariance.
    F, Q : (N, 6, 6) the prediction into step k, P⁻_k = F_k P_{k−1} F_kᵀ + Q_k (entry 0 unused).
    K, H, R, S : per step, the update's gain (6, n), Jacobian (n, 6), effective measurement noise
        (n, n) and innovation covariance (n, n); None at a step with nothing in view.
    """

    P0: np.ndarray
    F: np.ndarray
    Q: np.ndarray
    K: tuple
    H: tuple
    R: tuple
    S: tuple


def twin_covariances(lin: Linearization) -> np.ndarray:
    """(N, 6, 6) the twin's covariances from its recursion (Joseph form): the flight's P when the
    linearisation was recorded right."""
    N = len(lin.F)
    out = np.empty((N, 6, 6))
    P = lin.P0
    for k in range(N):
        if k:
            P = lin.F[k] @ P @ lin.F[k].T + lin.Q[k]
        if lin.K[k] is not None:
            A = np.eye(6) - lin.K[k] @ lin.H[k]
            P = A @ P @ A.T + lin.K[k] @ lin.R[k] @ lin.K[k].T
        out[k] = P
    return out


def _factor(C: np.ndarray) -> np.ndarray:
    """L with L Lᵀ = C for a symmetric positive semi-definite C (rounding's negative eigenvalues → 0)."""
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    return V * np.sqrt(np.clip(w, 0.0, None))


def twin_draws(lin: Linearization, P: np.ndarray, draws: int, rng: np.random.Generator):
    """``draws`` independent twins of one flight: (NEES (draws, N), NIS (draws, N); the NIS NaN where
    nothing was seen). ``P`` (N, 6, 6): the flight's covariances, against which the NEES is taken.

    Vectorised over the draws; the loop runs over the N steps. From a step at which the flight's
    filter overflowed (a matrix not finite, or P or S singular) there is no recursion to follow:
    the twin's NEES and NIS are then drawn from their χ²(6) and χ²(n) laws directly — what any
    consistent filter's are, step by step — so a diverged flight leaves the reference consistent
    (its steps then independent: the reference scatters a little less there than a real filter's
    would; the diverged flight's own NaN NEES counts as above the band anyway).
    """
    N = len(lin.F)
    nees, nis = np.empty((draws, N)), np.full((draws, N), np.nan)
    broken = False
    e = rng.standard_normal((draws, 6)) @ _factor(lin.P0).T
    for k in range(N):
        n = 0 if lin.K[k] is None else lin.K[k].shape[1]
        if not broken:
            try:
                e, nees[:, k], y_nis = _twin_step(lin, P, k, e, draws, rng)
                if n:
                    nis[:, k] = y_nis
            except (np.linalg.LinAlgError, FloatingPointError):
                broken = True
        if broken:
            nees[:, k] = rng.chisquare(6, draws)
            if n:
                nis[:, k] = rng.chisquare(n, draws)
    return nees, nis


def _twin_step(lin: Linearization, P: np.ndarray, k: int, e: np.ndarray, draws: int, rng: np.random.Generator):
    """One step of the twins' recursion: (e_k, NEES_k, NIS_k or None); raises where it breaks down."""
    mats = [P[k]] + ([lin.F[k], lin.Q[k]] if k else []) + ([lin.K[k], lin.H[k], lin.R[k], lin.S[k]] if lin.K[k] is not None else [])
    if not all(np.isfinite(m).all() for m in mats):
        raise FloatingPointError("the flight's filter overflowed")
    if k:
        e = e @ lin.F[k].T + rng.standard_normal((draws, 6)) @ _factor(lin.Q[k]).T
    nis = None
    if lin.K[k] is not None:
        L = _factor(lin.R[k])
        y = e @ lin.H[k].T + rng.standard_normal((draws, L.shape[1])) @ L.T
        nis = np.einsum("bi,bi->b", y, np.linalg.solve(lin.S[k], y.T).T)
        e = e - y @ lin.K[k].T
    nees = np.einsum("bi,bi->b", e, np.linalg.solve(P[k], e.T).T)
    if not (np.isfinite(nees).all() and (nis is None or np.isfinite(nis).all())):
        raise FloatingPointError("the flight's covariances are not usable")
    return e, nees, nis
