"""An imported floor plan before it is a scenario: outline, obstacles and thin walls, in metres.

Both importers (:mod:`.dxf`, :mod:`.rosmap`) produce a :class:`Plan`; :func:`plan_to_scenario`
turns it into a validated :class:`~markeropt.model.scenario.Scenario` (through the same validation as a
hand-written file) and :func:`write_plan` saves it with :func:`markeropt.io.scenario_file.save_scenario`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from markeropt.errors import ScenarioError
from markeropt.model.scenario import Scenario
from markeropt.io.scenario_file import load_scenario, save_scenario, scenario_from_dict, scenario_to_dict

__all__ = ["Plan", "PlanPolygon", "PlanWall", "plan_to_scenario", "write_plan", "drop_collinear"]


@dataclass(frozen=True)
class PlanPolygon:
    """A closed polygon; ``unmountable`` lists the indices of edges that take no marker."""

    points: tuple[tuple[float, float], ...]
    unmountable: tuple[int, ...] = ()
    source: str = ""  # where it came from, for messages ("LWPOLYLINE #2F on layer WALLS")


@dataclass(frozen=True)
class PlanWall:
    """A thin wall (partition, screen) from ``start`` to ``end``."""

    start: tuple[float, float]
    end: tuple[float, float]
    mountable: bool = True
    source: str = ""


@dataclass(frozen=True)
class Plan:
    """What an importer found: exactly one outline, zero or more obstacles and thin walls (metres)."""

    boundary: PlanPolygon
    obstacles: tuple[PlanPolygon, ...] = ()
    walls: tuple[PlanWall, ...] = ()
    notes: tuple[str, ...] = field(default=(), compare=False)  # what was assumed or dropped


def drop_collinear(points, tol: float) -> list[tuple[float, float]]:
    """Remove repeated points and vertices that lie within ``tol`` of the line through their neighbours."""
    pts = [tuple(map(float, p)) for p in points]
    changed = True
    while changed and len(pts) > 3:
        changed = False
        for i in range(len(pts)):
            a, b, c = np.array(pts[i - 1]), np.array(pts[i]), np.array(pts[(i + 1) % len(pts)])
            ac = c - a
            L = math.hypot(*ac)
            dev = math.hypot(*(b - a)) if L <= tol else abs(ac[0] * (b - a)[1] - ac[1] * (b - a)[0]) / L
            if dev <= tol and (L <= tol or 0.0 <= float(np.dot(b - a, ac)) <= L * L):
                del pts[i]
                changed = True
                break
    return pts


def _round(p, digits=6):
    return [round(float(p[0]), digits), round(float(p[1]), digits)]


def plan_to_scenario(plan: Plan, *, name: str, description: str = "", template=None, path=None) -> Scenario:
    """Validate the plan as a scenario file would be validated; settings come from ``template``.

    Parameters
    ----------
    plan : Plan
    name, description : the scenario's name and description.
    template : path of a scenario file, optional
        Its camera, markers, line-of-sight and pose settings are copied (its geometry is not).
    path : the file the scenario will be written to (relative pose files, messages).
    """
    data: dict = {}
    if template is not None:
        tmpl = load_scenario(template)
        full = scenario_to_dict(tmpl, relative_to=Path(path).parent.resolve() if path else None)
        data = {k: full[k] for k in ("camera", "markers", "los", "poses") if k in full}
    data["name"] = name
    data["description"] = description
    b = {"points": [_round(p) for p in plan.boundary.points]}
    if plan.boundary.unmountable:
        b["unmountable_edges"] = sorted(plan.boundary.unmountable)
    data["boundary"] = [b]
    obstacles = []
    for o in plan.obstacles:
        d = {"points": [_round(p) for p in o.points]}
        if o.unmountable:
            d["unmountable_edges"] = sorted(o.unmountable)
        obstacles.append(d)
    if obstacles:
        data["obstacle"] = obstacles
    if plan.walls:
        data["wall"] = [{"from": _round(w.start), "to": _round(w.end), "mountable": w.mountable} for w in plan.walls]
    try:
        return scenario_from_dict(data, path)
    except ScenarioError as exc:
        # name the element of the drawing, not only the key of a file that does not exist yet
        src = _source_of(plan, exc.key)
        raise ScenarioError(f"{exc.problem}{f' ({src})' if src else ''}", path=path, key=exc.key) from None


def _source_of(plan: Plan, key: str | None) -> str:
    if not key:
        return ""
    for prefix, items in (("obstacle[", plan.obstacles), ("wall[", plan.walls)):
        if key.startswith(prefix):
            try:
                return items[int(key[len(prefix):].split("]")[0])].source
            except (ValueError, IndexError):
                return ""
    return plan.boundary.source if key.startswith("boundary") else ""


def write_plan(plan: Plan, out, *, name: str | None = None, description: str = "", template=None) -> Scenario:
    """Validate ``plan`` and write it as a scenario file (TOML, or JSON for a ``.json`` path)."""
    out = Path(out)
    sc = plan_to_scenario(plan, name=name or out.stem, description=description, template=template, path=out)
    save_scenario(sc, out)
    return sc
