"""The flights' linear-Gaussian twins and the calibrated consistency test built on them."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

import markeropt as mo
from markeropt.errors import LocalizationError
from markeropt.localization import FilterSettings, fly, marker_set, run_study, sample_trajectory
from markeropt.localization.twin import twin_covariances, twin_draws

MODELS = Path(__file__).resolve().parents[1] / "models"
IMPLICIT = FilterSettings(imu=True, measurement="implicit", second_order=True)
SETTINGS = {"paper": FilterSettings(measurement="pixel"), "imu": FilterSettings(measurement="pixel", imu=True), "imu, implicit, 2nd": IMPLICIT,
            "bearing, 2nd": FilterSettings(measurement="bearing", R_px2=1e-6, second_order=True)}


@pytest.fixture(scope="module")
def room1():
    return mo.load_scenario(MODELS / "room1.toml")


@pytest.fixture(scope="module")
def greedy(room1):
    return mo.solve_placement(room1, 10, method="greedy")


@pytest.mark.parametrize("name", list(SETTINGS))
def test_the_recorded_linearisation_reproduces_the_flights_covariances(room1, greedy, name):
    """F, Q, K, H and the effective R = S − H P⁻ Hᵀ recorded along a flight give back, through the
    Joseph-form recursion, every P of the flight (≤ 1e-9 relative) — the second-order and implicit
    updates' extra terms included — and recording changes no estimate."""
    st = SETTINGS[name]
    ms, g = marker_set(room1, greedy), sample_trajectory(room1.trajectories[2], st.dt)
    f = fly(room1, ms, g, st, np.random.default_rng(3), record=True)
    plain = fly(room1, ms, g, st, np.random.default_rng(3))
    assert f.n_seen.sum() > 0 and (f.n_seen == 0).any()  # updates and blind predictions both
    np.testing.assert_array_equal(f.x, plain.x)
    P = twin_covariances(f.linearization)
    assert np.abs(P - f.P).max() <= 1e-9 * np.abs(f.P).max()
    assert all((k is None) == (n == 0) for k, n in zip(f.linearization.K, f.n_seen))


def test_twins_are_consistent_by_construction(room1, greedy):
    """4000 twins of one flight: at every step the NEES has mean 6 (± 6 standard errors) and its
    distribution is χ²(6), the NIS χ²(n) with n markers in view (Kolmogorov–Smirnov at every step,
    p ≥ 1e-4: a false alarm in about 1 of 250 such tests over the flight's 39 steps)."""
    ms, g = marker_set(room1, greedy), sample_trajectory(room1.trajectories[2])
    f = fly(room1, ms, g, IMPLICIT, np.random.default_rng(0), record=True)
    B = 4000
    nees, nis = twin_draws(f.linearization, f.P, B, np.random.default_rng(1))
    assert nees.shape == nis.shape == (B, len(g))
    assert np.all(np.abs(nees.mean(axis=0) - 6.0) <= 6 * np.sqrt(12.0 / B))
    seen = f.n_seen > 0
    assert min(stats.kstest(v, stats.chi2(6).cdf).pvalue for v in nees.T) >= 1e-4
    assert min(stats.kstest(nis[:, k], stats.chi2(f.n_seen[k]).cdf).pvalue for k in np.flatnonzero(seen)) >= 1e-4
    assert np.isnan(nis[:, ~seen]).all() and np.all(np.abs(nis[:, seen].mean(axis=0) / f.n_seen[seen] - 1) <= 0.1)


@pytest.mark.slow
def test_consistency_test_rejects_the_papers_filter_and_accepts_the_near_linear_regime(room1, greedy):
    """Room 1's five flights, 30 runs, greedy layout, 100 twins per flight. The twins keep their
    run-averaged NEES inside the 95 % band at 95 % of the in-view steps on average (measured
    0.947–0.953). The paper's filter (0–1 % inside) is rejected (p = 0); the IMU filter with the
    implicit second-order update at every uncertainty / 10 — the near-linear regime — is not
    (seeds 0–2 combined: NEES p 0.23, NIS p 0.12); at the study's scale it is (NEES p = 0: 0.79–0.86 inside
    where a consistent filter keeps ≥ 0.91 in 95 of 100 studies) — docs/localization.md."""
    def test(settings, seed=0):
        lr = run_study(room1, greedy, runs=30, seed=seed, settings=settings, layouts=("given",), twin_draws=100)
        return lr.layouts["given"].consistency_test()

    paper, near, scale = test(FilterSettings(measurement="pixel")), test(IMPLICIT.scaled(0.1)), test(IMPLICIT)
    # a consistent filter's p-values are uniform, so one seed is rejected at 5 % one time in twenty
    # (with the flights seeing whole markers, seed 0 gives NEES p 0.09, NIS p 0.03; seeds 1 and 2
    # 0.63/0.54 and 0.30/0.37, measured): the near-linear regime is judged on seeds 0–2 together,
    # by Fisher's combination −2 Σ ln p ~ χ²(6)
    near_all = [near] + [test(IMPLICIT.scaled(0.1), seed) for seed in (1, 2)]
    fisher = {q: stats.chi2(2 * len(near_all)).sf(-2 * sum(np.log(max(c[q]["p_value"], 1e-3)) for c in near_all))
              for q in ("nees", "nis")}
    for c in (paper, near, scale):
        assert c["draws"] == 100
        for q in ("nees", "nis"):
            assert 0.93 <= c[q]["twin_mean"] <= 0.97 and c[q]["twin_q05"] <= c[q]["twin_mean"], c
    assert paper["nees"]["p_value"] == 0.0 and paper["nis"]["p_value"] == 0.0, paper
    assert fisher["nees"] >= 0.05 and fisher["nis"] >= 0.05, (fisher, near_all)
    assert scale["nees"]["p_value"] < 0.05 and scale["nees"]["in_band_fraction"] < scale["nees"]["twin_q05"], scale


def test_twins_leave_the_flights_alone_and_reach_the_summary(room1, greedy):
    truths = [sample_trajectory(room1.trajectories[0])]
    kw = dict(runs=4, seed=2, truths=truths, layouts=("given",), settings=FilterSettings(measurement="pixel"))
    a = run_study(room1, greedy, **kw).layouts["given"]
    b = run_study(room1, greedy, twin_draws=20, **kw).layouts["given"]
    np.testing.assert_array_equal(a.nees[0], b.nees[0])
    assert a.twin_nees is None and b.twin_nees[0].shape == (20, len(truths[0]))
    assert "consistency_test" not in a.summary() and b.summary()["consistency_test"] == b.consistency_test()
    with pytest.raises(LocalizationError, match="twin_draws"):
        a.consistency_test()


@pytest.mark.parametrize("kw, key", [({"first_fix_steps": 3}, "first_fix_steps"), ({"iterations": 3}, "iterations")])
def test_recording_is_refused_where_the_step_is_no_kalman_update(room1, greedy, kw, key):
    st = FilterSettings(measurement="pixel", **kw)
    g = sample_trajectory(room1.trajectories[0], st.dt)
    with pytest.raises(LocalizationError) as e:
        fly(room1, marker_set(room1, greedy), g, st, np.random.default_rng(0), record=True)
    assert e.value.key == key


@pytest.mark.parametrize("bad", [-1, 2.5, True])
def test_twin_draws_must_be_a_whole_number(room1, greedy, bad):
    with pytest.raises(LocalizationError) as e:
        run_study(room1, greedy, runs=1, layouts=("given",), twin_draws=bad)
    assert e.value.key == "twin_draws"


def test_cli_simulate_twin_writes_the_test_and_refuses_bad_values(tmp_path, capsys, greedy):
    from markeropt.cli.main import main

    scen, lay, out = str(MODELS / "room1.toml"), tmp_path / "lay.json", tmp_path / "sim.json"
    lay.write_text(greedy.to_json())
    assert main(["simulate", scen, "--layout", str(lay), "--runs", "3", "--twin", "10", "--measurement", "pixel",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    doc = __import__("json").loads(out.read_text())
    c = doc["layouts"]["given"]["consistency_test"]
    assert c["draws"] == 10 and set(c["nees"]) == {"in_band_fraction", "twin_mean", "twin_q05", "p_value"}
    assert "consistency" in text and f"p = {c['nees']['p_value']:.3g}" in text
    assert main(["simulate", scen, "--layout", str(lay), "--twin", "-1"]) == 2
    assert "--twin: must be a whole number ≥ 0" in capsys.readouterr().err
    assert main(["simulate", scen, "--layout", str(lay), "--twin", "5", "--iterations", "2"]) == 2
    assert "--twin" in capsys.readouterr().err


def test_a_diverged_flight_leaves_the_twins_consistent(room1, greedy):
    """From the step at which a flight's covariances stop being usable (here: P made singular, then
    infinite), the twins' NEES and NIS are drawn from χ²(6) and χ²(n): finite, mean 6 and n."""
    from dataclasses import replace as dc_replace

    ms, g = marker_set(room1, greedy), sample_trajectory(room1.trajectories[2])
    f = fly(room1, ms, g, IMPLICIT, np.random.default_rng(0), record=True)
    k = 10
    P = f.P.copy()
    P[k] = 0.0
    Q = f.linearization.Q.copy()
    Q[k + 1 :] = np.inf
    lin = dc_replace(f.linearization, Q=Q)
    nees, nis = twin_draws(lin, P, 3000, np.random.default_rng(1))
    assert np.isfinite(nees).all() and np.isfinite(nis[:, f.n_seen > 0]).all()
    assert np.all(np.abs(nees[:, k:].mean(axis=0) - 6.0) <= 6 * np.sqrt(12.0 / 3000))
    seen = np.flatnonzero(f.n_seen[k:] > 0) + k
    assert np.all(np.abs(nis[:, seen].mean(axis=0) - f.n_seen[seen]) <= 6 * np.sqrt(2.0 * f.n_seen[seen] / 3000))
