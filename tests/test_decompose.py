"""A floor solved part by part (markeropt/solvers/decompose.py): the parts are independent, the exact
allocation of M equals brute force, the upper curves bound the parts' true curves, the decomposed
optimum equals the monolithic MILP's and brute force over the slots, and parts on an executor give
the serial result."""
from __future__ import annotations

import functools
import itertools
from dataclasses import replace
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import markeropt as mo
from markeropt.candidates.candidates import slot_candidates
from markeropt.formulations.components import model_parts
from markeropt.formulations.cover import reduce_cover, restrict_columns
from markeropt.placement.continuous import continuous_bound
from markeropt.placement.milp import solve_model
from markeropt.solvers.decompose import Curve, allocate, solve_decomposed, weighted_parts
from markeropt.solvers.greedy import greedy_swap

from tests._factory import scenario

ENGINE = functools.partial(solve_model, solver="scip", threads=1, n_groups=None, highs_options=None)


def rooms(n: int, *, gap_walls=()):
    """n rooms of 3 x 3 m in a row, each wall between two rooms closed (or with an opening in
    ``gap_walls``: [y0, y1] of the opening)."""
    walls = []
    for i in range(1, n):
        x = 3.0 * i
        opening = dict(gap_walls).get(i)
        if opening is None:
            walls.append({"from": [x, 0.0], "to": [x, 3.0]})
        else:
            walls += [{"from": [x, 0.0], "to": [x, opening[0]]}, {"from": [x, opening[1]], "to": [x, 3.0]}]
    return scenario(boundary=[{"points": [[0, 0], [3.0 * n, 0], [3.0 * n, 3], [0, 3]]}],
                    markers={"slot_spacing_m": 0.6, "edge_margin_m": 0.1, "min_separation_m": 0.2}, wall=walls,
                    poses={"grid_m": 0.6, "headings": 6, "clearance_m": 0.3})


@pytest.fixture(scope="module")
def three():
    sc = rooms(3)
    cand = slot_candidates(sc)
    return sc, cand, reduce_cover(cand)


def brute(model, M):
    """The best covered weight of any M columns (no conflicts in these models), by enumeration."""
    A = model.matrix().toarray() > 0
    best = 0.0
    for cols in itertools.combinations(range(model.n_cols), M):
        best = max(best, float(model.weight[A[:, list(cols)].any(axis=1)].sum()))
    return best


def test_parts_are_independent_and_cover_the_model(three):
    _, _, model = three
    parts = model_parts(model)
    heavy = weighted_parts(model)
    assert len(heavy) == 3  # three closed rooms
    rows = np.concatenate([p.rows for p in parts])
    cols = np.concatenate([p.cols for p in parts])
    assert sorted(rows.tolist()) == list(range(model.n_rows)) and sorted(cols.tolist()) == list(range(model.n_cols))
    A = model.matrix()
    for p in parts:  # a part's rows see its columns only, and its model is the restriction
        outside = np.setdiff1d(np.arange(model.n_cols), p.cols)
        assert A[p.rows][:, outside].nnz == 0
        assert (p.model.matrix() != A[p.rows][:, p.cols]).nnz == 0
        assert p.model.weight.sum() == pytest.approx(p.weight)
    assert sum(p.weight for p in parts) == pytest.approx(model.weight.sum())


def test_allocation_equals_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(30):
        n, M = int(rng.integers(1, 5)), int(rng.integers(0, 7))
        curves = [np.r_[0.0, np.cumsum(rng.integers(0, 9, int(rng.integers(0, 5))))] for _ in range(n)]
        value, m = allocate(curves, M)
        best = max(sum(c[k] for c, k in zip(curves, ks))
                   for ks in itertools.product(*[range(len(c)) for c in curves]) if sum(ks) <= M)
        assert value == best
        assert m.sum() <= M and sum(c[k] for c, k in zip(curves, m)) == value


def test_upper_curves_bound_the_true_curves(three):
    _, _, model = three
    for p in weighted_parts(model):
        c = Curve.start(p.model, 4)
        for m in range(1, min(4, p.model.n_cols) + 1):
            exact = brute(p.model, m)
            assert c.lo[m] <= exact + 1e-9 <= c.hi[m] + 2e-9, (m, c.lo[m], exact, c.hi[m])
        # a part solved at m: what propagates to the other m stays valid
        out = ENGINE(p.model, 2, greedy_swap(p.model, 2), time_limit=None, mip_rel_gap=1e-9, progress=None)
        c.record(2, out)
        for m in range(1, min(4, p.model.n_cols) + 1):
            assert brute(p.model, m) <= c.hi[m] + 2e-9


@pytest.mark.parametrize("M", [1, 2, 3])
def test_decomposed_optimum_equals_brute_force(three, M):
    _, cand, model = three
    out = solve_decomposed(model, M, ENGINE, mip_rel_gap=1e-9, faces=cand.face[model.columns])
    assert out.status == "optimal"
    assert out.objective == out.bound == brute(model, M)
    assert len(out.columns) == M and model.covered_weight(out.columns) == out.objective


@pytest.mark.parametrize("M", [4, 7, 10])
def test_decomposed_optimum_equals_the_monolithic_milp(three, M):
    _, cand, model = three
    faces = cand.face[model.columns]
    out = solve_decomposed(model, M, ENGINE, mip_rel_gap=1e-9, faces=faces)
    mono = ENGINE(model, M, greedy_swap(model, M), time_limit=None, mip_rel_gap=1e-9, progress=None, faces=faces)
    assert out.status == mono.status == "optimal"
    assert out.objective == mono.objective and len(out.columns) == M


def test_parts_on_an_executor_give_the_serial_result(three):
    _, cand, model = three
    faces = cand.face[model.columns]
    serial = solve_decomposed(model, 6, ENGINE, mip_rel_gap=1e-9, faces=faces)
    with ProcessPoolExecutor(2) as pool:
        parallel = solve_decomposed(model, 6, ENGINE, mip_rel_gap=1e-9, faces=faces, executor=pool)
    assert parallel.objective == serial.objective and parallel.bound == serial.bound
    assert np.array_equal(parallel.columns, serial.columns) and parallel.info == serial.info


def test_solve_placement_splits_a_floor_and_agrees_with_the_whole(three):
    sc, _, _ = three
    split = mo.solve_placement(sc, 5, time_limit=60, decompose=True)
    whole = mo.solve_placement(sc, 5, time_limit=60, decompose=False)
    assert "3 independent parts" in split.message and "independent parts" not in whole.message
    assert split.info["slot_status"] == whole.info["slot_status"] == "optimal"
    assert split.info["slot_coverage"] == pytest.approx(whole.info["slot_coverage"], abs=1e-12)
    assert split.coverage >= split.info["slot_coverage"] and split.bound >= split.coverage
    rows = split.info["decomposition"]["parts"]
    assert len(rows) == 3 and sum(r["markers"] for r in rows) <= 5
    assert sum(r["coverage"] for r in rows) == pytest.approx(split.info["slot_coverage"], abs=1e-12)


def test_decompose_option_is_checked(three):
    sc, _, _ = three
    with pytest.raises(mo.SolverError, match="decompose"):
        mo.solve_placement(sc, 2, decompose="yes")
    with pytest.raises(mo.SolverError, match="decompose"):
        mo.solve_placement(sc, 2, method="greedy", decompose=True)


@pytest.mark.parametrize("M", [2, 7])
def test_continuous_bound_split_agrees_with_the_whole(three, M):
    sc, _, _ = three
    res = mo.solve_placement(sc, M, time_limit=60, decompose=False)
    split = continuous_bound(sc, M, res.markers, solve_model=ENGINE, time_limit=60, mip_rel_gap=1e-9, decompose=True)
    whole = continuous_bound(sc, M, res.markers, solve_model=ENGINE, time_limit=60, mip_rel_gap=1e-9,
                             decompose=False)
    assert split.info["decomposition"]["parts"] == 3 and "decomposition" not in whole.info
    assert split.status == whole.status == "optimal"
    assert split.bound == whole.bound >= split.covered == mo.evaluate_coverage(sc, split.markers, detail=True).covered_weight


def test_restricted_columns_keep_the_optimum_over_them(three):
    _, _, model = three
    keep = np.zeros(model.n_cols, dtype=bool)
    keep[::3] = True
    sub = restrict_columns(model, keep)
    assert np.array_equal(sub.columns, model.columns[keep]) and sub.total_weight == model.total_weight
    full = model.matrix().toarray()[:, keep] > 0
    for M in (1, 2, 3):
        best = max(float(model.weight[full[:, list(c)].any(axis=1)].sum())
                   for c in itertools.combinations(range(int(keep.sum())), M))
        assert brute(sub, M) == best


def test_cli_prints_the_parts_and_workers_give_the_serial_result(three, tmp_path, capsys):
    from markeropt.cli.main import main

    sc, _, _ = three
    path = tmp_path / "rooms.toml"
    mo.save_scenario(sc, path)
    docs = []
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}.json"
        assert main(["-q", "solve", str(path), "-M", "5", "--workers", workers, "--json", str(out), "--decompose", "on"]) == 0
        text = capsys.readouterr().out
        assert "3 independent parts" in text and "part walls slots weight % markers coverage %  bound %" in text
        docs.append(__import__("json").loads(out.read_text()))
    one, two = docs
    assert one["coverage"] == two["coverage"] and one["markers"] == two["markers"]
    rows = one["info"]["decomposition"]["parts"]
    assert len(rows) == 3 and sum(r["markers"] for r in rows) <= 5
    assert sum(r["coverage"] for r in rows) == pytest.approx(one["info"]["slot_coverage"], abs=1e-12)
    assert main(["solve", str(path), "-M", "5", "--workers", "2", "--dask", "tcp://127.0.0.1:1"]) == 2
    assert "--workers: runs the visibility and a floor's parts in local processes" in capsys.readouterr().err


def test_by_default_the_whole_model_goes_first_and_the_parts_only_if_it_is_not_proven(three, monkeypatch):
    import markeropt.placement.milp as milp

    sc, _, _ = three
    easy = mo.solve_placement(sc, 5, time_limit=60)  # the whole model certifies three small rooms at once
    assert easy.info["whole_first"]["status"] == "optimal" and "decomposition" not in easy.info
    split = mo.solve_placement(sc, 5, time_limit=60, decompose=True)
    assert easy.info["slot_coverage"] == pytest.approx(split.info["slot_coverage"], abs=1e-12)
    # a whole model not proven within its budget (here: a solver that proves nothing): the parts take over
    real = milp.solve_model

    def unproven(model, M, start, **kw):
        out = real(model, M, start, **kw)
        return replace(out, status="time_limit", bound=model.total_weight) if model.n_cols > 30 else out

    monkeypatch.setattr(milp, "solve_model", unproven)
    hard = mo.solve_placement(sc, 10, time_limit=60, polish=False)
    assert hard.info["whole_first"]["status"] == "time_limit" and len(hard.info["decomposition"]["parts"]) == 3
    assert hard.status == "optimal"  # every part is small enough for the real engine: the floor is certified
    monkeypatch.undo()
    ref = mo.solve_placement(sc, 10, time_limit=60, decompose=False, polish=False)
    assert ref.status == "optimal" and hard.coverage == pytest.approx(ref.coverage, abs=1e-12)


def brute_views(model, M, q):
    """The best weight of rows seeing ≥ q of any M columns (no conflicts here), by enumeration."""
    A = (model.matrix().toarray() > 0).astype(int)
    return max(float(model.weight[A[:, list(cols)].sum(axis=1) >= q].sum())
               for cols in itertools.combinations(range(model.n_cols), M))


@pytest.fixture(scope="module")
def three_views():
    from markeropt.formulations.multicover import multicover_model

    sc = rooms(3)
    return sc, multicover_model(slot_candidates(sc), {2})


def test_q_coverage_curves_bound_the_true_curves(three_views):
    # q = 2 is no coverage function: c(1) = 0 < c(2); the upper curve keeps only the bounds valid for it
    _, model = three_views
    for p in weighted_parts(model):
        c = Curve.start(p.model, 4, q=2)
        assert c.hi[1] == c.lo[1] == 0.0
        for m in range(2, min(4, p.model.n_cols) + 1):
            exact = brute_views(p.model, m, 2)
            assert c.lo[m] <= exact + 1e-9 <= c.hi[m] + 2e-9, (m, c.lo[m], exact, c.hi[m])


@pytest.mark.parametrize("M", [2, 3])
def test_q_coverage_part_by_part_equals_brute_force(three_views, M):
    from markeropt.placement.objectives import _multicover_part

    _, model = three_views
    engine = functools.partial(_multicover_part, 2, 1, None)
    out = solve_decomposed(model, M, engine, mip_rel_gap=1e-9, q=2)
    assert out.status == "optimal"
    assert out.objective == pytest.approx(brute_views(model, M, 2)) and out.bound == pytest.approx(out.objective)


@pytest.mark.slow
def test_min_views_on_a_floor_part_by_part_equals_one_model(three_views):
    sc, _ = three_views
    M = 4
    split = mo.solve_placement(sc, M, min_views=2, mip_rel_gap=1e-9, time_limit=120, decompose=True)
    whole = mo.solve_placement(sc, M, min_views=2, mip_rel_gap=1e-9, time_limit=120, decompose=False)
    assert split.status == whole.status == "optimal"
    assert len(split.info["decomposition"]["parts"]) == 3 and "decomposition" not in whole.info
    assert split.coverage == pytest.approx(whole.coverage, abs=1e-12) and split.bound >= split.coverage
    # the layout the result prints, evaluated independently, sees q = 2 markers where it claims
    ev = mo.evaluate_coverage(sc, split.markers, detail=True)
    assert float(ev.views.__ge__(2) @ mo.site_of(sc).poses.weight) / ev.total_weight == pytest.approx(split.coverage)
    with ProcessPoolExecutor(2) as pool:
        parallel = mo.solve_placement(sc, M, min_views=2, mip_rel_gap=1e-9, time_limit=120, executor=pool,
                                      decompose=True)
    assert parallel.coverage == split.coverage and [m.to_dict() for m in parallel.markers] == \
        [m.to_dict() for m in split.markers]


@pytest.mark.slow
def test_by_default_min_views_tries_one_model_first(three_views, monkeypatch):
    # one model first for a quarter of the limit: certified there, no parts; stopped, the parts
    # finish the proof, and the result keeps the lesser bound and the better layout
    import markeropt.placement.objectives as objectives

    sc, _ = three_views
    first = mo.solve_placement(sc, 4, min_views=2, mip_rel_gap=1e-9, time_limit=120)
    assert first.status == "optimal" and first.info["whole_first"]["status"] == "optimal"
    assert "decomposition" not in first.info
    monkeypatch.setattr(objectives, "whole_first_budget", lambda limit: 0.05)
    then = mo.solve_placement(sc, 4, min_views=2, mip_rel_gap=1e-9, time_limit=120)
    assert then.info["whole_first"]["status"] != "optimal" and len(then.info["decomposition"]["parts"]) == 3
    assert then.status == "optimal" and then.coverage == pytest.approx(first.coverage) and then.bound >= then.coverage


@pytest.mark.slow
def test_cli_min_views_on_a_floor_prints_the_parts(three_views, tmp_path, capsys):
    from markeropt.cli.main import main

    sc, _ = three_views
    path = tmp_path / "three.toml"
    mo.save_scenario(sc, path)
    assert main(["--quiet", "solve", str(path), "-M", "4", "--min-views", "2", "--decompose", "on",
                 "--plot", str(tmp_path / "f.png")]) == 0
    out = capsys.readouterr().out
    assert "3 independent parts" in out and "optimal" in out
    assert (tmp_path / "f.png").stat().st_size > 10_000


def test_a_parts_lp_is_built_and_its_duals_bound_it(three):
    # a part's runs, clipped to its columns, touch where columns of other parts lay between them:
    # merged, so that the prefix form holds each prefix sum once (HiGHS refused the part before)
    from markeropt.solvers.highs_model import build_highs
    from markeropt.solvers.lagrangian import lagrangian_bound, lp_duals

    _, _, model = three
    for p in weighted_parts(model):
        h, layout = build_highs(p.model, 2, prefix=True)
        assert h.getNumCol() == layout["n_cols"] and h.getNumRow() == layout["n_rows"]
        assert np.array_equal(p.model.matrix().toarray(), model.matrix()[p.rows][:, p.cols].toarray())
        bound = lagrangian_bound(p.model, 2, lp_duals(p.model, 2))[0]
        assert brute(p.model, 2) - 1e-9 <= bound < float(p.model.weight.sum())
