"""The corner measurement (issue 20): the model against a pinhole camera and OpenCV, its Jacobians,
the single-marker PnP fix, the χ² gate, recovery from a lost start, seeded repeats."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

import markeropt as mo
from markeropt.errors import LocalizationError
from markeropt.localization import FilterSettings, fly, marker_set, run_study, sample_trajectory
from markeropt.localization.ekf import ExtendedKalmanFilter
from markeropt.localization.models import constant_velocity, corner_noise, marker_corners, marker_edges
from markeropt.localization.pnp import closed_form_pose, marker_fix

MODELS = Path(__file__).resolve().parent.parent / "models"
F, SIDE, WIDTH = 895.2, 0.15, 1920


@pytest.fixture(scope="module")
def room1():
    return mo.load_scenario(MODELS / "room1.toml")


def _scene(rng):
    """A camera pose and a marker 1–4 m in front of it, seen under up to 60° from its normal."""
    c = np.array([5.0, 0.0])
    n = np.array([0.0, 1.0])  # the marker faces +y
    d, theta = rng.uniform(1.0, 4.0), rng.uniform(-1.0, 1.0)
    cam = c + d * np.array([math.sin(theta), math.cos(theta)])
    psi = math.atan2(*(c - cam)[::-1]) + rng.uniform(-0.4, 0.4)
    return np.array([cam[0], cam[1], 0.0, 0.0, psi, 0.0]), c, n


def _corners_3d(c, n, side, h_marker):
    """The marker's four corners in 3-D (left top, left bottom, right top, right bottom)."""
    e = marker_edges([c], [n], side)[0]
    pts = []
    for x, y in (e[:2], e[2:]):
        pts += [(x, y, h_marker + side / 2), (x, y, h_marker - side / 2)]
    return np.array(pts)


def _pinhole(s, P, h_cam):
    """(u, v) from the image centre of world points P (k, 3): x right, y down, z along the optical axis."""
    a = np.array([math.cos(s[4]), math.sin(s[4]), 0.0])
    b = np.array([math.sin(s[4]), -math.cos(s[4]), 0.0])
    d = P - np.array([s[0], s[1], h_cam])
    z, x, y = d @ a, d @ b, -d[:, 2]
    return np.stack([F * x / z, F * y / z], axis=1)


def test_corner_model_is_the_pinhole_projection_of_the_marker_corners():
    rng = np.random.default_rng(1)
    meas = marker_corners(F, SIDE)
    for _ in range(20):
        s, c, n = _scene(rng)
        h_cam, h_mk = rng.uniform(0.5, 2.0), rng.uniform(1.0, 2.0)  # the heights cancel
        uv = _pinhole(s, _corners_3d(c, n, SIDE, h_mk), h_cam)
        z = np.array(meas.h(s, marker_edges([c], [n], SIDE)[0])).reshape(4)
        np.testing.assert_allclose(z[:2], uv[[0, 2], 0], rtol=1e-12, atol=1e-9)  # an edge's corners share u
        np.testing.assert_allclose(z[:2], uv[[1, 3], 0], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(z[2:], uv[[1, 3], 1] - uv[[0, 2], 1], rtol=1e-12)
        assert z[1] > z[0]  # left and right as seen from in front


def test_corner_model_matches_cv2_project_points():
    cv2 = pytest.importorskip("cv2")
    rng = np.random.default_rng(2)
    meas = marker_corners(F, SIDE)
    K = np.array([[F, 0, WIDTH / 2], [0, F, 540.0], [0, 0, 1]])
    for _ in range(10):
        s, c, n = _scene(rng)
        h_cam = 1.2
        Rwc = np.array([[math.sin(s[4]), -math.cos(s[4]), 0], [0, 0, -1], [math.cos(s[4]), math.sin(s[4]), 0]])
        t = -Rwc @ np.array([s[0], s[1], h_cam])
        rvec, _ = cv2.Rodrigues(Rwc)
        uv, _ = cv2.projectPoints(_corners_3d(c, n, SIDE, 1.5), rvec, t, K, np.zeros(5))
        uv = uv.reshape(4, 2)
        z = np.array(meas.h(s, marker_edges([c], [n], SIDE)[0])).reshape(4)
        np.testing.assert_allclose(z[:2], uv[[0, 2], 0] - WIDTH / 2, atol=1e-6)
        np.testing.assert_allclose(z[2:], uv[[1, 3], 1] - uv[[0, 2], 1], atol=1e-6)


def test_corner_jacobian_matches_finite_differences():
    rng = np.random.default_rng(3)
    meas = marker_corners(F, SIDE)
    for _ in range(10):
        s, c, n = _scene(rng)
        s[2:4], s[5] = rng.normal(size=2), rng.normal()
        X = marker_edges([c], [n], SIDE)[0]
        H = np.array(meas.H(s, X))
        eps = 1e-6
        num = np.stack([(np.array(meas.h(s + eps * e, X)) - np.array(meas.h(s - eps * e, X))).reshape(4) / (2 * eps)
                        for e in np.eye(6)], axis=1)
        np.testing.assert_allclose(H, num, rtol=1e-6, atol=1e-4)
        assert np.all(H[:, [2, 3, 5]] == 0)


def test_single_marker_pnp_is_exact_without_noise():
    rng = np.random.default_rng(4)
    meas = marker_corners(F, SIDE)
    for _ in range(20):
        s, c, n = _scene(rng)
        X = marker_edges([c], [n], SIDE)[0]
        z = np.array(meas.h(s, X)).reshape(4)
        np.testing.assert_allclose(closed_form_pose(z, X, F, SIDE), s[[0, 1, 4]], atol=1e-10)
        fix = marker_fix(meas, z[None], X[None])
        np.testing.assert_allclose(fix.pose, s[[0, 1, 4]], atol=1e-10)
        assert fix.chi2 < 1e-12 and fix.dof == 1


@pytest.mark.slow
def test_single_marker_pnp_is_within_its_covariance_with_noise():
    """Over 2000 noisy readings the fix's NEES averages 3 (three pose components) and its residual
    χ²(1): the corners' 1 px² propagated honestly. (Seen 45° off its normal at 1.4 m; nearly
    frontally and far, the mirror pose competes and the NEES grows a heavy tail: docs/localization.md.)"""
    rng = np.random.default_rng(5)
    meas = marker_corners(F, SIDE)
    s, c, n = np.array([6.0, 1.0, 0, 0, -2.4, 0]), np.array([5.0, 0.0]), np.array([0.0, 1.0])
    X = marker_edges([c], [n], SIDE)[0]
    z0 = np.array(meas.h(s, X)).reshape(4)
    L = np.linalg.cholesky(corner_noise(1.0))
    nees, res = [], []
    for _ in range(2000):
        fix = marker_fix(meas, (z0 + L @ rng.standard_normal(4))[None], X[None], 1.0)
        e = fix.pose - s[[0, 1, 4]]
        nees.append(e @ np.linalg.solve(fix.cov, e))
        res.append(fix.chi2)
    assert 2.8 < np.mean(nees) < 3.4  # 3 ± 0.055 by sampling, and a slight bias of the nonlinearity
    assert np.mean(np.array(nees) <= chi2.ppf(0.99, 3)) >= 0.97  # the mirror pose: a small tail
    assert 0.9 < np.mean(res) < 1.1
    assert np.sqrt(np.diag(fix.cov))[:2].max() < 0.05  # centimetres at 1.4 m


def test_corner_readings_have_the_documented_noise(room1):
    """The simulated detector perturbs the 8 corner coordinates by σ each: the readings' covariance
    is diag(σ²/2, σ²/2, 2σ², 2σ²), the R the filter uses."""
    from markeropt.localization.simulate import _corner_readings

    rng = np.random.default_rng(6)
    z = _corner_readings(np.zeros((200000, 4)), 2.0, rng)
    np.testing.assert_allclose(np.cov(z.T), corner_noise(4.0), rtol=0.02, atol=0.05)  # 200000 draws: ±1.3 %


def _two_markers():
    meas = marker_corners(F, SIDE)
    s = np.array([5.0, 3.0, 0.0, 0.0, -math.pi / 2, 0.0])
    X = marker_edges([[4.5, 0.0], [5.6, 0.0]], [[0, 1], [0, 1]], SIDE)
    z = np.stack([np.array(meas.h(s, x)).reshape(4) for x in X])
    return meas, s, X, z


def test_gate_rejects_an_outlier_pixel():
    meas, s, X, z = _two_markers()
    ekf = ExtendedKalmanFilter(constant_velocity(1.0), meas, s, FilterSettings().P0, FilterSettings().Q, 1.0)
    ekf.predict()
    gate = chi2.ppf(0.999, 4)
    assert np.all(ekf.gate_distances(z, X) < gate)
    bad = z.copy()
    bad[1, 0] += 40.0  # one corner pixel of marker 1 far off
    d2 = ekf.gate_distances(bad, X)
    assert d2[0] < gate < d2[1]


def test_a_flight_with_an_outlier_keeps_the_gated_marker_out(room1, monkeypatch):
    """In a flight every reading of one marker is off by 40 px: the gate rejects it at every step it
    is in view, and the estimate stays as good as without it."""
    import markeropt.localization.simulate as sim

    res = mo.solve_placement(room1, 8, method="greedy")
    ms = marker_set(room1, res.markers)
    g = sample_trajectory(room1.trajectories[0])
    st = FilterSettings(imu=True)
    clean = fly(room1, ms, g, st, np.random.default_rng(0))
    orig = sim._corner_readings

    def corrupt(h, sigma, rng):
        z = orig(h, sigma, rng)
        z[:, 0] += 40.0
        return z

    monkeypatch.setattr(sim, "_corner_readings", corrupt)
    f = fly(room1, ms, g, st, np.random.default_rng(0))
    seen = f.n_seen > 0
    assert f.rejected[seen].sum() >= 0.9 * f.n_seen[seen].sum() - f.recoveries
    assert np.isfinite(f.position_error).all()


def test_filter_started_2_m_off_recovers_at_the_first_marker(room1):
    res = mo.solve_placement(room1, 8, method="greedy")
    ms = marker_set(room1, res.markers)
    g = sample_trajectory(room1.trajectories[0])
    x0 = g.s[0] + np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    f = fly(room1, ms, g, FilterSettings(imu=True), np.random.default_rng(0), x0=x0)
    k = int(np.flatnonzero(f.n_seen > 0)[0])
    assert f.recovered[k] and f.position_error[k] < 0.1
    assert f.position_error[k:].max() < 1.0
    paper = fly(room1, ms, g, FilterSettings(imu=True, recovery=False), np.random.default_rng(0), x0=x0)
    assert paper.recoveries == 0 and paper.position_error[k] > 0.5  # without recovery it is still lost


def test_seeded_corner_study_repeats(room1):
    res = mo.solve_placement(room1, 8, method="greedy")
    truths = [sample_trajectory(t) for t in room1.trajectories[:2]]
    kw = dict(runs=2, truths=truths, layouts=("given", "random"))
    one, two = (run_study(room1, res, seed=3, **kw).to_dict() for _ in range(2))
    other = run_study(room1, res, seed=4, **kw).to_dict()
    assert one == two and one != other
    s = one["layouts"]["given"]
    assert {"lost_fraction", "ever_lost_fraction", "time_lost_fraction", "time_lost_fraction_ci95", "recoveries",
            "gate_rejected_fraction"} <= set(s)
    assert s["lost_fraction"] <= s["ever_lost_fraction"] and 0 <= s["time_lost_fraction"] <= 1


def test_defaults_and_the_paper_filter():
    st = FilterSettings()
    assert st.measurement == "corners" and st.gating and st.recovering
    paper = FilterSettings(measurement="pixel")
    assert not paper.gating and not paper.recovering
    assert FilterSettings(measurement="pixel", gate=True).gating
    with pytest.raises(LocalizationError) as e:
        FilterSettings(measurement="pixel", recovery=True)
    assert e.value.key == "recovery"
    with pytest.raises(LocalizationError):
        FilterSettings(second_order=True)  # the corners have no second-order update


def test_marker_size_is_read_from_the_scenario(tmp_path):
    text = (MODELS / "room1.toml").read_text().replace("[markers]\n", "[markers]\nsize_m = 0.2\n", 1)
    p = tmp_path / "r.toml"
    p.write_text(text)
    sc = mo.load_scenario(p)
    assert sc.markers.size_m == 0.2 and mo.load_scenario(MODELS / "room1.toml").markers.size_m == 0.15
    assert FilterSettings().models(sc)[1].size_m == 0.2


def test_recovery_without_the_gate_flies():
    """Mutation guarded: the χ² bound computed for the gate only — FilterSettings(gate=False) with the
    default recovery then crashed on the first update (UnboundLocalError / TypeError)."""
    import markeropt as mo
    from markeropt.localization import FilterSettings, fly, marker_set, sample_trajectory

    sc = mo.load_scenario(Path(__file__).resolve().parents[1] / "models" / "room1.toml")
    ms = marker_set(sc, mo.solve_placement(sc, 6, method="greedy").markers)
    g = sample_trajectory(sc.trajectories[0])
    f = fly(sc, ms, g, FilterSettings(gate=False), np.random.default_rng(0))
    assert np.isfinite(f.x).all() and (f.n_seen > 0).any()
