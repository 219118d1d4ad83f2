"""The Pareto front coverage vs number of markers, with what is proven about each point.

Two kinds of points (docs/objectives.md):

- ``"max_coverage"``: for each M, the best coverage C*(M) (by ≥ ``min_views`` markers) and its proven
  bound — the curve of ``markeropt curve``;
- ``"min_markers"``: for each target t, the fewest markers M*(t) whose coverage reaches t (the
  set-cover form), certified when the MILP's bound proves that M*(t) − 1 cannot.

A max-coverage point M is *on the front* (no layout with fewer markers reaches its coverage) when
the bound of M − 1 is below its coverage — proven only with M − 1 among the points; ``on_front`` is
None when unknown. With must-cover zones the front is over the layouts that meet them: an
``infeasible`` M is no point of it (``on_front`` False), and the first feasible M after an
infeasible M − 1 is on it. The two kinds are cross-checked: a certified M*(t) with certified C*(M*(t) − 1) ≥ t
would contradict one of the proofs, and raises.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from markeropt.errors import SolverError
from markeropt.placement.solve import request_path, solve_placement
from markeropt.placement.result import Placement

__all__ = ["FrontPoint", "ParetoFront", "pareto_front", "implied_minimum"]


@dataclass(frozen=True)
class FrontPoint:
    """One point: ``M`` markers reach ``coverage``; ``bound`` is the proven bound of its problem
    (coverage for "max_coverage", number of markers for "min_markers")."""

    kind: str  # "max_coverage" | "min_markers"
    M: int
    coverage: float
    bound: float | None
    status: str
    target: float | None = None
    on_front: bool | None = None

    @property
    def certified(self) -> bool:
        return self.status == "optimal"

    def to_dict(self) -> dict:
        return {"kind": self.kind, "M": self.M, "coverage": self.coverage, "bound": self.bound, "status": self.status,
                "certified": self.certified, "target": self.target, "on_front": self.on_front}


@dataclass(frozen=True)
class ParetoFront:
    """Max-coverage points (by M) and min-marker points (by target) of one scenario."""

    scenario: str
    min_views: int
    points: tuple[FrontPoint, ...]
    placements: tuple[Placement, ...] = field(default=(), compare=False, repr=False)

    def to_dict(self) -> dict:
        return {"scenario": self.scenario, "min_views": self.min_views, "points": [p.to_dict() for p in self.points],
                "layouts": [r.to_dict() for r in self.placements]}


def pareto_front(sc, Ms=(), targets=(), *, min_views: int = 1, time_limit=None, threads=None, progress=None,
                 **options) -> ParetoFront:
    """Solve max coverage for every M in ``Ms`` and fewest markers for every target in ``targets``.

    ``time_limit`` applies to each solve; options go to :func:`markeropt.solve_placement`. The points
    are certified slot layouts, not polished along the walls (``polish=False`` where the plain MILP
    path takes it), so a point's coverage and bound are over one problem and fewest-marker points
    compare with them.
    """
    curve, results = {}, []
    rest = {k: v for k, v in options.items() if k != "method"}
    plain = request_path(sc, options.get("method", "milp"), min_views=min_views, **rest) == "milp"
    fixed_m = {"polish": False, **options} if plain else options
    for M in sorted(set(Ms)):
        r = solve_placement(sc, M, min_views=min_views, time_limit=time_limit, threads=threads, **fixed_m)
        curve[M] = r
        results.append(r)
        if progress:
            progress(r)
    points = []
    for M, r in curve.items():
        below = curve.get(M - 1)
        if r.status == "infeasible":  # no layout of M markers meets the must-cover zones: no point of the front
            on = False
        elif below is not None and below.status == "infeasible":
            on = True  # M − 1 markers provably cannot even meet the zones
        elif M == 1:  # against no marker at all, which covers nothing
            on = True if r.coverage > 0 else (False if r.bound is not None and r.bound <= 1e-12 else None)
        elif below is not None and below.bound is not None and below.bound < r.coverage - 1e-12:
            on = True  # M − 1 markers provably cannot reach this coverage
        elif below is not None and r.bound is not None and r.bound <= below.coverage + 1e-12:
            on = False  # M markers provably do no better than M − 1
        else:
            on = None
        points.append(FrontPoint("max_coverage", M, r.coverage, r.bound, r.status, on_front=on))
    for t in sorted(set(targets)):
        r = solve_placement(sc, target_coverage=t, min_views=min_views, time_limit=time_limit, threads=threads, **options)
        results.append(r)
        if progress:
            progress(r)
        points.append(FrontPoint("min_markers", r.M, r.coverage, r.bound, r.status, target=t,
                                 on_front=True if r.status == "optimal" else None))
        below = curve.get(r.M - 1)
        if r.status == "optimal" and below is not None and below.status == "optimal" and below.coverage >= t - 1e-9:
            raise SolverError(f"internal error: {r.M} markers proven minimal for {t}, but {r.M - 1} reach {below.coverage}")
        hit = curve.get(r.M)
        if r.status == "optimal" and hit is not None and hit.bound is not None and hit.bound < t - 1e-9:
            raise SolverError(f"internal error: {r.M} markers reach {r.coverage} ≥ {t}, but the bound of M = {r.M} is {hit.bound}")
    return ParetoFront(sc.name, int(min_views), tuple(points), tuple(results))


def implied_minimum(front: ParetoFront, target: float) -> tuple[int | None, bool]:
    """The fewest markers for ``target`` read off the max-coverage points, and whether it is proven
    (the point reaches the target and the bound of one marker fewer is below it)."""
    pts = {p.M: p for p in front.points if p.kind == "max_coverage"}
    for M in sorted(pts):
        if pts[M].status != "infeasible" and pts[M].coverage >= target - 1e-12:
            prev = pts.get(M - 1)
            proven = M == 1 or (prev is not None and (prev.status == "infeasible" or (prev.bound is not None and prev.bound < target)))
            return M, proven
    return None, False
