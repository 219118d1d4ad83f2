"""The settings of a simulated flight's filter and sensors, and the filter they describe.

:class:`FilterSettings` holds everything the filter and the simulated sensors of a flight need
(docs/localization.md); :func:`make_filter` builds the EKF — or with ``particles`` the marginalised
particle filter — those settings describe.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from markeropt.errors import LocalizationError
from markeropt.localization.ekf import ExtendedKalmanFilter
from markeropt.localization.models import (constant_velocity, imu_driven, marker_bearing, marker_corners, marker_pixel,
                                           marker_pixel_implicit, white_acceleration_Q)
from markeropt.localization.particle import MarginalizedParticleFilter

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["MEASUREMENTS", "FilterSettings", "make_filter"]


#: The measurement models of ``FilterSettings.measurement``.
MEASUREMENTS = ("corners", "pixel", "bearing", "implicit")


@dataclass(frozen=True)
class FilterSettings:
    """Everything the filter and the simulated sensors need (docs/localization.md).

    The defaults are the paper's filter with the corner measurement, the χ² gate and recovery;
    ``FilterSettings(measurement="pixel")`` is the paper's filter exactly (no gate, no recovery).

    Attributes
    ----------
    dt : sampling period Δt, s (paper: 1 s).
    R_px2 : variance of one marker's pixel measurement (paper: 1 px²); with ``corners`` of each of
        the corners' 8 image coordinates.
    P0_diag : the paper's P0 = diag(0.04 m², 0.04 m², 0.02 (m/s)², 0.02 (m/s)², 1 deg², 0.25 (deg/s)²),
        in those units.
    sigma_a : std of the white acceleration in Q, m/s²: the RMS per-axis acceleration of the ten
        study flights (``trajectory.acceleration_rms``: 0.092), rounded; see docs/localization.md.
    sigma_alpha_deg : std of the white angular acceleration in Q, deg/s², likewise (RMS 8.06).
    imu : predict with the IMU's preintegrated acceleration and gyro readings as inputs (beyond the
        paper; :mod:`~markeropt.localization.imu`, the readings' rate is the truth's).
    acc_noise_density : white noise of the accelerometer, m/s²/√Hz (a step of Δt = 1 s then
        averages it to 0.05 m/s²; MEMS datasheets give 0.001–0.002, vibration on a drone more).
    gyro_noise_density_deg : white noise of the gyro, deg/s/√Hz (0.5 deg/s over a 1 s step).
    imu_sigma_a, imu_sigma_alpha_deg : white acceleration Q added in IMU mode for what the readings
        would miss (biases, vibration); 0: the simulated IMU has white noise only, and its
        preintegration errs by the midpoint rule only (mm per step at 100 Hz, docs/localization.md).
    measurement : "corners" (default: the two vertical edges' pixels and heights,
        :func:`~markeropt.localization.models.marker_corners`, the side from ``[markers] size_m``),
        "pixel" (the paper's eq. 25), "bearing" (the same marker as an angle; R then in rad²) or
        "implicit" (the pixel of eq. 25 fused through its implicit equation f·x_C − z·z_C = 0,
        :func:`~markeropt.localization.models.marker_pixel_implicit`; R in px²).
    gate : χ² gate on each marker's innovation (``gate_prob``); None (default): on with
        ``corners``, off with the one-pixel models (the paper's filter has none).
    gate_prob : the gate keeps a marker whose yᵢᵀSᵢ⁻¹yᵢ is below the ``gate_prob`` quantile of χ²
        with ``dim_z`` degrees of freedom (0.999: 18.5 for the corners, 10.8 for a pixel).
    recovery : when markers are in view and all fail the gate — or the filter's own position
        standard deviation exceeds ``recovery_sigma_m``, too wide for its linearisation to hold, or
        the updated estimate fails the gate on the very markers it fused (a diverged update) —
        re-initialise position and yaw from their planar PnP fix (``corners`` only); None
        (default): on with ``corners``.
    recovery_sigma_m : the prior position standard deviation √(P_xx + P_yy) beyond which a fix
        replaces the update, m.
    recovery_velocity_var : velocity variance after a re-initialisation, (m/s)² (the fix has none;
        the filter's own velocity is kept with its variance when larger and below 1 (m/s)², else
        restarted at 0).
    min_side_px : the corner detector finds a marker only if both its vertical edges are in the image
        and its image's shortest side is at least this long (cv2.aruco's minMarkerPerimeterRate
        0.03 of 1920 px is a perimeter of 58 px, a side of 14 px frontally; 12 px = 2 px per cell of
        a 4×4 marker with its border). ``corners`` only.
    lost_m : a flight has lost track once its position error exceeds this, m.
    runaway : a lost filter's guard: an estimate outside the plan (its bounding box widened by
        ``lost_m``) or faster than ``max_speed_m_s`` is a filter that lost track — it restarts at
        the plan's centre at rest, its position as uncertain as the plan is wide (the next markers in
        view re-initialise it from their fix), and is counted (``Flight.runaways``). None
        (default): with ``recovery``; the paper's filter has none.
    max_speed_m_s : the speed no flight reaches, m/s; None (default): the flight's top speed + 2 m/s.
    jit : compile the filter's steps to machine code (needs a C compiler).
    iterations : linearisations per update, 1 = the paper's EKF, k > 1 the iterated EKF
        (``ExtendedKalmanFilter``; docs/localization.md, Consistency).
    second_order : the Gaussian second-order update (``ExtendedKalmanFilter``; with ``iterations=1``):
        the bearing's curvature under the prior joins S — docs/localization.md, Consistency.
    first_fix_steps : W > 0 estimates the first W steps by a batch Gauss–Newton on all their
        measurements (:func:`~markeropt.localization.first_fix.batch_fix`), then hands over to the
        filter; 0 (default): the filter from step 0, as in the paper.
    particles : N > 0 flies the marginalised particle filter with N particles
        (:class:`~markeropt.localization.particle.MarginalizedParticleFilter`: the pixels' exact
        likelihood, the pose sampled, the velocities by a Kalman filter per particle) instead of the
        EKF; 0 (default): the EKF. With the pixel measurement ("pixel" or "implicit" alike), no
        iterations, second order or batch first fix, which are the EKF's.
    """

    dt: float = 1.0
    R_px2: float = 1.0
    P0_diag: tuple[float, ...] = (0.04, 0.04, 0.02, 0.02, 1.0, 0.25)
    sigma_a: float = 0.1
    sigma_alpha_deg: float = 8.0
    imu: bool = False
    acc_noise_density: float = 0.05
    gyro_noise_density_deg: float = 0.5
    imu_sigma_a: float = 0.0
    imu_sigma_alpha_deg: float = 0.0
    measurement: str = "corners"
    gate: bool | None = None
    gate_prob: float = 0.999
    recovery: bool | None = None
    recovery_sigma_m: float = 1.0
    recovery_velocity_var: float = 0.25
    min_side_px: float = 12.0
    lost_m: float = 1.0
    runaway: bool | None = None
    max_speed_m_s: float | None = None
    jit: bool = False
    iterations: int = 1
    second_order: bool = False
    first_fix_steps: int = 0
    particles: int = 0

    def __post_init__(self):
        W = self.first_fix_steps
        if isinstance(W, bool) or not isinstance(W, (int, np.integer)) or W < 0:
            raise LocalizationError(f"must be a whole number of steps ≥ 0, not {W!r}", key="first_fix_steps")
        if self.measurement not in MEASUREMENTS:
            raise LocalizationError(f"must be one of {', '.join(MEASUREMENTS)}, not {self.measurement!r}", key="measurement")
        if self.second_order and self.iterations != 1:
            raise LocalizationError(f"the second-order update is not iterated: needs iterations = 1, not {self.iterations!r}",
                                 key="second_order")
        if self.measurement == "corners":
            for key, bad in (("second_order", self.second_order), ("first_fix_steps", self.first_fix_steps)):
                if bad:
                    raise LocalizationError(f"is not available with the corner measurement: {getattr(self, key)!r}", key=key)
        elif self.recovery:
            raise LocalizationError("re-initialisation needs a pose from one marker: measurement='corners'", key="recovery")
        if not 0.0 < self.gate_prob < 1.0:
            raise LocalizationError(f"must be a probability in (0, 1), not {self.gate_prob!r}", key="gate_prob")
        n = self.particles
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise LocalizationError(f"must be a whole number of particles ≥ 0, not {n!r}", key="particles")
        if n:
            for key, bad in (("measurement", self.measurement in ("bearing", "corners")), ("iterations", self.iterations != 1),
                             ("second_order", self.second_order), ("first_fix_steps", self.first_fix_steps)):
                if bad:
                    raise LocalizationError(f"is an option of the EKF, not of the particle filter (particles = {n}): "
                                         f"{getattr(self, key)!r}", key=key)

    def scaled(self, k: float) -> "FilterSettings":
        """The same settings with every uncertainty's standard deviation multiplied by ``k``: P0's,
        the IMU's noise densities and the extra Q of either model (R, the sensor's, stays) — to see
        how far a filter's behaviour is the nonlinearity of the problem's scale."""
        return replace(self, P0_diag=tuple(v * k**2 for v in self.P0_diag), acc_noise_density=self.acc_noise_density * k,
                       gyro_noise_density_deg=self.gyro_noise_density_deg * k, sigma_a=self.sigma_a * k,
                       sigma_alpha_deg=self.sigma_alpha_deg * k, imu_sigma_a=self.imu_sigma_a * k,
                       imu_sigma_alpha_deg=self.imu_sigma_alpha_deg * k)

    @property
    def gating(self) -> bool:
        """Whether the filter gates each marker's innovation (``gate``, None: with ``corners``)."""
        return self.measurement == "corners" if self.gate is None else bool(self.gate)

    @property
    def recovering(self) -> bool:
        """Whether a lost filter re-initialises from a PnP fix (``recovery``, None: with ``corners``)."""
        return self.measurement == "corners" if self.recovery is None else bool(self.recovery)

    @property
    def guarding(self) -> bool:
        """Whether a runaway estimate restarts the filter (``runaway``, None: with ``recovering``)."""
        return self.recovering if self.runaway is None else bool(self.runaway)

    @property
    def P0(self) -> np.ndarray:
        """P0 in the state's units (degrees converted to radians)."""
        d = np.array(self.P0_diag, dtype=float)
        d[4:] *= (math.pi / 180.0) ** 2
        return np.diag(d)

    @property
    def Q(self) -> np.ndarray:
        if self.imu:
            return white_acceleration_Q(self.dt, self.imu_sigma_a, math.radians(self.imu_sigma_alpha_deg))
        return white_acceleration_Q(self.dt, self.sigma_a, math.radians(self.sigma_alpha_deg))

    def models(self, sc: "Scenario"):
        process = imu_driven(self.dt) if self.imu else constant_velocity(self.dt)
        if self.measurement == "bearing":
            return process, marker_bearing()
        if self.measurement == "corners":
            return process, marker_corners(sc.camera.focal_px, sc.markers.size_m)
        pixel = marker_pixel_implicit if self.measurement == "implicit" else marker_pixel
        return process, pixel(sc.camera.focal_px)


def make_filter(sc: "Scenario", settings: FilterSettings) -> ExtendedKalmanFilter | MarginalizedParticleFilter:
    """The filter the settings describe — the EKF, or with ``particles`` the marginalised particle
    filter — at x = 0, P = P0 (``fly`` resets it per flight)."""
    process, meas = settings.models(sc)
    if settings.particles:
        return MarginalizedParticleFilter(process, sc.camera.focal_px, np.zeros(6), settings.P0, settings.Q,
                                          settings.R_px2, particles=settings.particles, jit=settings.jit)
    return ExtendedKalmanFilter(process, meas, np.zeros(6), settings.P0, settings.Q, settings.R_px2, jit=settings.jit,
                                iterations=settings.iterations, second_order=settings.second_order)

