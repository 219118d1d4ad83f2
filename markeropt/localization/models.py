"""Process and measurement models of the localisation EKF as CasADi functions (paper §3.2, docs/localization.md).

State (eq. 23): s = [x, y, vx, vy, ψ, ω] of the camera in the world frame.

* :func:`constant_velocity` — the paper's discrete constant-velocity model (eqs. 16, 18–19):
  p' = p + v·Δt, v' = v, ψ' = ψ + ω·Δt, ω' = ω; no input.
* :func:`imu_driven` — beyond the paper (its future work): the IMU's readings of the step
  preintegrated in the body frame, u = [Δp (2), Δv (2), Δψ, g] (:mod:`.imu`):
  p' = p + v·Δt + Rot(ψ)·Δp, v' = v + Rot(ψ)·Δv, ψ' = ψ + Δψ, ω' = g.
* :func:`marker_pixel` — the measurement of one marker (eqs. 14, 24–25): its horizontal image
  coordinate X = f·x_C/z_C, with z_C the depth along the optical axis, x_C the lateral offset (to
  the right in the image) and f = (image_width/2)/tan(FOV/2) the paper's K·D.
* :func:`marker_bearing` — the same marker as an angle atan2(x_C, z_C) [rad]; its innovation is an
  angle and is wrapped to (−π, π].
* :func:`marker_corners` — what a corner detector (cv2.aruco, AprilTag) gives of one marker, in the
  plane: the horizontal pixels of its two vertical edges and their apparent heights f·s/z_C
  (s the marker's side) — range, bearing and viewing angle, the planar pose from one marker.

Every model carries its CasADi Jacobians (``F = ∂f/∂s``, ``G = ∂f/∂u``, ``H = ∂h/∂s``), computed by
CasADi's algorithmic differentiation, never by hand.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

__all__ = [
    "STATE",
    "ProcessModel",
    "MeasurementModel",
    "constant_velocity",
    "imu_driven",
    "marker_pixel",
    "marker_bearing",
    "marker_pixel_implicit",
    "marker_corners",
    "corner_noise",
    "marker_edges",
    "white_acceleration_Q",
    "wrap_angle",
]

#: Names of the state components (eq. 23).
STATE = ("x", "y", "vx", "vy", "psi", "omega")
DIM_X = 6


@dataclass(frozen=True, eq=False)
class ProcessModel:
    """s' = f(s, u) with its Jacobians, as CasADi Functions of (s, u) (eq. 16).

    Attributes
    ----------
    f : Function (s[6], u[n_u]) -> s'[6].
    F : Function (s, u) -> (6, 6), ∂f/∂s (eq. 19's F_k).
    G : Function (s, u) -> (6, n_u), ∂f/∂u: maps input noise into the state.
    dt : the sampling period Δt, s.
    n_u : input size (0 for the constant-velocity model).
    name : "constant_velocity" or "imu".
    sym_s, sym_u, expr : the CasADi symbols and the expression of f (to build fused steps).
    """

    f: ca.Function
    F: ca.Function
    G: ca.Function
    dt: float
    n_u: int
    name: str
    sym_s: ca.SX
    sym_u: ca.SX
    expr: ca.SX


@dataclass(frozen=True, eq=False)
class MeasurementModel:
    """z = h(s; X) of one marker with parameters X (eqs. 24–25), and its Jacobian.

    X is the marker's world point (x_W, y_W) for the one-pixel models, the world points of its two
    vertical edges (x_l, y_l, x_r, y_r) for :func:`marker_corners`; z has ``dim_z`` entries per marker.

    Attributes
    ----------
    h : Function (s[6], X[dim_m]) -> (dim_z,).
    H : Function (s, X) -> (dim_z, 6), ∂h/∂s.
    angular : True when z is an angle: the innovation is wrapped to (−π, π].
    name : "pixel", "bearing" or "pixel_implicit"; unit : "px" or "rad".
    sym_s, sym_m, expr : the CasADi symbols and expression of h.
    c : None, or the implicit measurement equation — Function (s, X, z) -> scalar, zero at the
        noise-free measurement and linear in z — which the filter then fuses instead of z − h(s)
        (``ExtendedKalmanFilter``; h still simulates the sensor).
    c_s : Function (s, X, z) -> (1, 6), ∂c/∂s.
    sym_z, c_expr : the CasADi symbol of z and the expression of c.
    dim_z : measurements per marker (1; 4 for the corners).  dim_m : marker parameters (2; 4).
    noise : (dim_z, dim_z) covariance of one marker's measurement per unit of R (the filter's R is
        the variance of one pixel): None for the identity.
    size_m : the marker's side s (the corner model's scale), None for the others.
    """

    h: ca.Function
    H: ca.Function
    angular: bool
    name: str
    unit: str
    sym_s: ca.SX
    sym_m: ca.SX
    expr: ca.SX
    c: ca.Function | None = None
    c_s: ca.Function | None = None
    sym_z: ca.SX | None = None
    c_expr: ca.SX | None = None
    dim_z: int = 1
    dim_m: int = 2
    noise: tuple | None = None
    size_m: float | None = None

    def noise_block(self, n: int, R: float) -> np.ndarray:
        """(n·dim_z, n·dim_z) covariance of the measurements of n markers, R the variance of one pixel."""
        if self.noise is None:
            return R * np.eye(n * self.dim_z)
        return R * np.kron(np.eye(n), np.asarray(self.noise, float))

    @property
    def implicit(self) -> bool:
        """Whether the filter fuses the implicit equation c(s; X, z) = 0 rather than z − h(s)."""
        return self.c is not None


def _process(name: str, s: ca.SX, u: ca.SX, expr: ca.SX, dt: float) -> ProcessModel:
    f = ca.Function("f", [s, u], [expr], ["s", "u"], ["s_next"])
    F = ca.Function("F", [s, u], [ca.jacobian(expr, s)], ["s", "u"], ["F"])
    G = ca.Function("G", [s, u], [ca.jacobian(expr, u)], ["s", "u"], ["G"])
    return ProcessModel(f, F, G, float(dt), int(u.numel()), name, s, u, expr)


@lru_cache(maxsize=None)  # one model object per setting: compiled steps are cached on it
def constant_velocity(dt: float = 1.0) -> ProcessModel:
    """The paper's discrete constant-velocity model (eqs. 16, 18–19), Δt = ``dt`` seconds."""
    s = ca.SX.sym("s", DIM_X)
    u = ca.SX.sym("u", 0)
    x, y, vx, vy, psi, om = (s[i] for i in range(DIM_X))
    expr = ca.vertcat(x + vx * dt, y + vy * dt, vx, vy, psi + om * dt, om)
    return _process("constant_velocity", s, u, expr, dt)


@lru_cache(maxsize=None)  # one model object per setting: compiled steps are cached on it
def imu_driven(dt: float = 1.0) -> ProcessModel:
    """IMU-driven prediction from preintegrated readings (beyond the paper: its future work).

    The input u = [Δp_x, Δp_y, Δv_x, Δv_y, Δψ, g] is what the IMU's readings of the step add up to
    in the body frame at its start (:func:`~markeropt.localization.imu.preintegrate`): the
    displacement and velocity change due to acceleration, the yaw change, and the last gyro
    reading. Rot(ψ) turns them into the world frame::

        p' = p + v·Δt + Rot(ψ)·Δp,   v' = v + Rot(ψ)·Δv,   ψ' = ψ + Δψ,   ω' = g

    Exact for exact readings (the motion between two samples is what the IMU integrates); the
    noise of the readings enters through G = ∂f/∂u and the preintegrated covariance U.
    """
    s = ca.SX.sym("s", DIM_X)
    u = ca.SX.sym("u", 6)
    x, y, vx, vy, psi, _ = (s[i] for i in range(DIM_X))
    c, si = ca.cos(psi), ca.sin(psi)
    expr = ca.vertcat(
        x + vx * dt + c * u[0] - si * u[1],
        y + vy * dt + si * u[0] + c * u[1],
        vx + c * u[2] - si * u[3],
        vy + si * u[2] + c * u[3],
        psi + u[4],
        u[5],
    )
    return _process("imu", s, u, expr, dt)


def _camera_frame(s: ca.SX, m: ca.SX):
    """(x_C, z_C) of world point m seen from state s (eq. 14 restricted to the horizontal plane).

    The optical axis is (cos ψ, sin ψ); the image's x axis points to the camera's right,
    (sin ψ, −cos ψ) in the world.
    """
    dx, dy = m[0] - s[0], m[1] - s[1]
    c, si = ca.cos(s[4]), ca.sin(s[4])
    z_c = c * dx + si * dy
    x_c = si * dx - c * dy
    return x_c, z_c


def _measurement(name: str, unit: str, s, m, expr, angular: bool, z=None, c_expr=None, **extra) -> MeasurementModel:
    h = ca.Function("h", [s, m], [expr], ["s", "X"], ["z"])
    H = ca.Function("H", [s, m], [ca.jacobian(expr, s)], ["s", "X"], ["H"])
    if c_expr is None:
        return MeasurementModel(h, H, angular, name, unit, s, m, expr, **extra)
    names = ["s", "X", "z"]
    c = ca.Function("c", [s, m, z], [c_expr], names, ["c"])
    c_s = ca.Function("c_s", [s, m, z], [ca.jacobian(c_expr, s)], names, ["c_s"])
    return MeasurementModel(h, H, angular, name, unit, s, m, expr, c, c_s, z, c_expr)


@lru_cache(maxsize=None)  # one model object per setting: compiled steps are cached on it
def marker_pixel(focal_px: float) -> MeasurementModel:
    """Horizontal pixel coordinate of a marker centre, X_n = f·x_C/z_C (eq. 25), f = ``focal_px``.

    The coordinate is measured from the image centre; with f = (width/2)/tan(FOV/2) a marker on
    the edge of the field of view sits at ±width/2.
    """
    s, m = ca.SX.sym("s", DIM_X), ca.SX.sym("X", 2)
    x_c, z_c = _camera_frame(s, m)
    return _measurement("pixel", "px", s, m, focal_px * x_c / z_c, angular=False)


@lru_cache(maxsize=None)  # one model object per setting: compiled steps are cached on it
def marker_bearing() -> MeasurementModel:
    """Bearing of a marker centre from the optical axis, atan2(x_C, z_C) in radians (wrapped innovation)."""
    s, m = ca.SX.sym("s", DIM_X), ca.SX.sym("X", 2)
    x_c, z_c = _camera_frame(s, m)
    return _measurement("bearing", "rad", s, m, ca.atan2(x_c, z_c), angular=True)


@lru_cache(maxsize=None)  # one model object per setting: compiled steps are cached on it
def marker_pixel_implicit(focal_px: float) -> MeasurementModel:
    """The pixel of eq. 25, fused through its implicit form c(s; X, z) = f·x_C − z·z_C = 0.

    The sensor is the same (h = :func:`marker_pixel`'s, which simulates it); what changes is what the
    filter linearises. Clearing the denominator of z = f·x_C/z_C leaves an equation that is linear in
    the camera's position and bilinear in position and (cos ψ, sin ψ): the ray through the marker
    at the measured angle, whose normal comes from the measurement rather than from the prior.
    Linearising z − h(s) at a prior a decimetre or more off instead turns the information the
    bearing carries in the wrong direction, by the angle under which that error is seen from the
    marker — at a few metres, enough to make the filter overconfident by orders of magnitude
    (docs/localization.md, Consistency). The pseudo-linear measurement of bearings-only tracking
    (Lingren & Gong 1978; Doğançay 2004), here as an implicit measurement equation (Soatto,
    Frezza & Perona 1996).

    Its noise: with z = h(s) + v, c(s; X, z) = −z_C(s)·v exactly, variance R·z_C(s)² — the filter
    takes it as ∂c/∂z R ∂c/∂zᵀ at its estimate, and under ``second_order`` adds R·Var(z_C) under P
    (``ekf._implicit_noise``).
    """
    s, m, z = ca.SX.sym("s", DIM_X), ca.SX.sym("X", 2), ca.SX.sym("z")
    x_c, z_c = _camera_frame(s, m)
    return _measurement("pixel_implicit", "px", s, m, focal_px * x_c / z_c, angular=False, z=z,
                        c_expr=focal_px * x_c - z * z_c)


#: Covariance of one marker's corner measurement [u_l, u_r, h_l, h_r] per px² of corner noise: an
#: edge's pixel is the mean of its two corners' u (σ²/2), its height the difference of their v (2σ²),
#: all four independent when the corners' 8 coordinates are (cv2.aruco's sub-pixel corners, σ px each).
CORNER_NOISE = ((0.5, 0.0, 0.0, 0.0), (0.0, 0.5, 0.0, 0.0), (0.0, 0.0, 2.0, 0.0), (0.0, 0.0, 0.0, 2.0))


def corner_noise(R_px2: float = 1.0) -> np.ndarray:
    """(4, 4) covariance of [u_l, u_r, h_l, h_r] from corners with R_px2 px² of noise per coordinate."""
    return R_px2 * np.asarray(CORNER_NOISE)


@lru_cache(maxsize=None)  # one model object per setting: compiled steps are cached on it
def marker_corners(focal_px: float, size_m: float = 0.15) -> MeasurementModel:
    """One marker as a corner detector sees it, in the plane: z = [u_l, u_r, h_l, h_r] px.

    X = (x_l, y_l, x_r, y_r): the world points of the marker's left and right vertical edges (left
    and right as seen from in front of it). For an edge at (x_C, z_C) in the camera frame,
    u = f·x_C/z_C is its horizontal pixel (eq. 25's, from the image centre) and h = f·s/z_C the
    image length of that edge (the marker's side s = ``size_m``; with an upright camera the
    heights of camera and marker cancel: v_bottom − v_top = f·s/z_C whatever they are). Two
    bearings and two depths: range, bearing and viewing angle — the camera's planar pose (x, y, ψ)
    from a single marker (:func:`~markeropt.localization.pnp.marker_fix`).

    The detector's corners (u, v) carry σ px each; the four entries derived from them have the
    covariance :data:`CORNER_NOISE`·σ² (``noise``), which the filter uses as R.
    """
    s, m = ca.SX.sym("s", DIM_X), ca.SX.sym("X", 4)
    xl, zl = _camera_frame(s, m[0:2])
    xr, zr = _camera_frame(s, m[2:4])
    f = float(focal_px)
    expr = ca.vertcat(f * xl / zl, f * xr / zr, f * size_m / zl, f * size_m / zr)
    return _measurement("corners", "px", s, m, expr, angular=False, dim_z=4, dim_m=4, noise=CORNER_NOISE,
                        size_m=float(size_m))


def marker_edges(xy: np.ndarray, normal: np.ndarray, size_m: float) -> np.ndarray:
    """(n, 4) the corner model's marker parameters: the left and right edge points of markers with
    centres ``xy`` (n, 2), outward unit normals ``normal`` (n, 2) and side ``size_m``.

    Seen from in front (the camera looking along −normal), the camera's right is (−n_y, n_x)."""
    xy, normal = np.asarray(xy, float).reshape(-1, 2), np.asarray(normal, float).reshape(-1, 2)
    t = np.stack([-normal[:, 1], normal[:, 0]], axis=1) * (0.5 * size_m)
    return np.hstack([xy - t, xy + t])


def white_acceleration_Q(dt: float, sigma_a: float, sigma_alpha: float) -> np.ndarray:
    """Process noise Q of the constant-velocity model: piecewise-constant white acceleration.

    Per axis (Bar-Shalom, Li & Kirubarajan 2001, §6.3.3), with acceleration std ``sigma_a``
    [m/s²] for x, y and angular acceleration std ``sigma_alpha`` [rad/s²] for ψ::

        Q_axis = σ² · [[Δt⁴/4, Δt³/2],
                       [Δt³/2, Δt² ]]

    arranged in the state order [x, y, vx, vy, ψ, ω].
    """
    q = np.array([[dt**4 / 4.0, dt**3 / 2.0], [dt**3 / 2.0, dt**2]])
    Q = np.zeros((DIM_X, DIM_X))
    for (i, j), sig in (((0, 2), sigma_a), ((1, 3), sigma_a), ((4, 5), sigma_alpha)):
        idx = np.ix_([i, j], [i, j])
        Q[idx] = sig**2 * q
    return Q


def wrap_angle(a):
    """Angles wrapped to (−π, π] (numpy arrays or scalars)."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * math.pi)
