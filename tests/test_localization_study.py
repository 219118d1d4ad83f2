"""Trajectories, simulated flights, the layout study and ``markeropt simulate``."""
from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import markeropt as mo
from markeropt.cli.main import main
from markeropt.localization import (FilterSettings, even_layout, fly, marker_set, random_layout, run_study, sample_trajectory,
                                    visible_markers)
from markeropt.localization.trajectory import flown_path
from markeropt.site.poses import Poses, free_space_mask
from markeropt.model.scenario import Trajectory

MODELS = Path(__file__).resolve().parents[1] / "models"


@pytest.fixture(scope="module")
def room1():
    return mo.load_scenario(MODELS / "room1.toml")


@pytest.mark.parametrize("room", ["room1", "room2"])
def test_five_trajectories_per_room_fly_in_free_space(room):
    sc = mo.load_scenario(MODELS / f"{room}.toml")
    assert len(sc.trajectories) == 5
    for tr in sc.trajectories:
        assert free_space_mask(sc, np.asarray(tr.waypoints), 0.3).all(), tr.name
        assert free_space_mask(sc, flown_path(tr, step=0.02), 0.3 - 1e-6).all(), tr.name


def test_sampled_truth_is_consistent():
    """Constant speed along the path, velocity = derivative of position, yaw rules as documented."""
    tr = Trajectory("L", ((0.0, 0.0), (4.0, 0.0), (4.0, 3.0)), speed_m_s=0.5, yaw="tangent")
    g = sample_trajectory(tr, dt=0.1, corner_radius_m=1.0, turn_window_s=0.0)
    speed = np.hypot(g.s[:, 2], g.s[:, 3])
    np.testing.assert_allclose(speed, 0.5, atol=1e-12)
    # position differences match the velocity (midpoint rule, smooth path)
    mid = 0.5 * (g.s[1:, 2:4] + g.s[:-1, 2:4])
    np.testing.assert_allclose(np.diff(g.xy, axis=0) / 0.1, mid, atol=5e-3)
    # no velocity jump at the corner: |Δv| per step is at most the arc's v²/r·Δt
    assert np.abs(np.diff(g.s[:, 2:4], axis=0)).max() <= 0.5**2 / 1.0 * 0.1 + 1e-12
    np.testing.assert_allclose(g.yaw, np.arctan2(g.s[:, 3], g.s[:, 2]), atol=1e-12)  # tangent
    # the corner arc: path length 4 + 3 − 2 + π/2 (radius 1, a quarter circle replaces 2 m of legs)
    assert g.t[-1] == pytest.approx(math.floor((5 + math.pi / 2) / 0.5 / 0.1 + 1e-9) * 0.1)
    # with the turn window (default 2 s) the camera yaw is the heading averaged over the window:
    # the yaw rate ramps instead of jumping to v/r = 0.5 rad/s, ω is the derivative of yaw, and on
    # the legs far from the corner the camera still looks along the flight
    w = sample_trajectory(tr, dt=0.1, corner_radius_m=1.0, turn_window_s=2.0)
    np.testing.assert_allclose(w.xy, g.xy)
    # ω is piecewise linear in t: the trapezoid rule is exact except across a kink (≤ α·Δt/4)
    np.testing.assert_allclose(np.diff(w.yaw) / 0.1, 0.5 * (w.s[1:, 5] + w.s[:-1, 5]), atol=0.25 * 0.1 / 4)
    assert np.abs(np.diff(w.s[:, 5])).max() / 0.1 <= 0.5 / 2.0 + 1e-9  # angular acceleration ≤ (v/r) / window
    assert np.abs(np.diff(g.s[:, 5])).max() / 0.1 == pytest.approx(5.0)  # the raw heading's jump: 0.5 rad/s in 0.1 s
    far = np.hypot(*(g.xy - (4.0, 0.0)).T) > 2.5
    np.testing.assert_allclose(w.yaw[far], g.yaw[far], atol=1e-9)
    rot = sample_trajectory(Trajectory("r", ((0, 0), (3, 0)), yaw="rotate", yaw_deg=30, yaw_rate_deg_s=-10), dt=1.0)
    np.testing.assert_allclose(np.degrees(rot.yaw), 30 - 10 * rot.t)
    np.testing.assert_allclose(np.degrees(rot.s[:, 5]), -10)


def test_measurements_follow_the_spec_visibility_rules(room1):
    """The markers a flight measures are exactly those ``sees()`` says the true pose sees."""
    res = mo.solve_placement(room1, 6, method="greedy")
    ms = marker_set(room1, res.markers)
    g = sample_trajectory(room1.trajectories[1])
    f = fly(room1, ms, g, FilterSettings(measurement="pixel"), np.random.default_rng(0))
    # The independent side is the interval kernel (fly evaluates the point rules of `sees`): a pose
    # sees a marker when the marker's offset lies in one of the pose's seen intervals on its face.
    # Mutation guarded: fly counting markers behind a wall, or out of range, as seen.
    # Flights detect by the point rules at the marker's centre (visible_markers), so the kernel is
    # the point model's, mo.paper_model: room 1's own (default "whole") kernel erodes by the marker's
    # half side + tolerance and differs from the flights at 1 step of flights 2 and 3 of this layout.
    from markeropt.site.markers import resolve_markers

    face, offset = resolve_markers(room1, res.markers)
    iv = mo.seen_intervals(mo.paper_model(room1), poses=Poses.from_arrays(g.xy, g.yaw))
    kernel = np.zeros(len(g.xy), dtype=np.int64)
    for fc, o in zip(face, offset):
        kernel[iv.contains(int(fc), float(o))] += 1
    np.testing.assert_array_equal(f.n_seen, kernel)
    assert 0 < (kernel > 0).mean() < 1  # the flight has blind and seen stretches: the check bites
    assert np.all(np.isnan(f.nis[f.n_seen == 0])) and np.all(np.isfinite(f.nis[f.n_seen > 0]))


def test_even_layout_spaces_markers_evenly_along_the_mountable_faces(room1):
    M = 12
    lay = even_layout(room1, M)
    faces, m = mo.site_of(room1).faces, room1.markers.edge_margin_m
    usable = faces.length - 2 * m
    starts = np.concatenate([[0.0], np.cumsum(usable)[:-1]])
    f_idx = [faces.index(mk.wall, mk.face) for mk in lay]
    pos = np.array([starts[f] + mk.offset_m - m for f, mk in zip(f_idx, lay)])
    np.testing.assert_allclose(np.diff(pos), usable.sum() / M, atol=1e-9)
    assert all(m - 1e-12 <= mk.offset_m <= faces.length[f] - m + 1e-12 for f, mk in zip(f_idx, lay))


def test_random_layout_is_seeded_and_uses_distinct_slots(room1):
    a = random_layout(room1, 10, np.random.default_rng(3))
    b = random_layout(room1, 10, np.random.default_rng(3))
    c = random_layout(room1, 10, np.random.default_rng(4))
    assert a == b and a != c
    assert len({(mk.wall, mk.face, mk.offset_m) for mk in a}) == 10


@pytest.mark.slow
def test_seeded_study_repeats_exactly(room1):
    res = mo.solve_placement(room1, 5, method="greedy")
    settings = FilterSettings()
    truths = [sample_trajectory(t) for t in room1.trajectories[:2]]
    one = run_study(room1, res, runs=3, seed=11, settings=settings, truths=truths).to_dict()
    two = run_study(room1, res.markers, runs=3, seed=11, settings=settings, truths=truths).to_dict()
    other = run_study(room1, res.markers, runs=3, seed=12, settings=settings, truths=truths).to_dict()
    assert json.dumps(one) == json.dumps(two)
    assert one["layouts"]["given"]["mean_position_error_m"] != other["layouts"]["given"]["mean_position_error_m"]
    # the fixed layouts do not depend on the seed: their blind fraction is a property of the layout
    assert one["layouts"]["given"]["blind_fraction"] == other["layouts"]["given"]["blind_fraction"]


def test_blind_fraction_is_the_share_of_steps_without_a_marker(room1):
    res = mo.solve_placement(room1, 4, method="greedy")
    truths = [sample_trajectory(t) for t in room1.trajectories]
    st = run_study(room1, res.markers, runs=1, truths=truths, layouts=("given",), settings=FilterSettings(measurement="pixel"))
    ms = marker_set(room1, res.markers)
    xy = np.vstack([t.xy for t in truths])
    yaw = np.concatenate([t.yaw for t in truths])
    # the flight sees by the marker model, the marker where it hangs (its whole side, no tolerance):
    # checked by the sampled evaluation, written apart from the kernel
    seen = mo.sees_marker(room1, ms.face, ms.offset, half_width=room1.markers.size_m / 2, poses=Poses.from_arrays(xy, yaw))
    blind = ~seen.any(axis=1)
    assert st.layouts["given"].summary()["blind_fraction"] == pytest.approx(blind.mean())


def test_cli_simulate_writes_the_documented_json(tmp_path):
    layout = tmp_path / "layout.json"
    assert main(["-q", "solve", str(MODELS / "room1.toml"), "-M", "6", "--method", "greedy", "--json", str(layout)]) == 0
    out, fig = tmp_path / "flights.json", tmp_path / "flights.png"
    rc = main(["-q", "simulate", str(MODELS / "room1.toml"), "--layout", str(layout), "--runs", "2", "--seed", "5",
               "--json", str(out), "--plot", str(fig)])
    assert rc == 0
    def no_constants(name):
        raise AssertionError(f"{name} is not JSON")

    doc = json.loads(out.read_text(), parse_constant=no_constants)  # an overflowed mean is null, never Infinity
    assert set(doc["layouts"]) == {"given", "random", "even"}
    for s in doc["layouts"].values():
        assert {"mean_position_error_m", "mean_yaw_error_deg", "blind_fraction", "lost_fraction", "runs"} <= set(s)
        assert s["runs"] == 2 and 0 <= s["blind_fraction"] <= 1 and 0 <= s["lost_fraction"] <= 1
        lo, hi = s["mean_position_error_ci95_m"]
        assert lo <= s["mean_position_error_m"] <= hi
    assert fig.stat().st_size > 10_000


def test_cli_simulate_bad_inputs_exit_2(tmp_path, capsys):
    scen = str(MODELS / "room1.toml")
    assert main(["simulate", scen, "--layout", str(tmp_path / "missing.json")]) == 2
    assert "missing.json: file does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"markers": [{"wall": 99, "face": "left", "offset_m": 1.0}]}))
    assert main(["simulate", scen, "--layout", str(bad)]) == 2
    assert "markers[0].wall" in capsys.readouterr().err
    ok = tmp_path / "ok.json"
    ok.write_text(json.dumps({"markers": [{"wall": 0, "face": "left", "offset_m": 1.0}]}))
    assert main(["simulate", scen, "--layout", str(ok), "--runs", "0"]) == 2
    assert "--runs" in capsys.readouterr().err
    assert main(["simulate", scen, "--layout", str(ok), "--iterations", "0"]) == 2
    assert "--iterations" in capsys.readouterr().err
    bare = tmp_path / "bare.toml"
    bare.write_text('[[boundary]]\npoints = [[0, 0], [4, 0], [4, 3], [0, 3]]\n')
    assert main(["simulate", str(bare), "--layout", str(ok)]) == 2
    assert "trajectory" in capsys.readouterr().err


def test_consistency_on_a_study_flight_where_the_model_holds(room1):
    """Run-averaged NEES / NIS against their two-sided 95 % χ² bands (30 runs × 6 dof, Σn dof) on
    room 1's "spinning crossing" — the study flight whose motion is exactly the constant-velocity
    model (constant velocity and yaw rate; its RMS acceleration is 0) — counted at every step
    with a marker in view, no run left out (greedy M = 10 layout, seed 0).

    * With Q matched to the flight (σ → 0) and a first fix inside the linear range (P0 / 100:
      2 cm, 0.1°), the NIS is inside its band at ≥ 76 % of the steps (0.80 at seed 0, 0.64–0.80
      over seeds 0–3) and the NEES above it (overconfident) at ≤ 36 % (0.32; 0.32–0.68 over seeds
      0–3). Measured with the default marker model's greedy layout (whole markers, 25 in-view
      steps); the paper model's layout (22 steps) gave 0.91 (0.59–0.91) and 0.36 (0.36–0.59).
    * With the study's settings — the paper's P0 (20 cm, 1°) against a 1 px sensor — the NEES is
      above its band at every step: the first fixes' linearisation error is far larger than the
      noise, the filter becomes overconfident and does not recover (docs/localization.md).
    """
    from markeropt.localization.study import consistency_bands
    from markeropt.localization.trajectory import acceleration_rms

    truth = [sample_trajectory(room1.trajectories[3])]
    assert truth[0].name == "spinning crossing" and acceleration_rms(truth) == (0.0, 0.0)
    layout = mo.solve_placement(room1, 10, method="greedy")
    small_p0 = tuple(v / 100 for v in FilterSettings(measurement="pixel").P0_diag)
    matched = FilterSettings(measurement="pixel", sigma_a=1e-4, sigma_alpha_deg=1e-3, P0_diag=small_p0)

    def bands(settings):
        lr = run_study(room1, layout, runs=30, seed=0, settings=settings, truths=truth, layouts=("given",)).layouts["given"]
        return consistency_bands(lr.nees, lr.nis, lr.n_seen)

    good, study = bands(matched), bands(FilterSettings(measurement="pixel"))
    in_sight = int(visible_markers(room1, marker_set(room1, layout.markers), truth[0].xy, truth[0].yaw).any(axis=1).sum())
    assert good["nees_steps"] == good["nis_steps"] == in_sight > 0  # the steps at which the layout is in sight
    # measured, default marker model ("whole"), greedy M = 10: seed 0 gives NIS inside at 20 of the
    # 25 in-view steps (0.80) and NEES above at 8 (0.32); the margin is one step each way (the paper
    # model's layout had 22 in-view steps: 20 and 8 of 22; the old bounds, 0.5 and 0.65, caught little)
    assert in_sight == 25
    assert good["nis_in"] >= 19 / 25 - 1e-9 and good["nees_above"] <= 9 / 25 + 1e-9, good
    assert study["nees_above"] >= 0.9, study


@pytest.mark.slow
def test_implicit_second_order_imu_filter_is_the_most_consistent_on_the_study_flights(room1):
    """All five flights of room 1 (corners, tangent, fixed and spinning yaw, blind stretches), the
    preintegrated IMU, 30 runs, greedy M = 10 layout, every in-view step counted: fusing each pixel
    through its implicit equation with the second-order update puts the run-averaged NEES inside
    its 95 % band at ≥ 75 % of the steps (0.78–0.86 over seeds 0–3) and the NIS at ≥ 85 %
    (0.89–0.90); per state component the RMS normalised error eᵢ/√Pᵢᵢ is within [0.9, 1.15]
    (0.97–1.07 over seeds 0–3). The second-order update of z − h(s) is overconfident much more
    often: NEES above its band at ≥ 15 % of the steps (0.22–0.34), and inside less often (0.04–0.28
    less; 0.27 at seed 0). Measured with the default marker model's layout, the flights seeing
    whole markers (133 in-view steps at seed 0; the seed ranges above from the layout alone, 135 steps); the paper model's layout (138 steps) gave 0.79–0.86, 0.91–0.94, 0.21–0.41 and
    0.10–0.27."""
    from markeropt.localization.study import consistency_bands
    from markeropt.localization.simulate import make_filter

    layout = mo.solve_placement(room1, 10, method="greedy")
    truths = [sample_trajectory(t) for t in room1.trajectories]
    implicit = FilterSettings(imu=True, second_order=True, measurement="implicit")

    def bands(settings):
        lr = run_study(room1, layout, runs=30, seed=0, settings=settings, truths=truths, layouts=("given",)).layouts["given"]
        return consistency_bands(lr.nees, lr.nis, lr.n_seen)

    imp, exp = bands(implicit), bands(FilterSettings(measurement="pixel", imu=True, second_order=True))
    # measured, default marker model ("whole"; the flights see a marker's whole side), greedy M = 10,
    # seed 0: the implicit filter's NEES inside at 112 of 133 in-view steps (0.842), NIS at 116
    # (0.872); the explicit one's NEES above at 47 (0.353), inside at 76 (0.571). Margin: two steps
    # each. (The paper model's layout and point flights: 138 steps, 118, 125, 29 and 98.)
    assert imp["nees_steps"] == imp["nis_steps"] == 133
    assert imp["nees_in"] >= 110 / 133 - 1e-9 and imp["nis_in"] >= 114 / 133 - 1e-9, imp
    assert exp["nees_above"] >= 45 / 133 - 1e-9 and exp["nees_in"] <= imp["nees_in"] - 0.12, exp
    ms, ekf = marker_set(room1, layout), make_filter(room1, implicit)
    z = []
    for j, g in enumerate(truths):
        vis = visible_markers(room1, ms, g.xy, g.yaw)
        for r in range(30):
            f = fly(room1, ms, g, implicit, np.random.default_rng([0, r, j]), visible=vis, ekf=ekf)
            z.append((f.error / np.sqrt(np.einsum("kii->ki", f.P)))[vis.any(axis=1)])
    rms = np.sqrt(np.mean(np.concatenate(z) ** 2, axis=0))
    assert np.all((rms >= 0.9) & (rms <= 1.15)), rms


def test_scaled_settings_scale_every_uncertainty_but_the_sensors():
    st = FilterSettings(measurement="pixel", imu=True, imu_sigma_a=0.02).scaled(0.5)
    np.testing.assert_allclose(np.sqrt(np.diag(st.P0)), 0.5 * np.sqrt(np.diag(FilterSettings(measurement="pixel").P0)))
    assert (st.acc_noise_density, st.gyro_noise_density_deg, st.imu_sigma_a) == (0.025, 0.25, 0.01)
    np.testing.assert_allclose(st.Q, 0.25 * FilterSettings(measurement="pixel", imu=True, imu_sigma_a=0.02).Q)
    assert st.R_px2 == 1.0 and st.imu and FilterSettings(measurement="pixel").scaled(1.0) == FilterSettings(measurement="pixel")


def test_second_order_settings_and_cli_refuse_iterations(tmp_path):
    from markeropt.errors import LocalizationError

    with pytest.raises(LocalizationError, match="iterations"):
        FilterSettings(measurement="pixel", second_order=True, iterations=3)
    with pytest.raises(LocalizationError, match="pixel, bearing, implicit"):
        FilterSettings(measurement="pixels")
    layout = tmp_path / "l.json"
    assert main(["-q", "solve", str(MODELS / "room1.toml"), "-M", "2", "--method", "greedy", "--json", str(layout)]) == 0
    assert main(["simulate", str(MODELS / "room1.toml"), "--layout", str(layout), "--second-order", "--iterations", "2"]) == 2


def test_consistency_bands_hold_95_percent_of_chi2_draws():
    """Draws from the very distributions a consistent filter gives (NEES ~ χ²(6), NIS ~ χ²(n) per
    run) fall inside the run-averaged bands at ≈ 95 % of the steps; steps without a marker in view
    are not counted, and a NaN NEES counts as above its band."""
    from markeropt.localization.study import consistency_bands

    rng = np.random.default_rng(1)
    runs, steps = 20, 2000
    n = np.tile(rng.integers(0, 4, size=steps), (runs, 1))  # a fixed layout: every run sees the same
    nees = rng.chisquare(6, size=(runs, steps))
    nis = np.where(n > 0, rng.chisquare(np.maximum(n, 1)), np.nan)
    c = consistency_bands([nees], [nis], [n])
    assert c["nees_steps"] == c["nis_steps"] == int((n[0] > 0).sum())
    assert 0.93 <= c["nees_in"] <= 0.97 and 0.93 <= c["nis_in"] <= 0.97, c
    assert c["nees_above"] + c["nees_below"] == pytest.approx(1 - c["nees_in"])
    nees[0, n[0] > 0] = np.nan
    assert consistency_bands([nees], [nis], [n])["nees_above"] == 1.0


@pytest.mark.slow
def test_batch_first_fix_makes_the_spinning_crossing_consistent_with_the_papers_p0(room1):
    """The flight and layout of the test above with Q matched (σ → 0) and the paper's P0 (20 cm,
    1°), 30 runs, seed 0: the EKF's NEES is above its band at every in-view step and its NIS inside
    at 12 %; with the first 10 steps estimated by the batch Gauss–Newton first fix (then the IEKF,
    5 iterations) the NIS is inside its band at ≥ 84 % of the in-view steps (measured 88 %, 22 of 25,
    at seeds 0–2) and the NEES above it at ≤ 60 % (40 %; 32–60 % over seeds 0–2) — what the EKF
    reached only with P0 / 100. Measured with the default marker model's layout (whole markers); the
    paper model's layout (22 in-view steps) gave NIS inside at 95.5 % (21 of 22) and NEES above at
    45 % (27–55 %), and the EKF's NIS inside at 9 %."""
    from markeropt.localization.study import consistency_bands

    truth = [sample_trajectory(room1.trajectories[3])]
    layout = mo.solve_placement(room1, 10, method="greedy")
    matched = FilterSettings(measurement="pixel", sigma_a=1e-4, sigma_alpha_deg=1e-3)

    def bands(settings):
        lr = run_study(room1, layout, runs=30, seed=0, settings=settings, truths=truth, layouts=("given",)).layouts["given"]
        return consistency_bands(lr.nees, lr.nis, lr.n_seen)

    ekf, batch = bands(matched), bands(replace(matched, iterations=5, first_fix_steps=10))
    assert ekf["nees_above"] == 1.0 and ekf["nis_in"] <= 0.2, ekf  # measured: 1.0 and 0.12 (3 of 25)
    # measured, default marker model, seed 0: NIS inside at 22 of 25 in-view steps, NEES above at 10;
    # the NIS margin is one step (the paper model's layout: 21 of 22 against 0.9)
    assert batch["nis_steps"] == 25
    assert batch["nis_in"] >= 21 / 25 - 1e-9 and batch["nees_above"] <= 0.6, batch


@pytest.mark.parametrize("flags, settings", [
    (["--iterations", "3"], FilterSettings(iterations=3)),
    (["--imu", "--implicit", "--second-order"], FilterSettings(imu=True, measurement="implicit", second_order=True)),
], ids=["iterated", "imu-implicit-second-order"])
def test_cli_simulate_flies_the_filter_its_options_name(tmp_path, flags, settings):
    """``--iterations K`` flies the study with the IEKF, ``--implicit`` fuses the pixels through
    their implicit equation: recorded in the JSON settings, and the numbers are those of
    ``run_study`` with the same ``FilterSettings``."""
    layout = tmp_path / "layout.json"
    layout.write_text(json.dumps({"markers": [{"wall": 0, "face": "left", "offset_m": 1.0},
                                              {"wall": 2, "face": "left", "offset_m": 1.5}]}))
    out = tmp_path / "flights.json"
    assert main(["-q", "simulate", str(MODELS / "room1.toml"), "--layout", str(layout), "--runs", "1",
                 *flags, "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert {k: doc["settings"][k] for k in ("iterations", "imu", "measurement", "second_order")} == \
        {k: getattr(settings, k) for k in ("iterations", "imu", "measurement", "second_order")}
    from markeropt.io.layout_file import read_layout

    sc = mo.load_scenario(MODELS / "room1.toml")
    ref = run_study(sc, read_layout(layout), runs=1, settings=settings).to_dict()
    assert doc["layouts"]["given"] == json.loads(json.dumps(ref["layouts"]["given"]))
