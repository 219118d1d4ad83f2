"""Honest coverage: the fine random-pose estimate, its confidence interval, seeding, and the CLI."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

import markeropt as mo
from markeropt.cli.main import main
from markeropt.coverage.fine import fine_coverage, fine_poses, wilson_interval
from markeropt.io.scenario_file import save_scenario

from _factory import scenario

#: Unlimited range in a convex room: a pose sees a marker exactly when the bearing to it lies within
#: ±FOV/2 of the heading, so with uniform headings every position sees it with probability FOV/360° —
#: for the paper's point marker (``mo.paper_model``; a whole marker needs both its ends in view).
FOV = 94.0
EXACT = FOV / 360.0


def _open_box(**kw):
    return mo.paper_model(scenario(camera={"fov_deg": FOV, "range_m": "inf"}, **kw))


def _centre_marker(sc, wall=0):
    f = int(np.flatnonzero(mo.site_of(sc).faces.wall == wall)[0])
    return [(f, float(mo.site_of(sc).faces.length[f]) / 2.0)]


def test_estimate_covers_the_exact_coverage_and_shrinks_with_n():
    sc = _open_box()
    small = fine_coverage(sc, _centre_marker(sc), 4_000, seed=1)
    big = fine_coverage(sc, _centre_marker(sc), 40_000, seed=1)
    for r in (small, big):
        assert r.low <= EXACT <= r.high, r
        assert r.interval == "wilson" and r.effective_n == r.n
    ratio = (small.high - small.low) / (big.high - big.low)
    assert ratio == pytest.approx(math.sqrt(10), rel=0.1)  # width ∝ 1/√n
    assert abs(big.coverage - EXACT) < 4 * math.sqrt(EXACT * (1 - EXACT) / big.n)


def test_weighted_estimate_uses_an_effective_size_and_still_covers_the_exact_value():
    sc = _open_box(interest=[{"points": [[0, 0], [2, 0], [2, 4], [0, 4]], "weight": 5.0}])
    r = fine_coverage(sc, _centre_marker(sc, wall=1), 30_000, seed=2)
    # the conditional probability is FOV/360 at every position, so weighting does not change it
    assert r.low <= EXACT <= r.high, r
    assert r.effective_n < r.n and "effective" in r.interval
    # cross-check the effective size: for weights independent of y it is close to Kish's
    w = fine_poses(sc, 30_000, seed=2).weight
    assert r.effective_n == pytest.approx(w.sum() ** 2 / (w**2).sum(), rel=0.05)


def test_a_layout_seeing_everything_scores_one_with_a_one_sided_interval():
    sc = scenario(camera={"fov_deg": 170.0, "range_m": "inf"})
    all_slots = [(int(f), float(o)) for f, o in zip(mo.site_of(sc).slots.face, mo.site_of(sc).slots.offset)]
    assert mo.evaluate_coverage(sc, all_slots) == 1.0
    r = fine_coverage(sc, all_slots, 5_000, seed=0)
    assert r.coverage == 1.0 and r.high == 1.0 and r.grid_coverage == 1.0
    z = 1.959963984540054
    assert r.low == pytest.approx(r.n / (r.n + z * z), rel=1e-9)  # Wilson at p̂ = 1


def test_wilson_interval_textbook_values():
    lo, hi = wilson_interval(0.5, 100, 0.95)  # p̂ = 1/2, n = 100: 0.5 ± 0.0961...
    assert lo == pytest.approx(0.40383, abs=1e-5) and hi == pytest.approx(0.59617, abs=1e-5)
    lo, hi = wilson_interval(0.0, 50, 0.95)
    assert lo == 0.0 and hi == pytest.approx(0.07135, abs=1e-5)


def test_seeded_repeatable_and_independent_of_the_optimisation_poses():
    sc = scenario(poses={"random": 500, "seed": 0, "clearance_m": 0.3})
    m = _centre_marker(sc)
    a, b = fine_coverage(sc, m, 3_000, seed=7), fine_coverage(sc, m, 3_000, seed=7)
    assert a == b
    assert fine_coverage(sc, m, 3_000, seed=8).coverage != a.coverage
    # seed 0 of the fine sample does not replay poses.random with seed 0
    fp = fine_poses(sc, 500, seed=0)
    assert not np.isin(fp.xy[:, 0], mo.site_of(sc).poses.xy[:, 0]).any()
    # every fine pose is in the free space, clearance included
    from markeropt.site.poses import free_space_mask

    assert free_space_mask(sc, fp.xy, sc.pose_settings.clearance_m).all()


def test_typed_markers_use_their_own_range_in_the_fine_sample():
    sc = mo.paper_model(scenario(camera={"fov_deg": FOV, "range_m": 1.5}, marker_type=[{"name": "far", "range_m": "inf"}]))
    f, o = _centre_marker(sc)[0]
    wall, side = int(mo.site_of(sc).faces.wall[f]), mo.site_of(sc).faces.side[f]
    far = fine_coverage(sc, [{"wall": wall, "face": side, "offset_m": o, "type": "far"}], 20_000, seed=3)
    near = fine_coverage(sc, [{"wall": wall, "face": side, "offset_m": o}], 20_000, seed=3)
    assert far.low <= EXACT <= far.high
    assert near.high < far.low


def test_grid_error_is_what_the_fine_sample_shows():
    sc = _open_box(poses={"grid_m": 1.0, "headings": 4, "clearance_m": 0.3})  # a coarse grid: visible error
    r = fine_coverage(sc, _centre_marker(sc), 20_000, seed=4)
    assert r.grid_coverage == pytest.approx(mo.evaluate_coverage(sc, _centre_marker(sc)), abs=0)
    assert not r.low <= r.grid_coverage <= r.high  # 4 headings misjudge a 94° field of view
    assert r.low <= EXACT <= r.high


def test_bad_requests():
    sc = _open_box()
    with pytest.raises(mo.MarkeroptError, match="whole number ≥ 1"):
        fine_coverage(sc, _centre_marker(sc), 0)
    with pytest.raises(mo.MarkeroptError, match=r"in \(0, 1\)"):
        fine_coverage(sc, _centre_marker(sc), 10, confidence=1.0)


def test_cli_evaluate_fine(tmp_path, capsys):
    sc = _open_box()
    path = tmp_path / "box.toml"
    save_scenario(sc, path)
    layout = tmp_path / "layout.json"
    res = mo.solve_placement(sc, 2)
    layout.write_text(res.to_json())
    out = tmp_path / "ev.json"
    assert main(["-q", "evaluate", str(path), str(layout), "--fine", "5000", "--seed", "3", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    ref = fine_coverage(sc, res.markers, 5000, seed=3)
    assert data["fine"] == ref.to_dict()
    assert data["coverage"] == pytest.approx(res.coverage, abs=1e-12) == data["fine"]["grid_coverage"]
    assert data["fine"]["low"] <= data["fine"]["coverage"] <= data["fine"]["high"]
    text = capsys.readouterr().out
    assert "5000 random poses" in text and "CI" in text
    assert main(["-q", "evaluate", str(path), str(layout), "--fine", "0"]) == 2
    assert "--fine: must be a number of poses ≥ 1" in capsys.readouterr().err


def test_a_whole_marker_is_seen_from_fewer_fresh_poses_than_its_centre():
    # the fine sample judges by the scenario's marker model, as the grid does
    whole = scenario(camera={"fov_deg": FOV, "range_m": "inf"})
    point = mo.paper_model(whole)
    w = fine_coverage(whole, _centre_marker(whole), 20_000, seed=5)
    p = fine_coverage(point, _centre_marker(point), 20_000, seed=5)
    assert w.coverage < p.coverage and p.low <= EXACT <= p.high
    assert w.grid_coverage == pytest.approx(mo.evaluate_coverage(whole, _centre_marker(whole)), abs=0)
