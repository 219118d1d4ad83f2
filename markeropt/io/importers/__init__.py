"""Floor-plan importers: DXF drawings and ROS map_server maps become scenario files.

>>> from markeropt.io.importers import import_plan
>>> sc = import_plan("plan.dxf", "scenario.toml", layers=["WALLS"])   # doctest: +SKIP
"""
from __future__ import annotations

from pathlib import Path

from markeropt.errors import ScenarioError
from markeropt.io.importers.plan import Plan, PlanPolygon, PlanWall, plan_to_scenario, write_plan

__all__ = ["Plan", "PlanPolygon", "PlanWall", "plan_to_scenario", "write_plan", "read_plan", "import_plan"]


def read_plan(path, **options) -> Plan:
    """Read a ``.dxf`` drawing or a map_server ``.yaml`` map into a :class:`Plan` (by extension)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".dxf":
        from markeropt.io.importers.dxf import read_dxf

        return read_dxf(path, **options)
    if suffix in (".yaml", ".yml"):
        from markeropt.io.importers.rosmap import read_rosmap

        return read_rosmap(path, **options)
    raise ScenarioError("cannot import this kind of file: give a .dxf drawing or a map_server .yaml", path=path)


def import_plan(path, out, *, name=None, description="", template=None, **options):
    """Read a plan and write it as a validated scenario file; returns the Scenario."""
    plan = read_plan(path, **options)
    desc = description or f"imported from {Path(path).name}"
    return write_plan(plan, out, name=name, description=desc, template=template)
