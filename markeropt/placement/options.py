"""One rule for the options of :func:`markeropt.solve_placement`: every path declares the options it takes.

A path is what a request runs: the compact covering MILP, the paper's literal model, the continuous
refinement, the objectives beyond eq. 13, the budget (MILP or greedy), annealing, greedy. An option
that the chosen path does not use raises :class:`~markeropt.errors.SolverError` naming the option and
the method — on every path, never a warning or a silent drop. ``executor`` is taken by every path (the
visibility kernel's blocks run on it).

The checks of the values every path shares (whole numbers, positive numbers, the limits) live here too.
"""
from __future__ import annotations

import math

import numpy as np

from markeropt.errors import SolverError

__all__ = ["PATHS", "COMMON", "MILP_SOLVERS", "METHOD_NAMES", "DEFAULT_SOLVER", "check_options", "milp_path", "check_whole", "check_number", "check_limits",
           "check_decompose"]

#: The placement methods of ``solve_placement(method=...)`` (the command line's ``--method`` choices).
METHOD_NAMES = ("milp", "greedy", "sa")

#: The values of ``solver`` on the compact MILP path: our branch-and-Benders-cut on HiGHS node LPs
#: (solvers/benders.py), HiGHS's MIP (solvers/highs.py), the Benders cuts in SCIP's tree (solvers/scip_bc.py).
MILP_SOLVERS = ("branch-and-cut", "highs", "scip")

#: The engine of the compact MILP when none is asked for: it certifies the most of the three
#: (``python -m benchmarks.milp --engines``, docs/placement.md, "Engines").
DEFAULT_SOLVER = "scip"

_MILP = ("mip_rel_gap", "solver", "n_groups", "highs_options", "formulation", "candidates")

#: The options each path takes (besides the arguments of solve_placement itself), and its description.
PATHS: dict[str, tuple[str, tuple[str, ...]]] = {
    # polish: the certified layout along the walls; cut_pool: cuts kept across the M of a curve;
    # decompose: part by part when the model splits (a floor's rooms)
    "milp": ("the compact covering MILP", _MILP + ("polish", "cut_pool", "decompose")),
    "milp literal": ("formulation='literal'", ("formulation", "mip_rel_gap", "highs_options", "strength", "symmetry",
                                               "start")),
    "objectives": ("min_views, objective, target_coverage or must-cover zones",
                   ("mip_rel_gap", "highs_options", "candidates", "solver", "redundancy_weight", "formulation",
                    "decompose")),
    "budget milp": ("a budget", ("mip_rel_gap", "solver", "highs_options", "n_groups", "hull")),
    "budget greedy": ("a budget", ()),
    "sa": ("simulated annealing", ("restarts", "schedule", "iterations", "positions", "step", "jump")),
    "greedy": ("greedy + swap", ()),
}
#: Options every path takes.
COMMON = ("executor",)


def milp_path(options: dict) -> str:
    """The path of method "milp" with these options (fixed M, plain coverage)."""
    if options.get("formulation", "compact") == "literal":
        return "milp literal"
    return "milp"


def check_options(path: str, method: str, options) -> None:
    """Raise :class:`SolverError` for the first option in ``options`` that ``path`` does not take."""
    what, takes = PATHS[path]
    for k in options:
        if k not in takes and k not in COMMON:
            takes_s = ", ".join(takes) if takes else "no options"
            raise SolverError(f"solve_placement: option {k!r} does not apply to method {method!r} ({what}); "
                              f"it takes: {takes_s}", key=k)


def _is_number(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))


def check_decompose(decompose) -> None:
    """``decompose``: None (the whole model first, then the parts), True (the parts at once) or False."""
    if decompose not in (None, True, False):
        raise SolverError(f"`decompose` must be None, True or False, not {decompose!r}", key="decompose")


def check_whole(value, key: str, minimum: int = 1, *, label: str | None = None, none_ok: bool = False,
                numpy_ok: bool = True) -> None:
    """Raise :class:`SolverError` unless ``value`` is a whole number ≥ ``minimum`` (or None, if ``none_ok``)."""
    if none_ok and value is None:
        return
    kinds = (int, np.integer) if numpy_ok else (int,)
    if isinstance(value, bool) or not isinstance(value, kinds) or value < minimum:
        raise SolverError(f"{label or f'`{key}`'} must be a whole number ≥ {minimum}{' or None' if none_ok else ''}, "
                          f"not {value!r}", key=key)


def check_number(value, key: str, *, what: str = "a number", finite: bool = False, numpy_ok: bool = True) -> None:
    """Raise :class:`SolverError` unless ``value`` is a number > 0 (finite, if ``finite``)."""
    ok = _is_number(value) if numpy_ok else (not isinstance(value, bool) and isinstance(value, (int, float)))
    if not ok or (finite and not math.isfinite(value)) or not value > 0:
        raise SolverError(f"`{key}` must be {what} > 0, not {value!r}", key=key)


def check_limits(time_limit, threads) -> None:
    """Raise :class:`SolverError` unless ``time_limit`` is None or seconds > 0 and ``threads`` is None
    or a whole number ≥ 1."""
    if time_limit is not None:
        check_number(time_limit, "time_limit", what="a number of seconds", numpy_ok=False)
    if threads is not None:
        check_whole(threads, "threads", 1, numpy_ok=False)
