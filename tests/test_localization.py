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

from markeropt.localization import (ExtendedKalmanFilter, constant_velocity, imu_driven, marker_bearing, marker_pixel,
                                    marker_pixel_implicit)
from markeropt.errors import LocalizationError
from markeropt.localization.imu import preintegrate, read_imu
from markeropt.localization.models import _measurement, white_acceleration_Q, wrap_angle
from markeropt.localization.trajectory import sample_trajectory
from markeropt.model.scenario import Trajectory

F_PX = 960 / math.tan(math.radians(47))  # the paper's camera: 1920 px, 94° FOV
P0 = np.diag([0.04, 0.04, 0.02, 0.02, math.radians(1) ** 2, math.radians(0.5) ** 2])
U_IMU = np.diag([1e-4, 1e-4, 0.01, 0.01, 1e-4, 1e-3])  # a preintegrated input's noise (IMU model)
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


def test_implicit_pixel_equation_vanishes_at_the_pixel_and_carries_its_noise():
    """c(s; X, z) = f·x_C − z·z_C: zero at the noise-free pixel h(s) (the same h as eq. 25's model),
    −z_C·v for a reading z = h(s) + v, and ∂c/∂s matches finite differences."""
    imp, exp = marker_pixel_implicit(F_PX), marker_pixel(F_PX)
    rng = np.random.default_rng(4)
    for _ in range(5):
        s = np.r_[rng.uniform(-1, 1, 2), rng.normal(size=2), rng.uniform(-0.6, 0.6), rng.normal()]
        X = np.array([3.0, 0.0]) + rng.uniform(-1, 1, 2)
        z = float(exp.h(s, X))
        assert float(imp.h(s, X)) == z
        assert abs(float(imp.c(s, X, z))) < 1e-9
        z_c = math.cos(s[4]) * (X[0] - s[0]) + math.sin(s[4]) * (X[1] - s[1])  # depth along the optical axis
        assert float(imp.c(s, X, z + 2.5)) == pytest.approx(-z_c * 2.5, rel=1e-9)
        C = np.array(imp.c_s(s, X, z + 2.5))
        np.testing.assert_allclose(C, _fd_jacobian(lambda v: imp.c(v, X, z + 2.5), s), rtol=1e-6, atol=1e-6 * np.abs(C).max())
    assert imp.implicit and not exp.implicit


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
    Q, U = white_acceleration_Q(1.0, 0.1, 0.02), U_IMU
    x0 = np.array([0.0, 0.0, 0.2, 0.1, 0.3, 0.0])
    fast = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U, jit=jit)
    ref = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U, fast=False)
    rng = np.random.default_rng(5)
    for k in range(15):
        u = rng.normal(scale=0.1, size=6)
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
    traces, eig_min = [np.trace(ekf.P)], [np.linalg.eigvalsh(ekf.P).min()]
    for _ in range(10):
        ekf.predict()
        ekf.update([], np.empty((0, 2)))
        x, P = F @ x, F @ P @ F.T + Q
        np.testing.assert_allclose(ekf.x, x, atol=1e-12)
        np.testing.assert_allclose(ekf.P, P, atol=1e-12)
        np.testing.assert_allclose(ekf.x_post, ekf.x_prior)
        traces.append(np.trace(ekf.P))
        eig_min.append(np.linalg.eigvalsh(ekf.P).min())
    assert np.all(np.diff(traces) > 0)
    # Mutation guarded: the old `np.diff([single value])` was empty, so this held for any P; now the
    # smallest eigenvalue must grow at every blind step (P stays positive definite and only grows)
    assert eig_min[0] > 0 and np.all(np.diff(eig_min) > 0), eig_min


def _ring_flight(rng, steps, Q, R=1.0, iterations=1):
    """Truth from the constant-velocity model itself (process noise Q), markers on a ring of
    radius 4 m around the origin; every marker in front of the camera's 94° FOV is measured."""
    proc, meas = constant_velocity(1.0), marker_pixel(F_PX)
    L = np.linalg.cholesky(Q + 1e-18 * np.eye(6))
    s = np.array([0.0, 0.0, 0.0, 0.0, 0.0, math.radians(20)])
    ekf = ExtendedKalmanFilter(proc, meas, s + np.linalg.cholesky(P0) @ rng.standard_normal(6), P0, Q, R,
                               iterations=iterations)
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
    # seed [7, r] gives 0.90 and 0.90 (18 of the 20 judged steps); a consistent filter scores 0.95 on
    # average. Tight on purpose: one step more outside its band fails (the old 0.85 allowed it).
    assert nees_in >= 0.90, nees_in
    assert nis_in >= 0.90, nis_in


def _imu_steps(g, dt):
    """The study's preintegrated IMU inputs of a noise-free flight and the states they predict."""
    proc = imu_driven(dt)
    u, _ = preintegrate(g.acc, g.gyro, dt, 0.05, math.radians(0.5))
    return np.array([np.array(proc.f(g.s[k], u[k])).ravel() for k in range(len(g) - 1)])


def test_imu_prediction_is_exact_without_corners_and_noise():
    """On a straight, spinning flight the preintegrated noise-free readings reproduce the truth exactly."""
    tr = Trajectory("line", ((0.0, 0.0), (6.0, 2.0)), speed_m_s=0.4, yaw="rotate", yaw_deg=10.0, yaw_rate_deg_s=12.0)
    g = sample_trajectory(tr, dt=0.5)
    np.testing.assert_allclose(_imu_steps(g, 0.5), g.s[1:], atol=1e-9)


def test_imu_prediction_converges_on_flights_with_corners():
    """Through the arcs the midpoint rule errs only where the acceleration jumps (an arc's ends):
    first order in the IMU period, millimetres at 100 Hz against centimetres of noise per step."""
    tr = Trajectory("loop", ((1.0, 1.0), (5.0, 1.0), (5.0, 5.0), (1.0, 5.0)), speed_m_s=0.5, yaw="tangent")
    errs = []
    for rate in (100.0, 1000.0):
        g = sample_trajectory(tr, dt=1.0, imu_rate_hz=rate)
        e = np.abs(_imu_steps(g, 1.0) - g.s[1:])
        e[:, 4] = np.abs(wrap_angle(e[:, 4]))
        errs.append(e.max(axis=0))
    assert errs[0][:2].max() < 2e-3 and errs[0][2:4].max() < 4e-3 and errs[0][4] < 1e-5  # m, m/s, rad
    assert (errs[1] <= errs[0] / 3 + 1e-12).all()  # 10× the rate: several times smaller (first order)


def test_preintegrated_covariance_matches_monte_carlo():
    """U of one step (readings on an arc, turning camera) is the covariance of the preintegrated
    input over draws of the readings' white noise, in every entry of the 6 × 6 matrix."""
    tr = Trajectory("arc", ((0.0, 0.0), (3.0, 0.0), (3.0, 3.0)), speed_m_s=0.5, yaw="tangent")
    g = sample_trajectory(tr, dt=1.0, imu_rate_hz=50.0)
    k = int(np.argmax(np.abs(g.gyro).mean(axis=1)))  # the step that turns most
    draws = 20000
    acc, gyro = read_imu(np.repeat(g.acc[k:k + 1], draws, 0), np.repeat(g.gyro[k:k + 1], draws, 0), 1.0, 0.05,
                         math.radians(0.5), np.random.default_rng(4))
    u, U = preintegrate(acc, gyro, 1.0, 0.05, math.radians(0.5))
    C = np.cov(u.T)
    scale = np.sqrt(np.outer(np.diag(C), np.diag(C)))
    np.testing.assert_allclose(U.mean(axis=0) / scale, C / scale, atol=0.04)  # correlations to ±0.04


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
    Q, U = white_acceleration_Q(1.0, 0.1, 0.02), U_IMU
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
        u = rng.normal(scale=0.1, size=6)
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
    assert sorted(fast._steps) == [(1, 1), (2, 1)] and (3, 1) in fast._updates  # by (n, iterations)


# ------------------------------------------------------------------ the iterated EKF (IEKF)
def _pixel_flight_inputs(rng, steps):
    """Marker subsets of varying size (0–3) from the ring and pixel readings around them."""
    sets = [RING[[0, 1, 11]], RING[[0]], RING[:0], RING[[0, 11]], RING[[1, 2]]]
    return [(sets[k % len(sets)], rng.normal(scale=40.0, size=len(sets[k % len(sets)]))) for k in range(steps)]


@pytest.mark.parametrize("fast", [True, False], ids=["fast", "numpy"])
def test_iterated_update_with_one_iteration_is_the_ekf(fast):
    """iterations=1 is one linearisation at the prior: the very EKF update (≤ 1e-12), whether set on
    the filter or per call, fused with the predict or not."""
    proc, meas = imu_driven(1.0), marker_pixel(F_PX)
    Q, U = white_acceleration_Q(1.0, 0.1, 0.02), U_IMU
    x0 = np.array([0.2, -0.1, 0.1, 0.0, 0.3, 0.01])
    ekf = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U, fast=fast)
    one = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U, fast=fast, iterations=1)
    per_call = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U, fast=fast, iterations=4)
    rng = np.random.default_rng(11)
    for X, z in _pixel_flight_inputs(rng, 12):
        u = rng.normal(scale=0.1, size=6)
        for f in (ekf, one, per_call):
            f.predict(u)
        ekf.update(z, X)
        one.update(z, X)
        per_call.update(z, X, iterations=1)
        for f in (one, per_call):
            np.testing.assert_allclose(f.x, ekf.x, rtol=0, atol=1e-12)
            np.testing.assert_allclose(f.P, ekf.P, rtol=0, atol=1e-12)
            if len(z):
                assert f.nis == ekf.nis


def test_iterated_update_on_a_linear_model_is_the_kalman_filter():
    """With a linear measurement the Gauss–Newton iterations stop at the first: the IEKF with 5
    iterations is the Kalman filter (the textbook recursion)."""
    proc, meas = constant_velocity(1.0), _linear_measurement()
    Q = white_acceleration_Q(1.0, 0.3, 0.1)
    F = np.array(proc.F(np.zeros(6), []))
    rng = np.random.default_rng(12)
    x, P = rng.normal(size=6), P0.copy()
    iekf = ExtendedKalmanFilter(proc, meas, x, P, Q, R=0.5, iterations=5)
    for k in range(20):
        iekf.predict()
        x, P = F @ x, F @ P @ F.T + Q
        n = k % 4
        X, z = rng.normal(size=(n, 2)), rng.normal(size=n)
        iekf.update(z, X)
        if n:
            H = np.column_stack([X, np.zeros((n, 4))])
            R = 0.5 * np.eye(n)
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            x = x + K @ (z - H @ x)
            P = (np.eye(6) - K @ H) @ P @ (np.eye(6) - K @ H).T + K @ R @ K.T
        np.testing.assert_allclose(iekf.x, x, atol=1e-9)
        np.testing.assert_allclose(iekf.P, P, atol=1e-9)


def test_iterated_update_is_gauss_newton_on_the_map_cost():
    """One pixel update from a far-off prior (P0's 0.2 m against 1 px): the IEKF's estimate is the
    minimiser of the MAP cost ½‖x − x⁻‖²_{P⁻⁻¹} + ½‖z − h(x)‖²_{R⁻¹} (its gradient vanishes, scipy's
    minimiser agrees), where the EKF's single step is not; fast path and numpy reference agree."""
    from scipy.optimize import minimize

    proc, meas = constant_velocity(1.0), marker_pixel(F_PX)
    X = RING[[0, 1, 11]]
    truth = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    x_prior = truth + np.array([0.35, -0.3, 0.1, 0.0, math.radians(2.0), 0.0])
    z = np.array([float(meas.h(truth, m)) for m in X]) + np.array([0.5, -1.0, 0.3])
    Pi = np.linalg.inv(P0)

    def cost(x):
        r = z - np.array([float(meas.h(x, m)) for m in X])
        return 0.5 * (x - x_prior) @ Pi @ (x - x_prior) + 0.5 * r @ r

    def grad(x):
        r = z - np.array([float(meas.h(x, m)) for m in X])
        H = np.vstack([np.array(meas.H(x, m)).reshape(1, 6) for m in X])
        return Pi @ (x - x_prior) - H.T @ r

    best = minimize(cost, x_prior, jac=grad, method="BFGS", options={"gtol": 1e-10}).x
    out = {}
    for it in (1, 8):
        for fast in (True, False):
            f = ExtendedKalmanFilter(proc, meas, x_prior, P0, np.zeros((6, 6)), 1.0, fast=fast, iterations=it)
            f.update(z, X)
            out[it, fast] = f.x.copy(), f.P.copy()
        np.testing.assert_allclose(out[it, True][0], out[it, False][0], atol=1e-10)
        np.testing.assert_allclose(out[it, True][1], out[it, False][1], atol=1e-14)
    g_iekf, g_ekf = np.linalg.norm(grad(out[8, True][0])), np.linalg.norm(grad(out[1, True][0]))
    assert g_iekf < 1e-6 * g_ekf, (g_iekf, g_ekf)
    np.testing.assert_allclose(out[8, True][0], best, atol=1e-6)
    assert cost(out[8, True][0]) < cost(out[1, True][0])


def test_iterations_must_be_a_whole_number_of_at_least_one():
    with pytest.raises(LocalizationError, match="iterations"):
        ExtendedKalmanFilter(constant_velocity(1.0), marker_pixel(F_PX), np.zeros(6), P0, np.eye(6), iterations=0)


def test_iterated_ekf_is_consistent_from_the_first_fix_on_a_model_matched_simulation():
    """The model-matched ring flight of the EKF consistency test, judged from step 0: the EKF's
    first fixes are overconfident (run-averaged NEES above its band at each of the first 5 steps —
    measured ≈ 32, 37, 12, 8, 7 per run against 6), the IEKF's (3 iterations) are not — its NEES is
    inside the band at each of them and at ≥ 85 % of all 25 steps (measured 92 %, the EKF 72 %),
    its NIS at ≥ 90 % (96 %)."""
    Q = white_acceleration_Q(1.0, 0.01, math.radians(0.5))
    runs, steps = 50, 25
    lo, hi = stats.chi2.ppf([0.025, 0.975], 6 * runs)
    inside = {}
    for it in (1, 3):
        out = [_ring_flight(np.random.default_rng([7, r]), steps, Q, iterations=it) for r in range(runs)]
        nees = np.array([o[0] for o in out]).sum(axis=0)
        nis = np.array([o[1] for o in out]).sum(axis=0)
        dof = np.array([o[2] for o in out]).sum(axis=0)
        inside[it] = ((nees >= lo) & (nees <= hi), nees > hi,
                      (nis >= stats.chi2.ppf(0.025, dof)) & (nis <= stats.chi2.ppf(0.975, dof)))
    assert inside[1][1][:5].all()  # the EKF: overconfident first fixes
    assert inside[3][0][:5].all()
    # the seed gives 0.92 (23 of 25 steps) and 0.96 (24 of 25): one step fewer inside fails
    assert inside[3][0].mean() >= 0.92, inside[3][0].mean()
    assert inside[3][2].mean() >= 0.96, inside[3][2].mean()


# ------------------------------------------------------------------ the batch first fix
def test_batch_first_fix_on_a_linear_model_is_the_kalman_filter():
    """With a linear measurement the MAP of steps 0 … k is Gaussian: its last state and covariance
    are the Kalman filter's at step k (≤ 1e-12), with 0–3 measurements per step and process noise."""
    from markeropt.localization.first_fix import batch_fix

    proc, meas = constant_velocity(1.0), _linear_measurement()
    Q = white_acceleration_Q(1.0, 0.3, 0.1)
    rng = np.random.default_rng(3)
    x0 = rng.normal(size=6)
    kf = ExtendedKalmanFilter(proc, meas, x0, P0, Q, R=0.5)
    us, zs, Xs, theta = [], [], [], None
    for k in range(8):
        if k:
            kf.predict()
            us.append(np.zeros(0))
        n = k % 4
        Xs.append(rng.normal(size=(n, 2)))
        zs.append(rng.normal(size=n))
        kf.update(zs[-1], Xs[-1])
        states, P_k, theta = batch_fix(proc, meas, x0, P0, Q, None, 0.5, us, zs, Xs, guess=theta)
        assert states.shape == (k + 1, 6)
        np.testing.assert_allclose(states[-1], kf.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(P_k, kf.P, rtol=0, atol=1e-12)


def test_batch_first_fix_of_one_step_is_the_converged_iterated_update():
    """A window of one step is the MAP of one update: the IEKF's, iterated to convergence."""
    from markeropt.localization.first_fix import batch_fix

    proc, meas = constant_velocity(1.0), marker_pixel(F_PX)
    X = RING[[0, 1]]
    x_prior = np.array([0.3, -0.25, 0.1, 0.0, math.radians(1.5), 0.0])
    z = np.array([float(meas.h(np.zeros(6), m)) for m in X]) + np.array([0.4, -0.8])
    iekf = ExtendedKalmanFilter(proc, meas, x_prior, P0, np.zeros((6, 6)), 1.0, iterations=30)
    iekf.update(z, X)
    states, P_k, _ = batch_fix(proc, meas, x_prior, P0, np.zeros((6, 6)), None, 1.0, [], [z], [X])
    np.testing.assert_allclose(states[0], iekf.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(P_k, iekf.P, rtol=1e-6, atol=1e-14)


_JIT = pytest.mark.skipif(shutil.which("gcc") is None, reason="CasADi's JIT needs a C compiler (gcc)")


@pytest.mark.parametrize("kw", [{"iterations": 4}, {"second_order": True}, pytest.param({"second_order": True, "jit": True}, marks=_JIT),
                                {"implicit": True}, {"implicit": True, "iterations": 3}, {"implicit": True, "second_order": True}],
                         ids=["iekf4", "second-order", "second-order-jit", "implicit", "implicit-iekf3", "implicit-second-order"])
def test_update_variants_fused_with_the_predict_equal_the_numpy_reference(kw):
    """The IEKF's k iterations, the second-order update and the implicit pixel equation (with
    either) inside the fused, in-place predict + update Function give the numpy reference's numbers
    (IMU model, 0–3 markers per step)."""
    kw = dict(kw)
    proc, meas = imu_driven(1.0), (marker_pixel_implicit if kw.pop("implicit", False) else marker_pixel)(F_PX)
    Q, U = white_acceleration_Q(1.0, 0.1, 0.02), U_IMU
    x0 = np.array([0.1, 0.0, 0.2, 0.1, 0.3, 0.0])
    fast = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U, **kw)
    ref = ExtendedKalmanFilter(proc, meas, x0, P0, Q, 1.0, U, fast=False, **{k: v for k, v in kw.items() if k != "jit"})
    rng = np.random.default_rng(13)
    for X, z in _pixel_flight_inputs(rng, 15):
        u = rng.normal(scale=0.1, size=6)
        for f in (fast, ref):
            f.predict(u)
            f.update(z, X)
        np.testing.assert_allclose(fast.x, ref.x, atol=1e-9)
        np.testing.assert_allclose(fast.P, ref.P, atol=1e-12)
        if len(z):
            assert fast.nis == pytest.approx(ref.nis, rel=1e-7, abs=1e-9)
            np.testing.assert_allclose(fast.K, ref.K, atol=1e-9)
    assert any(k[1] == kw.get("iterations", 1) for k in fast._steps)  # the fused path was taken


@pytest.mark.parametrize("fast", [True, False], ids=["fast", "numpy"])
def test_implicit_update_with_a_known_yaw_conditions_the_prior_on_the_measured_ray(fast):
    """With the yaw known, the set of positions consistent with a pixel is a straight line, the ray
    from the marker at the measured angle, so the exact posterior is the Gaussian prior conditioned
    on that line. The implicit update is that conditioning (≤ 1e-9 with a noise-free pixel and
    R → 0), the prior's mean 1σ off along the ray and 0.6σ to its side. The EKF update of z − h(s)
    linearises at the prior mean instead: its information direction is turned by the angle under
    which the offset is seen from the marker, and with a 1 px² noise the truth lies far outside its
    posterior (NEES of position and velocity > 100; the implicit update's below the prior's)."""
    truth = np.array([0.0, 0.0, 0.0, 0.0, math.radians(20), 0.0])
    X = np.array([[2.5, 1.4]])
    ray = (X[0] - truth[:2]) / np.linalg.norm(X[0] - truth[:2])
    P = np.diag([0.25, 0.25, 0.02, 0.02, 0.0, 0.0])  # 0.5 m position σ, the yaw (and ω) exactly known
    P[0, 2] = P[2, 0] = P[1, 3] = P[3, 1] = 0.05  # position–velocity correlation, as after some predicts
    x = truth.copy()
    x[:2] -= 0.5 * ray  # 1σ closer to the marker, on the ray
    x[:2] += 0.3 * np.array([-ray[1], ray[0]])  # and 30 cm to its side
    z = np.array([float(marker_pixel(F_PX).h(truth, X[0]))])
    R = 1e-12
    # the exact posterior: N(x, P) conditioned on nᵀ(p − X) = 0, n the normal of the ray
    n = np.r_[-ray[1], ray[0], 0.0, 0.0, 0.0, 0.0]
    gain = P @ n / (n @ P @ n)
    m_exact = x - gain * (n[:2] @ (x[:2] - X[0]))
    P_exact = P - np.outer(gain, n @ P)
    imp = ExtendedKalmanFilter(constant_velocity(1.0), marker_pixel_implicit(F_PX), x, P, np.zeros((6, 6)), R, fast=fast)
    imp.update(z, X)
    np.testing.assert_allclose(imp.x, m_exact, atol=1e-9)
    np.testing.assert_allclose(imp.P, P_exact, atol=1e-9)
    # with the paper's 1 px² noise, the NEES of the position and velocity (yaw known: P singular there)
    e = (x - truth)[:4]
    nees = {"prior": e @ np.linalg.solve(P[:4, :4], e)}  # 2.72
    for name, meas in (("implicit", marker_pixel_implicit(F_PX)), ("ekf", marker_pixel(F_PX))):
        f = ExtendedKalmanFilter(constant_velocity(1.0), meas, x, P, np.zeros((6, 6)), 1.0, fast=fast)
        f.update(z, X)
        e = (f.x - truth)[:4]
        nees[name] = e @ np.linalg.solve(f.P[:4, :4], e)
    assert nees["implicit"] < nees["prior"] and nees["ekf"] > 100, nees  # 2.36 and 171
    # the second-order z − h(s) update counts the curvature as noise: not overconfident here, but its
    # σ across the ray is many times what the pixel supports (86 mm against 3.7 mm)
    so = ExtendedKalmanFilter(constant_velocity(1.0), marker_pixel(F_PX), x, P, np.zeros((6, 6)), 1.0, fast=fast,
                              second_order=True)
    so.update(z, X)
    imp = ExtendedKalmanFilter(constant_velocity(1.0), marker_pixel_implicit(F_PX), x, P, np.zeros((6, 6)), 1.0, fast=fast)
    imp.update(z, X)
    across = n[:2] @ so.P[:2, :2] @ n[:2], n[:2] @ imp.P[:2, :2] @ n[:2]
    assert math.sqrt(across[0]) > 10 * math.sqrt(across[1]), across


@pytest.mark.parametrize("second_order", [False, True], ids=["first-order", "second-order"])
@pytest.mark.parametrize("fast", [True, False], ids=["fast", "numpy"])
def test_implicit_update_noise_is_the_pixel_noise_scaled_by_the_depth(fast, second_order):
    """The pseudo-measurement of marker i carries −z_C,i·v_i: with a full pixel covariance R (two
    markers, correlated readings) S = H P Hᵀ + R ∘ (a aᵀ) with a = −z_C at the prior, and with the
    second-order update + R ∘ (A P Aᵀ) (A = ∂a/∂s) + T (T_ij = ½ tr(Cᵢᵢ P Cⱼⱼ P), Cᵢᵢ = ∂²cᵢ/∂s²
    by finite differences of ∂c/∂s), the innovation −c(x⁻) − ½ tr(Cᵢᵢ P) — all computed here by hand."""
    meas = marker_pixel_implicit(F_PX)
    x = np.array([0.3, -0.2, 0.1, 0.0, 0.25, 0.02])
    A_ = np.random.default_rng(8).normal(size=(6, 6))
    P = 0.01 * (A_ @ A_.T) + 0.01 * np.eye(6)
    X = np.array([[3.0, 1.0], [2.5, -0.8]])
    z = np.array([120.0, -310.0])
    R = np.array([[1.0, 0.3], [0.3, 2.0]])
    ekf = ExtendedKalmanFilter(constant_velocity(1.0), meas, x, P, np.zeros((6, 6)), 1.0, fast=fast, second_order=second_order)
    ekf.update(z, X, R=R)
    c, s_ = math.cos(x[4]), math.sin(x[4])
    z_c = np.array([c * (m[0] - x[0]) + s_ * (m[1] - x[1]) for m in X])
    dz_c = np.array([[-c, -s_, 0, 0, -s_ * (m[0] - x[0]) + c * (m[1] - x[1]), 0] for m in X])  # ∂z_C/∂s
    H = np.vstack([np.array(meas.c_s(x, m, zi)).reshape(6) for m, zi in zip(X, z)])
    noise = R * np.outer(z_c, z_c)  # S − H P Hᵀ: compared apart, H P Hᵀ (≈ f²·P) would hide it
    y = -np.array([float(meas.c(x, m, zi)) for m, zi in zip(X, z)])
    if second_order:
        noise = noise + R * (dz_c @ P @ dz_c.T)
        C2 = [_fd_jacobian(lambda v: np.array(meas.c_s(v, m, zi)).ravel(), x) for m, zi in zip(X, z)]
        noise = noise + np.array([[0.5 * np.trace(A @ P @ B @ P) for B in C2] for A in C2])
        y = y - np.array([0.5 * np.trace(A @ P) for A in C2])
    np.testing.assert_allclose(ekf.H, H, rtol=1e-12)
    np.testing.assert_allclose(ekf.S - H @ P @ H.T, noise, rtol=1e-5)
    np.testing.assert_allclose(ekf.y, y, rtol=1e-6, atol=1e-6)


# ------------------------------------------------------------- the second-order update
def _quadratic_measurement():
    """z = x² + x·y + 0.5·ψ² − vx: quadratic in the state ('marker' X unused)."""
    s, m = ca.SX.sym("s", 6), ca.SX.sym("X", 2)
    return _measurement("quadratic", "m", s, m, s[0] ** 2 + s[0] * s[1] + 0.5 * s[4] ** 2 - s[2] + 0 * m[0], angular=False)


@pytest.mark.parametrize("fast", [True, False], ids=["fast", "numpy"])
def test_second_order_update_has_the_exact_moments_of_a_quadratic_measurement(fast):
    """For quadratic h and x ~ N(x⁻, P⁻), the second-order update's predicted measurement
    z − y and its S − R are exactly E[h(x)] and Cov[h(x)] — checked against 10⁶ samples — and the
    gain is the one those moments give."""
    meas = _quadratic_measurement()
    x = np.array([0.4, -0.3, 0.2, 0.1, 0.5, 0.0])
    A = np.random.default_rng(1).normal(size=(6, 6))
    P = 0.05 * (A @ A.T) + 0.01 * np.eye(6)
    ekf = ExtendedKalmanFilter(constant_velocity(1.0), meas, x, P, np.zeros((6, 6)), R=0.01, fast=fast, second_order=True)
    X = np.zeros((2, 2))  # two identical readings: S is 2 × 2, its off-diagonal the same covariance
    ekf.update(np.array([0.3, 0.2]), X)
    draws = np.random.default_rng(2).multivariate_normal(x, P, size=1_000_000)
    h = draws[:, 0] ** 2 + draws[:, 0] * draws[:, 1] + 0.5 * draws[:, 4] ** 2 - draws[:, 2]
    mean, var = h.mean(), h.var()
    np.testing.assert_allclose(np.array([0.3, 0.2]) - ekf.y, [mean, mean], rtol=0, atol=4 * h.std() / 1000)
    np.testing.assert_allclose(ekf.S - 0.01 * np.eye(2), np.full((2, 2), var), rtol=0.01)
    H = np.array(meas.H(x, X[:, 0])).reshape(1, 6)
    np.testing.assert_allclose(ekf.K, np.tile(P @ H.T, 2) @ np.linalg.inv(ekf.S), rtol=1e-9, atol=1e-12)


def test_second_order_update_of_a_linear_measurement_is_the_ekf():
    proc, meas = constant_velocity(1.0), _linear_measurement()
    Q = white_acceleration_Q(1.0, 0.3, 0.1)
    a = ExtendedKalmanFilter(proc, meas, np.ones(6), P0, Q, R=0.5)
    b = ExtendedKalmanFilter(proc, meas, np.ones(6), P0, Q, R=0.5, second_order=True)
    rng = np.random.default_rng(6)
    for n in (2, 0, 1, 3):
        X, z = rng.normal(size=(n, 2)), rng.normal(size=n)
        for f in (a, b):
            f.predict()
            f.update(z, X)
        np.testing.assert_allclose(b.x, a.x, atol=1e-12)
        np.testing.assert_allclose(b.P, a.P, atol=1e-12)


def test_second_order_update_is_not_iterated():
    proc, meas = constant_velocity(1.0), marker_pixel(F_PX)
    with pytest.raises(LocalizationError, match="iterations=1"):
        ExtendedKalmanFilter(proc, meas, np.zeros(6), P0, np.eye(6), iterations=3, second_order=True)
    ekf = ExtendedKalmanFilter(proc, meas, np.zeros(6), P0, np.eye(6), second_order=True)
    with pytest.raises(LocalizationError, match="iterations must be 1"):
        ekf.update(np.zeros(1), RING[:1], iterations=2)
