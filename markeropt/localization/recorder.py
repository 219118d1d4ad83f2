"""The linearisation a filter makes along a flight (``fly(record=True)``), for the flight's linear-Gaussian twin."""
from __future__ import annotations

import numpy as np

from markeropt.errors import LocalizationError
from markeropt.localization.ekf import ExtendedKalmanFilter
from markeropt.localization.settings import FilterSettings
from markeropt.localization.twin import Linearization

__all__ = ["Recorder", "check_recordable"]


def check_recordable(settings: FilterSettings) -> None:
    """Refuse ``record=True`` where a step is no Kalman update with a gain to record."""
    if settings.first_fix_steps:
        raise LocalizationError("the batch first fix's steps have no Kalman gain to record: needs first_fix_steps = 0",
                                key="first_fix_steps")
    if settings.particles:
        raise LocalizationError("a particle filter has no Kalman gain to record: needs particles = 0", key="particles")
    if settings.iterations != 1:
        raise LocalizationError("the iterated update's P is not its innovation's: recording needs iterations = 1",
                                key="iterations")
    if settings.recovering:
        raise LocalizationError("a re-initialisation is no Kalman update to record: needs recovery = False", key="recovery")


class Recorder:
    """The filter's linearisation along a flight (``fly(record=True)``): F, Q of every prediction,
    K, H, S and the effective R of every update."""

    def __init__(self, ekf: ExtendedKalmanFilter, P0: np.ndarray, N: int):
        self.process, self.Qf, self.P0 = ekf.process, ekf.Q, P0
        self.F, self.Qk, self.P_prior = np.zeros((N, 6, 6)), np.zeros((N, 6, 6)), P0
        self.gains = {name: [None] * N for name in ("K", "H", "R", "S")}

    def predict(self, k: int, x_prev, P_prev, u, U) -> None:
        """The prediction the filter makes at step k from its posterior (``x_prev``, ``P_prev``) of step k − 1."""
        process = self.process
        uu = np.zeros(process.n_u) if u is None else u
        self.F[k] = np.array(process.F(x_prev, uu))
        G = np.array(process.G(x_prev, uu)).reshape(6, process.n_u)
        self.Qk[k] = self.Qf + (G @ U @ G.T if U is not None else 0.0)
        self.P_prior = self.F[k] @ P_prev @ self.F[k].T + self.Qk[k]

    def update(self, k: int, ekf: ExtendedKalmanFilter) -> None:
        H, S = ekf.H, ekf.S
        self.gains["K"][k], self.gains["H"][k], self.gains["S"][k] = ekf.K, H, S
        Rk = S - H @ self.P_prior @ H.T  # what the update counted as noise, its extra terms included
        self.gains["R"][k] = 0.5 * (Rk + Rk.T)

    def linearization(self) -> Linearization:
        return Linearization(self.P0, self.F, self.Qk, *(tuple(self.gains[n]) for n in ("K", "H", "R", "S")))
