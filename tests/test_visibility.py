"""The interval kernel against the literal point test of docs/reference/visibility.md, and one hand-made case per rule.

The point test ``sees`` is the paper's model (eqs. 4–12 at one point), so those comparisons run under
``mo.paper_model`` (``visibility = "point"``, ``install_tolerance_m = 0``: the kernel's seen intervals
are the points seen). Under the default whole-marker model (docs/marker_model.md) the kernel is checked
against ``mo.sees_marker``, the sampled whole-marker test written apart from it, on the same rooms."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import markeropt as mo
from markeropt.coverage.evaluate import coverage_matrix, marker_views
from markeropt.site.poses import Poses
from markeropt.site.visibility import seen_intervals, sees

from _factory import scenario


def point_scenario(*args, **tables):
    """``_factory.scenario`` under the paper's point model: the model the point test ``sees`` decides."""
    return mo.paper_model(scenario(*args, **tables))


def _random_scenario(seed: int, range_model: str, finite: bool, incidence: float, paper: bool = True):
    """A room with random pillars and partitions at generic (non-degenerate) coordinates; under the
    paper's point model unless ``paper=False`` (then the default whole-marker model)."""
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
    return (point_scenario if paper else scenario)(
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


#: The random convex-ish rooms of _random_scenario, as hypothesis strategies (point and whole model alike).
ROOMS = dict(
    seed=st.integers(0, 10**6),
    range_model=st.sampled_from(["triangle", "disc"]),
    finite=st.booleans(),
    incidence=st.sampled_from([90.0, 75.0, 45.0]),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**ROOMS)
def test_interval_kernel_agrees_with_point_test(seed, range_model, finite, incidence):
    _check_kernel_against_point_test(_random_scenario(seed, range_model, finite, incidence), seed)


def _kernel_at(iv, sel, o, K):
    """The kernel's answer at offset ``o`` of the intervals ``sel`` (one face): which poses see it, and
    which are compared — points within 1e-6 m of an interval end sit on a boundary of the rules."""
    got = np.zeros(K, dtype=bool)
    got[iv.pose[sel & (iv.lo <= o) & (iv.hi >= o)]] = True
    near = sel & ((np.abs(iv.lo - o) < 1e-6) | (np.abs(iv.hi - o) < 1e-6))
    ok = np.ones(K, dtype=bool)
    ok[iv.pose[near]] = False
    return got, ok


def _check_kernel_against_point_test(sc, seed, n_offsets=12):
    """The interval kernel (``seen_intervals``) against the literal point test (``sees``) at random
    offsets of every face: two independent implementations of docs/reference/visibility.md."""
    iv = seen_intervals(sc)
    rng = np.random.default_rng(seed + 1)
    site = mo.site_of(sc)
    faces = site.faces
    K = len(site.poses)
    compared = 0
    for f in range(len(faces)):
        m = sc.markers.edge_margin_m
        if faces.length[f] <= 2 * m:
            continue
        offs = rng.uniform(m, faces.length[f] - m, size=n_offsets)
        X = faces.point(np.full(len(offs), f), offs)
        ref = sees(sc, X, np.repeat(faces.normal[f][None], len(offs), 0), np.full(len(offs), faces.wall[f]))
        sel = iv.face == f
        for i, o in enumerate(offs):
            got, ok = _kernel_at(iv, sel, o, K)
            assert np.array_equal(got[ok], ref[ok, i]), (seed, f, o, np.flatnonzero(got != ref[:, i]))
            compared += int(ref[ok, i].sum())
    return compared


def _check_kernel_against_whole_marker_test(sc, seed, n_offsets=12):
    """Under the whole-marker model: the kernel's seen intervals (centres λ whose span [λ − h, λ + h]
    is seen, eroded in ``site.kernel._erode``) against ``mo.sees_marker`` — 41 points of the span, each
    by the point test ``sees`` — at random offsets of every face. Offsets within 1e-6 m of an interval
    end (a span with an end on a boundary of the rules) are not compared.

    Where the kernel counts a pose, the sampled test must too. The sampled test can miss a shadow
    narrower than its spacing (2h/40 ≈ 4 mm: a wall standing on the face, a thin wall seen edge-on), so
    where only it counts a pose the kernel must name a witness — the middle of a gap, narrower than the
    spacing, in the pose's seen points on the span (the kernel's point model, no edge margin) — and the
    point test ``sees`` must reject that point. Returns (pairs compared seen, such narrow shadows)."""
    assert sc.markers.visibility == "whole" and sc.markers.half_width() > 0
    h = sc.markers.half_width()
    iv = seen_intervals(sc)
    points = seen_intervals(replace(sc, markers=replace(sc.markers, visibility="point", install_tolerance_m=0.0,
                                                        edge_margin_m=0.0)))
    rng = np.random.default_rng(seed + 1)
    faces = mo.site_of(sc).faces
    K = len(mo.site_of(sc).poses)
    compared = shadows = 0
    for f in range(len(faces)):
        m = sc.markers.edge_margin_m
        if faces.length[f] <= 2 * m:
            continue
        offs = rng.uniform(m, faces.length[f] - m, size=n_offsets)
        ref = mo.sees_marker(sc, np.full(len(offs), f), offs)
        sel = iv.face == f
        for i, o in enumerate(offs):
            got, ok = _kernel_at(iv, sel, o, K)
            assert not np.any(got[ok] & ~ref[ok, i]), (seed, f, o, np.flatnonzero(ok & got & ~ref[:, i]))
            for k in np.flatnonzero(ok & ref[:, i] & ~got):
                mine = (points.face == f) & (points.pose == k) & (points.hi >= o - h) & (points.lo <= o + h)
                gaps, at = [], o - h  # the parts of the span outside every seen interval
                for lo, hi in sorted(zip(points.lo[mine], points.hi[mine])):
                    if lo > at:
                        gaps.append((at, lo))
                    at = max(at, hi)
                if at < o + h:
                    gaps.append((at, o + h))
                assert gaps and all(b - a < 2 * h / 40 for a, b in gaps), (seed, f, o, k, gaps)
                a, b = gaps[0]
                X = faces.point(np.array([f]), np.array([0.5 * (a + b)]))
                assert not sees(sc, X, faces.normal[f][None], [faces.wall[f]])[k, 0], (seed, f, o, k, gaps)
                shadows += 1
            compared += int(ref[ok, i].sum())
    return compared, shadows


def _inside(poly, pts):
    """Ray casting: which of ``pts`` lie strictly inside the polygon ``poly`` (an (n, 2) array)."""
    pts = np.atleast_2d(pts)
    x, y = pts[:, 0][:, None], pts[:, 1][:, None]
    a, b = poly, np.roll(poly, -1, axis=0)
    cross = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return (cross & (x < xs)).sum(axis=1) % 2 == 1


def _outline(rng, shape):
    """An outline with inward (reflex) corners: an L, a U or a T, with random proportions."""
    W, H = rng.uniform(5, 9), rng.uniform(4, 7)
    if shape == "L":
        a, b = rng.uniform(0.35, 0.65) * W, rng.uniform(0.35, 0.65) * H
        return [[0, 0], [W, 0], [W, b], [a, b], [a, H], [0, H]]
    if shape == "U":
        t, d = rng.uniform(0.25, 0.4) * W, rng.uniform(0.3, 0.6) * H
        return [[0, 0], [W, 0], [W, H], [W - t, H], [W - t, d], [t, d], [t, H], [0, H]]
    x1, x2, h = rng.uniform(0.2, 0.4) * W, rng.uniform(0.6, 0.8) * W, rng.uniform(0.4, 0.6) * H
    return [[x1, 0], [x2, 0], [x2, h], [W, h], [W, H], [0, H], [0, h], [x1, h]]


def _nonconvex_scenario(seed: int, shape: str, rotate: bool, kinds: tuple[str, ...], range_model: str,
                        paper: bool = True):
    """A non-convex room (L, U or T outline, maybe rotated by a random angle and clockwise) with
    interior walls of the requested kinds: "thin" (any angle), "tee" (a wall standing on the
    outline: a T-junction), "collinear" (two walls on one line with a gap), "touching" (two walls
    sharing an end), "stem" (a wall standing on another wall's middle), and a rotated pillar.
    Under the paper's point model unless ``paper=False`` (then the default whole-marker model)."""
    rng = np.random.default_rng(seed)
    poly = np.array(_outline(rng, shape), dtype=float)
    if rotate:
        t = rng.uniform(0, 2 * math.pi)
        R = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
        poly = poly @ R.T + rng.uniform(-3, 3, 2)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    walls, obstacles = [], []

    def fits(a, b, skip_start=False):  # the segment a→b lies inside the room (its start may be on a wall)
        # (the far end is always tested: a tee or stem ending outside the room is not a valid scenario)
        ts = np.linspace(0.03, 1.0, 12) if skip_start else np.linspace(0.0, 1.0, 12)
        return bool(np.all(_inside(poly, a + ts[:, None] * (b - a))))

    def direction(angle=None):
        t = rng.uniform(0, 2 * math.pi) if angle is None else angle
        return np.array([math.cos(t), math.sin(t)])

    def add(a, b, skip_start=False):
        if fits(a, b, skip_start) and np.linalg.norm(b - a) > 0.3:
            walls.append({"from": a.tolist(), "to": b.tolist(), "mountable": bool(rng.integers(0, 4) > 0)})
            return True
        return False

    for kind in kinds:
        for _ in range(30):  # tries until a wall of this kind fits
            a = rng.uniform(lo, hi)
            if kind == "thin":
                ok = add(a, a + rng.uniform(0.6, 2.0) * direction())
            elif kind == "tee":  # from a point inside an outline edge, roughly across the room
                e = int(rng.integers(0, len(poly)))
                p, q = poly[e], poly[(e + 1) % len(poly)]
                a = p + rng.uniform(0.25, 0.75) * (q - p)
                n = np.array([-(q - p)[1], (q - p)[0]]) / np.linalg.norm(q - p)
                if not _inside(poly, a + 0.05 * n)[0]:
                    n = -n
                ok = add(a, a + rng.uniform(0.6, 1.5) * (n + rng.uniform(-0.5, 0.5) * (q - p) / np.linalg.norm(q - p)),
                         skip_start=True)
            elif kind == "collinear":
                d = direction()
                l1, gap, l2 = rng.uniform(0.5, 1.2), rng.uniform(0.3, 0.8), rng.uniform(0.5, 1.2)
                ok = fits(a, a + (l1 + gap + l2) * d) and add(a, a + l1 * d) and add(a + (l1 + gap) * d, a + (l1 + gap + l2) * d)
            elif kind == "touching":
                d1, d2 = direction(), direction()
                ok = fits(a, a + d1) and fits(a, a + d2) and abs(d1 @ d2) < 0.95 and add(a, a + rng.uniform(0.5, 1.2) * d1) \
                    and add(a + rng.uniform(0.5, 1.2) * d2, a)  # the second ends where the first starts
            elif kind == "stem" and walls:
                w = walls[int(rng.integers(0, len(walls)))]
                p, q = np.array(w["from"]), np.array(w["to"])
                a = p + rng.uniform(0.3, 0.7) * (q - p)
                n = np.array([-(q - p)[1], (q - p)[0]]) / np.linalg.norm(q - p)
                ok = add(a, a + rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.2) * n, skip_start=True)
            elif kind == "pillar":
                s, t = rng.uniform(0.2, 0.5), rng.uniform(0, math.pi / 2)
                sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * s / 2 @ np.array(
                    [[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]]) + a
                ok = bool(np.all(_inside(poly, sq * 1.0))) and bool(np.all(_inside(poly, a + 1.5 * (sq - a))))
                if ok:
                    obstacles.append({"points": sq.tolist()})
            else:
                ok = False
            if ok:
                break
    boundary = poly.tolist()
    if rng.integers(0, 2):
        boundary = boundary[::-1]  # clockwise outline
    return (point_scenario if paper else scenario)(
        camera={"fov_deg": float(rng.uniform(50, 150)), "range_m": float(rng.uniform(2, 7)), "range_model": range_model,
                "max_incidence_deg": float(rng.choice([90.0, 75.0]))},
        los={"corner_clearance_m": float(rng.uniform(0, 0.05))},
        poses={"random": 50, "seed": int(seed), "clearance_m": 0.2},
        boundary=[{"points": boundary, "unmountable_edges": [int(rng.integers(0, len(boundary)))]}],
        obstacle=obstacles,
        wall=walls,
    )


_KINDS = ("thin", "tee", "collinear", "touching", "stem", "pillar")

#: The non-convex rooms of _nonconvex_scenario, as hypothesis strategies.
NONCONVEX_ROOMS = dict(
    seed=st.integers(0, 10**6),
    shape=st.sampled_from(["L", "U", "T"]),
    rotate=st.booleans(),
    kinds=st.lists(st.sampled_from(_KINDS), min_size=0, max_size=4).map(tuple),
    range_model=st.sampled_from(["triangle", "disc"]),
)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**NONCONVEX_ROOMS)
def test_interval_kernel_agrees_with_point_test_in_nonconvex_rooms(seed, shape, rotate, kinds, range_model):
    """Non-convex rooms: inward corners of the outline occlude, rotated and thin walls, T-junctions
    on the outline and on walls, collinear walls with a gap, walls touching at their ends.

    Mutations, run in process by wrapping ``site.kernel._candidate_walls`` (25 fixed seeds of each
    strategy): "outline edges never occlude" (true only in a convex room) — 0/25 convex rooms fail,
    21/25 of these do; "walls sharing an end with the marker's wall are skipped as its own" — 13/25
    of these fail. The point test ``sees`` is not touched by either: the two sides stay independent.
    """
    sc = _nonconvex_scenario(seed, shape, rotate, kinds, range_model)
    _check_kernel_against_point_test(sc, seed)


@pytest.mark.slow
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**ROOMS)
def test_interval_kernel_agrees_with_whole_marker_test(seed, range_model, finite, incidence):
    """The same rooms under the default whole-marker model: the kernel against ``mo.sees_marker``."""
    _check_kernel_against_whole_marker_test(_random_scenario(seed, range_model, finite, incidence, paper=False), seed)


@pytest.mark.slow
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**NONCONVEX_ROOMS)
def test_interval_kernel_agrees_with_whole_marker_test_in_nonconvex_rooms(seed, shape, rotate, kinds, range_model):
    """The non-convex rooms under the default whole-marker model: walls standing on a face and walls
    touching it cast the narrow shadows the sampled test can miss, each witnessed by the point test
    (seeds 0–299 of both generators: 132 such shadows among 332 008 seen pairs, each witnessed)."""
    _check_kernel_against_whole_marker_test(_nonconvex_scenario(seed, shape, rotate, kinds, range_model, paper=False), seed)


def test_nonconvex_generator_builds_what_it_says():
    """The strategy really produces the features: a reflex corner, and each kind of wall."""
    sc = _nonconvex_scenario(7, "U", True, _KINDS, "triangle")
    poly = sc.boundary.array
    a, b, c = poly, np.roll(poly, -1, axis=0), np.roll(poly, -2, axis=0)
    u, v = b - a, c - b
    turn = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    assert (turn > 0).any() and (turn < 0).any()  # both convex and reflex corners
    assert len(sc.thin_walls) >= 6 and len(sc.obstacles) == 1
    ends = [tuple(np.round(p, 9)) for w in sc.thin_walls for p in (w.start, w.end)]
    assert len(ends) > len(set(ends))  # two walls share an end
    # a "tee": some wall end lies on an outline edge
    e = np.array([[w.start, w.end] for w in sc.thin_walls], dtype=float).reshape(-1, 2)
    on = []
    for p, q in zip(poly, np.roll(poly, -1, axis=0)):
        d = q - p
        t = ((e - p) @ d) / (d @ d)
        dist = np.abs(d[0] * (e - p)[:, 1] - d[1] * (e - p)[:, 0]) / np.linalg.norm(d)
        on.append((dist < 1e-9) & (t > 0) & (t < 1))
    assert np.any(on)
    assert _check_kernel_against_point_test(sc, 7) > 50  # and the comparison saw many seen pairs
    whole = _nonconvex_scenario(7, "U", True, _KINDS, "triangle", paper=False)
    assert whole.boundary == sc.boundary and whole.thin_walls == sc.thin_walls  # the same room, the default model
    assert _check_kernel_against_whole_marker_test(whole, 7)[0] > 50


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
    sc = point_scenario(wall=[{"from": [3, 0.5], "to": [3, 3.5]}])  # wall 4, direction +y: left faces −x
    west, east = _one_pose(sc, 1.5, 2.0, 0.0), _one_pose(sc, 4.5, 2.0, 180.0)
    assert _seen(sc, west, 4, "right", 1.5) is False  # the right face points +x, away from a west pose
    assert _seen(sc, west, 4, "left", 1.5) is True
    assert _seen(sc, east, 4, "right", 1.5) is True
    assert _seen(sc, east, 4, "left", 1.5) is False


def test_incidence_limit():
    # pose at (1, 1) looking at the south wall's marker at (3.5, 0): incidence atan(2.5/1) ≈ 68°
    for theta, expect in ((90.0, True), (75.0, True), (60.0, False)):
        sc = point_scenario(camera={"max_incidence_deg": theta, "fov_deg": 120, "range_m": 10})
        p = _one_pose(sc, 1.0, 1.0, -math.degrees(math.atan2(1, 2.5)))
        assert _seen(sc, p, 0, "left", 3.5) is expect, theta


def test_triangle_disc_and_infinite_range():
    # marker 30° off the optical axis at distance 1.1 R: triangle ξ = 0.95 R (seen), disc d > R (not seen)
    R = 2.0
    d = 1.1 * R
    px, py = 3.0 - d * math.sin(math.radians(30)), 4.0 - d * math.cos(math.radians(30))
    results = {}
    for model, rng in (("triangle", R), ("disc", R), ("triangle", "inf")):
        sc = point_scenario(camera={"range_model": model, "range_m": rng, "fov_deg": 94})
        p = _one_pose(sc, px, py, 90.0)
        results[(model, rng)] = _seen(sc, p, 2, "left", 3.0)  # north wall runs 6 → 0: offset 3 is x = 3
    assert results == {("triangle", R): True, ("disc", R): False, ("triangle", "inf"): True}
    sc = point_scenario(camera={"range_m": "inf"})
    far = _one_pose(sc, 3.0, 0.5, 90.0)
    assert _seen(sc, far, 2, "left", 3.0) is True


def test_sight_line_within_corner_clearance_of_a_wall_end_is_blocked():
    # partition end at (3, 2); the sight line from (1, 0.5) to a north-wall point passes near it
    for eps, gap, expect in ((0.01, 0.005, False), (0.01, 0.02, True), (0.0, 0.005, True)):
        sc = point_scenario(wall=[{"from": [3.0, 0.0], "to": [3.0, 2.0], "mountable": False}], los={"corner_clearance_m": eps},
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
    sc = point_scenario(wall=[{"from": [1.0, 2.0], "to": [5.0, 2.0], "mountable": False}])
    assert 4 not in set(mo.site_of(sc).faces.wall)
    pose = _one_pose(sc, 3.0, 1.0, 90.0)
    assert _seen(sc, pose, 2, "left", 3.0) is False  # the glass wall at y = 2 hides the north wall
    assert _seen(sc, _one_pose(sc, 3.0, 3.0, 90.0), 2, "left", 3.0) is True


def test_marker_own_wall_never_blocks_and_other_walls_behind_do_not_either():
    sc = point_scenario(camera={"range_m": "inf"})
    pose = _one_pose(sc, 3.0, 2.0, -90.0)
    for o in (0.5, 2.0, 3.0, 4.0, 5.5):
        assert _seen(sc, pose, 0, "left", o) is (abs(o - 3.0) <= 2.0 * math.tan(math.radians(47)))


def test_clockwise_outline_markers_are_seen_from_inside():
    sc = point_scenario(boundary=[{"points": [[0, 0], [0, 4], [6, 4], [6, 0]]}], camera={"range_m": "inf"})
    # edge 1 runs (0,4) → (6,4): the north wall, its inner face is "right"
    assert _seen(sc, _one_pose(sc, 3.0, 2.0, 90.0), 1, "right", 3.0) is True


def test_weighted_coverage_counts_weights():
    """Both sides independent of evaluate_coverage: which poses see the marker comes from the point
    test ``sees`` (not the interval kernel behind ``views``), and each pose's weight from the interest
    rectangle's geometry (x < 3 → 5, else 1), not from ``poses.weight``. Catches: coverage counted per
    pose instead of by weight, the interest weight applied to the wrong poses (e.g. ``x ≤ 3`` read as
    the east half), and covered weight summed from the kernel's views of a different face."""
    sc = point_scenario(interest=[{"points": [[0, 0], [3, 0], [3, 4], [0, 4]], "weight": 5.0}])
    site = mo.site_of(sc)
    f = site.faces.index(3, "left")  # the west wall, running (0, 4) → (0, 0): offset 2 is (0, 2)
    assert np.allclose(site.faces.point(f, 2.0), [0.0, 2.0])
    ev = mo.evaluate_coverage(sc, [(f, 2.0)], detail=True)
    x = site.poses.xy[:, 0]
    weight = np.where(x < 3.0, 5.0, 1.0)  # no pose sits on x = 3 (the grid is at 0.75, 1.25, …)
    assert np.all(np.abs(x - 3.0) > 0.1)
    seen = sees(sc, np.array([[0.0, 2.0]]), np.array([[1.0, 0.0]]), [3])[:, 0]
    assert 0 < seen.sum() < len(seen)
    assert ev.covered_weight == pytest.approx(float(weight[seen].sum()), abs=1e-9)
    assert ev.total_weight == pytest.approx(float(weight.sum()), abs=1e-9)
    assert ev.coverage == pytest.approx(float(weight[seen].sum() / weight.sum()), abs=1e-12)
    # markers on the west wall are mostly seen from the weighted west half
    assert ev.coverage > seen.mean()


def test_weighted_coverage_counts_weights_of_whole_markers():
    """The same room and marker under the default whole-marker model: which poses count comes from the
    sampled whole-marker test ``mo.sees_marker`` (the point test along the 17 cm span), each weight from
    the interest rectangle's geometry. A whole marker is seen from no more poses than its centre."""
    sc = scenario(interest=[{"points": [[0, 0], [3, 0], [3, 4], [0, 4]], "weight": 5.0}])
    assert sc.markers.visibility == "whole"
    site = mo.site_of(sc)
    f = site.faces.index(3, "left")
    ev = mo.evaluate_coverage(sc, [(f, 2.0)], detail=True)
    weight = np.where(site.poses.xy[:, 0] < 3.0, 5.0, 1.0)
    seen = mo.sees_marker(sc, [f], [2.0])[:, 0]
    centre = sees(sc, np.array([[0.0, 2.0]]), np.array([[1.0, 0.0]]), [3])[:, 0]
    assert 0 < seen.sum() < centre.sum() and not np.any(seen & ~centre)
    assert ev.covered_weight == pytest.approx(float(weight[seen].sum()), abs=1e-9)
    assert ev.coverage == pytest.approx(float(weight[seen].sum() / weight.sum()), abs=1e-12)


@pytest.mark.slow
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10**6))
def test_sparse_matrix_agrees_with_whole_marker_test_at_the_slots(seed):
    """Under the default whole-marker model: the coverage matrix is the kernel's single-marker views,
    and at every slot it agrees with ``mo.sees_marker`` but for configurations on a boundary."""
    sc = _random_scenario(seed, "triangle", True, 90.0, paper=False)
    A = coverage_matrix(sc).toarray().astype(bool)
    slots = mo.site_of(sc).slots
    for s in range(0, len(slots), max(1, len(slots) // 25)):
        views = marker_views(sc, [(int(slots.face[s]), float(slots.offset[s]))])
        assert np.array_equal(views > 0, A[:, s])
    ref = mo.sees_marker(sc, slots.face, slots.offset)
    assert ref.any() and (A != ref).sum() <= 0.001 * A.size


def test_marker_at_a_t_junction_is_hidden_from_both_sides():
    # partition standing on the south wall at x = 3: a marker exactly at its foot is inside the joint
    sc = point_scenario(wall=[{"from": [3.0, 0.0], "to": [3.0, 2.0]}], camera={"range_m": "inf", "fov_deg": 120})
    west, east = _one_pose(sc, 2.0, 1.0, -90.0), _one_pose(sc, 4.0, 1.0, -90.0)
    assert _seen(sc, west, 0, "left", 3.0) is False and _seen(sc, east, 0, "left", 3.0) is False
    assert _seen(sc, west, 0, "left", 2.9) is True and _seen(sc, east, 0, "left", 2.9) is False
    assert _seen(sc, east, 0, "left", 3.1) is True and _seen(sc, west, 0, "left", 3.1) is False
    f = mo.site_of(sc).faces.index(0, "left")
    assert mo.evaluate_coverage(sc, [(f, 3.0)]) == 0.0
