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
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from markeropt.errors import LocalizationError
from markeropt.site.poses import Poses
from markeropt.site.visibility import sees_typed
from markeropt.localization.ekf import ExtendedKalmanFilter
from markeropt.localization.first_fix import batch_fix
from markeropt.localization.imu import preintegrate, read_imu
from markeropt.localization.models import (constant_velocity, imu_driven, marker_bearing, marker_corners, marker_edges, marker_pixel,
                                           marker_pixel_implicit, white_acceleration_Q, wrap_angle)
from markeropt.localization.pnp import marker_fix
from markeropt.localization.particle import MarginalizedParticleFilter
from markeropt.localization.trajectory import GroundTruth
from markeropt.localization.twin import Linearization
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["FilterSettings", "Flight", "MarkerSet", "marker_set", "visible_markers", "corner_detected", "make_filter", "fly"]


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


@dataclass(frozen=True, eq=False)
class MarkerSet:
    """Marker centres X (n, 2), unit normals (n, 2) and own walls (n,), as visibility needs them."""

    xy: np.ndarray
    normal: np.ndarray
    wall: np.ndarray
    #: (n,) index into ``sc.marker_types`` of each marker's type, −1 for the camera's own range; None: all −1
    kind: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.xy)


def marker_set(sc: "Scenario", markers) -> MarkerSet:
    """Markers given as a :class:`~markeropt.placement.result.Placement`, :class:`~markeropt.site.markers.Marker`
    objects, layout dicts or (face, offset) pairs."""
    from markeropt.site.markers import resolve_markers, resolve_types

    markers = list(getattr(markers, "markers", markers))  # a Placement, or its markers
    face, offset = resolve_markers(sc, markers)
    faces = site_of(sc).faces
    return MarkerSet(faces.point(face, offset).reshape(-1, 2), faces.normal[face].reshape(-1, 2), faces.wall[face],
                     resolve_types(sc, markers))


def visible_markers(sc: "Scenario", ms: MarkerSet, xy, yaw) -> np.ndarray:
    """(N, n) bool: which markers each pose (xy[k], yaw[k]) sees, by the rules of docs/reference/visibility.md (``sees``)."""
    if len(ms) == 0:
        return np.zeros((len(yaw), 0), dtype=bool)
    kind = np.full(len(ms), -1) if ms.kind is None else ms.kind  # a typed marker: its type's range
    return sees_typed(sc, ms.xy, ms.normal, ms.wall, kind, poses=Poses.from_arrays(xy, yaw))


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
    """

    truth: GroundTruth
    x: np.ndarray
    P: np.ndarray
    n_seen: np.ndarray
    nis: np.ndarray
    linearization: Linearization | None = None
    rejected: np.ndarray | None = None
    recovered: np.ndarray | None = None

    @property
    def recoveries(self) -> int:
        """How many times the filter re-initialised from a PnP fix."""
        return 0 if self.recovered is None else int(self.recovered.sum())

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


def corner_detected(sc: "Scenario", ms: MarkerSet, truth: GroundTruth, vis: np.ndarray, min_side_px: float) -> np.ndarray:
    """(N, n) bool: the views of ``vis`` (the visibility rules') in which a corner detector finds the
    marker — both vertical edges in front of the camera and inside the image, and the image's
    shortest side (the two edges' heights f·s/z_C and their horizontal distance, a lower bound on
    the top and bottom sides) at least ``min_side_px``.

    Against the visibility kernel's range rule: frontally the side is f·s/d, so the detector alone
    would see a marker of side s = 0.15 m to d = f·s/min_side_px = 11.2 m (f = 895 px, 12 px) —
    beyond the ArUco range of 4.4 m the kernel keeps; obliquely the horizontal extent f·s·cos θ/d
    binds first: at 4.4 m a marker is found up to θ ≈ 67° from its normal, at 2 m to ≈ 80°.
    """
    meas = marker_corners(sc.camera.focal_px, sc.markers.size_m)
    out = np.zeros_like(vis, dtype=bool)
    k_idx, m_idx = np.nonzero(vis)
    if not len(k_idx):
        return out
    edges = marker_edges(ms.xy, ms.normal, meas.size_m)
    z = np.asarray(meas.h.map(len(k_idx))(truth.s[k_idx].T, edges[m_idx].T)).T  # (K, 4)
    half = sc.camera.image_width_px / 2.0
    with np.errstate(invalid="ignore"):
        ok = (z[:, 2] > 0) & (z[:, 3] > 0) & (np.abs(z[:, 0]) <= half) & (np.abs(z[:, 1]) <= half)
        ok &= np.minimum(np.minimum(z[:, 2], z[:, 3]), z[:, 1] - z[:, 0]) >= min_side_px
    out[k_idx[ok], m_idx[ok]] = True
    return out


def make_filter(sc: "Scenario", settings: FilterSettings) -> ExtendedKalmanFilter | MarginalizedParticleFilter:
    """The filter the settings describe — the EKF, or with ``particles`` the marginalised particle
    filter — at x = 0, P = P0 (``fly`` resets it per flight)."""
    process, meas = settings.models(sc)
    if settings.particles:
        return MarginalizedParticleFilter(process, sc.camera.focal_px, np.zeros(6), settings.P0, settings.Q,
                                          settings.R_px2, particles=settings.particles, jit=settings.jit)
    return ExtendedKalmanFilter(process, meas, np.zeros(6), settings.P0, settings.Q, settings.R_px2, jit=settings.jit,
                                iterations=settings.iterations, second_order=settings.second_order)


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
        _check_recordable(settings)
    _, meas = settings.models(sc)
    N = len(truth)
    vis = visible_markers(sc, ms, truth.xy, truth.yaw) if visible is None else visible
    corners = meas.dim_z != 1
    if corners:  # the detector's own rule on top of the visibility rules
        vis = corner_detected(sc, ms, truth, vis, settings.min_side_px)
        params = marker_edges(ms.xy, ms.normal, meas.size_m)
    else:
        params = ms.xy
    P0 = settings.P0
    e0 = np.linalg.cholesky(P0) @ rng.standard_normal(6)  # drawn either way: the flight's other draws stay the same
    x0 = truth.s[0] + e0 if x0 is None else np.asarray(x0, float).reshape(6)
    R = settings.R_px2
    ekf = ekf or make_filter(sc, settings)
    if isinstance(ekf, MarginalizedParticleFilter):
        ekf.reset(x0, P0, rng=rng.spawn(1)[0])
    else:
        ekf.reset(x0, P0)
    h, m_idx, ptr = _noise_free_measurements(meas, truth, params, vis)
    if settings.imu:  # the step inputs u_k and their covariances U_k, from the noisy readings
        acc, gyro = read_imu(truth.acc, truth.gyro, settings.dt, settings.acc_noise_density,
                             math.radians(settings.gyro_noise_density_deg), rng)
        us, Us = preintegrate(acc, gyro, settings.dt, settings.acc_noise_density,
                              math.radians(settings.gyro_noise_density_deg))
    xs, Ps = np.empty((N, 6)), np.empty((N, 6, 6))
    n_seen, nis = np.diff(ptr), np.full(N, np.nan)
    W = min(settings.first_fix_steps, N)
    window = {"u": [], "U": [], "z": [], "X": [], "theta": None}  # the batch first fix's data so far
    rec = _Recorder(ekf, P0, N) if record else None
    gating, recovering = settings.gating, settings.recovering
    rejected = np.zeros(N, dtype=int) if gating else None
    recovered = np.zeros(N, dtype=bool) if recovering else None
    if gating:
        from scipy.stats import chi2

        gate = float(chi2.ppf(settings.gate_prob, meas.dim_z))
    for k in range(N):
        if k > 0:
            u = None
            if settings.imu:
                u, ekf.U = us[k - 1], Us[k - 1]
            if rec is not None:
                rec.predict(k, xs[k - 1], Ps[k - 1], u, Us[k - 1] if settings.imu else None)
            ekf.predict(u)
            if k < W:
                window["u"].append(np.zeros(0) if u is None else u)
                window["U"].append(None if u is None else Us[k - 1])
        a, b = ptr[k], ptr[k + 1]
        if corners:
            z = _corner_readings(h[a:b], math.sqrt(R), rng)
        else:
            z = h[a:b] + math.sqrt(R) * rng.standard_normal(b - a)
        X = params[m_idx[a:b]]
        if b > a and gating:
            keep = ekf.gate_distances(z, X) <= gate
            rejected[k] = int((~keep).sum())
            lost = not keep.any()
            if recovering and not lost:
                P = ekf.P
                lost = not P[0, 0] + P[1, 1] <= settings.recovery_sigma_m ** 2  # NaN: lost too
            if lost and recovering and _recover(ekf, meas, z, X, R, settings):
                recovered[k] = True
                z, X = z[:0], X[:0]
            else:
                z, X = z[keep], X[keep]
        if len(X):
            ekf.update(z, X)
            if recovering and not (ekf.gate_distances(z, X) <= gate).all():
                # the update does not explain what it fused (its linearisation failed): the fix instead
                if _recover(ekf, meas, z, X, R, settings):
                    recovered[k] = True
            nis[k] = ekf.nis  # in the window: the innovation against the batch estimate of step k − 1
            if rec is not None:
                rec.update(k, ekf)
        elif b > a:
            ekf.update(z[:0], X[:0])  # nothing fused: the prediction (or the fix) stands
        if k < W:  # the batch estimate of step k from all measurements of steps 0 … k replaces the filter's
            window["z"].append(z)
            window["X"].append(params[m_idx[a:b]])
            states, P_k, window["theta"] = batch_fix(ekf.process, ekf.measurement, x0, P0, settings.Q,
                                                     window["U"], R, window["u"], window["z"], window["X"],
                                                     guess=window["theta"])
            ekf.reset(states[-1], P_k)
        xs[k], Ps[k] = ekf.x, ekf.P
    return Flight(truth, xs, Ps, n_seen, nis, rec.linearization() if rec is not None else None, rejected, recovered)


def _corner_readings(h: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 4) noisy [u_l, u_r, h_l, h_r] from noise-free ones (n, 4): each marker's 4 corners' 8 image
    coordinates get σ px of noise (in the order u_l top, u_l bottom, u_r top, u_r bottom, then the
    same four v); an edge's u is the mean of its corners' u, its height the difference of their v."""
    e = sigma * rng.standard_normal((len(h), 8))
    z = h.copy()
    z[:, 0] += 0.5 * (e[:, 0] + e[:, 1])
    z[:, 1] += 0.5 * (e[:, 2] + e[:, 3])
    z[:, 2] += e[:, 5] - e[:, 4]
    z[:, 3] += e[:, 7] - e[:, 6]
    return z


def _recover(ekf, meas, z, X, R: float, settings: FilterSettings) -> bool:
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


def _check_recordable(settings: FilterSettings) -> None:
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


def _noise_free_measurements(meas, truth: GroundTruth, params: np.ndarray, vis: np.ndarray):
    """The noise-free measurements of every (step, marker) in view, with one vectorised CasADi call:
    (h, the marker of each, ptr) with step k's in ``h[ptr[k]:ptr[k + 1]]`` — (K,) for the one-pixel
    models, (K, dim_z) otherwise; ``params`` (n, dim_m) the markers' parameters."""
    k_idx, m_idx = np.nonzero(vis)
    if len(k_idx):
        h = np.asarray(meas.h.map(len(k_idx))(truth.s[k_idx].T, params[m_idx].T))
        h = h.reshape(-1) if meas.dim_z == 1 else h.T.copy()
    else:
        h = np.empty(0) if meas.dim_z == 1 else np.empty((0, meas.dim_z))
    return h, m_idx, np.searchsorted(k_idx, np.arange(len(truth) + 1))


class _Recorder:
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
