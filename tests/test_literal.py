"""The paper's literal model (eqs. 2–13): γ's and flags against the kernel, Table 1, and the MILP
optimum against the compact model's on tiny scenarios.

The literal model tests one point per marker, so every scenario here is under the paper's point model
(``mo.paper_model``: ``visibility = "point"``, ``install_tolerance_m = 0``, docs/marker_model.md), where
the kernel is the paper's point rule; on any other marker model the formulation refuses with one error
(:func:`test_literal_on_another_marker_model_is_one_clear_error`)."""
from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

import markeropt as mo
from markeropt.coverage.evaluate import coverage_matrix, evaluate_coverage
from markeropt.formulations.literal import big_m, build_literal, literal_data, sight_flags
from markeropt.site.poses import Poses
from markeropt.io.scenario_file import scenario_from_dict
from markeropt.placement.literal import solve_literal
from markeropt.solvers.literal import literal_start
from markeropt.site.visibility import sees


def tiny(K=24, seed=1, spacing=1.0, camera=None, paper=True, **extra):
    """A 5 × 3.5 m room, one pillar, one partition: 9 walls (≤ 8 take markers), K random poses; under
    the paper's point model unless ``paper=False`` (the file's defaults: the whole-marker model)."""
    d = {
        "name": "tiny",
        "camera": {"fov_deg": 94.0, "range_m": 4.0, **(camera or {})},
        "markers": {"slot_spacing_m": spacing, "min_separation_m": 0.2},
        "poses": {"random": K, "seed": seed, "clearance_m": 0.3},
        "boundary": [{"points": [[0, 0], [5, 0], [5, 3.5], [0, 3.5]]}],
        "obstacle": [{"points": [[2, 1.2], [2.6, 1.2], [2.6, 1.8], [2, 1.8]]}],
        "wall": [{"from": [3.6, 0.0], "to": [3.6, 1.6]}],
        **extra,
    }
    sc = scenario_from_dict(d)
    return mo.paper_model(sc) if paper else sc


@pytest.mark.parametrize(
    "camera",
    [{}, {"range_model": "disc"}, {"range_m": "inf"}, {"max_incidence_deg": 60.0, "fov_deg": 120.0}],
    ids=["triangle", "disc", "inf", "incidence"],
)
def test_slot_flags_agree_with_point_test_and_kernel(camera):
    sc = tiny(K=60, seed=7, spacing=0.5, camera=camera)
    fl = sight_flags(literal_data(sc))
    expect = sees(sc, mo.site_of(sc).slots.xy, mo.site_of(sc).slots.normal, mo.site_of(sc).slots.wall)
    assert np.array_equal(fl["seen"].T, expect)
    assert np.array_equal(coverage_matrix(sc).toarray().astype(bool), expect)
    assert expect.any() and not expect.all()


def test_snapped_gammas_give_the_kernel_flags_at_exact_thresholds():
    sc = tiny(K=60, seed=3, spacing=0.5)
    d = literal_data(sc)
    fl = sight_flags(d)
    W = d.wall_length[None, :, None]
    tol = 1e-12
    assert np.array_equal(W * d.gamma_w <= -d.eps + tol * W, fl["r"].astype(bool))
    assert np.array_equal(W * (d.gamma_w - 1) >= d.eps - tol * W, fl["s"].astype(bool))
    assert np.array_equal(d.gamma_p <= tol, fl["t"].astype(bool))
    assert np.array_equal(d.gamma_p >= 1 - tol, fl["u"].astype(bool))
    assert np.all(d.gamma_p[d.own] == 1.0)
    assert np.allclose(d.gamma_w[d.own], np.broadcast_to(d.lam[:, None, None], d.own.shape)[d.own])


def test_big_m_is_valid_and_tight_per_row():
    d = literal_data(tiny(K=40, seed=5, spacing=0.5))
    BM = big_m(d)
    W = d.wall_length[None, :, None]
    rows = {  # violation of each flag's condition at every slot, flag = 1 ⇒ ≤ 0
        "a": -d.gamma_a, "b": -d.gamma_b, "c": d.gamma_a + d.gamma_b - 1,
        "r": W * d.gamma_w + d.eps, "s": W + d.eps - W * d.gamma_w, "t": d.gamma_p, "u": 1 - d.gamma_p,
    }
    for name, viol in rows.items():
        worst = viol.max(axis=0)
        assert np.all(BM[name] >= worst - 1e-12), name  # valid: flag = 0 relaxes every slot
        assert np.allclose(BM[name], np.maximum(worst, 0.0)), name  # tight: no smaller constant is valid
    assert max(float(v.max()) for v in BM.values()) <= 2 * d.wall_length.max() + 2 * d.eps + 1e-9


# --------------------------------------------------------------------------------------------------
# Table 1 of the paper: hand-built sight lines. Pose P = (2, 5) looking along +x; the marker sits on a
# partition x = 8 (its own wall), facing the pose; the sight line is y = 5 from x = 2 to x = 8.
# --------------------------------------------------------------------------------------------------

ROOM = [[0, 0], [10, 0], [10, 10], [0, 10]]  # walls 0 south, 1 east, 2 north, 3 west
TABLE_WALLS = [
    ({"from": [8, 3], "to": [8, 7]}, "own", (0, 0, 0, 1)),  # the marker's own wall: γP = 1, γW = 1/2
    ({"from": [5, 6], "to": [5, 8], "mountable": False}, "before I", (1, 0, 0, 0)),  # γW = −1/2
    ({"from": [6, 2], "to": [6, 4], "mountable": False}, "beyond T", (0, 1, 0, 0)),  # γW = 3/2
    ({"from": [1, 4], "to": [1, 6], "mountable": False}, "behind camera", (0, 0, 1, 0)),  # γP = −1/6
    ({"from": [7, 5.02], "to": [7, 7], "mountable": False}, "2 cm past I", (1, 0, 0, 0)),  # W γW = −0.02 ≤ −ε
]


def _table_case(extra_walls):
    walls = [w for w, _, _ in TABLE_WALLS] + [w for w, _, _ in extra_walls]
    sc = mo.paper_model(scenario_from_dict({
        "camera": {"fov_deg": 94.0, "range_m": 10.0},
        "los": {"corner_clearance_m": 0.01},
        "poses": {"random": 1, "seed": 0},
        "boundary": [{"points": ROOM}],
        "wall": walls,
    }))
    own = 4  # the first thin wall
    f = mo.site_of(sc).faces.index(own, "left")  # direction +y, left normal −x: faces the pose
    slots = SimpleNamespace(xy=np.array([[8.0, 5.0]]), normal=mo.site_of(sc).faces.normal[[f]], wall=np.array([own]), offset=np.array([2.0]))
    poses = Poses.from_arrays([[2.0, 5.0]], [0.0])
    return sc, literal_data(sc, slots=slots, poses=poses), slots, poses


def test_table1_flags_for_a_clear_sight_line():
    sc, d, slots, poses = _table_case([])
    fl = sight_flags(d)
    # south, north: parallel to the sight line, u = 1 by convention; east: beyond the marker (γP = 4/3);
    # west: behind the camera (γP = −1/3)
    expected = {0: (0, 0, 0, 1), 1: (0, 0, 0, 1), 2: (0, 0, 0, 1), 3: (0, 0, 1, 0)}
    for n, (_, what, rstu) in enumerate(TABLE_WALLS):
        expected[4 + n] = rstu
    for j, rstu in expected.items():
        got = tuple(int(fl[x][0, j, 0]) for x in "rstu")
        assert got == rstu, (j, mo.site_of(sc).walls.label[j])
        assert fl["term"][0, j, 0] == 1
    assert d.raw_gamma_p[0, 4, 0] == pytest.approx(1.0) and d.raw_gamma_w[0, 4, 0] == pytest.approx(0.5)
    assert d.raw_gamma_p[0, 1, 0] == pytest.approx(8 / 6)  # the east wall lies beyond the marker: u
    assert d.raw_gamma_p[0, 7, 0] == pytest.approx(-1 / 6)
    assert d.parallel[0, 0, 0] and d.parallel[0, 2, 0]
    assert bool(fl["v"][0, 0]) and bool(fl["seen"][0, 0])
    assert sees(sc, slots.xy, slots.normal, slots.wall, poses=poses)[0, 0]


@pytest.mark.parametrize(
    "wall, why",
    [({"from": [4, 4], "to": [4, 6], "mountable": False}, "crosses the sight line"),
     ({"from": [7, 5.005], "to": [7, 7], "mountable": False}, "ends 5 mm from it, within eps = 1 cm")],
)
def test_table1_a_blocking_wall_zeroes_every_flag_and_v(wall, why):
    sc, d, slots, poses = _table_case([(wall, why, None)])
    fl = sight_flags(d)
    j = len(mo.site_of(sc).walls) - 1
    assert tuple(int(fl[x][0, j, 0]) for x in "rstu") == (0, 0, 0, 0), why
    assert fl["term"][0, j, 0] == 0 and fl["term"][0].sum() == len(mo.site_of(sc).walls) - 1
    assert not fl["v"][0, 0] and not fl["seen"][0, 0]
    assert not sees(sc, slots.xy, slots.normal, slots.wall, poses=poses)[0, 0]
    # the MILP on this one slot and pose agrees: its optimum z is v
    m = build_literal(sc, 1, d)
    import pyomo.environ as pyo
    from pyomo.contrib.solver.common.factory import SolverFactory

    SolverFactory("highs").solve(m)
    assert pyo.value(m.coverage) == pytest.approx(0.0)


def test_table1_clear_case_milp_counts_the_pose():
    sc, d, _, _ = _table_case([])
    m = build_literal(sc, 1, d)
    import pyomo.environ as pyo
    from pyomo.contrib.solver.common.factory import SolverFactory

    SolverFactory("highs").solve(m)
    assert pyo.value(m.coverage) == pytest.approx(1.0)
    assert [round(m.u[0, 4, 0].value), round(m.t[0, 7, 0].value), round(m.r[0, 5, 0].value)] == [1, 1, 1]


# --------------------------------------------------------------------------------------------------
# The MILP: literal optimum = compact optimum on the same slots.
# --------------------------------------------------------------------------------------------------


def _brute_force(sc, M):
    """Best covered weight over all M-subsets of non-conflicting slots, and the covered sets attaining it."""
    A = coverage_matrix(sc).toarray().astype(bool)
    w = mo.site_of(sc).poses.weight
    bad = {tuple(p) for p in mo.site_of(sc).slots.conflicts(sc.markers.min_separation_m)}
    best, sets = -1.0, set()
    for combo in itertools.combinations(range(len(mo.site_of(sc).slots)), M):
        if any(p in bad for p in itertools.combinations(combo, 2)):
            continue
        cov = A[:, combo].any(axis=1)
        val = float(w[cov].sum())
        if val > best + 1e-9:
            best, sets = val, {tuple(np.flatnonzero(cov))}
        elif abs(val - best) <= 1e-9:
            sets.add(tuple(np.flatnonzero(cov)))
    return best, sets


@pytest.mark.parametrize("M, seed, strength", [(1, 4, "bigm"), (1, 3, "flags"), (2, 1, "cover"), (2, 4, "cover")])
def test_literal_optimum_equals_compact_optimum(M, seed, strength):
    sc = tiny(K=20, seed=seed, spacing=1.0)
    lit = solve_literal(sc, M, time_limit=60, strength=strength)
    cmp_ = mo.solve_placement(sc, M, polish=False)  # the slot optimum, as the literal model's
    best, sets = _brute_force(sc, M)
    assert lit.status == "optimal" and cmp_.status == "optimal", lit.message
    assert lit.covered_weight == pytest.approx(cmp_.covered_weight) == pytest.approx(best)
    assert lit.bound == pytest.approx(lit.coverage, abs=1e-6)
    assert lit.info["model_covered_weight"] == pytest.approx(lit.covered_weight)
    assert evaluate_coverage(sc, lit.markers) == pytest.approx(lit.coverage)
    assert len(lit.markers) == M and lit.method == "milp" and lit.info["formulation"] == "literal"
    views = mo.coverage.marker_views(sc, lit.markers)
    assert len(sets) == 1  # these seeds have a unique optimal covered set (brute force): both models must find it
    (only,) = sets
    assert tuple(np.flatnonzero(views > 0)) == only
    assert tuple(np.flatnonzero(mo.coverage.marker_views(sc, cmp_.markers) > 0)) == only


def test_solve_placement_dispatches_to_the_literal_formulation():
    sc = tiny(K=12, seed=3, spacing=1.0)
    res = mo.solve_placement(sc, 1, formulation="literal", time_limit=60)
    assert res.info["formulation"] == "literal" and res.status == "optimal"
    assert res.covered_weight == pytest.approx(mo.solve_placement(sc, 1).covered_weight)


def test_greedy_start_is_a_feasible_point_of_the_model():
    import pyomo.environ as pyo

    sc = tiny(K=16, seed=2, spacing=1.0)
    d = literal_data(sc)
    m = build_literal(sc, 2, d)
    for name, values in literal_start(sc, 2, d).items():
        comp = getattr(m, name)
        for idx, x in values.items():
            if not comp[idx].fixed:
                comp[idx].set_value(x, skip_validation=True)
    for c in m.component_data_objects(pyo.Constraint, active=True):
        body = pyo.value(c.body)
        assert c.lower is None or body >= pyo.value(c.lower) - 1e-9, c.name
        assert c.upper is None or body <= pyo.value(c.upper) + 1e-9, c.name
    views = mo.coverage.marker_views(sc, [(int(mo.site_of(sc).slots.face[s]), float(mo.site_of(sc).slots.offset[s]))
                                          for s in range(len(mo.site_of(sc).slots)) for i in range(2) if m.y[i, s].value > 0.5])
    assert pyo.value(m.coverage) == pytest.approx(float(mo.site_of(sc).poses.weight[views > 0].sum()))


def test_progress_reports_incumbent_below_bound_and_bad_strength_is_one_clear_error():
    sc = tiny(K=8, seed=5, spacing=1.0)
    seen = []
    res = solve_literal(sc, 1, time_limit=60, start=False, progress=seen.append)
    assert res.status == "optimal"
    assert seen and all({"incumbent", "bound", "gap", "nodes", "time"} <= set(p) for p in seen)
    assert all(p["incumbent"] <= p["bound"] + 1e-9 for p in seen)
    assert seen[-1]["incumbent"] == pytest.approx(res.covered_weight)
    with pytest.raises(mo.errors.SolverError, match="`strength` must be one of 'bigm', 'flags', 'cover', not 'strong'"):
        solve_literal(sc, 1, strength="strong")


# --------------------------------------------------------------------------------------------------
# The literal model is the paper's point model: on any other marker model, one clear error.
# --------------------------------------------------------------------------------------------------

_POINT_MODEL_ERROR = r"^formulation: the literal formulation \(the paper's eqs\. 2–13\) models a marker as a point"


@pytest.mark.parametrize("markers", [{}, {"visibility": "point"}, {"visibility": "whole", "install_tolerance_m": 0.0}],
                         ids=["default-whole", "point-with-tolerance", "whole-exact"])
def test_literal_on_another_marker_model_is_one_clear_error(markers):
    """The whole-marker default, and either half of the paper's model alone (a point hung within the
    default 1 cm tolerance; a whole marker hung exactly), refuse the literal models — through
    solve_placement, solve_literal, the continuous MINLP and the model builders — with one message
    that says what to set in the file or call in Python. Catches the guard testing only one of the two
    settings, and a path that builds the point model on a whole-marker scenario (its layout would be
    re-evaluated by the other model and fail as an "error" far from the cause)."""
    from markeropt.formulations.literal_continuous import build_continuous
    from markeropt.placement.literal import solve_literal_continuous

    sc = tiny(K=8, seed=5, spacing=1.0, paper=False, markers={"slot_spacing_m": 1.0, **markers})
    assert sc.markers.visibility == markers.get("visibility", "whole")
    calls = [lambda: mo.solve_placement(sc, 1, formulation="literal"), lambda: solve_literal(sc, 1),
             lambda: solve_literal_continuous(sc, 1), lambda: build_literal(sc, 1), lambda: build_continuous(sc, 1),
             lambda: literal_data(sc)]
    for call in calls:
        with pytest.raises(mo.SolverError, match=_POINT_MODEL_ERROR) as err:
            call()
        assert err.value.key == "formulation"
        msg = str(err.value)
        assert "\n" not in msg
        assert f"visibility = {sc.markers.visibility!r}, install_tolerance_m = {sc.markers.install_tolerance_m:g}" in msg
        assert '[markers] visibility = "point" and install_tolerance_m = 0' in msg and "mo.paper_model(sc)" in msg


def test_literal_runs_on_the_point_model_set_in_the_file():
    """The remedy the message names works: the two keys in the file give the paper's model (equal to
    ``mo.paper_model``), and the literal optimum is then the compact one."""
    sc = tiny(K=12, seed=3, spacing=1.0, paper=False,
              markers={"slot_spacing_m": 1.0, "min_separation_m": 0.2, "visibility": "point", "install_tolerance_m": 0})
    assert sc == mo.paper_model(tiny(K=12, seed=3, spacing=1.0, paper=False))
    res = mo.solve_placement(sc, 1, formulation="literal", time_limit=60)
    assert res.status == "optimal" and res.covered_weight == pytest.approx(mo.solve_placement(sc, 1, polish=False).covered_weight)


def test_cli_prints_the_point_model_error_as_one_line(tmp_path, monkeypatch, capsys):
    """``markeropt solve`` has no formulation flag, so the literal model is asked for by wrapping the
    ``solve_placement`` the command calls: the SolverError reaches the user as one line on stderr
    (``markeropt: error: formulation: …``), exit status 2, no traceback, nothing on stdout."""
    import markeropt.placement.solve as solve_module
    from markeropt.cli.main import main
    from markeropt.io.scenario_file import save_scenario

    real = solve_module.solve_placement
    monkeypatch.setattr(solve_module, "solve_placement",
                        lambda sc, M, **kw: real(sc, M, formulation="literal", time_limit=kw.get("time_limit")))
    path = tmp_path / "tiny.toml"
    save_scenario(tiny(K=8, seed=5, spacing=1.0, paper=False), path)
    assert main(["-q", "solve", str(path), "-M", "1"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith("markeropt: error: formulation: the literal formulation (the paper's eqs. 2–13) models a marker as a point")
    assert lines[0].endswith("or mo.paper_model(sc) in Python (docs/marker_model.md)")
