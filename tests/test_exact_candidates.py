"""Exact candidates (maximal cells of the interval arrangement) and continuous polishing (issue 8)."""
from __future__ import annotations

import numpy as np
import pytest

import _factory

import markeropt as mo
from markeropt.candidates.exact import exact_candidates, maximal_cells, polish_layout
from markeropt.coverage.evaluate import evaluate_coverage
from markeropt.errors import SolverError

from _factory import scenario


def tiny(spacing=0.6, sep=None, **poses):
    markers = {"slot_spacing_m": spacing}
    if sep is not None:
        markers["min_separation_m"] = sep
    return scenario(poses={"grid_m": 1.0, "headings": 4, **poses}, markers=markers)


def fine_offsets(sc, step=0.01):
    """Every face sampled every ``step`` m over [m, W − m]: (face, offset) pairs."""
    m = sc.markers.edge_margin_m
    out = []
    for f, W in enumerate(mo.site_of(sc).faces.length):
        out += [(f, o) for o in np.arange(m, W - m + 1e-12, step)]
    return out


def single_weights(sc, pairs):
    return np.array([evaluate_coverage(sc, [p]) for p in pairs])


def test_cells_are_maximal_and_their_points_agree():
    sc = tiny()
    face, start, end = maximal_cells(sc)
    assert len(face) and np.all(start <= end)
    iv = mo.site_of(sc).visibility
    for f, a, b in zip(face, start, end):
        s = set(iv.contains(f, a))
        assert s == set(iv.contains(f, b)) == set(iv.contains(f, (a + b) / 2))
    # no kept set is contained in another kept set of the same face, nor in any sampled point's set
    sets = [set(iv.contains(f, (a + b) / 2)) for f, a, b in zip(face, start, end)]
    for i in range(len(face)):
        for j in range(len(face)):
            if i != j and face[i] == face[j]:
                assert not sets[i] <= sets[j]
    for f, o in fine_offsets(sc, 0.02):
        s = set(iv.contains(f, o))
        dominated = any(s <= sets[i] for i in np.flatnonzero(face == f))
        assert dominated or not s


def test_candidates_shape_runs_and_conflicts():
    sc = tiny()
    c = exact_candidates(sc)
    assert c.kind == "exact" and len(c) == len(maximal_cells(sc)[0])
    key = c.face * 100.0 + c.offset
    assert np.all(np.diff(key) > 0)
    A = c.matrix().toarray()
    for j in range(len(c)):  # the runs are exactly the poses seeing each candidate
        assert set(np.flatnonzero(A[:, j])) == set(mo.site_of(sc).visibility.contains(int(c.face[j]), float(c.offset[j])))
    sep = sc.markers.min_separation_m
    close = {(a, b) for a in range(len(c)) for b in range(a + 1, len(c))
             if c.face[a] == c.face[b] and abs(c.offset[a] - c.offset[b]) < sep - 1e-9}
    assert close == set(map(tuple, c.conflicts.tolist()))


def test_m1_exact_equals_brute_force_max():
    sc = tiny()
    c = exact_candidates(sc)
    best_cand = single_weights(sc, [(int(f), float(o)) for f, o in zip(c.face, c.offset)]).max()
    brute = single_weights(sc, fine_offsets(sc, 0.01)).max()
    iv = mo.site_of(sc).visibility  # every interval endpoint, clipped to the placeable range
    m = sc.markers.edge_margin_m
    W = mo.site_of(sc).faces.length[iv.face]
    ends = [(int(f), float(np.clip(o, m, w - m))) for f, o, w in
            zip(np.r_[iv.face, iv.face], np.r_[iv.lo, iv.hi], np.r_[W, W])]
    at_ends = single_weights(sc, ends).max()
    res = mo.solve_placement(sc, 1, candidates="exact")
    assert res.status == "optimal"
    assert res.coverage == pytest.approx(best_cand) == pytest.approx(at_ends)
    assert res.coverage >= brute - 1e-12
    assert res.info["candidates"] == {"kind": "exact", "count": len(c), "conflicts": len(c.conflicts),
                                      "continuous_exact": True}
    assert evaluate_coverage(sc, res.markers) == pytest.approx(res.coverage)


@pytest.mark.parametrize("M", [1, 2, 3])
def test_exact_at_least_every_slot_optimum(M):
    # without a minimum separation every layout moves into maximal cells, so exact ≥ slots always
    for spacing in (0.6, 0.3, 0.15):
        sc = tiny(spacing, sep=0.0)
        slots = mo.solve_placement(sc, M)
        exact = mo.solve_placement(sc, M, candidates="exact")
        assert exact.status == slots.status == "optimal"
        assert exact.info["candidates"]["continuous_exact"]
        assert exact.coverage >= slots.coverage - 1e-9
        assert evaluate_coverage(sc, exact.markers) == pytest.approx(exact.coverage)


def test_exact_m2_beats_brute_force_pairs():
    sc = tiny(sep=0.0)
    pts = fine_offsets(sc, 0.1)
    res = mo.solve_placement(sc, 2, candidates="exact")
    from markeropt.coverage.evaluate import marker_views

    seen = np.array([marker_views(sc, [p]) > 0 for p in pts])  # (P, K)
    w = mo.site_of(sc).poses.weight
    best = max(float(w[seen[i] | seen[j]].sum()) for i in range(len(pts)) for j in range(i, len(pts))) / w.sum()
    assert res.coverage >= best - 1e-12


def test_bad_candidates_option():
    with pytest.raises(SolverError, match="candidates"):
        mo.solve_placement(tiny(), 1, candidates="cells")


def test_polish_never_lowers_coverage():
    sc = tiny(headings=6)
    rng = np.random.default_rng(7)
    pts = fine_offsets(sc, 0.05)
    sep = sc.markers.min_separation_m
    for _ in range(15):
        k = int(rng.integers(1, 5))
        layout = []
        for i in rng.permutation(len(pts)):
            f, o = pts[i]
            if all(g != f or abs(o - p) >= sep for g, p in layout):
                layout.append((f, o))
            if len(layout) == k:
                break
        before = evaluate_coverage(sc, layout)
        out = polish_layout(sc, layout)
        assert len(out) == len(layout)
        assert evaluate_coverage(sc, out) >= before - 1e-12
        by_face = {}
        for mk in out:  # the result respects the margin and the separation
            f = mo.site_of(sc).faces.index(mk.wall, mk.face)
            assert sc.markers.edge_margin_m - 1e-9 <= mk.offset_m <= mo.site_of(sc).faces.length[f] - sc.markers.edge_margin_m + 1e-9
            by_face.setdefault(f, []).append(mk.offset_m)
        for offs in by_face.values():
            offs = np.sort(offs)
            assert np.all(np.diff(offs) >= sep - 1e-9)


def test_polish_improves_a_bad_layout_to_the_m1_optimum():
    sc = tiny()
    vals = single_weights(sc, fine_offsets(sc, 0.05))
    worst = fine_offsets(sc, 0.05)[int(np.argmin(vals))]
    out = polish_layout(sc, [worst])
    best = mo.solve_placement(sc, 1, candidates="exact").coverage
    assert evaluate_coverage(sc, [worst]) < best
    # one marker alone on its face: its best point on that face, never worse than the start
    f = worst[0]
    on_face = single_weights(sc, [p for p in fine_offsets(sc, 0.01) if p[0] == f]).max()
    assert evaluate_coverage(sc, out) >= on_face - 1e-12
    assert evaluate_coverage(sc, out) > evaluate_coverage(sc, [worst])
    # moving to any face, a single marker's best relocation is the continuous M = 1 optimum
    assert evaluate_coverage(sc, out) == pytest.approx(best, abs=1e-12)
    # kept on its face, it reaches that face's best point only
    own = polish_layout(sc, [worst], any_face=False)
    assert evaluate_coverage(sc, own) == pytest.approx(on_face, abs=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_polish_is_a_local_optimum_for_single_moves(seed):
    # after polishing no single marker can move to any point of any face (a fine grid here) and cover more
    sc = tiny(headings=6)
    rng = np.random.default_rng(seed)
    pts = fine_offsets(sc, 0.05)
    start = [pts[i] for i in rng.choice(len(pts), 3, replace=False)]
    sep = sc.markers.min_separation_m
    layout = [(mo.site_of(sc).faces.index(m.wall, m.face), m.offset_m) for m in polish_layout(sc, start)]
    base = evaluate_coverage(sc, layout)
    for i in range(len(layout)):
        rest = layout[:i] + layout[i + 1:]
        for f, o in pts:
            if all(g != f or abs(o - q) >= sep - 1e-9 for g, q in rest):
                assert evaluate_coverage(sc, rest + [(f, o)]) <= base + 1e-12


def micro(K=6, seed=5):
    """The triangular room of tests/test_literal_continuous.py; seed 5: the 0.5 m slots lose a pose."""
    return _factory.micro(K, seed)


@pytest.mark.parametrize("M, exact_w, slot_w", [(1, 5.0, 4.0), (2, 6.0, 5.0)])
def test_exact_beats_slots_on_micro(M, exact_w, slot_w):
    # M = 2 also covers a Benders cut with no x terms (tiny reduced model), which once crashed
    sc = micro()
    ex = mo.solve_placement(sc, M, candidates="exact")
    sl = mo.solve_placement(sc, M, polish=False)  # the slot optimum itself
    assert ex.status == sl.status == "optimal" and ex.info["candidates"]["continuous_exact"]
    assert (ex.covered_weight, sl.covered_weight) == (pytest.approx(exact_w), pytest.approx(slot_w))
    assert ex.bound_scope == "continuous" and sl.bound_scope == "slots"
    polished = mo.solve_placement(sc, M)  # the default: the slot optimum polished, between the two
    assert slot_w - 1e-9 <= polished.covered_weight <= exact_w + 1e-9
    assert polished.info["slot_covered_weight"] == pytest.approx(slot_w) and polished.bound_scope == "slots"


@pytest.mark.parametrize("M", [1, 2])
def test_exact_equals_scip_continuous_optimum(M):
    pytest.importorskip("pyscipopt")
    from markeropt.placement.literal import solve_literal_continuous

    sc = micro()
    cont = solve_literal_continuous(sc, M, time_limit=120, gamma_bound=20.0)  # γ bound as test_literal_continuous
    ex = mo.solve_placement(sc, M, candidates="exact")
    assert cont.status == ex.status == "optimal"
    assert ex.covered_weight == pytest.approx(cont.covered_weight)
