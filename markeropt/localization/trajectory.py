"""Ground truth of a flight: a scenario's ``[[trajectory]]`` sampled every Δt (paper §4.2).

The drone flies the waypoints in order at constant speed, each corner rounded by a circular arc
(radius 1 m by default, less where segments are short). Where the camera looks (``Trajectory.yaw``):

* ``"tangent"`` — along the direction of flight (turning with the arcs; ``yaw_rate_deg_s`` unused).
* ``"fixed"`` — always ``yaw_deg``.
* ``"rotate"`` — ``yaw_deg`` at the start, turning at ``yaw_rate_deg_s`` (counter-clockwise > 0).

Yaw is continuous (not wrapped), as the filter's state is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from markeropt.model.scenario import Trajectory

__all__ = ["GroundTruth", "sample_trajectory", "flown_path", "acceleration_rms", "TURN_WINDOW_S", "IMU_RATE_HZ"]

#: Window over which a "tangent" camera averages the direction of flight, s (see sample_trajectory).
TURN_WINDOW_S = 2.0
#: Sampling rate of the simulated IMU, Hz (flight controllers' IMUs run at 100 Hz – 1 kHz).
IMU_RATE_HZ = 100.0


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """The true states of one flight at t_k = k·Δt.

    Attributes
    ----------
    name : the trajectory's name.
    t : (N,) times, s.
    s : (N, 6) true states [x, y, vx, vy, ψ, ω] (eq. 23).
    acc : (N−1, n, 2) noise-free accelerometer readings of step k → k+1, n per step at the middle
        of each IMU period Δt/n: the acceleration in the body frame of that instant, m/s².
    gyro : (N−1, n) the yaw rate at the same instants, rad/s.
    """

    name: str
    t: np.ndarray
    s: np.ndarray
    acc: np.ndarray
    gyro: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    @property
    def xy(self) -> np.ndarray:
        return self.s[:, :2]

    @property
    def yaw(self) -> np.ndarray:
        return self.s[:, 4]


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _pieces(wp: np.ndarray, radius: float):
    """The flown path: straight pieces joined by circular arcs of radius ≤ ``radius`` at the waypoints.

    Returns rows (kind, length, start point, start heading, turn sign, arc radius); kind 0 = line,
    1 = arc. An arc's tangent length r·tan(|θ|/2) is capped at half of each adjacent segment.
    """
    d = np.diff(wp, axis=0)
    L = np.hypot(*d.T)
    keep = L > 1e-12  # a repeated waypoint is no segment
    d, L = d[keep], L[keep]
    pts = np.vstack([wp[:1], wp[1:][keep]])
    u = d / L[:, None]
    head = np.arctan2(u[:, 1], u[:, 0])
    turn = _wrap(np.diff(head))  # θ at each interior waypoint
    cut = np.zeros(len(turn))
    r_eff = np.zeros(len(turn))
    for i, th in enumerate(turn):
        if abs(th) > 1e-9 and radius > 0:
            cut[i] = min(radius * math.tan(abs(th) / 2.0), L[i] / 2.0, L[i + 1] / 2.0)
            r_eff[i] = cut[i] / math.tan(abs(th) / 2.0)
    pieces, h = [], head[0]
    for i in range(len(L)):
        a = pts[i] + (cut[i - 1] if i > 0 else 0.0) * u[i]
        length = L[i] - (cut[i - 1] if i > 0 else 0.0) - (cut[i] if i < len(turn) else 0.0)
        pieces.append((0, length, a, h, 0.0, 0.0))
        if i < len(turn) and r_eff[i] > 0:
            pieces.append((1, r_eff[i] * abs(turn[i]), a + length * u[i], h, math.copysign(1.0, turn[i]), r_eff[i]))
        if i < len(turn):
            h = h + turn[i]  # headings accumulate: yaw stays continuous
    return pieces


def _fly_path(pieces, sigma):
    """Position, unit velocity direction, heading and turn rate per unit length at arc lengths ``sigma``."""
    lengths = np.array([p[1] for p in pieces])
    s0 = np.concatenate([[0.0], np.cumsum(lengths)])
    idx = np.clip(np.searchsorted(s0, sigma, side="right") - 1, 0, len(pieces) - 1)
    xy, head, curv = np.empty((len(sigma), 2)), np.empty(len(sigma)), np.zeros(len(sigma))
    for i, (kind, _, a, h0, sign, r) in enumerate(pieces):  # pieces are few; samples are vectorised
        on = idx == i
        ds = sigma[on] - s0[i]
        if kind == 0:
            head[on] = h0
            xy[on] = a + ds[:, None] * np.array([math.cos(h0), math.sin(h0)])
        else:
            h = h0 + sign * ds / r
            centre = a + sign * r * np.array([-math.sin(h0), math.cos(h0)])
            head[on] = h
            xy[on] = centre + sign * r * np.column_stack([np.sin(h), -np.cos(h)])
            curv[on] = sign / r
    return xy, np.column_stack([np.cos(head), np.sin(head)]), head, curv


def _heading_in_time(pieces, v: float):
    """Start times, start headings and heading rates of the pieces flown at speed ``v``: the
    heading is piecewise linear in time (constant on lines, turning at ±v/r on arcs)."""
    t0 = np.concatenate([[0.0], np.cumsum([p[1] / v for p in pieces])])
    h0 = np.array([p[3] for p in pieces], dtype=float)
    rate = np.array([p[4] * v / p[5] if p[0] == 1 else 0.0 for p in pieces])
    return t0, h0, rate


def _heading_and_integral(pieces, v: float, tau: np.ndarray):
    """h(clip(τ, 0, T)) and its exact integral H(τ) = ∫₀^τ h(clip(s, 0, T)) ds (piecewise quadratic)."""
    t0, h0, rate = _heading_in_time(pieces, v)
    T = t0[-1]
    dur = np.diff(t0)
    H0 = np.concatenate([[0.0], np.cumsum(h0 * dur + 0.5 * rate * dur**2)])  # H at each piece's start
    c = np.clip(tau, 0.0, T)
    i = np.clip(np.searchsorted(t0, c, side="right") - 1, 0, len(dur) - 1)
    ds = c - t0[i]
    h = h0[i] + rate[i] * ds
    H = H0[i] + h0[i] * ds + 0.5 * rate[i] * ds**2 + h * (tau - c)  # outside [0, T] the heading is held
    return h, H


def _smoothed_heading(pieces, v: float, t: np.ndarray, window: float):
    """Heading averaged over the sliding window [t − w/2, t + w/2] (the heading held constant
    outside the flight), and its exact time derivative (h(t + w/2) − h(t − w/2))/w — both in
    closed form, the heading being piecewise linear in time."""
    h, H = _heading_and_integral(pieces, v, np.concatenate([t - window / 2, t + window / 2]))
    n = len(t)
    return (H[n:] - H[:n]) / window, (h[n:] - h[:n]) / window


def _yaw(tr: "Trajectory", pieces, v: float, t: np.ndarray, turn_window_s: float):
    """Yaw and yaw rate of the camera at times ``t`` (see :func:`sample_trajectory`)."""
    if tr.yaw == "tangent" and turn_window_s > 0:
        return _smoothed_heading(pieces, v, t, float(turn_window_s))
    if tr.yaw == "tangent":
        _, _, head, curv = _fly_path(pieces, v * t)
        return head, v * curv
    if tr.yaw == "fixed":
        return np.full(len(t), math.radians(tr.yaw_deg)), np.zeros(len(t))
    rate = math.radians(tr.yaw_rate_deg_s)  # "rotate"
    return math.radians(tr.yaw_deg) + rate * t, np.full(len(t), rate)


def sample_trajectory(tr: "Trajectory", dt: float = 1.0, corner_radius_m: float = 1.0,
                      turn_window_s: float = TURN_WINDOW_S, imu_rate_hz: float = IMU_RATE_HZ) -> GroundTruth:
    """Sample ``tr`` every ``dt`` seconds from its first waypoint to its last (inclusive when it
    falls on the grid): positions, velocities, yaw and yaw rate, and the IMU's noise-free readings
    between samples at ``imu_rate_hz``.

    The drone flies at constant speed along the waypoints' polyline with each corner rounded by
    an arc of radius ``corner_radius_m`` (less where the segments are short): a drone does not
    turn on the spot at speed, and the velocity then changes smoothly.

    With ``yaw = "tangent"`` the camera looks along the direction of flight averaged over the
    last and next ``turn_window_s``/2 seconds: its yaw rate ramps up and down over
    ``turn_window_s`` instead of jumping to v/r where an arc begins (bounded angular
    acceleration, at most the largest v/r over ``turn_window_s``). 0 gives the raw heading.

    The IMU reads, at the middle of each of its periods δ = Δt/n (n = round(Δt·rate) per step),
    the body-frame acceleration (the centripetal v²/r on the arcs, 0 on the lines, turned by the
    true yaw) and the true yaw rate. Integrated by the midpoint rule (``imu.preintegrate``) they give
    the motion to second order in δ where it is smooth, to first order where the acceleration jumps
    (an arc's ends).
    """
    wp = np.asarray(tr.waypoints, dtype=float)
    pieces = _pieces(wp, corner_radius_m)
    v = float(tr.speed_m_s)
    T = sum(p[1] for p in pieces) / v
    t = dt * np.arange(int(math.floor(T / dt + 1e-9)) + 1)
    xy, direction, _, _ = _fly_path(pieces, v * t)
    yaw, omega = _yaw(tr, pieces, v, t, turn_window_s)
    s = np.column_stack([xy, v * direction, yaw, omega])
    n = max(1, int(round(dt * imu_rate_hz)))
    t_imu = (t[:-1, None] + (np.arange(n) + 0.5) * (dt / n)).ravel()
    _, d, _, curv = _fly_path(pieces, v * t_imu)
    a_world = (v * v * curv)[:, None] * np.column_stack([-d[:, 1], d[:, 0]])  # towards the turn's centre
    yaw_i, omega_i = _yaw(tr, pieces, v, t_imu, turn_window_s)
    c, sn = np.cos(yaw_i), np.sin(yaw_i)
    body = np.column_stack([c * a_world[:, 0] + sn * a_world[:, 1], -sn * a_world[:, 0] + c * a_world[:, 1]])
    return GroundTruth(tr.name, t, s, body.reshape(len(t) - 1, n, 2), omega_i.reshape(len(t) - 1, n))


def flown_path(tr: "Trajectory", corner_radius_m: float = 1.0, step: float = 0.05) -> np.ndarray:
    """Points every ``step`` metres along the path actually flown (corners rounded)."""
    pieces = _pieces(np.asarray(tr.waypoints, dtype=float), corner_radius_m)
    total = sum(p[1] for p in pieces)
    return _fly_path(pieces, np.linspace(0.0, total, max(2, int(math.ceil(total / step)) + 1)))[0]


def acceleration_rms(truths, dt: float | None = None) -> tuple[float, float]:
    """(σ_a [m/s²], σ_α [rad/s²]): root mean square over every step of every flight of the
    per-axis acceleration Δv/Δt and of the angular acceleration Δω/Δt between samples.

    These are the accelerations the constant-velocity model's piecewise-constant white noise
    stands for (``white_acceleration_Q``): Q with these σ matches the flights' second moments.
    """
    dv, dw = [], []
    for g in truths:
        step = float(g.t[1] - g.t[0]) if dt is None and len(g.t) > 1 else (dt or 1.0)
        dv.append(np.diff(g.s[:, 2:4], axis=0).ravel() / step)
        dw.append(np.diff(g.s[:, 5]) / step)
    dv, dw = np.concatenate(dv), np.concatenate(dw)
    return float(np.sqrt(np.mean(dv**2))), float(np.sqrt(np.mean(dw**2)))
