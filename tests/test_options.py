"""One rule for options (markeropt/placement/options.py): an option the chosen path does not use
raises SolverError naming the option and the method — on every path, before any solving."""
from __future__ import annotations

import warnings

import pytest

import markeropt as mo
from markeropt.placement.options import PATHS, check_limits, check_number, check_whole

from _factory import scenario_from_dict

TYPES = [{"name": "short", "range_m": 1.2, "cost": 1.0}, {"name": "long", "range_m": 6.0, "cost": 1.5}]


@pytest.fixture(scope="module")
def sc():
    return scenario_from_dict({
        "name": "options",
        "camera": {"fov_deg": 94.0, "range_m": 3.0},
        "markers": {"slot_spacing_m": 0.8},
        "poses": {"random": 12, "seed": 2, "clearance_m": 0.3},
        "boundary": [{"points": [[0, 0], [4, 0], [3.2, 3]]}],
        "marker_type": TYPES,
    })


def _message(option, method, what, takes):
    return (f"solve_placement: option {option!r} does not apply to method {method!r} ({what}); "
            f"it takes: {', '.join(takes) if takes else 'no options'}")


@pytest.mark.parametrize("path, kwargs, option, method", [
    ("milp", dict(M=2), "restarts", "milp"),
    ("milp", dict(M=2, candidates="exact"), "refine_iterations", "milp"),
    ("milp literal", dict(M=2, formulation="literal"), "candidates", "milp"),
    ("milp literal", dict(M=2, formulation="literal"), "solver", "milp"),
    ("objectives", dict(M=2, min_views=2), "n_groups", "milp"),
    ("objectives", dict(M=2, min_views=2), "restarts", "milp"),
    ("budget milp", dict(budget=2.0), "restarts", "milp"),
    ("budget greedy", dict(budget=2.0, method="greedy"), "mip_rel_gap", "greedy"),
    ("sa", dict(M=2, method="sa"), "mip_rel_gap", "sa"),
    ("greedy", dict(M=2, method="greedy"), "restarts", "greedy"),
    ("greedy", dict(M=2, method="greedy"), "colour", "greedy"),
])
def test_stray_option_raises_naming_option_and_method(sc, path, kwargs, option, method):
    stray = {"candidates": "exact", "solver": "highs"}.get(option, 5)
    what, takes = PATHS[path]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # never a warning instead
        with pytest.raises(mo.SolverError) as err:
            mo.solve_placement(sc, **kwargs, **{option: stray})
    assert err.value.problem == _message(option, method, what, takes)
    assert str(err.value) == f"{option}: {err.value.problem}"
    assert err.value.key == option


@pytest.mark.parametrize("kwargs", [
    dict(M=2, restarts=2, iterations=50, method="sa", executor=None),
    dict(M=2, formulation="compact", candidates="slots", solver="highs", mip_rel_gap=1e-6),
    dict(M=2, min_views=2, redundancy_weight=2.0, objective="weighted", formulation="compact"),
    dict(budget=2.0, hull=False, solver="highs"),
])
def test_declared_options_are_taken(sc, kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = mo.solve_placement(sc, **kwargs)
    assert res.status in ("optimal", "heuristic")


def test_guarantee_field_mirrors_info(sc):
    milp = mo.solve_placement(sc, 2)
    assert milp.guarantee == milp.info["guarantee"] == "continuous"  # the polished layout's bound
    assert milp.to_dict()["guarantee"] == "continuous"
    plain = mo.solve_placement(sc, 2, polish=False)
    assert plain.guarantee == plain.info["guarantee"] == "slots"
    exact = mo.solve_placement(sc, 1, candidates="exact", polish=False)
    assert exact.guarantee == exact.info["guarantee"] == "robust cells"
    greedy = mo.solve_placement(sc, 2, method="greedy")
    assert greedy.guarantee is None and greedy.to_dict()["guarantee"] is None
    sa = mo.solve_placement(sc, 2, method="sa", restarts=1, iterations=50)
    assert sa.guarantee is None


def test_value_helpers():
    with pytest.raises(mo.SolverError) as err:
        check_whole(1, "n", 2)
    assert err.value.problem == "`n` must be a whole number ≥ 2, not 1" and err.value.key == "n"
    with pytest.raises(mo.SolverError) as err:
        check_whole(True, "n", none_ok=True)
    assert err.value.problem == "`n` must be a whole number ≥ 1 or None, not True"
    check_whole(None, "n", none_ok=True)
    with pytest.raises(mo.SolverError) as err:
        check_number(float("inf"), "x", what="a finite number", finite=True)
    assert err.value.problem == "`x` must be a finite number > 0, not inf"
    with pytest.raises(mo.SolverError, match="`time_limit` must be a number of seconds > 0"):
        check_limits(0, None)
    with pytest.raises(mo.SolverError, match="`threads` must be a whole number ≥ 1"):
        check_limits(None, 1.5)
