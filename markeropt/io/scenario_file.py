"""Scenario files: TOML or JSON with the keys of docs/reference/scenario_file.md, read with full validation, written back.

Every problem is raised as one :class:`~markeropt.errors.ScenarioError` naming the file, the key
(``obstacle[1].points``) and what is wrong.
"""
from __future__ import annotations

import json
import math
import os
import tomllib
from dataclasses import fields
from pathlib import Path

import numpy as np

from markeropt.errors import ScenarioError
from markeropt.io.atomic import write_atomic
from markeropt.io.scenario_checks import _warn, check_geometry, check_slots
from markeropt.io.table import Table, array_of_tables
from markeropt.model.geometry import (TOL, path_enters_polygon, point_segment_distance, points_in_polygon, polygon_is_simple,
                                      any_segments_intersect, signed_area)
from markeropt.model.scenario import (
    Camera,
    Interest,
    MarkerSettings,
    MarkerType,
    PoseSettings,
    Polygon,
    Scenario,
    SightSettings,
    ThinWall,
    Trajectory,
    VISIBILITY_MODELS,
    Zone,
    ZONE_KINDS,
)
from markeropt.site.site import site_of

__all__ = ["load_scenario", "save_scenario", "scenario_from_dict", "scenario_to_dict"]

_TOP_KEYS = {"name", "description", "camera", "markers", "los", "poses", "boundary", "obstacle", "wall", "interest", "trajectory", "zone",
             "marker_type"}

#: Ranges of the paper's marker kinds (ref. [6]); a ``[[marker_type]]`` with one of these names may omit range_m.
BUILTIN_RANGES_M = {"aruco": 4.4, "whycon": 13.181}


#: Keys of the polygon tables that are regions of the floor (not walls).
_POLYGON_KEYS = {"interest": {"points", "weight"}, "zone": {"points", "kind", "name", "min_coverage", "min_views"}}


def _polygon(t: Table, kind: str) -> Polygon:
    t.check_keys(_POLYGON_KEYS.get(kind, {"points", "unmountable_edges", "mountable"}))
    pts = t.points("points", min_count=3)
    arr = np.array(pts)
    edge = np.hypot(*(np.roll(arr, -1, axis=0) - arr).T)
    if np.any(edge <= TOL):
        i = int(np.flatnonzero(edge <= TOL)[0])
        t.fail("points", f"edge {i} has zero length (repeated point)")
    scale = max(1.0, float(np.ptp(arr, axis=0).max()))
    degenerate = abs(signed_area(pts)) <= 1e-9 * scale**2
    if not polygon_is_simple(pts):
        # all points on one line fold back on themselves too: call that degenerate, not crossing
        t.fail("points", "polygon is degenerate (zero area)" if degenerate and np.linalg.matrix_rank(arr - arr[0], tol=1e-9) < 2 else "polygon is self-intersecting")
    if degenerate:
        t.fail("points", "polygon is degenerate (zero area)")
    if kind in _POLYGON_KEYS:
        return Polygon(points=pts)
    bad = t.data.get("unmountable_edges", [])
    if not isinstance(bad, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in bad):
        t.fail("unmountable_edges", f"must be a list of edge indices, not {bad!r}")
    for i in bad:
        if not 0 <= i < len(pts):
            t.fail("unmountable_edges", f"edge {i} does not exist (the polygon has edges 0..{len(pts) - 1})")
    return Polygon(points=pts, unmountable_edges=tuple(sorted(set(bad))), mountable=t.boolean("mountable", True))


def _inside_boundary(boundary: Polygon, pts, t: Table, what: str):
    """Raise unless every point is inside (or on) the boundary and no edge crosses it."""
    b = boundary.array
    inside = points_in_polygon(pts, b)
    a_b, b_b = b, np.roll(b, -1, axis=0)
    on_edge = np.zeros(len(pts), dtype=bool)
    for p, q in zip(a_b, b_b):
        on_edge |= point_segment_distance(pts, p, q) <= 1e-7
    if not np.all(inside | on_edge):
        i = int(np.flatnonzero(~(inside | on_edge))[0])
        key = {"obstacle": "points", "trajectory": f"waypoints[{i}]"}.get(what, "from" if i == 0 else "to")
        t.fail(key, f"{what} is outside the boundary (point ({float(pts[i][0]):g}, {float(pts[i][1]):g}))")


def _zone(t: Table, i: int) -> Zone:
    """A ``[[zone]]``: ``kind`` (required), a polygon, and for must-cover zones how much of it."""
    if "kind" not in t.data:
        t.fail("kind", f"is required: one of {', '.join(map(repr, ZONE_KINDS))}")
    kind = t.string("kind", None, ZONE_KINDS)
    poly = _polygon(t, "zone")
    if kind != "must_cover":
        for k in ("min_coverage", "min_views"):
            if k in t.data:
                t.fail(k, "applies to kind = 'must_cover' zones only")
    share = t.number("min_coverage", 1.0, positive=True)
    if share > 1:
        t.fail("min_coverage", f"is a share of the zone's pose weight, in (0, 1], not {share!r}")
    return Zone(points=poly.points, kind=kind, min_coverage=share, name=t.string("name", f"zone {i + 1}"),
                min_views=t.number("min_views", 1, positive=True, integer=True))


def _camera(data, path) -> Camera:
    """``[camera]``: the field of view, range and detector (paper eqs. 4–5)."""
    cam_t = Table(data.get("camera", {}), path, "camera")
    cam_t.check_keys({f.name for f in fields(Camera)})
    fov = cam_t.number("fov_deg", Camera.fov_deg)
    if not 0 < fov < 180:
        cam_t.fail("fov_deg", f"must be in (0, 180) degrees, not {fov!r}")
    inc = cam_t.number("max_incidence_deg", Camera.max_incidence_deg)
    if not 0 < inc <= 90:
        cam_t.fail("max_incidence_deg", f"must be in (0, 90] degrees, not {inc!r}")
    for key, v, top in (("fov_deg", fov, math.pi), ("max_incidence_deg", inc, math.pi / 2)):
        if v <= top:  # a value a radian could be: say what it would mean in degrees
            _warn(path, f"camera.{key}", f"{v:g}° is very small; the key is in degrees, and {v:g} rad would be "
                                         f"{math.degrees(v):.0f}° (write {math.degrees(v):.0f} if that is meant)")
    return Camera(
        fov_deg=fov,
        range_m=cam_t.number("range_m", Camera.range_m, positive=True, allow_inf=True),
        range_model=cam_t.string("range_model", Camera.range_model, ("triangle", "disc")),
        image_width_px=cam_t.number("image_width_px", Camera.image_width_px, positive=True, integer=True),
        max_incidence_deg=inc,
    )


def _marker_settings(data, path) -> MarkerSettings:
    """``[markers]``: edge margin (paper eq. 3's ε), separation, slot spacing, mounting height, side."""
    mk_t = Table(data.get("markers", {}), path, "markers")
    mk_t.check_keys({f.name for f in fields(MarkerSettings)})
    out = MarkerSettings(
        edge_margin_m=mk_t.number("edge_margin_m", MarkerSettings.edge_margin_m, nonneg=True),
        min_separation_m=mk_t.number("min_separation_m", MarkerSettings.min_separation_m, nonneg=True),
        slot_spacing_m=mk_t.number("slot_spacing_m", MarkerSettings.slot_spacing_m, positive=True),
        height_m=mk_t.number("height_m", MarkerSettings.height_m, nonneg=True),
        size_m=mk_t.number("size_m", MarkerSettings.size_m, positive=True),
        visibility=mk_t.string("visibility", MarkerSettings.visibility, VISIBILITY_MODELS),
        install_tolerance_m=mk_t.number("install_tolerance_m", MarkerSettings.install_tolerance_m, nonneg=True),
    )
    if out.size_m > 5.0:
        mk_t.fail("size_m", f"is the printed side of a marker in metres; {out.size_m:g} m looks like millimetres "
                            f"(0.15 is a 15 cm marker)")
    if out.install_tolerance_m > 0.5:
        mk_t.fail("install_tolerance_m", f"is in metres; {out.install_tolerance_m:g} m looks like millimetres or "
                                         f"centimetres (0.01 is ±1 cm)")
    _check_margin(mk_t, out, out.size_m, "edge_margin_m")
    return out


def _check_margin(t: Table, mk: MarkerSettings, size_m: float, key: str) -> None:
    """A whole marker must fit inside the edge margin: m ≥ half its side (docs/marker_model.md); the
    error names ``key`` of table ``t`` ([markers] edge_margin_m, or a [[marker_type]]'s size_m)."""
    if mk.visibility == "whole" and mk.edge_margin_m < 0.5 * size_m - 1e-12:
        t.fail(key,
               f"the edge margin {mk.edge_margin_m:g} m is less than half the marker's side (size_m = {size_m:g} m): a marker centred "
               f"inside the margin would hang over the wall's end; use edge_margin_m >= {0.5 * size_m:g}, or "
               f"visibility = 'point' for the paper's point markers")


def _sight_settings(data, path) -> SightSettings:
    """``[los]``: the corner clearance ε of paper eq. 9."""
    los_t = Table(data.get("los", {}), path, "los")
    los_t.check_keys({f.name for f in fields(SightSettings)})
    return SightSettings(corner_clearance_m=los_t.number("corner_clearance_m", SightSettings.corner_clearance_m, nonneg=True))


def _pose_settings(data, path) -> PoseSettings:
    """``[poses]``: grid × headings, K random poses, or a CSV file (the paper's K poses)."""
    ps_t = Table(data.get("poses", {}), path, "poses")
    ps_t.check_keys({f.name for f in fields(PoseSettings)})
    if "random" in ps_t.data and "file" in ps_t.data:
        ps_t.fail("random", "give either poses.random or poses.file, not both")
    return PoseSettings(
        grid_m=ps_t.number("grid_m", PoseSettings.grid_m, positive=True),
        headings=ps_t.number("headings", PoseSettings.headings, positive=True, integer=True),
        clearance_m=ps_t.number("clearance_m", PoseSettings.clearance_m, nonneg=True),
        random=ps_t.number("random", None, positive=True, integer=True),
        seed=ps_t.number("seed", PoseSettings.seed, nonneg=True, integer=True),
        file=ps_t.string("file", None),
        path_weight=ps_t.number("path_weight", PoseSettings.path_weight, positive=True),
        path_radius_m=ps_t.number("path_radius_m", PoseSettings.path_radius_m, positive=True),
        path_heading_deg=ps_t.number("path_heading_deg", PoseSettings.path_heading_deg, nonneg=True),
    )


def _boundary(data, path) -> Polygon:
    """``[[boundary]]``: exactly one outline."""
    bounds = array_of_tables(data, "boundary", path)
    if len(bounds) != 1:
        raise ScenarioError(f"exactly one boundary polygon is required, found {len(bounds)}", path=path, key="boundary")
    return _polygon(bounds[0], "boundary")


def _obstacles(data, path, boundary: Polygon) -> list[Polygon]:
    """``[[obstacle]]``: polygons strictly inside the outline, crossing none of its edges."""
    obstacles = []
    for t in array_of_tables(data, "obstacle", path):
        poly = _polygon(t, "obstacle")
        arr = poly.array
        if not np.all(points_in_polygon(arr, boundary.array)):
            t.fail("points", "obstacle is outside the boundary (every vertex must be strictly inside)")
        ba, bb = boundary.array, np.roll(boundary.array, -1, axis=0)
        oa, ob = arr, np.roll(arr, -1, axis=0)
        if any_segments_intersect(oa, ob, ba, bb):
            t.fail("points", "obstacle crosses the boundary")
        obstacles.append(poly)
    return obstacles


def _thin_walls(data, path, boundary: Polygon) -> list[ThinWall]:
    """``[[wall]]``: free segments (partitions) inside the outline."""
    thin = []
    for t in array_of_tables(data, "wall", path):
        t.check_keys({"from", "to", "mountable"})
        a, b = t.point("from"), t.point("to")
        if math.hypot(b[0] - a[0], b[1] - a[1]) <= TOL:
            t.fail("to", "wall has zero length (from == to)")
        _inside_boundary(boundary, np.array([a, b]), t, "wall")
        thin.append(ThinWall(start=a, end=b, mountable=t.boolean("mountable", True)))
    return thin


def _trajectories(data, path, boundary: Polygon) -> list[Trajectory]:
    """``[[trajectory]]``: the flights of the localisation study, inside the outline."""
    trajectories = []
    for i, t in enumerate(array_of_tables(data, "trajectory", path)):
        t.check_keys({f.name for f in fields(Trajectory)})
        tr = Trajectory(
            name=t.string("name", f"trajectory {i + 1}"),
            waypoints=t.points("waypoints", min_count=2),
            speed_m_s=t.number("speed_m_s", Trajectory.speed_m_s, positive=True),
            yaw=t.string("yaw", Trajectory.yaw, ("tangent", "fixed", "rotate")),
            yaw_deg=t.number("yaw_deg", Trajectory.yaw_deg),
            yaw_rate_deg_s=t.number("yaw_rate_deg_s", Trajectory.yaw_rate_deg_s),
        )
        _inside_boundary(boundary, np.array(tr.waypoints), t, "trajectory")
        trajectories.append(tr)
    return trajectories


def scenario_from_dict(data: dict, path=None) -> Scenario:
    """Build and validate a :class:`Scenario` from the parsed file contents (docs/reference/scenario_file.md)."""
    top = Table(data, path, "")
    top.check_keys(_TOP_KEYS)
    camera, markers, los, pose_settings = _camera(data, path), _marker_settings(data, path), _sight_settings(data, path), \
        _pose_settings(data, path)
    boundary = _boundary(data, path)
    obstacles, thin = _obstacles(data, path, boundary), _thin_walls(data, path, boundary)
    interest = [Interest(points=_polygon(t, "interest").points, weight=t.number("weight", 1.0, positive=True))
                for t in array_of_tables(data, "interest", path)]
    trajectories = _trajectories(data, path, boundary)
    zones = [_zone(t, i) for i, t in enumerate(array_of_tables(data, "zone", path))]
    _trajectories_avoid(trajectories, zones, path)
    marker_types = _marker_types(data, path, markers)

    sc = Scenario(
        boundary=boundary,
        name=top.string("name", Path(path).stem if path else "scenario"),
        description=top.string("description", ""),
        camera=camera,
        markers=markers,
        los=los,
        pose_settings=pose_settings,
        obstacles=tuple(obstacles),
        thin_walls=tuple(thin),
        interest=tuple(interest),
        trajectories=tuple(trajectories),
        zones=tuple(zones),
        marker_types=marker_types,
        source=Path(path) if path else None,
    )
    check_geometry(sc, path)
    site_of(sc).poses  # noqa: B018 — generate now, so that "no pose left" or a bad pose file fails at load
    check_slots(sc, path)
    return sc


def _trajectories_avoid(trajectories, zones, path) -> None:
    """A trajectory must not fly into a never-fly zone: no waypoint inside, no straight leg through it."""
    for i, tr in enumerate(trajectories):
        for j, z in enumerate(zones):
            if z.kind != "never_fly" or (hit := path_enters_polygon(tr.waypoints, z.points)) is None:
                continue
            k, what = hit
            pt = lambda n: "({:g}, {:g})".format(*tr.waypoints[n])  # noqa: E731
            where = f"waypoint {k} {pt(k)}" if what == "waypoint" else f"the leg from waypoint {k} {pt(k)} to {k + 1} {pt(k + 1)}"
            raise ScenarioError(f"{where} is inside never-fly zone[{j}] ({z.name})", path=path, key=f"trajectory[{i}].waypoints")


def _marker_types(data, path, markers: MarkerSettings) -> tuple[MarkerType, ...]:
    """The ``[[marker_type]]`` tables: unique names, ranges > 0 (or "inf"), costs > 0, sizes > 0 that
    fit the edge margin."""
    out, seen = [], {}
    for t in array_of_tables(data, "marker_type", path):
        t.check_keys({"name", "range_m", "cost", "size_m"})
        if "name" not in t.data:
            t.fail("name", "is required")
        name = t.string("name", None).strip()
        if not name:
            t.fail("name", "must not be empty")
        if name.lower() in seen:
            t.fail("name", f"duplicate marker type {name!r} (also {seen[name.lower()]})")
        seen[name.lower()] = t.prefix
        if "range_m" not in t.data and name.lower() not in BUILTIN_RANGES_M:
            t.fail("range_m", f"is required (only {', '.join(sorted(BUILTIN_RANGES_M))} have a default range)")
        rng = t.number("range_m", BUILTIN_RANGES_M.get(name.lower()), positive=True, allow_inf=True)
        size = t.number("size_m", None, positive=True)
        if size is not None:
            _check_margin(t, markers, size, "size_m")
        out.append(MarkerType(name=name, range_m=rng, cost=t.number("cost", 1.0, positive=True), size_m=size))
    return tuple(out)


def load_scenario(path) -> Scenario:
    """Read a scenario from a ``.toml`` or ``.json`` file (docs/reference/scenario_file.md) and validate it.

    Raises
    ------
    ScenarioError
        The file is missing or unreadable, or a key is wrong; the message names file, key and problem.
    """
    path = Path(path)
    if path.is_dir():
        raise ScenarioError("is a directory, not a scenario file", path=path)
    if not path.is_file():
        raise ScenarioError("file does not exist", path=path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a UTF-8 byte-order mark (Windows editors) is accepted
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read: {exc}", path=path) from None
    kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
    try:
        data = json.loads(text) if kind == "JSON" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ScenarioError(f"not valid {kind}: {exc}", path=path) from None
    except RecursionError:
        raise ScenarioError(f"not valid {kind}: nested too deeply", path=path) from None
    if not isinstance(data, dict):
        raise ScenarioError(f"must be a {kind} object (table) at the top, not {type(data).__name__}", path=path)
    return scenario_from_dict(data, path)


def scenario_to_dict(sc: Scenario, relative_to: Path | None = None) -> dict:
    """The scenario as the nested dict of the file format (docs/reference/scenario_file.md), every key written out."""
    cam = sc.camera
    ps = sc.pose_settings
    poses = {"grid_m": ps.grid_m, "headings": ps.headings, "clearance_m": ps.clearance_m, "seed": ps.seed}
    if ps.path_weight != PoseSettings.path_weight:
        poses.update(path_weight=ps.path_weight, path_radius_m=ps.path_radius_m, path_heading_deg=ps.path_heading_deg)
    if ps.random is not None:
        poses["random"] = ps.random
    if ps.file is not None:
        f = Path(ps.file)
        if not f.is_absolute() and relative_to is not None:
            f = Path(os.path.relpath(sc.base_dir / f, relative_to))
        poses["file"] = f.as_posix()

    def poly(p: Polygon):
        d = {"points": [list(q) for q in p.points]}
        if p.unmountable_edges:
            d["unmountable_edges"] = list(p.unmountable_edges)
        if not p.mountable:
            d["mountable"] = False
        return d

    out = {
        "name": sc.name,
        "description": sc.description,
        "camera": {
            "fov_deg": cam.fov_deg,
            "range_m": "inf" if math.isinf(cam.range_m) else cam.range_m,
            "range_model": cam.range_model,
            "image_width_px": cam.image_width_px,
            "max_incidence_deg": cam.max_incidence_deg,
        },
        "markers": {f.name: getattr(sc.markers, f.name) for f in fields(MarkerSettings)},
        "los": {"corner_clearance_m": sc.los.corner_clearance_m},
        "poses": poses,
        "boundary": [poly(sc.boundary)],
        "obstacle": [poly(o) for o in sc.obstacles],
        "wall": [{"from": list(w.start), "to": list(w.end), "mountable": w.mountable} for w in sc.thin_walls],
        "interest": [{"points": [list(q) for q in r.points], "weight": r.weight} for r in sc.interest],
        "zone": [
            {"name": z.name, "kind": z.kind, "points": [list(q) for q in z.points]}
            | ({"min_coverage": z.min_coverage, "min_views": z.min_views} if z.kind == "must_cover" else {})
            for z in sc.zones
        ],
        "trajectory": [
            {f.name: ([list(p) for p in getattr(tr, f.name)] if f.name == "waypoints" else getattr(tr, f.name)) for f in fields(Trajectory)}
            for tr in sc.trajectories
        ],
        "marker_type": [{"name": t.name, "range_m": "inf" if math.isinf(t.range_m) else t.range_m, "cost": t.cost}
                        | ({} if t.size_m is None else {"size_m": t.size_m}) for t in sc.marker_types],
    }
    return {k: v for k, v in out.items() if v != []}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a JSON string is a valid TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ScenarioError(f"cannot write {v!r} to TOML")


def _to_toml(d: dict) -> str:
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items() if not isinstance(v, (dict, list)) or (isinstance(v, list) and v and not isinstance(v[0], dict))]
    for k, v in d.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines += ["", f"[[{k}]]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def save_scenario(sc: Scenario, path) -> None:
    """Write the scenario as TOML (or JSON for a ``.json`` path); it loads back equal."""
    path = Path(path)
    d = scenario_to_dict(sc, relative_to=path.parent.resolve())
    write_atomic(path, json.dumps(d, indent=2) + "\n" if path.suffix.lower() == ".json" else _to_toml(d))
