"""The marginalised particle filter (markeropt.localization.particle): its geometry is the CasADi
models', its prediction the exact one, its first fix the exact posterior's, and it takes the EKF's
place in the flights without changing their noise."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import markeropt as mo
from markeropt.errors import LocalizationError
from markeropt.localization import FilterSettings, sample_trajectory
from markeropt.localization.ekf import ExtendedKalmanFilter
from research.exact_update import exact_update
from markeropt.localization.models import constant_velocity, marker_pixel, marker_pixel_implicit
from markeropt.localization.particle import POSE, MarginalizedParticleFilter, pixel_geometry
from markeropt.localization.simulate import fly, marker_set, visible_markers

MODELS = Path(__file__).resolve().parents[1] / "models"


@pytest.fixture(scope="module")
def room1():
    from markeropt.io.layout_file import read_layout

    sc = mo.load_scenario(MODELS / "room1.toml")
    return sc, marker_set(sc, read_layout(MODELS.parent / "docs" / "img" / "layout_room1.json"))


def test_pixel_geometry_is_the_casadi_models():
    rng = np.random.default_rng(0)
    f = 320.0
    pose = np.column_stack([rng.uniform(0, 5, 40), rng.uniform(0, 5, 40), rng.uniform(-np.pi, np.pi, 40)])
    X = rng.uniform(-3, 8, (3, 2))
    h, z_c, x_c, Dx, Dz = pixel_geometry(pose, X, f)
    s = np.zeros((40, 6))
    s[:, POSE] = pose
    px, imp = marker_pixel(f), marker_pixel_implicit(f)
    z = rng.normal(0, 100, 3)
    for j in range(3):
        for i in range(40):
            assert h[i, j] == pytest.approx(float(px.h(s[i], X[j])), rel=1e-12, abs=1e-9)
            H = np.array(px.H(s[i], X[j])).ravel()[POSE]
            assert np.allclose(f * (Dx[i, j] * z_c[i, j] - x_c[i, j] * Dz[i, j]) / z_c[i, j] ** 2, H, rtol=1e-10, atol=1e-9)
            c_s = np.array(imp.c_s(s[i], X[j], z[j])).ravel()[POSE]
            assert np.allclose(f * Dx[i, j] - z[j] * Dz[i, j], c_s, rtol=1e-10, atol=1e-9)


def test_predictions_alone_are_the_kalman_filters():
    """No pixel: the constant-velocity model is linear, so the particles' mixture after k predictions
    is the Kalman filter's Gaussian — up to the Monte-Carlo error of drawing the poses."""
    P0 = FilterSettings(measurement="pixel").P0
    Q = FilterSettings(measurement="pixel").Q
    x0 = np.array([1.0, 2.0, 0.3, -0.2, 0.5, 0.05])
    pf = MarginalizedParticleFilter(constant_velocity(1.0), 300.0, x0, P0, Q, particles=40_000,
                                    rng=np.random.default_rng(1))
    kf = ExtendedKalmanFilter(constant_velocity(1.0), marker_pixel(300.0), x0, P0, Q)
    for _ in range(5):
        pf.predict()
        kf.predict()
        sd = np.sqrt(np.diag(kf.P))
        assert np.all(np.abs(pf.x - kf.x) < 0.03 * sd)
        assert np.allclose(np.diag(pf.P), np.diag(kf.P), rtol=0.05)


def test_first_fix_is_the_exact_posterior(room1):
    """At a flight's first pixels the posterior is a three-dimensional density that importance sampling
    gets exactly (``exact_update``); the particle filter's is the same, where the EKF's is not."""
    sc, ms = room1
    st = FilterSettings(imu=True, measurement="implicit")
    g = sample_trajectory(sc.trajectories[0], st.dt)
    vis = visible_markers(sc, ms, g.xy, g.yaw)
    k = int(np.argmax(vis.any(axis=1)))
    X = ms.xy[vis[k]]
    _, meas = st.models(sc)
    f = sc.camera.focal_px
    rng = np.random.default_rng(3)
    z = np.array([float(meas.h(g.s[k], Xi)) for Xi in X]) + rng.standard_normal(len(X))
    x0 = g.s[k] + np.linalg.cholesky(st.P0) @ rng.standard_normal(6)
    pf = MarginalizedParticleFilter(st.models(sc)[0], f, x0, st.P0, st.Q, particles=40_000, rng=np.random.default_rng(4))
    pf.update(z, X)
    ekf = ExtendedKalmanFilter(st.models(sc)[0], meas, x0, st.P0, st.Q, second_order=True)
    ekf.update(z, X)
    m, C, ess = exact_update(meas, x0, st.P0, z, X, st.R_px2, (ekf.x, ekf.P), draws=400_000, rng=np.random.default_rng(5))
    assert ess > 2000
    sd = np.sqrt(np.diag(C))
    assert np.all(np.abs(pf.x - m) < 0.05 * sd)
    assert np.allclose(np.diag(pf.P), np.diag(C), rtol=0.08)
    assert pf.ess > 2000  # 4387 of 40 000 measured: one bearing against P0 is the hardest step


def test_flights_repeat_and_keep_the_ekfs_noise(room1):
    sc, ms = room1
    st = FilterSettings(measurement="pixel", imu=True, particles=500)
    g = sample_trajectory(sc.trajectories[2], st.dt)
    a, b = (fly(sc, ms, g, st, np.random.default_rng(7)) for _ in range(2))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P, equal_nan=True)
    assert np.isfinite(a.nees).all() and np.isfinite(a.nis[a.n_seen > 0]).all()
    # the particles draw from rng.spawn: the flight's own draws are those the EKF's flight makes
    r1, r2 = np.random.default_rng(7), np.random.default_rng(7)
    fly(sc, ms, g, st, r1)
    fly(sc, ms, g, replace(st, particles=0), r2)
    assert r1.random() == r2.random()


@pytest.mark.parametrize("kw, key", [({"particles": -1}, "particles"), ({"particles": 1.5}, "particles"),
                                     ({"particles": 10, "measurement": "bearing"}, "measurement"),
                                     ({"particles": 10, "iterations": 3}, "iterations"),
                                     ({"particles": 10, "second_order": True}, "second_order"),
                                     ({"particles": 10, "first_fix_steps": 2}, "first_fix_steps")])
def test_bad_particle_settings_are_refused(kw, key):
    with pytest.raises(LocalizationError) as e:
        FilterSettings(**{"measurement": "pixel", **kw})
    assert e.value.key == key


def test_a_particle_filter_has_no_linearisation_to_record(room1):
    sc, ms = room1
    g = sample_trajectory(sc.trajectories[0], 1.0)
    with pytest.raises(LocalizationError) as e:
        fly(sc, ms, g, FilterSettings(measurement="pixel", particles=10), np.random.default_rng(0), record=True)
    assert e.value.key == "particles"


def test_cli_simulate_particles(tmp_path, capsys):
    """``markeropt simulate --particles N`` flies the particle filter (the same study, the same noise:
    the blind fractions are the EKF's) and refuses the EKF's options with it."""
    import json

    from markeropt.cli.main import main

    scen, lay = str(MODELS / "room1.toml"), str(MODELS.parent / "docs" / "img" / "layout_room1.json")
    out_pf, out_ekf = tmp_path / "pf.json", tmp_path / "ekf.json"
    common = ["-q", "simulate", scen, "--layout", lay, "--runs", "1", "--imu", "--measurement", "pixel"]
    assert main(common + ["--particles", "200", "--json", str(out_pf)]) == 0
    assert "marginalised particle filter (200 particles)" in capsys.readouterr().out
    assert main(common + ["--json", str(out_ekf)]) == 0
    pf, ekf = (json.loads(p.read_text())["layouts"]["given"] for p in (out_pf, out_ekf))
    assert pf["blind_fraction"] == ekf["blind_fraction"] and pf["runs"] == 1
    assert 0 < pf["mean_position_error_m"] < 5
    for extra, flag in ((["--particles", "-3"], "--particles: must be a whole number ≥ 0"),
                        (["--particles", "50", "--second-order"], "--second-order belongs to the EKF"),
                        (["--particles", "50", "--twin", "5"], "--twin belongs to the EKF")):
        assert main(common + extra) == 2
        assert flag in capsys.readouterr().err


def test_a_particle_filter_that_has_lost_track_keeps_going():
    """Every particle has the marker behind its camera: no particle explains the pixel, the weights
    stay equal (as if the step had not been seen), and nothing breaks."""
    x0 = np.array([0.0, 0.0, 0.2, 0.0, np.pi, 0.0])  # looking along −x, the marker at +x
    pf = MarginalizedParticleFilter(constant_velocity(1.0), 300.0, x0, FilterSettings(measurement="pixel").P0, FilterSettings(measurement="pixel").Q,
                                    particles=500, rng=np.random.default_rng(0))
    pf.update([10.0], [[3.0, 0.0]])
    pf.predict()
    pf.update([10.0], [[3.0, 0.0]])
    assert np.isfinite(pf.x).all() and np.isfinite(pf.P).all()
    assert np.isnan(pf.nis) and pf.ess == pytest.approx(pf.particles)
