"""Simulated annealing (method="sa"): brute-force optima on tiny rooms, determinism, the incremental
objective against the independent evaluation, and the limits of what SA can be compared with.

Slots are the MILP's discretisation; SA searches the continuous walls, so it may beat the slot
optimum. Its true ceiling is the continuous optimum, computed here by brute force over the interval
lower ends (docs/sa.md, "What SA is compared with").
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import markeropt as mo
from markeropt.coverage.evaluate import coverage_matrix
from markeropt.model.geometry import TOL
from markeropt.io.scenario_file import scenario_from_dict
from markeropt.solvers.sa import Stabber, temperature


def tiny(**over) -> mo.Scenario:
    """A 3 x 2 m room with a pillar: 132 poses, 44 slots — small enough for brute force."""
    data = {
        "name": "tiny",
        "camera": {"fov_deg": 94.0, "range_m": 2.5},
        "markers": {"edge_margin_m": 0.1, "min_separation_m": 0.2, "slot_spacing_m": 0.3},
        "poses": {"grid_m": 0.35, "headings": 6, "clearance_m": 0.3},
        "boundary": [{"points": [[0, 0], [3, 0], [3, 2], [0, 2]]}],
        "obstacle": [{"points": [[1.9, 0.8], [2.2, 0.8], [2.2, 1.1], [1.9, 1.1]]}],
    }
    for k, v in over.items():
        data[k] = {**data[k], **v} if isinstance(v, dict) else v
    return scenario_from_dict(data)


def brute_force(A: np.ndarray, w: np.ndarray, M: int, ok=lambda combo: True) -> float:
    """Max over M-subsets of candidate columns of the covered weight (A: K x C boolean, unit weights).

    Each column is a Python int bit set of its poses, so a subset's coverage is one OR and a popcount."""
    assert np.all(w == 1.0)
    bits = [int("".join("1" if b else "0" for b in col[::-1]) or "0", 2) for col in A.T]
    best = 0
    for combo in itertools.combinations(range(len(bits)), M):
        u = 0
        for c in combo:
            u |= bits[c]
        n = u.bit_count()
        if n > best and ok(combo):
            best = n
    return float(best)


def slot_optimum(sc, M):
    A = coverage_matrix(sc).toarray().astype(bool)
    conflict = {tuple(map(int, p)) for p in mo.site_of(sc).slots.conflicts(sc.markers.min_separation_m)}
    return brute_force(A, mo.site_of(sc).poses.weight, M, lambda c: not any(p in conflict for p in itertools.combinations(c, 2)))


def continuous_candidates(sc):
    """Every distinct interval lower end per face: some optimum of the continuous problem without the
    separation rule sits at such points (slide each marker left to the last lower end it passes —
    it keeps every pose it saw), so brute force over them is that problem's exact optimum."""
    iv = mo.site_of(sc).visibility
    pairs = sorted({(int(f), float(o)) for f, o in zip(iv.face, iv.lo)})
    stab = Stabber(iv)
    A = np.zeros((iv.n_poses, len(pairs)), dtype=bool)
    for c, (f, o) in enumerate(pairs):
        A[stab(f, o), c] = True
    # drop candidates whose pose set is contained in another's: they never improve a brute force
    keep = [c for c in range(len(pairs))
            if not any((A[:, c] <= A[:, d]).all() and ((A[:, c] < A[:, d]).any() or d < c) for d in range(len(pairs)) if d != c)]
    return [pairs[c] for c in keep], A[:, keep]


@pytest.fixture(scope="module")
def sc():
    return tiny()


@pytest.fixture(scope="module")
def cont(sc):
    return continuous_candidates(sc)


def test_tiny_scenario_is_small(sc):
    assert (len(mo.site_of(sc).poses), len(mo.site_of(sc).slots)) == (132, 44)


@pytest.mark.parametrize("M", [1, 2, 3])
def test_sa_on_slots_reaches_the_slot_brute_force_optimum(sc, M):
    res = mo.solve_placement(sc, M, method="sa", seed=3, restarts=10, positions="slots")
    assert res.covered_weight == pytest.approx(slot_optimum(sc, M), abs=1e-12)
    assert all(np.isclose(m.offset_m, mo.site_of(sc).slots.offset).any() for m in res.markers)


@pytest.mark.parametrize("M", [1, 2, 3])
def test_sa_reaches_the_continuous_brute_force_optimum(sc, cont, M):
    pairs, A = cont
    w = mo.site_of(sc).poses.weight
    sep = sc.markers.min_separation_m

    def separated(combo):
        return all(pairs[a][0] != pairs[b][0] or abs(pairs[a][1] - pairs[b][1]) >= sep - TOL for a, b in itertools.combinations(combo, 2))

    relaxed = brute_force(A, w, M)  # continuous optimum without the separation rule: an upper bound
    feasible = brute_force(A, w, M, separated)  # a layout that obeys it: a lower bound
    res = mo.solve_placement(sc, M, method="sa", seed=3, restarts=10)
    slot = slot_optimum(sc, M)
    assert slot <= feasible + 1e-12, "the slots are continuous positions: the continuous optimum cannot be lower"
    assert res.covered_weight <= relaxed + 1e-9, "SA beat the continuous bound: the incremental objective or the stabbing query is wrong"
    assert res.covered_weight >= feasible - 1e-12, f"SA with ten restarts missed the optimum {feasible} (got {res.covered_weight})"


def test_continuous_sa_beats_the_slots_on_this_room(sc):
    """The point of the comparison: at 0.3 m spacing the slots lose coverage that SA finds."""
    res = mo.solve_placement(sc, 3, method="sa", seed=3)
    assert res.covered_weight > slot_optimum(sc, 3)


def test_sa_on_slots_never_beats_the_certified_bound(sc):
    for M in (2, 4):
        milp = mo.solve_placement(sc, M, threads=1)
        assert milp.status == "optimal"
        sa = mo.solve_placement(sc, M, method="sa", seed=1, positions="slots", restarts=3)
        assert sa.coverage <= milp.bound + 1e-9, (
            f"M = {M}: SA over slots {sa.coverage} above the MILP bound {milp.bound}: the bound or the MILP model is wrong "
            f"(evaluate_coverage confirms SA's layout at {mo.evaluate_coverage(sc, sa.markers)})"
        )


def test_same_seed_same_layout(sc):
    a = mo.solve_placement(sc, 3, method="sa", seed=11, restarts=3)
    b = mo.solve_placement(sc, 3, method="sa", seed=11, restarts=3)
    assert a.markers == b.markers and a.coverage == b.coverage
    assert a.info["run_coverage"] == b.info["run_coverage"]
    c = mo.solve_placement(sc, 3, method="sa", seed=12, restarts=3)
    assert c.info["run_coverage"] != a.info["run_coverage"] or c.markers != a.markers


def test_reported_coverage_is_the_evaluated_coverage():
    sc = mo.load_scenario(_root() / "models" / "ci" / "lroom.toml")
    res = mo.solve_placement(sc, 4, method="sa", seed=5, restarts=2, schedule="logarithmic")
    ev = mo.evaluate_coverage(sc, res.markers, detail=True)
    assert res.coverage == ev.coverage and res.covered_weight == ev.covered_weight
    # and from the JSON layout, as `markeropt evaluate` reads it
    assert mo.evaluate_coverage(sc, [dict(m.to_dict()) for m in res.markers]) == pytest.approx(res.coverage, abs=1e-12)


def test_result_fields_and_constraints(sc):
    res = mo.solve_placement(sc, 5, method="sa", seed=2, restarts=2)
    assert (res.bound, res.gap, res.status, res.method, res.M) == (None, None, "heuristic", "sa", 5)
    assert len(res.markers) == 5 and not res.success
    faces, m, sep = mo.site_of(sc).faces, sc.markers.edge_margin_m, sc.markers.min_separation_m
    for a, b in itertools.combinations(res.markers, 2):
        if (a.wall, a.face) == (b.wall, b.face):
            assert abs(a.offset_m - b.offset_m) >= sep - TOL
    for mk in res.markers:
        f = faces.index(mk.wall, mk.face)
        assert m - TOL <= mk.offset_m <= faces.length[f] - m + TOL


def test_min_separation_is_respected_when_it_binds():
    """With a 1.2 m separation only a few markers fit per wall; SA must keep them apart."""
    sc = tiny(markers={"min_separation_m": 1.2})
    res = mo.solve_placement(sc, 6, method="sa", seed=0, restarts=2)
    by_face = {}
    for mk in res.markers:
        by_face.setdefault((mk.wall, mk.face), []).append(mk.offset_m)
    for offs in by_face.values():
        assert np.all(np.diff(sorted(offs)) >= 1.2 - TOL)


def test_stabbing_query_matches_the_kernel(sc):
    iv, stab = mo.site_of(sc).visibility, Stabber(mo.site_of(sc).visibility)
    rng = np.random.default_rng(0)
    points = [(int(f), float(o)) for f, o in zip(iv.face[::7], iv.lo[::7])]  # on interval ends
    points += [(int(f), float(o)) for f, o in zip(iv.face[::7], iv.hi[::7])]
    points += [(int(f), float(rng.uniform(0.1, mo.site_of(sc).faces.length[f] - 0.1))) for f in rng.integers(0, len(mo.site_of(sc).faces), 200)]
    for f, o in points:
        assert np.array_equal(np.sort(stab(f, o)), iv.contains(f, o))


def test_cooling_schedules():
    t = np.arange(1000)
    geo = temperature("geometric", t, 1.0, 1e-3, 1000)
    log = temperature("logarithmic", t, 1.0, 1e-3, 1000)
    assert geo[0] == pytest.approx(1.0) and geo[-1] == pytest.approx(1e-3)
    assert np.all(np.diff(geo) < 0) and np.all(np.diff(log) < 0)
    assert log[0] == pytest.approx(1.0) and log[-1] == pytest.approx(math.log(2) / math.log(1001))


def test_time_limit_stops_early_and_says_so():
    sc = mo.load_scenario(_root() / "models" / "ci" / "lroom.toml")
    res = mo.solve_placement(sc, 3, method="sa", seed=0, time_limit=0.05, iterations=10**7)
    assert res.status == "heuristic" and res.info["time_limit_hit"]
    assert "time limit" in res.message
    assert res.coverage == mo.evaluate_coverage(sc, res.markers)


def test_ctrl_c_keeps_the_best_layout_met_so_far(monkeypatch):
    """Mutation guarded: a KeyboardInterrupt inside the Metropolis loop escaping (the CLI then wrote nothing)."""
    import markeropt.solvers.sa as sa

    sc = mo.load_scenario(_root() / "models" / "ci" / "lroom.toml")
    calls = {"n": 0}

    class Interrupting(sa.Stabber):
        def __call__(self, f, o):
            calls["n"] += 1
            if calls["n"] == 3000:  # well into the first restart's Metropolis steps
                raise KeyboardInterrupt
            return super().__call__(f, o)

    monkeypatch.setattr(sa, "Stabber", Interrupting)
    res = mo.solve_placement(sc, 3, method="sa", seed=0, restarts=4, iterations=20_000)
    assert res.status == "interrupted" and res.bound is None and "interrupted" in res.message
    assert res.info["restarts"] == 1 and len(res.markers) == 3  # the other restarts never started
    assert res.coverage == mo.evaluate_coverage(sc, res.markers) > 0


@pytest.mark.parametrize(
    "opts, key",
    [({"restarts": 0}, "restarts"), ({"schedule": "fast"}, "schedule"), ({"iterations": 1.5}, "iterations"),
     ({"positions": "grid"}, "positions"), ({"jump": 2.0}, "jump"), ({"step": -1}, "step")],
)
def test_bad_options_raise_one_clear_error(sc, opts, key):
    with pytest.raises(mo.SolverError) as err:
        mo.solve_placement(sc, 2, method="sa", **opts)
    assert err.value.key == key and f"`{key}`" in str(err.value)


def test_cli_solve_with_sa(tmp_path, capsys):
    from markeropt.cli.main import main

    out = tmp_path / "sa.json"
    path = _root() / "models" / "ci" / "box4x3.toml"
    assert main(["-q", "solve", str(path), "-M", "2", "--method", "sa", "--seed", "4", "--json", str(out)]) == 0
    import json

    data = json.loads(out.read_text())
    assert data["method"] == "sa" and data["status"] == "heuristic" and data["bound"] is None
    sc = mo.load_scenario(path)
    assert mo.evaluate_coverage(sc, data["markers"]) == pytest.approx(data["coverage"], abs=1e-12)


def _root():
    from pathlib import Path

    return Path(__file__).resolve().parents[1]
