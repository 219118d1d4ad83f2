"""The coverage curve: the best layout for every number of markers M (paper Figs. 8–9).

Each M is an independent solve, so the sweep splits cleanly: with an ``executor`` every M is one
task (sent the scenario, its file content only; a worker computes the visibility once for all its tasks).
"""
from __future__ import annotations

from typing import Callable, Iterable, Iterator

from markeropt.parallel import imap_ordered
from markeropt.placement.options import DEFAULT_SOLVER
from markeropt.solvers.cut_pool import CutPool
from markeropt.site.site import resident
from markeropt.placement.solve import request_path, solve_placement
from markeropt.placement.result import Placement

__all__ = ["coverage_curve", "iter_coverage_curve"]


def _solve_task(sc, M: int, method: str, options: dict) -> Placement:
    return solve_placement(resident(sc), M, method=method, **options)


def _shares_cuts(sc, method: str, executor, options: dict) -> bool:
    """Whether the solves of the sweep are one covering model solved by our branch-and-cut in this
    process, so that they can share a :class:`~markeropt.solvers.cut_pool.CutPool`."""
    return (executor is None and request_path(sc, method, **options) == "milp"
            and options.get("solver", DEFAULT_SOLVER) == "branch-and-cut" and "cut_pool" not in options)


def iter_coverage_curve(sc, Ms: Iterable[int], *, method: str = "milp", executor=None, share_cuts: bool = False,
                        **options) -> Iterator[Placement]:
    """:func:`coverage_curve`, yielding each Placement (in the order of ``Ms``) as soon as it is known.

    ``share_cuts=True`` (run here, the MILP with ``solver="branch-and-cut"``): the solves share one cut
    pool — the Benders cuts of a covering model do not depend on M, so every M starts from the cuts
    the earlier ones separated (``info["pool_cuts"]``); the layouts and bounds are those of separate
    solves. Off by default: on room 2, M = 1..6 it saved almost no LP solves and took 1.08× the time
    (``python -m benchmarks.cut_pool``, docs/placement.md, "Sweeps"). With the default engine (SCIP's
    tree) it does nothing: SCIP keeps its own cuts.
    """
    if share_cuts and _shares_cuts(sc, method, executor, options):
        options = {**options, "cut_pool": CutPool()}
    return imap_ordered(_solve_task, [(sc, int(M), method, options) for M in Ms], executor)


def coverage_curve(sc, Ms: Iterable[int], *, method: str = "milp", executor=None,
                   on_result: Callable[[Placement], None] | None = None, share_cuts: bool = False,
                   **options) -> list[Placement]:
    """``solve_placement(sc, M, method=method, **options)`` for every M in ``Ms``, in order.

    With ``executor`` (any :class:`concurrent.futures.Executor`, e.g. Dask's) the solves run as
    tasks; without a time limit every result equals the serial one (the MILP's layout, bound and
    status; SA's seeded runs) — only ``runtime_s`` differs. ``on_result`` is called with each
    Placement in order. Options are those of :func:`~markeropt.solve_placement`; a ``progress``
    callback cannot be sent to workers and is refused with an executor.
    """
    if executor is not None and options.get("progress") is not None:
        from markeropt.errors import SolverError

        raise SolverError("a `progress` callback runs in the caller's process only; drop it or the executor", key="progress")
    out = []
    for res in iter_coverage_curve(sc, Ms, method=method, executor=executor, share_cuts=share_cuts, **options):
        out.append(res)
        if on_result is not None:
            on_result(res)
    return out
