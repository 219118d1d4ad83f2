"""The marker model (issue 28, "a real marker's coverage"): a pose counts a marker at offset λ iff it
sees all of [λ − h, λ + h], h = size/2 + install tolerance ("whole", the default) or the tolerance
alone ("point"). The kernel erodes the seen intervals by h (markeropt/site/kernel.py ``_erode``);
``mo.sees_marker`` / ``mo.evaluate_sampled`` ask the same question point by point, sharing no code
with it. Every layout a solve returns must hold, at its coordinates rounded to the millimetre, by
that second evaluation.
"""
from __future__ import annotations

import numpy as np
import pytest

import _factory

import markeropt as mo
from markeropt.placement.curve import coverage_curve

from _factory import scenario, tiny_room


def tiny(**poses):
    return scenario(poses={"grid_m": 1.0, "headings": 4, **poses}, markers={"slot_spacing_m": 0.6})


ROOMS = {
    "tiny_room": tiny_room,
    "micro": lambda: _factory.micro(8, 2),
    "tiny": tiny,
}


def face_of(sc, mk):
    return mo.site_of(sc).faces.index(mk.wall, mk.face)


def printed(markers):
    """The layout as written out: offsets rounded to the millimetre, as plain dicts."""
    return [{"wall": m.wall, "face": m.face, "offset_m": round(m.offset_m, 3)} for m in markers]


# ------------------------------------------------------------------------ (a) kernel = sampled at slots

@pytest.mark.parametrize("name", list(ROOMS))
def test_kernel_equals_sampled_whole_marker_at_every_slot(name):
    sc = ROOMS[name]()
    assert sc.markers.visibility == "whole" and sc.markers.half_width() == pytest.approx(0.085)
    s = mo.site_of(sc).slots
    A = mo.coverage_matrix(sc).toarray().astype(bool)
    B = mo.sees_marker(sc, s.face, s.offset)
    assert A.shape == B.shape == (len(mo.site_of(sc).poses), len(s))
    assert A.any() and not A.all()
    assert np.array_equal(A, B)


# ------------------------------------------------------------------ (b) random layouts: kernel = sampled

@pytest.mark.parametrize("seed", range(5))
def test_random_layouts_kernel_equals_sampled(seed):
    rng = np.random.default_rng(seed)
    for name, make in ROOMS.items():
        sc = make()
        W = mo.site_of(sc).faces.length
        m = sc.markers.edge_margin_m
        for _ in range(4):
            k = int(rng.integers(1, 6))
            f = rng.integers(0, len(W), k)
            o = m + rng.random(k) * (W[f] - 2 * m)
            layout = list(zip(f.tolist(), o.tolist()))
            kernel = mo.evaluate_coverage(sc, layout, detail=True)
            sampled = mo.evaluate_sampled(sc, layout)
            assert sampled.covered_weight == kernel.covered_weight, (name, layout)
            assert sampled.total_weight == kernel.total_weight


# ------------------------------------------------- (c) every solve's layout holds at its printed mm


RUNS = {
    "default": {},
    "polish=False": {"polish": False},
    "exact": {"candidates": "exact"},
    "sa": {"method": "sa", "seed": 0, "iterations": 300, "restarts": 2},
    "greedy": {"method": "greedy"},
}


@pytest.mark.parametrize("run", list(RUNS))
@pytest.mark.parametrize("M", [2, 4])
@pytest.mark.parametrize("name", list(ROOMS))
def test_solved_layouts_hold_at_printed_millimetres(name, M, run):
    sc = ROOMS[name]()
    res = mo.solve_placement(sc, M, **RUNS[run])
    assert len(res.markers) == M and res.covered_weight > 0
    ev = mo.evaluate_sampled(sc, printed(res.markers))
    assert ev.covered_weight == res.covered_weight
    assert ev.total_weight == res.total_weight


# ------------------------------------------------------------------- (d) the installation tolerance

@pytest.mark.parametrize("name, M", [("tiny_room", 3), ("micro", 2), ("tiny", 4)])
def test_installation_within_tolerance_keeps_every_claimed_pose(name, M):
    sc = ROOMS[name]()
    tol, size = sc.markers.install_tolerance_m, sc.markers.size_m
    assert tol == 0.01
    res = mo.solve_placement(sc, M)
    claimed_union = np.zeros(len(mo.site_of(sc).poses), dtype=bool)
    for mk in res.markers:
        f = face_of(sc, mk)
        claimed = mo.sees_marker(sc, f, mk.offset_m)[:, 0]
        assert claimed.any()
        assert set(np.flatnonzero(claimed).tolist()) == set(mo.site_of(sc).visibility.contains(f, mk.offset_m).tolist())
        claimed_union |= claimed
        for d in (-tol, -tol / 2, tol / 2, tol):
            physical = mo.sees_marker(sc, f, mk.offset_m + d, half_width=size / 2)[:, 0]
            assert np.all(physical[claimed]), (mk, d)
    assert float(mo.site_of(sc).poses.weight[claimed_union].sum()) == res.covered_weight


# ------------------------------------------------------------------------------ (e) erosion exactness

def _intervals(sc):
    iv = mo.site_of(sc).visibility
    return iv.pose, iv.face, iv.lo, iv.hi


def test_point_model_without_tolerance_is_the_papers_point_model():
    sc = tiny_room()
    point = tiny_room(markers={"slot_spacing_m": 0.6, "visibility": "point", "install_tolerance_m": 0.0})
    paper = mo.paper_model(sc)
    assert point.markers == paper.markers and point.markers.half_width() == 0.0
    for a, b in zip(_intervals(point), _intervals(paper)):
        assert np.array_equal(a, b)
    # the paper's point test (eqs. 4–12) at the centre, at every slot and on a fine grid of each face
    faces = mo.site_of(paper).faces
    for f in range(len(faces)):
        o = np.arange(paper.markers.edge_margin_m, faces.length[f] - paper.markers.edge_margin_m, 0.0137)
        xy = faces.point(np.full(len(o), f), o)
        lit = mo.sees(paper, xy, np.repeat(faces.normal[f][None], len(o), axis=0), np.full(len(o), faces.wall[f]))
        kern = np.zeros_like(lit)
        for j, x in enumerate(o):
            kern[mo.site_of(paper).visibility.contains(f, x), j] = True
        assert np.array_equal(lit, kern), f
    s = mo.site_of(paper).slots
    assert np.array_equal(mo.coverage_matrix(paper).toarray().astype(bool), mo.sees_marker(paper, s.face, s.offset))
    # and the whole marker sees less than its centre point: a subset at every slot, strictly somewhere
    A_whole = mo.coverage_matrix(sc).toarray().astype(bool)
    A_point = mo.coverage_matrix(paper).toarray().astype(bool)
    assert np.array_equal(mo.site_of(sc).slots.offset, s.offset)
    assert not np.any(A_whole & ~A_point) and np.any(A_point & ~A_whole)


def test_whole_intervals_are_the_point_intervals_eroded():
    # the point model with no margin gives the raw seen intervals of the whole face; eroded by
    # h = size/2 + tol and clipped to [m, W − m] they are the whole model's intervals exactly
    sc = tiny_room()
    raw = tiny_room(markers={"slot_spacing_m": 0.6, "visibility": "point", "install_tolerance_m": 0.0,
                             "edge_margin_m": 0.0})
    h, m = sc.markers.half_width(), sc.markers.edge_margin_m
    assert h == pytest.approx(0.085)
    pose, face, lo, hi = _intervals(raw)
    W = mo.site_of(sc).faces.length[face]
    elo, ehi = np.maximum(lo + h, m), np.minimum(hi - h, W - m)
    keep = elo <= ehi
    assert (~keep).any()  # some seen stretches are narrower than a marker: they go
    order = np.lexsort((elo[keep], face[keep], pose[keep]))
    wp, wf, wlo, whi = _intervals(sc)
    assert np.array_equal(wp, pose[keep][order]) and np.array_equal(wf, face[keep][order])
    assert np.allclose(wlo, elo[keep][order], rtol=0, atol=1e-12)
    assert np.allclose(whi, ehi[keep][order], rtol=0, atol=1e-12)


def test_larger_marker_sees_a_subset_at_every_slot():
    kw = {"slot_spacing_m": 0.6, "edge_margin_m": 0.15}
    small = tiny_room(markers={**kw, "size_m": 0.15})
    large = tiny_room(markers={**kw, "size_m": 0.3})
    assert np.array_equal(mo.site_of(small).slots.offset, mo.site_of(large).slots.offset)
    A15 = mo.coverage_matrix(small).toarray().astype(bool)
    A30 = mo.coverage_matrix(large).toarray().astype(bool)
    assert A30.any()
    assert not np.any(A30 & ~A15)  # a subset, pose by pose, at every slot
    assert np.any(A15 & ~A30)  # and strictly: the wider marker loses poses
    s = mo.site_of(large).slots
    assert np.array_equal(A30, mo.sees_marker(large, s.face, s.offset))
    assert mo.evaluate_coverage(large, list(zip(s.face, s.offset))) < mo.evaluate_coverage(small, list(zip(s.face, s.offset)))


# ---------------------------------------------------------------------------- (f) SCIP's root bound

def test_scip_root_bound_is_above_the_final_bound_when_it_branches():
    # tiny(), M = 3 over the slots: SCIP needs a tree (31 nodes when written)
    sc = tiny()
    res = mo.solve_placement(sc, 3, polish=False, solver="scip")
    assert res.info["solver"] == "scip" and res.status == "optimal"
    assert res.nodes > 1
    root = res.info["root_bound"]
    assert res.coverage <= res.bound <= root + 1e-12 <= 1.0 + 1e-12
    assert root > res.bound  # the tree closed a real gap


# --------------------------------------------------------------------------- (g) bound ≥ coverage

@pytest.mark.parametrize("name", ["tiny_room", "tiny"])
def test_default_bound_at_least_coverage(name):
    sc = ROOMS[name]()
    prev = 0.0
    for M in (1, 2, 3, 4):
        res = mo.solve_placement(sc, M)
        assert res.bound_scope == "continuous" and res.bound is not None
        assert res.bound >= res.coverage
        assert res.coverage >= prev  # one more marker never covers less
        prev = res.coverage


def test_coverage_curve_bound_at_least_coverage():
    sc = tiny_room()
    curve = coverage_curve(sc, [1, 2, 3])
    assert [r.M for r in curve] == [1, 2, 3]
    for r in curve:
        assert r.bound_scope == "continuous" and r.bound >= r.coverage
        assert mo.evaluate_sampled(sc, printed(r.markers)).covered_weight == r.covered_weight
    assert curve[0].coverage < curve[1].coverage < curve[2].coverage


def test_cli_evaluate_sampled_checks_the_layout_apart_from_the_kernel(tmp_path, capsys):
    import json as _json

    from markeropt.cli.main import main
    from markeropt.io.scenario_file import save_scenario

    path, lay, out = tmp_path / "tiny.json", tmp_path / "layout.json", tmp_path / "eval.json"
    save_scenario(_factory.tiny_room(), path)
    assert main(["-q", "solve", str(path), "-M", "3", "--json", str(lay)]) == 0
    claimed = _json.loads(lay.read_text())["covered_weight"]
    capsys.readouterr()
    assert main(["-q", "evaluate", str(path), str(lay), "--sampled", "--json", str(out)]) == 0
    assert "checked apart from the kernel" in capsys.readouterr().out
    data = _json.loads(out.read_text())
    assert data["sampled"]["covered_weight"] == data["covered_weight"] == claimed
    assert data["sampled"]["poses_only_kernel"] == data["sampled"]["poses_only_sampled"] == 0


def test_a_relative_gap_proof_does_not_lower_the_bound():
    from markeropt.placement.continuous import _proven_bound

    # integral weights, an integral proof: every layout covers a whole number ≤ ⌊bound⌋ = covered
    assert _proven_bound(4001.4, 4001.0, 11664.0, True) == 4001.0
    # a proof by the relative gap only (bound a weight unit or more above): the bound stays what is proven
    assert _proven_bound(4002.0000003, 4001.0, 11664.0, True) == 4002.0000003
    assert _proven_bound(10.3, 10.25, 30.0, False) == 10.3
    # and on a solve: with a loose tolerance the reported bound is never below the Lagrangian bound
    # unless the integral proof holds
    sc = _factory.tiny_room()
    res = mo.solve_placement(sc, 3, mip_rel_gap=0.05)
    W = res.total_weight
    D = res.info["continuous"]["lagrangian_bound"] * W
    assert res.bound * W >= min(D, np.floor(D + 1e-6 * W)) - 1e-9 and res.bound >= res.coverage
