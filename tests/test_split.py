"""Rooms joined by an open doorway, split by the poses seen from both sides
(markeropt/formulations/split.py): the groups' values bound every layout, the split-pose bound is ≥
the optimum (brute force and the monolithic MILP) ≥ the layout it returns, conflicts never cross a
cut, and solve_placement takes the split when a part is too large."""
from __future__ import annotations

import numpy as np
import pytest

import markeropt as mo
from markeropt.candidates.candidates import slot_candidates
from markeropt.formulations.components import sub_model
from markeropt.formulations.cover import reduce_cover
from markeropt.formulations.split import double_counted, split_columns, split_parts, wall_blocks
from markeropt.solvers.decompose import solve_decomposed, weighted_parts
from markeropt.solvers.greedy import greedy_swap

from tests._factory import scenario
from tests.test_decompose import ENGINE, brute, rooms


@pytest.fixture(scope="module")
def doorway():
    """Two 3 × 3 m rooms joined by a 1 m doorway: one part."""
    sc = rooms(2, gap_walls=[(1, (1.0, 2.0))])
    cand = slot_candidates(sc)
    model = reduce_cover(cand)
    assert len(weighted_parts(model)) == 1
    return sc, cand, model


def test_groups_partition_the_columns_along_the_doorway(doorway):
    sc, cand, model = doorway
    groups = split_columns(model, model.n_cols // 2 + 2, wall_blocks(cand.face[model.columns], cand.offset[model.columns]))
    assert len(groups) == 2
    assert sorted(np.concatenate(groups).tolist()) == list(range(model.n_cols))
    # the cut runs through the doorway: each group's slots are the walls of one room (x < 3 or x > 3,
    # the dividing wall's two faces going one to each side)
    slots = mo.site_of(sc).slots
    assert len(cand) == len(slots.face)  # slot candidates are the slots, in order
    for g in groups:
        side = (slots.xy + 0.05 * slots.normal)[model.columns[g], 0]  # a point just off the wall, in its room
        assert (side < 3.0).all() or (side > 3.0).all()


def test_a_clipped_sub_model_counts_what_the_model_counts(doorway):
    _, _, model = doorway
    rng = np.random.default_rng(0)
    A = model.matrix().toarray() > 0
    for _ in range(20):
        cols = np.sort(rng.choice(model.n_cols, size=int(rng.integers(1, model.n_cols)), replace=False))
        rows = np.flatnonzero(A[:, cols].any(axis=1))
        sub = sub_model(model, rows, cols)
        assert (sub.matrix().toarray() > 0).tolist() == A[np.ix_(rows, cols)].tolist()
        pick = rng.choice(len(cols), size=min(3, len(cols)), replace=False)
        assert sub.covered_weight(pick) == pytest.approx(model.covered_weight(cols[pick]))


def test_the_groups_values_bound_every_layout(doorway):
    _, cand, model = doorway
    parts = split_parts(weighted_parts(model), split_cols=10, max_cols=model.n_cols // 2 + 2, blocks=wall_blocks(cand.face[model.columns], cand.offset[model.columns]))
    assert len(parts) == 2 and double_counted(parts) > 0
    rng = np.random.default_rng(1)
    for _ in range(50):
        x = rng.choice(model.n_cols, size=int(rng.integers(1, 6)), replace=False)
        split = sum(p.model.covered_weight(np.flatnonzero(np.isin(p.cols, x))) for p in parts)
        whole = model.covered_weight(x)
        assert whole <= split + 1e-9 <= whole + double_counted(parts) + 1e-9


@pytest.mark.parametrize("M", [1, 2, 3])
def test_split_pose_bound_is_above_the_optimum_and_the_layout_below(doorway, M):
    _, cand, model = doorway
    parts = split_parts(weighted_parts(model), split_cols=10, max_cols=model.n_cols // 2 + 2, blocks=wall_blocks(cand.face[model.columns], cand.offset[model.columns]))
    out = solve_decomposed(model, M, ENGINE, mip_rel_gap=1e-9, faces=cand.face[model.columns], parts=parts)
    best = brute(model, M)
    assert out.bound + 1e-9 >= best >= out.objective - 1e-9
    assert out.objective == model.covered_weight(out.columns) and len(out.columns) == M
    assert out.bound <= best + double_counted(parts) + 1e-9
    assert out.status in ("optimal", "node_limit") and "split by the poses seen from both sides" in out.message
    if out.status == "optimal":
        assert out.objective == best


def test_split_pose_bound_against_the_monolithic_milp_on_three_rooms():
    sc = rooms(3, gap_walls=[(1, (1.0, 2.0)), (2, (1.0, 2.0))])
    cand = slot_candidates(sc)
    model = reduce_cover(cand)
    faces = cand.face[model.columns]
    parts = split_parts(weighted_parts(model), split_cols=10, max_cols=model.n_cols // 3 + 2, blocks=wall_blocks(cand.face[model.columns], cand.offset[model.columns]))
    assert len(parts) == 3
    for M in (3, 6):
        mono = ENGINE(model, M, greedy_swap(model, M), time_limit=None, mip_rel_gap=1e-9, progress=None, faces=faces)
        out = solve_decomposed(model, M, ENGINE, mip_rel_gap=1e-9, faces=faces, parts=parts)
        assert mono.status == "optimal"
        assert out.bound + 1e-9 >= mono.objective >= out.objective - 1e-9


def test_conflicts_never_cross_a_cut():
    sc = scenario(boundary=[{"points": [[0, 0], [6, 0], [6, 3], [0, 3]]}],
                  markers={"slot_spacing_m": 0.1, "edge_margin_m": 0.1, "min_separation_m": 0.35},
                  wall=[{"from": [3.0, 0.0], "to": [3.0, 1.0]}, {"from": [3.0, 2.0], "to": [3.0, 3.0]}],
                  poses={"grid_m": 0.6, "headings": 6, "clearance_m": 0.3})
    model = reduce_cover(slot_candidates(sc))
    assert len(model.conflicts)
    groups = split_columns(model, max_cols=model.n_cols // 4)
    label = np.empty(model.n_cols, dtype=np.int64)
    for k, g in enumerate(groups):
        label[g] = k
    cf = model.conflicts.reshape(-1, 2)
    assert (label[cf[:, 0]] == label[cf[:, 1]]).all() and len(groups) >= 2
    cand = slot_candidates(sc)  # with blocks: each block in one group
    blocks = wall_blocks(cand.face[model.columns], cand.offset[model.columns])
    for g in split_columns(model, model.n_cols // 4, blocks):
        assert not np.isin(blocks[np.setdiff1d(np.arange(model.n_cols), g)], blocks[g]).any()


def test_solve_placement_splits_a_large_part_and_keeps_bound_above_coverage(doorway, monkeypatch):
    import markeropt.placement.milp as milp

    sc, _, model = doorway
    whole = mo.solve_placement(sc, 4, time_limit=60, decompose=False, polish=False)
    monkeypatch.setattr(milp, "SPLIT_COLS", model.n_cols - 1)
    split = mo.solve_placement(sc, 4, time_limit=60, decompose=True, polish=False)
    assert whole.status == "optimal" and len(split.info["decomposition"]["parts"]) >= 2
    assert split.info["decomposition"]["double_counted"] > 0
    assert split.bound + 1e-12 >= whole.coverage >= split.coverage - 1e-12
    assert split.coverage == pytest.approx(mo.evaluate_coverage(sc, split.markers), abs=1e-12)


def test_cli_prints_the_split_and_plots_the_parts_beside_the_plan(doorway, monkeypatch, tmp_path, capsys):
    import json

    import markeropt.placement.milp as milp
    from markeropt.cli.main import main
    from markeropt.reports.figures import figure_floor

    sc, _, model = doorway
    path = tmp_path / "doorway.toml"
    mo.save_scenario(sc, path)
    monkeypatch.setattr(milp, "SPLIT_COLS", model.n_cols - 1)
    out, png = tmp_path / "r.json", tmp_path / "r.png"
    assert main(["-q", "solve", str(path), "-M", "4", "--decompose", "on", "--json", str(out), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    doc = json.loads(out.read_text())
    dec = doc["info"]["decomposition"]
    assert f"{len(dec['parts'])} parts (closed walls and doors between most; the poses seen across a cut" in text
    assert f"{100 * dec['double_counted']:.2f} % of the weight" in text and 0 < dec["double_counted"] < 1
    assert png.stat().st_size > 10_000
    fig = figure_floor(sc, doc["markers"], dec["parts"])
    plan, table = fig.axes[0], fig.axes[1]
    labels = {t.get_text() for t in plan.texts}
    assert {f"P{i}" for i in range(len(dec["parts"]))} <= labels
    cells = table.tables[0].get_celld()
    assert max(r for r, _ in cells) == len(dec["parts"])  # a header and one row per part
    for r in dec["parts"]:  # each part's middle lies on the plan
        assert 0.0 <= r["xy"][0] <= 6.0 and 0.0 <= r["xy"][1] <= 3.0
