"""The EKF and its models: Jacobians, the linear-Gaussian special case, variable-size updates,
predict-only behaviour, convergence with markers in view, consistency (NEES/NIS) on a model-matched
simulation, and the IMU model's exactness."""
from __future__ import annotations

import math
import shutil

import casadi as ca
import numpy as np
import pytest
from scipy import stats

from markeropt.localization import ExtendedKalmanFilter, constant_velocity, imu_driven, marker_bearing, marker_pixel
from markeropt.localization.models import _measurement, white_acceleration_Q, wrap_angle
from markeropt.localization.trajectory import sample_trajectory
from markeropt.scenario import Trajectory

F_PX = 960 / math.tan(math.radians(47))  # the paper's camera: 1920 px, 94° FOV
P0 = np.diag([0.04, 0.04, 0.02, 0.02, math.radians(1) ** 2, math.radians(0.5) ** 2])
RING = np.array([[4 * math.cos(a), 4 * math.sin(a)] for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)])


def _fd_jacobian(fun, x, eps=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = eps
        cols.append((np.asarray(fun(x + d)).ravel() - np.asarray(fun(x - d)).ravel()) / (2 * eps))
    return np.column_stack(cols)


@pytest.mark.parametrize("meas", [marker_pixel(F_PX), marker_bearing()], ids=["pixel", "bearing"])
def test_measurement_jacobian_matches_finite_differences(meas):
    rng = np.random.default_rng(1)
    for _ in range(5):
        s = np.r_[rng.uniform(-1, 1, 2), rng.normal(size=2), rng.uniform(-0.6, 0.6), rng.normal()]
        X = np.array([3.0, 0.0]) + rng.uniform(-1, 1, 2)
        H = np.array(meas.H(s, X))
        fd = _fd_jacobian(lambda v: meas.h(v, X), s)
        np.testing.assert_allclose(H, fd, rtol=1e-6, atol=1e-6 * max(1.0, np.abs(H).max()))


@pytest.mark.parametrize("proc", [constant_velocity(1.0), imu_driven(0.5)], ids=["cv", "imu"])
def test_process_jacobians_match_finite_differences(proc):
    rng = np.random.default_rng(2)
    s, u = rng.normal(size=6), rng.normal(size=proc.n_u)
    np.testing.assert_allclose(np.array(proc.F(s, u)), _fd_jacobian(lambda v: proc.f(v, u), s), atol=1e-8)
    if proc.n_u:
        np.testing.assert_allclose(np.array(proc.G(s, u)), _fd_jacobian(lambda v: proc.f(s, v), u), atol=1e-8)


def test_pixel_model_is_the_paper_eq25():
    """A marker straight ahead is at pixel 0; one on the right edge of the FOV at +width/2."""
    meas = marker_pixel(F_PX)
    s = np.array([1.0, 2.0, 0, 0, math.radians(30), 0])
    ahead = np.array([1 + 3 * math.cos(math.radians(30)), 2 + 3 * math.sin(math.radians(30))])
    right = np.array([1 + 3 * math.cos(math.radians(30 - 47)), 2 + 3 * math.sin(math.radians(30 - 47))])
    assert abs(float(meas.h(s, ahead))) < 1e-9
    assert float(meas.h(s, right)) == pytest.approx(960.0, rel=1e-12)


def _linear_measurement():
    """z = X·(x, y): linear in the state, the 'marker' X holding the coefficients."""
    s, m = ca.SX.sym("s", 6), ca.SX.sym("X", 2)
    return _measurement("linear", "m", s, m, m[0] * s[0] + m[1] * s[1], angular=False)


def test_linear_gaussian_case_equals_the_kalman_filter():
    """With a linear model the EKF is the Kalman filter: compare with the textbook recursion."""
    proc, meas = constant_velocity(1.0), _linear_measurement()
    Q = white_acceleration_Q(1.0, 0.3, 0.1)
    F = np.array(proc.F(np.zeros(6), []))
    rng = np.random.default_rng(3)
    x, P = rng.normal(size=6), P0.copy()
    ekf = ExtendedKalmanFilter(proc, meas, x, P, Q, R=0.5)
    for k in range(30):
        ekf.predict()
        x, P = F @ x, F @ P @ F.T + Q
        n = k % 4  # 0..3 measurements: the vector changes size, sometimes empty
        X = rng.normal(size=(n, 2))
        z = rng.normal(size=n)
        ekf.update(z, X)
        if n:
            H = np.column_stack([X, np.zeros((n, 4))])
            R = 0.5 * np.eye(n)
            S = H @ P @ H.T + R
            K = P @ H.T @ np.linalg.inv(S)
            x = x + K @ (z - H @ x)
            P = (np.eye(6) - K @ H) @ P @ (np.eye(6) - K @ H).T + K @ R @ K.T
        np.testing.assert_allclose(ekf.x, x, atol=1e-9)
        np.testing.assert_allclose(ekf.P, P, atol=1e-9)


def test_linear_gaussian_case_equals_filterpy_kalman_filter():
    filterpy = pytest.importorskip("filterpy.kalman")
    proc, meas = constant_velocity(1.0), _linear_measurement()
    Q = white_acceleration_Q(1.0, 0.2, 0.05)
    X = np.array([[1.0, 0.0], [0.0, 1.0], [0.6, -0.8]])
    kf = filterpy.KalmanFilter(dim_x=6, dim_z=3)
    kf.F, kf.Q, kf.P, kf.R = np.array(proc.F(np.zeros(6), [])), Q, P0.copy(), 2.0 * np.eye(3)
    kf.H = np.column_stack([X, np.zeros((3, 4))])
    ekf = ExtendedKalmanFilter(proc, meas, np.zeros(6), P0, Q, R=2.0)
    rng = np.random.default_rng(4)
    for _ in range(25):
        z = rng.normal(size=3)
        kf.predict()
        kf.update(z)
        ekf.predict()
        ekf.update(z, X)
        np.testing.assert_allclose(ekf.x, kf.x.ravel(), atol=1e-9)
        np.testing.assert_allclose(ekf.P, kf.P, atol=1e-9)
        np.testing.assert_allclose(ekf.K, kf.K, atol=1e-9)


@pytest.mark.parametrize("jit", [False, pytest.param(True, marks=pytest.mark.skipif(
    shutil.which("gcc") is None, reason="CasADi's JIT needs a C compiler (gcc)"))], ids=["vm", "jit"])
def test_fast_path_equals_the_numpy_reference(jit):
    proc, meas = imu_driven(1.0), marker_pixel(F_PX)
    Q, U = white_acceleration_Q(1.0, 0.1, 0.02), np.diag([0.01, 0.01, 1e-4])
    x0 = np.array([0.0, 0.0, 0.2, 0.1, 0.3, 0.0])
    fast = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U, jit=jit)
    ref = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U, fast=False)
    rng = np.random.default_rng(5)
    for k in range(15):
        u = rng.normal(scale=0.1, size=3)
        n = [3, 1, 0, 2][k % 4]
        X = RING[[0, 1, 11][:n]] if n != 2 else RING[[0, 11]]
        z = np.array([float(meas.h(fast.x, m)) for m in X]) + rng.normal(size=len(X))
        for f in (fast, ref):
            f.predict(u)
            f.update(z, X)
        np.testing.assert_allclose(fast.x, ref.x, atol=1e-9)
        np.testing.assert_allclose(fast.P, ref.P, atol=1e-12)
        np.testing.assert_allclose(fast.x_prior, ref.x_prior, atol=1e-9)
        if n:
            assert fast.nis == pytest.approx(ref.nis, rel=1e-7, abs=1e-9)
            np.testing.assert_allclose(fast.K, ref.K, atol=1e-9)


def test_angle_innovation_is_wrapped():
    meas = marker_bearing()
    ekf = ExtendedKalmanFilter(constant_velocity(1.0), meas, [0, 0, 0, 0, math.pi - 0.01, 0], P0, np.zeros((6, 6)), R=1e-4)
    X = np.array([[-2.0, -0.001]])  # behind-left, bearing ≈ ±π
    z_true = float(meas.h(ekf.x, X[0]))
    ekf.update([wrap_angle(z_true + 2 * math.pi + 0.001)], X)  # the same angle, one turn away
    assert abs(ekf.y[0] - 0.001) < 1e-9


def test_without_markers_the_filter_only_predicts_and_P_grows():
    proc, meas = constant_velocity(1.0), marker_pixel(F_PX)
    Q = white_acceleration_Q(1.0, 0.2, 0.1)
    F = np.array(proc.F(np.zeros(6), []))
    x, P = np.array([1.0, 2.0, 0.3, -0.1, 0.2, 0.05]), P0.copy()
    ekf = ExtendedKalmanFilter(proc, meas, x, P, Q)
    traces = [np.trace(ekf.P)]
    for _ in range(10):
        ekf.predict()
        ekf.update([], np.empty((0, 2)))
        x, P = F @ x, F @ P @ F.T + Q
        np.testing.assert_allclose(ekf.x, x, atol=1e-12)
        np.testing.assert_allclose(ekf.P, P, atol=1e-12)
        np.testing.assert_allclose(ekf.x_post, ekf.x_prior)
        traces.append(np.trace(ekf.P))
    assert np.all(np.diff(traces) > 0)
    assert np.all(np.diff([np.linalg.eigvalsh(P).min()]) >= 0)


def _ring_flight(rng, steps, Q, R=1.0):
    """Truth from the constant-velocity model itself (process noise Q), markers on a ring of
    radius 4 m around the origin; every marker in front of the camera's 94° FOV is measured."""
    proc, meas = constant_velocity(1.0), marker_pixel(F_PX)
    L = np.linalg.cholesky(Q + 1e-18 * np.eye(6))
    s = np.array([0.0, 0.0, 0.0, 0.0, 0.0, math.radians(20)])
    ekf = ExtendedKalmanFilter(proc, meas, s + np.linalg.cholesky(P0) @ rng.standard_normal(6), P0, Q, R)
    nees, nis, dof, err = [], [], [], []
    for k in range(steps):
        if k:
            s = np.array(proc.f(s, [])).ravel() + L @ rng.standard_normal(6)
            ekf.predict()
        rel = RING - s[:2]
        bearing = wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - s[4])
        X = RING[np.abs(bearing) < math.radians(45)]
        z = np.array([float(meas.h(s, m)) for m in X]) + math.sqrt(R) * rng.standard_normal(len(X))
        ekf.update(z, X)
        e = ekf.x - s
        e[4] = wrap_angle(e[4])
        nees.append(e @ np.linalg.solve(ekf.P, e))
        nis.append(ekf.nis)
        dof.append(len(X))
        err.append(math.hypot(e[0], e[1]))
    return np.array(nees), np.array(nis), np.array(dof), np.array(err)


def test_with_markers_always_in_view_the_error_settles():
    """Spinning in a ring of markers (≥ 1 always in view), the initial error drawn from P0 (≈ 0.25 m
    on average): from 10 s on the mean error is below 3 cm and no run is ever off by 15 cm."""
    Q = white_acceleration_Q(1.0, 0.01, math.radians(0.5))
    errs = np.array([_ring_flight(np.random.default_rng([6, r]), 30, Q)[3] for r in range(20)])
    assert errs[:, 10:].mean() < 0.03
    assert errs[:, 10:].max() < 0.15


def test_nees_and_nis_inside_their_95_percent_bands_on_a_model_matched_simulation():
    Q = white_acceleration_Q(1.0, 0.01, math.radians(0.5))
    runs, steps = 50, 25
    out = [_ring_flight(np.random.default_rng([7, r]), steps, Q) for r in range(runs)]
    nees = np.array([o[0] for o in out]).sum(axis=0)
    nis = np.array([o[1] for o in out]).sum(axis=0)
    dof = np.array([o[2] for o in out]).sum(axis=0)
    # the first few updates are overconfident (P0's 0.2 m against 1 px: the linearisation error of
    # the first fix is larger than its noise); judge the filter after that transient
    nees, nis, dof = nees[5:], nis[5:], dof[5:]
    lo, hi = stats.chi2.ppf([0.025, 0.975], 6 * runs)
    nees_in = np.mean((nees >= lo) & (nees <= hi))
    nis_in = np.mean((nis >= stats.chi2.ppf(0.025, dof)) & (nis <= stats.chi2.ppf(0.975, dof)))
    assert nees_in >= 0.85, nees_in  # 95 % expected; the EKF's linearisation costs a little
    assert nis_in >= 0.85, nis_in


def test_imu_prediction_is_exact_without_corners_and_noise():
    """On a straight, spinning flight the step-averaged IMU inputs reproduce the truth exactly."""
    tr = Trajectory("line", ((0.0, 0.0), (6.0, 2.0)), speed_m_s=0.4, yaw="rotate", yaw_deg=10.0, yaw_rate_deg_s=12.0)
    g = sample_trajectory(tr, dt=0.5)
    proc = imu_driven(0.5)
    s = g.s[0]
    for k in range(len(g) - 1):
        s = np.array(proc.f(s, g.imu[k])).ravel()
        np.testing.assert_allclose(s, g.s[k + 1], atol=1e-9)


def test_reset_filter_repeats_a_fresh_filter_exactly():
    proc, meas = constant_velocity(1.0), marker_pixel(F_PX)
    Q = white_acceleration_Q(1.0, 0.2, 0.1)
    rng = np.random.default_rng(8)
    data = [(rng.normal(size=n), RING[:n]) for n in (2, 0, 1, 3, 2)]

    def run(ekf):
        out = []
        for z, X in data:
            ekf.predict()
            ekf.update(z, X)
            out.append(ekf.x.copy())
        return np.array(out)

    used = ExtendedKalmanFilter(proc, meas, np.ones(6), np.eye(6), Q)
    run(used)
    used.reset(np.zeros(6), P0)
    np.testing.assert_array_equal(run(used), run(ExtendedKalmanFilter(proc, meas, np.zeros(6), P0, Q)))


def test_fused_predict_update_is_invisible_to_the_user():
    """The fast path evaluates predict() lazily, fused with the next update into one in-place
    CasADi call: every way of reading or changing the filter in between gives the numpy
    reference's numbers (prior read before the update, two predicts, Q changed after predict,
    an update without markers, an update without predict, IMU inputs)."""
    proc, meas = imu_driven(1.0), marker_pixel(F_PX)
    Q, U = white_acceleration_Q(1.0, 0.1, 0.02), np.diag([0.01, 0.01, 1e-4])
    x0 = np.array([0.0, 0.0, 0.2, 0.1, 0.3, 0.0])
    fast = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U)
    ref = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U, fast=False)
    rng = np.random.default_rng(11)
    z2 = lambda: rng.normal(scale=30, size=2)  # noqa: E731
    script = [
        ("predict",), ("read",), ("update", 2),          # prior read before the fused update could run
        ("predict",), ("predict",), ("update", 1),        # two predicts: the first is evaluated on its own
        ("predict",), ("Q", 2.0), ("update", 3),          # Q changed after predict: the predict used the old Q
        ("predict",), ("update", 0), ("predict",), ("update", 2),
        ("update", 1),                                    # an update without a predict
        ("predict",), ("update", 2), ("prior",),
    ]
    for op in script:
        u = rng.normal(scale=0.1, size=3)
        data = (z2()[:1] if op[-1] == 1 else rng.normal(scale=30, size=op[1])) if op[0] == "update" else None
        for f in (fast, ref):
            if op[0] == "predict":
                f.predict(u)
            elif op[0] == "update":
                f.update(data, RING[[0, 1, 11][: op[1]]])
            elif op[0] == "Q":
                f.Q = op[1] * Q
        if op[0] in ("predict", "Q"):
            continue  # reading now would evaluate the pending predict: compare after the update
        np.testing.assert_allclose(fast.x, ref.x, atol=1e-9)
        np.testing.assert_allclose(fast.P, ref.P, atol=1e-12)
        np.testing.assert_allclose(fast.x_prior, ref.x_prior, atol=1e-9)
        np.testing.assert_allclose(fast.P_prior, ref.P_prior, atol=1e-12)
        np.testing.assert_allclose(fast.Q, ref.Q)
    # fused for n = 1, 2; the n = 3 update came after Q was set, which evaluated the pending predict
    assert sorted(fast._steps) == [1, 2] and 3 in fast._updates
