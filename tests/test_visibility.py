"""The interval kernel against the literal point test of docs/reference/visibility.md, and one hand-made case per rule."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import markeropt as mo
from markeropt.coverage.evaluate import coverage_matrix, marker_views
from markeropt.site.poses import Poses
from markeropt.site.visibility import seen_intervals, sees

from _factory import scenario


def _random_scenario(seed: int, range_model: str, finite: bool, incidence: float):
    """A room with random pillars and partitions at generic (non-degenerate) coordinates."""
    rng = np.random.default_rng(seed)
    W, H = rng.uniform(4, 9), rng.uniform(3, 7)
    obstacles, walls = [], []
    for _ in range(rng.integers(0, 3)):
        c = rng.uniform([1, 1], [W - 1, H - 1])
        s = rng.uniform(0.2, 0.6)
        obstacles.append({"points": (c + s * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) / 2).tolist()})
    for _ in range(rng.integers(0, 3)):
        a = rng.uniform([0.5, 0.5], [W - 0.5, H - 0.5])
        b = a + rng.uniform(0.8, 2.0) * np.array([math.cos(t := rng.uniform(0, 2 * math.pi)), math.sin(t)])
        b = np.clip(b, 0.2, [W - 0.2, H - 0.2])
        walls.append({"from": a.tolist(), "to": b.tolist(), "mountable": bool(rng.integers(0, 4) > 0)})
    boundary = [[0, 0], [W, 0], [W, H], [0, H]]
    if rng.integers(0, 2):
        boundary = boundary[::-1]  # clockwise outline
    return scenario(
        camera={
            "fov_deg": float(rng.uniform(40, 150)),
            "range_m": float(rng.uniform(1.5, 6)) if finite else "inf",
            "range_model": range_model,
            "max_incidence_deg": incidence,
        },
        los={"corner_clearance_m": float(rng.uniform(0, 0.05))},
        poses={"random": 60, "seed": int(seed), "clearance_m": 0.2},
        boundary=[{"points": boundary, "unmountable_edges": [int(rng.integers(0, 4))]}],
        obstacle=obstacles,
        wall=walls,
    )


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10**6),
    range_model=st.sampled_from(["triangle", "disc"]),
    finite=st.booleans(),
    incidence=st.sampled_from([90.0, 75.0, 45.0]),
)
def test_interval_kernel_agrees_with_point_test(seed, range_model, finite, incidence):
    sc = _random_scenario(seed, range_model, finite, incidence)
    iv = seen_intervals(sc)
    rng = np.random.default_rng(seed + 1)
    faces = mo.site_of(sc).faces
    for f in range(len(faces)):
        m = sc.markers.edge_margin_m
        offs = rng.uniform(m, faces.length[f] - m, size=12)
        X = faces.point(np.full(len(offs), f), offs)
        ref = sees(sc, X, np.repeat(faces.normal[f][None], len(offs), 0), np.full(len(offs), faces.wall[f]))
        sel = iv.face == f
        for i, o in enumerate(offs):
            inside = sel & (iv.lo <= o) & (iv.hi >= o)
            got = np.zeros(len(mo.site_of(sc).poses), dtype=bool)
            got[iv.pose[inside]] = True
            # Points within 1e-6 m of an interval end sit on a boundary of the rules: not compared.
            near = sel & ((np.abs(iv.lo - o) < 1e-6) | (np.abs(iv.hi - o) < 1e-6))
            ok = np.ones(len(mo.site_of(sc).poses), dtype=bool)
            ok[iv.pose[near]] = False
            assert np.array_equal(got[ok], ref[ok, i]), (seed, f, o, np.flatnonzero(got != ref[:, i]))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10**6))
def test_sparse_matrix_agrees_with_evaluate_coverage_of_single_markers(seed):
    sc = _random_scenario(seed, "triangle", True, 90.0)
    A = coverage_matrix(sc).toarray().astype(bool)
    slots = mo.site_of(sc).slots
    for s in range(0, len(slots), max(1, len(slots) // 25)):
        views = marker_views(sc, [(int(slots.face[s]), float(slots.offset[s]))])
        assert np.array_equal(views > 0, A[:, s])
    ref = sees(sc, slots.xy, slots.normal, slots.wall)
    assert (A != ref).sum() <= 0.001 * A.size  # only configurations on a boundary may differ


def _one_pose(sc, x, y, yaw_deg):
    return Poses.from_arrays([[x, y]], [math.radians(yaw_deg)])


def _seen(sc, poses, wall, side, offset):
    f = mo.site_of(sc).faces.index(wall, side)
    X = mo.site_of(sc).faces.point(f, offset)
    ref = bool(sees(sc, X[None], mo.site_of(sc).faces.normal[f][None], [wall], poses=poses)[0, 0])
    iv = seen_intervals(sc, poses)
    hit = bool(np.any((iv.face == f) & (iv.lo <= offset + 1e-12) & (iv.hi >= offset - 1e-12)))
    assert hit == ref
    return hit


def test_front_face_and_both_faces_of_a_thin_wall():
    sc = scenario(wall=[{"from": [3, 0.5], "to": [3, 3.5]}])  # wall 4, direction +y: left faces −x
    west, east = _one_pose(sc, 1.5, 2.0, 0.0), _one_pose(sc, 4.5, 2.0, 180.0)
    assert _seen(sc, west, 4, "right", 1.5) is False  # the right face points +x, away from a west pose
    assert _seen(sc, west, 4, "left", 1.5) is True
    assert _seen(sc, east, 4, "right", 1.5) is True
    assert _seen(sc, east, 4, "left", 1.5) is False


def test_incidence_limit():
    # pose at (1, 1) looking at the south wall's marker at (3.5, 0): incidence atan(2.5/1) ≈ 68°
    for theta, expect in ((90.0, True), (75.0, True), (60.0, False)):
        sc = scenario(camera={"max_incidence_deg": theta, "fov_deg": 120, "range_m": 10})
        p = _one_pose(sc, 1.0, 1.0, -math.degrees(math.atan2(1, 2.5)))
        assert _seen(sc, p, 0, "left", 3.5) is expect, theta


def test_triangle_disc_and_infinite_range():
    # marker 30° off the optical axis at distance 1.1 R: triangle ξ = 0.95 R (seen), disc d > R (not seen)
    R = 2.0
    d = 1.1 * R
    px, py = 3.0 - d * math.sin(math.radians(30)), 4.0 - d * math.cos(math.radians(30))
    results = {}
    for model, rng in (("triangle", R), ("disc", R), ("triangle", "inf")):
        sc = scenario(camera={"range_model": model, "range_m": rng, "fov_deg": 94})
        p = _one_pose(sc, px, py, 90.0)
        results[(model, rng)] = _seen(sc, p, 2, "left", 3.0)  # north wall runs 6 → 0: offset 3 is x = 3
    assert results == {("triangle", R): True, ("disc", R): False, ("triangle", "inf"): True}
    sc = scenario(camera={"range_m": "inf"})
    far = _one_pose(sc, 3.0, 0.5, 90.0)
    assert _seen(sc, far, 2, "left", 3.0) is True


def test_sight_line_within_corner_clearance_of_a_wall_end_is_blocked():
    # partition end at (3, 2); the sight line from (1, 0.5) to a north-wall point passes near it
    for eps, gap, expect in ((0.01, 0.005, False), (0.01, 0.02, True), (0.0, 0.005, True)):
        sc = scenario(wall=[{"from": [3.0, 0.0], "to": [3.0, 2.0], "mountable": False}], los={"corner_clearance_m": eps},
                      camera={"range_m": "inf", "fov_deg": 170})
        P = np.array([1.0, 0.5])
        end = np.array([3.0, 2.0])
        # aim at a north-wall point so that the line passes `gap` above the wall's end
        aim = end + np.array([0.0, gap])
        t = (4.0 - P[1]) / (aim[1] - P[1])
        X = P + t * (aim - P)
        pose = _one_pose(sc, *P, math.degrees(math.atan2(*(X - P)[::-1])))
        assert _seen(sc, pose, 2, "left", 6.0 - X[0]) is expect, (eps, gap)


def test_unmountable_wall_blocks_sight_and_takes_no_marker():
    sc = scenario(wall=[{"from": [1.0, 2.0], "to": [5.0, 2.0], "mountable": False}])
    assert 4 not in set(mo.site_of(sc).faces.wall)
    pose = _one_pose(sc, 3.0, 1.0, 90.0)
    assert _seen(sc, pose, 2, "left", 3.0) is False  # the glass wall at y = 2 hides the north wall
    assert _seen(sc, _one_pose(sc, 3.0, 3.0, 90.0), 2, "left", 3.0) is True


def test_marker_own_wall_never_blocks_and_other_walls_behind_do_not_either():
    sc = scenario(camera={"range_m": "inf"})
    pose = _one_pose(sc, 3.0, 2.0, -90.0)
    for o in (0.5, 2.0, 3.0, 4.0, 5.5):
        assert _seen(sc, pose, 0, "left", o) is (abs(o - 3.0) <= 2.0 * math.tan(math.radians(47)))


def test_clockwise_outline_markers_are_seen_from_inside():
    sc = scenario(boundary=[{"points": [[0, 0], [0, 4], [6, 4], [6, 0]]}], camera={"range_m": "inf"})
    # edge 1 runs (0,4) → (6,4): the north wall, its inner face is "right"
    assert _seen(sc, _one_pose(sc, 3.0, 2.0, 90.0), 1, "right", 3.0) is True


def test_weighted_coverage_counts_weights():
    sc = scenario(interest=[{"points": [[0, 0], [3, 0], [3, 4], [0, 4]], "weight": 5.0}])
    f = mo.site_of(sc).faces.index(3, "left")  # the west wall
    ev = mo.evaluate_coverage(sc, [(f, 2.0)], detail=True)
    w = mo.site_of(sc).poses.weight
    assert ev.covered_weight == pytest.approx(float(w[ev.views > 0].sum()))
    assert ev.total_weight == pytest.approx(float(w.sum()))
    # markers on the west wall are mostly seen from the weighted west half
    assert ev.coverage > (ev.views > 0).mean()


def test_marker_at_a_t_junction_is_hidden_from_both_sides():
    # partition standing on the south wall at x = 3: a marker exactly at its foot is inside the joint
    sc = scenario(wall=[{"from": [3.0, 0.0], "to": [3.0, 2.0]}], camera={"range_m": "inf", "fov_deg": 120})
    west, east = _one_pose(sc, 2.0, 1.0, -90.0), _one_pose(sc, 4.0, 1.0, -90.0)
    assert _seen(sc, west, 0, "left", 3.0) is False and _seen(sc, east, 0, "left", 3.0) is False
    assert _seen(sc, west, 0, "left", 2.9) is True and _seen(sc, east, 0, "left", 2.9) is False
    assert _seen(sc, east, 0, "left", 3.1) is True and _seen(sc, west, 0, "left", 3.1) is False
    f = mo.site_of(sc).faces.index(0, "left")
    assert mo.evaluate_coverage(sc, [(f, 3.0)]) == 0.0
