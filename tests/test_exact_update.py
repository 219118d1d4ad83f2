"""The exact Bayesian update (importance sampling over the pose) and what it says about the χ² test."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import markeropt as mo
from markeropt.localization import FilterSettings, sample_trajectory
from research.exact_update import exact_update
from markeropt.localization.models import marker_pixel, wrap_angle
from markeropt.localization.simulate import make_filter, marker_set, visible_markers

MODELS = Path(__file__).resolve().parents[1] / "models"
IMPLICIT = FilterSettings(measurement="implicit", second_order=True)


@pytest.fixture(scope="module")
def room1():
    return mo.load_scenario(MODELS / "room1.toml")


def _nees(m, C, s):
    e = m - s
    e[4] = wrap_angle(e[4])
    return float(e @ np.linalg.solve(C, e))


def test_exact_update_is_the_kalman_update_where_the_pixel_is_linear(room1):
    """A prior of 2 mm and 0.01° against two markers 3–4 m away: the pixel is linear over the prior,
    and the exact posterior is the EKF's (mean within 2 % of a σ, covariance within 3 %)."""
    P = np.diag([4e-6, 4e-6, 1e-4, 1e-4, math.radians(0.01) ** 2, 1e-6])
    x = np.array([1.0, 1.0, 0.2, 0.0, 0.3, 0.0])
    X = np.array([[4.0, 2.5], [3.5, 3.5]])
    ekf = make_filter(room1, FilterSettings(measurement="pixel"))
    pixel = marker_pixel(room1.camera.focal_px)
    z = np.array([float(pixel.h(x, Xi)) for Xi in X]) + np.array([0.7, -1.2])
    ekf.reset(x, P)
    ekf.update(z, X)
    m, C, ess = exact_update(pixel, x, P, z, X, 1.0, (ekf.x, ekf.P), draws=200_000, rng=np.random.default_rng(0))
    sd = np.sqrt(np.diag(ekf.P))
    assert ess > 5_000
    assert np.all(np.abs(m - ekf.x) <= 0.02 * sd)
    np.testing.assert_allclose(C, ekf.P, rtol=0.03, atol=0.03 * np.outer(sd, sd).max())


@pytest.mark.slow
def test_at_the_first_fix_the_exact_posterior_is_not_gaussian_and_the_update_matches_it(room1):
    """Room 1's "west loop" starts with one marker in view; 150 first fixes from the paper's P0
    (20 cm, 1°) and 1 px. The exact posterior's NEES has mean 6 (within 4 standard errors) — as it
    must — but variance ≥ 18, not χ²(6)'s 12 (measured 26 over 400 runs, research/exact_updates.py):
    the posterior is not Gaussian, and the mean of 50 runs misses the χ² band far more often than
    5 % of the time whatever the filter. The implicit second-order update's NEES matches it (mean
    within 0.3, paired runs); the paper's EKF is off by more than 3× in the mean."""
    layout = mo.solve_placement(room1, 10, method="greedy")
    ms = marker_set(room1, layout)
    g = sample_trajectory(room1.trajectories[0])
    seen = visible_markers(room1, ms, g.xy[:1], g.yaw[:1])[0]
    assert seen.sum() == 1
    X, s0 = ms.xy[seen], g.s[0]
    pixel = marker_pixel(room1.camera.focal_px)
    so, ekf = make_filter(room1, IMPLICIT), make_filter(room1, FilterSettings(measurement="pixel"))
    P0 = FilterSettings(measurement="pixel").P0
    out = {"exact": [], "so": [], "ekf": []}
    for r in range(150):
        rng = np.random.default_rng([4, r])
        x0 = s0 + np.linalg.cholesky(P0) @ rng.standard_normal(6)
        z = np.array([float(pixel.h(s0, Xi)) for Xi in X]) + rng.standard_normal(len(X))
        for name, f in (("so", so), ("ekf", ekf)):
            f.reset(x0, P0)
            f.update(z, X)
            out[name].append(_nees(f.x, f.P, s0))
        m, C, _ = exact_update(pixel, x0, P0, z, X, 1.0, (so.x, so.P), draws=20_000, rng=rng)
        out["exact"].append(_nees(m, C, s0))
    exact, so_n, ekf_n = (np.array(out[k]) for k in ("exact", "so", "ekf"))
    assert abs(exact.mean() - 6.0) <= 4 * exact.std() / math.sqrt(len(exact)), exact.mean()
    assert exact.var() >= 18.0, exact.var()
    assert abs(so_n.mean() - exact.mean()) <= 0.3, (so_n.mean(), exact.mean())
    assert ekf_n.mean() >= 3 * exact.mean(), ekf_n.mean()
