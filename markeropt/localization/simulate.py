"""Monte-Carlo flights: the EKF run along a ground-truth trajectory with simulated marker measurements.

Per step k (paper §4.2, docs/localization.md): the markers the true pose sees — by exactly the rules of docs/reference/visibility.md,
:func:`markeropt.site.visibility.sees`, a typed marker within its type's range — each give a
measurement: with the paper's ``pixel`` model one pixel z = h(s_k; X) + v, v ~ N(0, R) (R = 1 px²
by default, eq. 25); with ``corners`` (the default) the marker's four corners, each of its 8 image
coordinates with R px² of noise, read as [u_l, u_r, h_l, h_r] (:func:`~.models.marker_corners`) —
and only if the detector would find it (:func:`corner_detected`: both edges in the image, every side
at least ``min_side_px`` long). The filter predicts (eqs. 18–19), gates each marker's innovation
(χ², ``gate``), fuses those that pass (eqs. 20–22) and, when every marker in view fails the gate,
re-initialises from their planar PnP fix (``recovery``, :func:`~.pnp.marker_fix`). When no marker
is in view it only predicts. The initial estimate is the true state plus an error drawn from P0.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from markeropt.localization.ekf import ExtendedKalmanFilter
from markeropt.localization.first_fix import batch_fix
from markeropt.localization.flight import Flight
from markeropt.localization.imu import preintegrate, read_imu
from markeropt.localization.marker_set import MarkerSet, marker_set, visible_markers
from markeropt.localization.measurements import corner_detected, noise_free_measurements
from markeropt.localization.measurements import corner_readings as _corner_readings
from markeropt.localization.models import marker_edges
from markeropt.localization.particle import MarginalizedParticleFilter
from markeropt.localization.recorder import Recorder, check_recordable
from markeropt.localization.recovery import check_update, gate_markers, gate_threshold
from markeropt.localization.settings import MEASUREMENTS, FilterSettings, make_filter
from markeropt.localization.trajectory import GroundTruth

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

# FilterSettings, Flight, the marker set and the detector live in modules of their own (settings, flight,
# marker_set, measurements) and are re-exported here, where the package and its users import them from;
# fly reads the corners' noise through this module's ``_corner_readings``, which a test may replace.
__all__ = ["FilterSettings", "Flight", "MarkerSet", "marker_set", "visible_markers", "corner_detected", "make_filter", "fly",
           "MEASUREMENTS"]


def fly(sc: "Scenario", ms: MarkerSet, truth: GroundTruth, settings: FilterSettings, rng: np.random.Generator,
        visible: np.ndarray | None = None, ekf: ExtendedKalmanFilter | None = None, record: bool = False,
        x0=None) -> Flight:
    """Run the EKF along ``truth`` with noisy measurements of the markers in view.

    ``visible`` (N, n) may be passed when already computed (it depends on the layout and the
    trajectory only, not on the noise). ``ekf`` may be a filter from :func:`make_filter` with the
    same settings, reused across flights. Random draws, in this order: the initial error, the noise
    of every IMU reading of the flight (IMU mode), then per step the measurement noise.

    ``record``: also keep the filter's linearisation (``Flight.linearization``: F, Q of every
    prediction, K, H, S and the effective R of every update), for the flight's linear-Gaussian twin;
    not with the batch first fix, whose steps are no Kalman recursion, nor the particle filter.

    ``x0``: the initial estimate (default: the truth plus an error drawn from P0; P0 stays the filter's).

    The particle filter (``settings.particles``) draws from its own stream, ``rng.spawn(1)[0]``,
    which leaves ``rng``'s draws — the flight's noise — as they are for the EKF.
    """
    if record:
        check_recordable(settings)
    _, meas = settings.models(sc)
    vis, params = _views(sc, ms, truth, settings, meas, visible)
    P0 = settings.P0
    e0 = np.linalg.cholesky(P0) @ rng.standard_normal(6)  # drawn either way: the flight's other draws stay the same
    x0 = truth.s[0] + e0 if x0 is None else np.asarray(x0, float).reshape(6)
    ekf = ekf or make_filter(sc, settings)
    if isinstance(ekf, MarginalizedParticleFilter):
        ekf.reset(x0, P0, rng=rng.spawn(1)[0])
    else:
        ekf.reset(x0, P0)
    h, m_idx, ptr = noise_free_measurements(meas, truth, params, vis)
    inputs = _imu_inputs(truth, settings, rng)
    N = len(truth)
    track = _Track(N, settings, Recorder(ekf, P0, N) if record else None)
    W = min(settings.first_fix_steps, N)
    window = {"u": [], "U": [], "z": [], "X": [], "theta": None}  # the batch first fix's data so far
    # the χ² bound serves the gate and the recovery's check of an update (recovery also runs without the gate)
    gate = gate_threshold(settings.gate_prob, meas.dim_z) if settings.gating or settings.recovering else None
    guard = _Guard(sc, truth, settings) if settings.guarding else None
    for k in range(N):
        if k > 0:
            _predict(ekf, k, inputs, track, window if k < W else None)
        a, b = ptr[k], ptr[k + 1]
        z = _readings(meas, h[a:b], settings.R_px2, rng)
        X = params[m_idx[a:b]]
        if b > a and settings.gating:
            z, X, track.rejected[k], recovered = gate_markers(ekf, meas, z, X, settings, gate)
            if recovered:
                track.recovered[k] = True
        _fuse(ekf, meas, z, X, b > a, settings, gate, track, k)
        if k < W:  # the batch estimate of step k from all measurements of steps 0 … k replaces the filter's
            _first_fix(ekf, window, z, params[m_idx[a:b]], x0, P0, settings)
        if guard is not None and guard.restart(ekf):
            track.runaway[k] = True
        track.x[k], track.P[k] = ekf.x, ekf.P
    return track.flight(truth, np.diff(ptr))


class _Track:
    """What a flight records step by step: the estimates, covariances and NIS, the markers the gate
    rejected, the re-initialisations, and with ``fly(record=True)`` the filter's linearisation."""

    def __init__(self, N: int, settings: FilterSettings, rec: Recorder | None):
        self.x, self.P = np.empty((N, 6)), np.empty((N, 6, 6))
        self.nis = np.full(N, np.nan)
        self.rec = rec
        self.rejected = np.zeros(N, dtype=int) if settings.gating else None
        self.recovered = np.zeros(N, dtype=bool) if settings.recovering else None
        self.runaway = np.zeros(N, dtype=bool) if settings.guarding else None

    def flight(self, truth: GroundTruth, n_seen: np.ndarray) -> Flight:
        linearization = self.rec.linearization() if self.rec is not None else None
        return Flight(truth, self.x, self.P, n_seen, self.nis, linearization, self.rejected, self.recovered,
                      self.runaway)


class _Guard:
    """A lost filter's guard (``FilterSettings.runaway``): an estimate outside the plan's bounding box
    widened by ``lost_m``, faster than ``max_speed_m_s`` or not finite is no estimate of a drone in
    this room. The filter restarts at the plan's centre at rest, its position variance that of a
    uniform position over the box (the next markers in view then re-initialise it from their fix:
    its standard deviation exceeds ``recovery_sigma_m`` on any room a drone flies), yaw kept."""

    def __init__(self, sc: "Scenario", truth: GroundTruth, settings: FilterSettings):
        pts = np.asarray(sc.boundary.points, dtype=float)
        self.lo, self.hi = pts.min(axis=0), pts.max(axis=0)
        self.margin = settings.lost_m
        top = float(np.hypot(truth.s[:, 2], truth.s[:, 3]).max()) if len(truth.s) else 0.0
        self.v_max = settings.max_speed_m_s if settings.max_speed_m_s is not None else top + 2.0
        self.var_v = settings.recovery_velocity_var
        self.var_yaw = max(float(settings.P0[4, 4]), 0.25)
        self.var_w = float(settings.P0[5, 5])

    def restart(self, ekf) -> bool:
        """Restart ``ekf`` if its estimate ran away; whether it did."""
        x = ekf.x
        inside = np.all(x[:2] >= self.lo - self.margin) and np.all(x[:2] <= self.hi + self.margin)
        if np.isfinite(x).all() and inside and math.hypot(x[2], x[3]) <= self.v_max:
            return False
        xn = np.zeros(6)
        xn[:2] = (self.lo + self.hi) / 2.0
        P = np.zeros((6, 6))
        P[0, 0], P[1, 1] = (self.hi - self.lo) ** 2 / 12.0  # a uniform position over the plan's box
        P[2, 2] = P[3, 3] = self.var_v
        yaw_ok = np.isfinite(x[4]) and np.isfinite(ekf.P[4, 4])
        xn[4], P[4, 4] = (x[4], max(float(ekf.P[4, 4]), self.var_yaw)) if yaw_ok else (0.0, math.pi**2 / 3.0)
        P[5, 5] = self.var_w
        ekf.reset(xn, P)
        return True


def _views(sc: "Scenario", ms: MarkerSet, truth: GroundTruth, settings: FilterSettings, meas, visible):
    """(vis, params): which markers each step measures — the visibility rules' views (``visible``
    when given), with ``corners`` only those the detector finds — and the markers' parameters of the
    measurement model (their edges with ``corners``, their centres otherwise)."""
    vis = visible_markers(sc, ms, truth.xy, truth.yaw) if visible is None else visible
    if meas.dim_z != 1:  # the detector's own rule on top of the visibility rules
        return corner_detected(sc, ms, truth, vis, settings.min_side_px), marker_edges(ms.xy, ms.normal, meas.size_m)
    return vis, ms.xy


def _imu_inputs(truth: GroundTruth, settings: FilterSettings, rng: np.random.Generator):
    """IMU mode: the step inputs u_k and their covariances U_k, from the noisy readings; else None."""
    if not settings.imu:
        return None
    acc, gyro = read_imu(truth.acc, truth.gyro, settings.dt, settings.acc_noise_density,
                         math.radians(settings.gyro_noise_density_deg), rng)
    return preintegrate(acc, gyro, settings.dt, settings.acc_noise_density, math.radians(settings.gyro_noise_density_deg))


def _predict(ekf, k: int, inputs, track: _Track, window: dict | None) -> None:
    """The prediction to step k (with the IMU's input of step k − 1 when ``inputs``), recorded when
    the track records, its input kept for the batch first fix when in its ``window``."""
    u = U = None
    if inputs is not None:
        us, Us = inputs
        u, U = us[k - 1], Us[k - 1]
        ekf.U = U
    if track.rec is not None:
        track.rec.predict(k, track.x[k - 1], track.P[k - 1], u, U)
    ekf.predict(u)
    if window is not None:
        window["u"].append(np.zeros(0) if u is None else u)
        window["U"].append(U)


def _readings(meas, h: np.ndarray, R: float, rng: np.random.Generator) -> np.ndarray:
    """The noisy readings of the noise-free measurements ``h`` of one step, R px² of noise on each."""
    if meas.dim_z != 1:
        return _corner_readings(h, math.sqrt(R), rng)
    return h + math.sqrt(R) * rng.standard_normal(len(h))


def _fuse(ekf, meas, z, X, seen: bool, settings: FilterSettings, gate, track: _Track, k: int) -> None:
    """Step k's update with the readings (z, X) the gate kept; when markers were ``seen`` but none
    kept, an empty update: the prediction (or the fix) stands."""
    if len(X):
        ekf.update(z, X)
        if check_update(ekf, meas, z, X, settings, gate):
            track.recovered[k] = True
        track.nis[k] = ekf.nis  # in the window: the innovation against the batch estimate of step k − 1
        if track.rec is not None:
            track.rec.update(k, ekf)
    elif seen:
        ekf.update(z[:0], X[:0])


def _first_fix(ekf, window: dict, z, X, x0, P0, settings: FilterSettings) -> None:
    """Add step k's readings to the batch first fix's window and replace the filter's estimate by the
    batch estimate of step k from all measurements of steps 0 … k."""
    window["z"].append(z)
    window["X"].append(X)
    states, P_k, window["theta"] = batch_fix(ekf.process, ekf.measurement, x0, P0, settings.Q, window["U"],
                                             settings.R_px2, window["u"], window["z"], window["X"], guess=window["theta"])
    ekf.reset(states[-1], P_k)
