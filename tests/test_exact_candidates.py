"""Maximal cells, robust cells, polishing and the continuous bound (issues 8 and 28, docs/exact.md).

Every check here is against values computed apart from the code under test: the kernel's seen
intervals read point by point (``seen``), the millimetre grid of robust points built directly from
the interval ends (``robust_grid``), and brute force over dense sampled positions.
"""
from __future__ import annotations

import numpy as np
import pytest

import _factory

import markeropt as mo
from markeropt.candidates.exact import (INSIDE_M, PRINT_STEP_M, exact_candidates, maximal_cells, polish_layout,
                                        robust_cells)
from markeropt.coverage.evaluate import evaluate_coverage
from markeropt.errors import SolverError
from markeropt.model.geometry import TOL

from _factory import scenario, tiny_room


def tiny(spacing=0.6, sep=None, **poses):
    markers = {"slot_spacing_m": spacing}
    if sep is not None:
        markers["min_separation_m"] = sep
    return scenario(poses={"grid_m": 1.0, "headings": 4, **poses}, markers=markers)


# ---------------------------------------------------------------------------------------------- oracles

def endpoints(sc, f):
    """Distinct ends of the seen intervals of face f, sorted (the kernel's intervals are already
    eroded and clipped to the placeable range)."""
    iv = mo.site_of(sc).visibility
    sel = iv.face == f
    return np.unique(np.r_[iv.lo[sel], iv.hi[sel]])


def grid(sc, step):
    """(face, offset) of every point of the ``step`` grid over [m, W − m] of every face, sorted."""
    m = sc.markers.edge_margin_m
    F, O = [], []
    for f, W in enumerate(mo.site_of(sc).faces.length):
        k = np.arange(np.ceil(m / step - 1e-9), np.floor((W - m) / step + 1e-9) + 1)
        F.append(np.full(len(k), f))
        O.append(np.round(k * step, 9))
    return np.concatenate(F).astype(np.int64), np.concatenate(O)


def robust_grid(sc):
    """Every robust point, built from its definition: a point of the millimetre grid in [m, W − m] at
    least INSIDE_M from every end of a seen interval of its face."""
    F, O = grid(sc, PRINT_STEP_M)
    keep = np.ones(len(F), dtype=bool)
    for f in np.unique(F):
        e = endpoints(sc, f)
        if len(e):
            on = F == f
            d = np.min(np.abs(O[on][:, None] - e[None, :]), axis=1)
            keep[np.flatnonzero(on)[d < INSIDE_M - 1e-12]] = False
    return F[keep], O[keep]


def seen(sc, face, offset):
    """(K, P) bool: pose k sees the marker at (face[p], offset[p]) by the kernel's intervals (the
    containment rule of SeenIntervals.contains); ``face, offset`` sorted by (face, offset)."""
    iv = mo.site_of(sc).visibility
    face, offset = np.asarray(face), np.asarray(offset, dtype=float)
    span = float(mo.site_of(sc).faces.length.max()) + 10.0
    key = face * span + offset
    assert np.all(np.diff(key) >= 0)
    first = np.searchsorted(key, iv.face * span + iv.lo - TOL, side="left")
    stop = np.searchsorted(key, iv.face * span + iv.hi + TOL, side="right")
    A = np.zeros((iv.n_poses, len(face)), dtype=bool)
    for k, a, b in zip(iv.pose, first, stop):
        A[k, a:b] = True
    return A


def pose_set(sc, f, x):
    return set(mo.site_of(sc).visibility.contains(int(f), float(x)).tolist())


def weight_of(sc, poses):
    return float(mo.site_of(sc).poses.weight[sorted(poses)].sum()) if poses else 0.0


def face_of(sc, mk):
    return mo.site_of(sc).faces.index(mk.wall, mk.face)


def as_pairs(sc, markers):
    return [(face_of(sc, mk), mk.offset_m) for mk in markers]


def on_mm_grid(x):
    return abs(x / PRINT_STEP_M - round(x / PRINT_STEP_M)) < 1e-6


def inside_open_cell(sc, f, x):
    e = endpoints(sc, f)
    return not len(e) or float(np.min(np.abs(e - x))) >= INSIDE_M - 1e-12


def pair_brute_force(sc, F, O, sep):
    """Best covered weight of two markers at the sampled positions (F, O): with ``sep`` the pairs on
    one face closer than it are left out; ``sep=None``: every pair (the separation relaxed)."""
    w = mo.site_of(sc).poses.weight
    A = seen(sc, F, O).astype(float)
    single = w @ A
    both = A.T @ (w[:, None] * A)  # weight seen by both markers of each pair
    union = single[:, None] + single[None, :] - both
    if sep is not None:
        close = (F[:, None] == F[None, :]) & (np.abs(O[:, None] - O[None, :]) < sep - 1e-9)
        np.fill_diagonal(close, False)  # one marker twice is a single marker, always allowed
        union[close] = -1.0
    return float(union.max())


# ------------------------------------------------------------------------------------- maximal cells

@pytest.mark.parametrize("make", [tiny, tiny_room], ids=["tiny", "tiny_room"])
def test_cells_are_maximal_and_their_points_agree(make):
    sc = make()
    face, start, end = maximal_cells(sc)
    assert len(face) and np.all(start <= end)
    key = face * 1000.0 + start
    assert np.all(np.diff(key) > 0)  # sorted by (face, start), each stretch once
    for f, a, b in zip(face, start, end):  # one pose set over the whole closed stretch
        s = pose_set(sc, f, a)
        assert s and s == pose_set(sc, f, b) == pose_set(sc, f, (a + b) / 2)
    # no kept set is contained in another kept set of the same face
    sets = [pose_set(sc, f, (a + b) / 2) for f, a, b in zip(face, start, end)]
    for i in range(len(face)):
        for j in range(len(face)):
            if i != j and face[i] == face[j]:
                assert not sets[i] <= sets[j]
    # and every point of every face (a 2 cm grid, the interval ends, the robust points) is dominated
    F, O = grid(sc, 0.02)
    iv = mo.site_of(sc).visibility
    RF, RO = robust_grid(sc)
    for f, o in list(zip(F, O)) + list(zip(iv.face, iv.lo)) + list(zip(iv.face, iv.hi)) + list(zip(RF[::7], RO[::7])):
        s = pose_set(sc, f, o)
        assert not s or any(s <= sets[i] for i in np.flatnonzero(face == f))


def test_knife_edges_are_kept_as_single_point_cells(tmp_path):
    # two poses whose seen stretches of the bottom wall overlap by 0.1 mm: the one maximal cell is that
    # overlap, narrower than the millimetre grid, so there is no robust point seeing both
    sc = knife_room(tmp_path)
    face, start, end = maximal_cells(sc)
    assert face.tolist() == [0]
    assert end[0] - start[0] == pytest.approx(1e-4, abs=1e-8)
    assert pose_set(sc, 0, (start[0] + end[0]) / 2) == {0, 1}
    assert robust_cells(sc)[0].size == 0  # the maximal open cell has no robust point


# -------------------------------------------------------------------------------------- robust cells

@pytest.mark.parametrize("make", [tiny, tiny_room, lambda: _factory.micro(8, 2)], ids=["tiny", "tiny_room", "micro"])
def test_robust_cells_are_printable_points_inside_maximal_open_cells(make):
    sc = make()
    rf, rx = robust_cells(sc)
    assert len(rf) and np.all(np.diff(rf * 1000.0 + rx) > 0)
    cf, cs, ce = maximal_cells(sc)
    RF, RO = robust_grid(sc)
    for f, x in zip(rf, rx):
        assert on_mm_grid(x)
        e = endpoints(sc, f)
        below, above = e[e < x].max(), e[e > x].min()  # the open cell (below, above) holding x
        assert x - below >= INSIDE_M - 1e-12 and above - x >= INSIDE_M - 1e-12
        # x sees the pose set of the whole open cell: the intervals strictly around it
        iv = mo.site_of(sc).visibility
        sel = (iv.face == f) & (iv.lo <= below + 1e-12) & (iv.hi >= above - 1e-12)
        s = pose_set(sc, f, x)
        assert s == set(iv.pose[sel].tolist()) == pose_set(sc, f, (below + above) / 2)
        # maximal among the open cells of its face: a start at its left end, an end at its right end
        assert np.any((iv.face == f) & (iv.lo == below)) and np.any((iv.face == f) & (iv.hi == above))
        # and inside a closed maximal cell's set (what makes the cells' MILP bound the robust one)
        assert any(s <= pose_set(sc, g, (a + b) / 2) for g, a, b in zip(cf, cs, ce) if g == f)
    # every robust point of the grid sees a subset of some robust cell of its face
    sets = {}
    for f, x in zip(rf, rx):
        sets.setdefault(int(f), []).append(pose_set(sc, f, x))
    A = seen(sc, RF, RO)
    for p in range(0, len(RF), 5):
        s = set(np.flatnonzero(A[:, p]).tolist())
        assert not s or any(s <= t for t in sets.get(int(RF[p]), []))


@pytest.mark.parametrize("robust", [False, True])
def test_candidates_shape_runs_and_conflicts(robust):
    sc = tiny_room()
    c = exact_candidates(sc, robust=robust)
    if robust:
        rf, rx = robust_cells(sc)
        assert c.kind == "robust cells" and c.face.tolist() == rf.tolist() and np.array_equal(c.offset, rx)
    else:
        f, a, b = maximal_cells(sc)
        assert c.kind == "exact" and c.face.tolist() == f.tolist() and np.allclose(c.offset, (a + b) / 2)
    assert np.all(np.diff(c.face * 100.0 + c.offset) > 0)
    A = c.matrix().toarray()
    for j in range(len(c)):  # the runs are exactly the poses seeing each candidate
        assert set(np.flatnonzero(A[:, j])) == pose_set(sc, c.face[j], c.offset[j])
    sep = sc.markers.min_separation_m
    close = {(a, b) for a in range(len(c)) for b in range(a + 1, len(c))
             if c.face[a] == c.face[b] and abs(c.offset[a] - c.offset[b]) < sep - 1e-9}
    assert close and close == set(map(tuple, c.conflicts.tolist()))


# ------------------------------------------------------------------------------------ the continuous bound

def test_m1_bound_and_layout_against_brute_force():
    sc = tiny_room()
    W = float(mo.site_of(sc).poses.weight.sum())
    res = mo.solve_placement(sc, 1)
    assert (res.guarantee, res.bound_scope, res.status) == ("continuous", "continuous", "optimal")
    # brute force: every millimetre of every face, every interval end, every cell
    F, O = grid(sc, 0.001)
    dense = float((mo.site_of(sc).poses.weight @ seen(sc, F, O)).max())
    iv = mo.site_of(sc).visibility
    at_ends = max(weight_of(sc, pose_set(sc, f, o)) for f, o in zip(np.r_[iv.face, iv.face], np.r_[iv.lo, iv.hi]))
    cf, cs, ce = maximal_cells(sc)
    cells = max(weight_of(sc, pose_set(sc, f, (a + b) / 2)) for f, a, b in zip(cf, cs, ce))
    assert cells == at_ends >= dense
    RF, RO = robust_grid(sc)
    robust = float((mo.site_of(sc).poses.weight @ seen(sc, RF, RO)).max())
    assert res.bound * W >= cells - 1e-9
    assert res.covered_weight == robust  # polish: the best robust point of any face
    assert res.covered_weight >= res.info["slot_covered_weight"]
    assert res.info["continuous"]["cells"] == len(cf)


@pytest.fixture(scope="module")
def room_and_dense():
    sc = tiny_room()
    F, O = grid(sc, 0.01)
    return sc, F, O


def test_m2_bound_at_least_brute_force_with_and_without_separation(room_and_dense):
    sc, F, O = room_and_dense
    W = float(mo.site_of(sc).poses.weight.sum())
    sep = sc.markers.min_separation_m
    assert sep > 0
    with_sep = pair_brute_force(sc, F, O, sep)
    relaxed = pair_brute_force(sc, F, O, None)
    assert relaxed >= with_sep > 0
    res = mo.solve_placement(sc, 2)
    assert (res.guarantee, res.bound_scope, res.status) == ("continuous", "continuous", "optimal")
    assert res.bound * W >= relaxed - 1e-9  # the bound relaxes the separation: above both
    assert res.covered_weight >= with_sep  # optimal: no sampled layout keeping the separation is better
    assert res.bound >= res.coverage
    offs = sorted(mk.offset_m for mk in res.markers if face_of(sc, mk) == face_of(sc, res.markers[0]))
    assert all(b - a >= sep - 1e-9 for a, b in zip(offs, offs[1:]))


@pytest.mark.parametrize("make", [tiny, tiny_room], ids=["tiny", "tiny_room"])
@pytest.mark.parametrize("M", [1, 2, 3, 4])
def test_candidate_milps_below_the_continuous_bound(make, M):
    sc = make()
    W = float(mo.site_of(sc).poses.weight.sum())
    default = mo.solve_placement(sc, M)
    robust = mo.solve_placement(sc, M, candidates="exact", polish=False)
    slots = mo.solve_placement(sc, M, polish=False)
    assert default.guarantee == default.bound_scope == "continuous"
    assert (robust.guarantee, robust.bound_scope) == ("robust cells", "slots")
    assert (slots.guarantee, slots.bound_scope) == ("slots", "slots")
    for r in (default, robust, slots):
        assert r.bound >= r.coverage
        assert evaluate_coverage(sc, r.markers) == pytest.approx(r.coverage, abs=1e-12)
        assert r.covered_weight <= default.bound * W + 1e-9  # every layout is below the continuous bound
    assert robust.info["candidates"] == {"kind": "robust cells", "count": len(robust_cells(sc)[0]),
                                         "conflicts": len(exact_candidates(sc, robust=True).conflicts)}
    # the slot certificate of the default is the polish=False run's, and polishing never lost
    assert default.info["slot_coverage"] == pytest.approx(slots.coverage)
    assert default.info["slot_bound"] == pytest.approx(slots.bound)
    assert default.info["slot_status"] == slots.status == "optimal"
    assert default.covered_weight >= slots.covered_weight
    assert "continuous_exact" not in default.info["candidates"]
    assert isinstance(default.info["continuous"], dict) and default.info["continuous"]["cells"] == len(maximal_cells(sc)[0])


@pytest.mark.parametrize("make", [tiny, tiny_room, lambda: _factory.micro(6, 5), lambda: tiny(sep=0.0)],
                         ids=["tiny", "tiny_room", "micro", "tiny_nosep"])
@pytest.mark.parametrize("M", [1, 2, 3])
def test_exact_path_equals_slot_path_when_both_continuous_optimal(make, M):
    sc = make()
    slots = mo.solve_placement(sc, M)
    exact = mo.solve_placement(sc, M, candidates="exact")
    for r in (slots, exact):
        assert (r.status, r.guarantee, r.bound_scope) == ("optimal", "continuous", "continuous")
        assert r.bound >= r.coverage and r.gap <= 1e-6
        for mk in r.markers:  # each marker printed on a slot or on a robust point
            f = face_of(sc, mk)
            assert (f, mk.offset_m) in slot_positions(sc) or (on_mm_grid(mk.offset_m) and inside_open_cell(sc, f, mk.offset_m))
    assert exact.covered_weight == slots.covered_weight
    assert exact.bound == pytest.approx(slots.bound, abs=1e-12)


def slot_positions(sc):
    s = mo.site_of(sc).slots
    return set(zip(s.face.tolist(), s.offset.tolist()))


def knife_room(tmp_path, extra_rows=""):
    """BOX with hand-placed poses, 45° incidence limit: poses 0 and 1 see the bottom wall over
    [0.1, 1.915] and [1.9149, 3.7449] (eroded by the 0.085 m half-marker), overlapping by 0.1 mm."""
    (tmp_path / "p.csv").write_text("x,y,yaw_deg,weight\n1.0,1.0,-90,1\n2.8299,1.0,-90,1\n" + extra_rows)
    return scenario(camera={"max_incidence_deg": 45.0, "range_m": 3.0}, poses={"file": "p.csv"},
                    path=tmp_path / "knife.toml")


def test_sub_millimetre_optimum_is_reported_honestly(tmp_path):
    # the continuous optimum (both poses) needs a marker in a 0.1 mm cell: the printed layout covers
    # one pose, the bound says two, and the status is not "optimal"
    sc = knife_room(tmp_path)
    res = mo.solve_placement(sc, 1)
    assert res.covered_weight == 1.0 and res.bound == 1.0 and res.total_weight == 2.0
    assert res.status != "optimal" and res.gap == pytest.approx(1.0)
    assert res.bound_scope == "continuous"
    assert mo.evaluate_sampled(sc, res.markers).covered_weight == 1.0


def test_sub_millimetre_optimum_exact_candidates(tmp_path):
    # the same room through the robust cells: none exists, yet a robust layout covering a pose does
    sc = knife_room(tmp_path)
    res = mo.solve_placement(sc, 1, candidates="exact")
    assert res.covered_weight == 1.0 and res.bound == 1.0 and res.status != "optimal"
    assert res.bound >= res.coverage


def test_bad_candidates_option_and_refine_is_gone():
    with pytest.raises(SolverError, match="candidates"):
        mo.solve_placement(tiny(), 1, candidates="cells")
    with pytest.raises(SolverError, match="refine"):
        mo.solve_placement(tiny(), 1, candidates="refine")


# -------------------------------------------------------------------------------------------- polish

def random_layout(sc, rng, k, pts):
    sep = sc.markers.min_separation_m
    layout = []
    for i in rng.permutation(len(pts[0])):
        f, o = int(pts[0][i]), float(pts[1][i])
        if all(g != f or abs(o - p) >= sep for g, p in layout):
            layout.append((f, o))
        if len(layout) == k:
            break
    return layout


def test_polish_never_lowers_coverage_and_prints_robust_points():
    sc = tiny(headings=6)
    rng = np.random.default_rng(7)
    pts = grid(sc, 0.05)
    pts = (pts[0], pts[1] + rng.uniform(-0.02, 0.02, len(pts[1])))  # off the grid, as SA's layouts are
    sep, m = sc.markers.min_separation_m, sc.markers.edge_margin_m
    raised = 0
    for _ in range(15):
        layout = random_layout(sc, rng, int(rng.integers(1, 5)), pts)
        layout = [(f, float(np.clip(o, m, mo.site_of(sc).faces.length[f] - m))) for f, o in layout]
        before = evaluate_coverage(sc, layout)
        out = polish_layout(sc, layout)
        assert len(out) == len(layout)
        after = evaluate_coverage(sc, out)
        assert after >= before - 1e-12
        raised += after > before
        by_face = {}
        for mk, (f0, o0) in zip(out, layout):
            f = face_of(sc, mk)
            assert m - 1e-9 <= mk.offset_m <= mo.site_of(sc).faces.length[f] - m + 1e-9
            if (f, mk.offset_m) != (f0, o0):  # a moved marker sits on a robust point
                assert on_mm_grid(mk.offset_m) and inside_open_cell(sc, f, mk.offset_m)
            by_face.setdefault(f, []).append(mk.offset_m)
        for offs in by_face.values():
            assert np.all(np.diff(np.sort(offs)) >= sep - 1e-9)
    assert raised >= 5  # the starts are bad: polishing does real work


def test_polish_improves_a_bad_layout_to_the_robust_m1_optimum():
    sc = tiny()
    w = mo.site_of(sc).poses.weight
    F, O = grid(sc, 0.05)
    vals = w @ seen(sc, F, O)
    worst = (int(F[np.argmin(vals)]), float(O[np.argmin(vals)]))
    RF, RO = robust_grid(sc)
    rvals = w @ seen(sc, RF, RO)
    best, own_best = float(rvals.max()), float(rvals[RF == worst[0]].max())
    out = polish_layout(sc, [worst])
    assert evaluate_coverage(sc, [worst], detail=True).covered_weight < own_best <= best
    # moving to any face: the best robust point of the room, which the continuous M = 1 bound meets
    assert evaluate_coverage(sc, out, detail=True).covered_weight == best
    res = mo.solve_placement(sc, 1)
    assert res.covered_weight == best and res.bound * res.total_weight == pytest.approx(best)
    # kept on its face, it reaches that face's best robust point only
    own = polish_layout(sc, [worst], any_face=False)
    assert face_of(sc, own[0]) == worst[0]
    assert evaluate_coverage(sc, own, detail=True).covered_weight == own_best


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_polish_is_a_local_optimum_for_single_moves(seed):
    # after polishing no single marker can move to any robust point of any face and cover more
    sc = tiny(headings=6)
    rng = np.random.default_rng(seed)
    pts = grid(sc, 0.05)
    start = random_layout(sc, rng, 3, pts)
    sep = sc.markers.min_separation_m
    layout = as_pairs(sc, polish_layout(sc, start))
    w = mo.site_of(sc).poses.weight
    base = evaluate_coverage(sc, layout, detail=True).covered_weight
    RF, RO = robust_grid(sc)
    A = seen(sc, RF, RO)
    for i, (fi, oi) in enumerate(layout):
        rest = layout[:i] + layout[i + 1:]
        covered = np.zeros(len(w), dtype=bool)
        for f, o in rest:
            covered[sorted(pose_set(sc, f, o))] = True
        gain = w[~covered] @ A[~covered]
        ok = np.ones(len(RF), dtype=bool)
        for f, o in rest:  # a move keeps the separation from the markers that stay
            ok &= (RF != f) | (np.abs(RO - o) >= sep - 1e-9)
        assert gain[ok].max() > 0
        assert float(w[covered].sum() + gain[ok].max()) <= base + 1e-9


# ------------------------------------------------------------------------- against SCIP's continuous MINLP

def test_continuous_bound_meets_scip_continuous_optimum():
    # SCIP's global MINLP over continuous λ on a room where the 0.5 m slots lose a pose (M = 1; M = 2
    # takes SCIP three times as long, and the brute force above covers two markers)
    pytest.importorskip("pyscipopt")
    from markeropt.placement.literal import solve_literal_continuous

    sc = _factory.micro(6, 5, paper=True)  # the point model the literal MINLP needs
    cont = solve_literal_continuous(sc, 1, time_limit=120, gamma_bound=20.0)
    res = mo.solve_placement(sc, 1)
    assert cont.status == res.status == "optimal" and res.bound_scope == "continuous"
    # printed (robust) layout = the continuous optimum = the continuous bound
    assert res.covered_weight == pytest.approx(cont.covered_weight) == pytest.approx(5.0)
    assert res.bound * res.total_weight == pytest.approx(5.0)
    assert res.info["slot_covered_weight"] == pytest.approx(4.0)


def test_polish_stops_at_its_deadline_and_never_lowers_coverage():
    import time

    import markeropt as mo
    from markeropt.candidates.exact import polish_layout

    sc = mo.load_scenario(__import__("pathlib").Path(__file__).resolve().parent.parent / "models" / "room1.toml")
    start = mo.solve_placement(sc, 8, method="greedy").markers
    t = time.perf_counter()
    now = polish_layout(sc, start, deadline=t)  # already due: nothing moves
    assert time.perf_counter() - t < 1.0 and [(m.face, m.offset_m) for m in now] == [(m.face, m.offset_m) for m in start]
    full = polish_layout(sc, start)
    assert mo.evaluate_coverage(sc, full) >= mo.evaluate_coverage(sc, start)
