"""One filter run along one trajectory, as :func:`~markeropt.localization.simulate.fly` returns it, and its errors."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from markeropt.localization.models import wrap_angle
from markeropt.localization.trajectory import GroundTruth
from markeropt.localization.twin import Linearization

__all__ = ["Flight"]



@dataclass(frozen=True, eq=False)
class Flight:
    """One filter run along one trajectory.

    Attributes
    ----------
    truth : GroundTruth.  x : (N, 6) estimates after each step's update.  P : (N, 6, 6) covariances.
    n_seen : (N,) markers in view at each step.  nis : (N,) yᵀS⁻¹y, NaN when nothing was seen.
    linearization : the filter's linearisation along the flight (``fly(..., record=True)``), for
        its linear-Gaussian twin (:mod:`~markeropt.localization.twin`); None otherwise.
    rejected : (N,) markers in view the χ² gate rejected at each step (None: no gate).
    recovered : (N,) bool, the steps at which the filter re-initialised from a PnP fix (None: no recovery).
    runaway : (N,) bool, the steps at which the estimate left the plan or outran any flight and the
        filter restarted (None: no guard; ``FilterSettings.runaway``).
    """

    truth: GroundTruth
    x: np.ndarray
    P: np.ndarray
    n_seen: np.ndarray
    nis: np.ndarray
    linearization: Linearization | None = None
    rejected: np.ndarray | None = None
    recovered: np.ndarray | None = None
    runaway: np.ndarray | None = None

    @property
    def recoveries(self) -> int:
        """How many times the filter re-initialised from a PnP fix."""
        return 0 if self.recovered is None else int(self.recovered.sum())

    @property
    def runaways(self) -> int:
        """How many times the estimate ran away (left the plan or outran any flight) and the filter restarted."""
        return 0 if self.runaway is None else int(self.runaway.sum())

    @property
    def error(self) -> np.ndarray:
        """(N, 6) estimate − truth, the yaw difference wrapped to (−π, π]."""
        e = self.x - self.truth.s
        e[:, 4] = wrap_angle(e[:, 4])
        return e

    @property
    def position_error(self) -> np.ndarray:
        """(N,) distance from the true to the estimated position, m (paper §4.2)."""
        e = self.error
        d = np.hypot(e[:, 0], e[:, 1])
        return np.where(np.isfinite(d), d, np.inf)  # a filter that overflowed is infinitely far off

    @property
    def yaw_error_deg(self) -> np.ndarray:
        """(N,) |estimated − true yaw|, wrapped, degrees."""
        d = np.degrees(np.abs(self.error[:, 4]))
        return np.where(np.isfinite(d), d, 180.0)  # an overflowed yaw is as wrong as a yaw can be

    @property
    def nees(self) -> np.ndarray:
        """(N,) normalised estimation error squared eᵀP⁻¹e (6 degrees of freedom)."""
        e = self.error
        out = np.full(len(e), np.nan)
        ok = np.isfinite(self.P).all(axis=(1, 2)) & np.isfinite(e).all(axis=1)
        idx = np.flatnonzero(ok)
        try:
            out[idx] = np.einsum("ki,ki->k", e[idx], np.linalg.solve(self.P[idx], e[idx][..., None])[..., 0])
        except np.linalg.LinAlgError:  # a filter that has lost track may hold a singular P: step by step
            for k in idx:
                try:
                    out[k] = e[k] @ np.linalg.solve(self.P[k], e[k])
                except np.linalg.LinAlgError:
                    pass
        return out
