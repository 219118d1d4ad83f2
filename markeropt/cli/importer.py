"""``markeropt import``: a DXF drawing or a ROS map_server map becomes a scenario file."""
from __future__ import annotations

import argparse
import sys

from markeropt.cli.common import EXIT_OK, out_path
from markeropt.errors import MarkeroptError
from markeropt.io.importers.dxf_entities import UNITS
from markeropt.site.site import site_of

__all__ = ["register", "cmd_import"]


def _names(text):
    """A comma-separated list of layer names (None when the flag is absent; ``""``: an empty list)."""
    return None if text is None else [s.strip() for s in text.split(",") if s.strip()]


def _metres(text, flag: str) -> float:
    """A length in metres ≥ 0 from the command line; anything else is one clear error."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        value = float("nan")
    if not 0 <= value < float("inf"):
        raise MarkeroptError(f"must be a number of metres ≥ 0, not {text!r}", key=flag)
    return value


def cmd_import(args) -> int:
    from markeropt.io.importers import read_plan, write_plan
    from markeropt.cli.progress import emit_json, step

    out = out_path(args.output, "-o")
    if out.suffix.lower() not in (".toml", ".json"):
        raise MarkeroptError(f"the scenario file must end in .toml or .json, not {out.suffix or 'no suffix'!r}", key="-o")
    out_path(args.json, "--json", stdout=True)
    kind = args.plan.lower().rsplit(".", 1)[-1]
    if kind == "dxf":
        opts = {"layers": _names(args.layers), "unmountable_layers": _names(args.unmountable_layers), "units": args.units,
                "route": args.route or "auto"}
        if args.snap is not None:
            if not args.snap > 0:
                raise MarkeroptError(f"must be a number of metres > 0, not {args.snap:g}", key="--snap")
            opts["snap_m"] = args.snap
        if args.gap_m is not None:
            opts["gap_m"] = _metres(args.gap_m, "--gap-m")
        if args.tolerance is not None:
            opts["arc_tolerance_m"] = args.tolerance
        if args.room is not None:
            r = args.room.strip()
            try:
                opts["room"] = "all" if r.lower() == "all" else int(r) if r.isdigit() else tuple(float(v) for v in r.split(","))
            except ValueError:
                raise MarkeroptError(f"must be 'all', a room number or X,Y, not {r!r}", key="--room") from None
    else:
        for flag, v in (("--layers", args.layers), ("--unmountable-layers", args.unmountable_layers), ("--units", args.units),
                        ("--gap-m", args.gap_m), ("--route", args.route)):
            if v is not None:
                raise MarkeroptError("applies to DXF drawings only", key=flag)
        if args.room is not None:
            raise MarkeroptError("applies to DXF drawings only (maps: --seed X Y)", key="--room")
        opts = {"tolerance_m": args.tolerance, "min_obstacle_m2": args.min_obstacle, "seed_xy": args.seed,
                "mount_unknown": args.mount_unknown}
    with step(args, f"reading {args.plan}"):
        plan = read_plan(args.plan, **opts)
    with step(args, "validating the scenario and generating its poses"):
        try:
            sc = write_plan(plan, out, name=args.name, description=f"imported from {args.plan}", template=args.template)
        except MarkeroptError as e:
            if e.path != str(out):
                raise
            # the scenario that fails is the drawing's, never written: name the drawing, its size and units
            import numpy as np

            w, h = np.ptp(np.asarray(plan.boundary.points, dtype=float), axis=0)
            units = f" read with --units {args.units}" if getattr(args, "units", None) else ""
            raise type(e)(f"{e.problem} (the plan as imported{units}, its outline {w:.4g} × {h:.4g} m; "
                          f"{out} was not written)", path=args.plan, key=e.key) from None
    summary = {
        "scenario": str(out), "name": sc.name, "walls": len(site_of(sc).walls), "boundary_edges": len(sc.boundary.points),
        "obstacles": len(sc.obstacles), "thin_walls": len(sc.thin_walls), "unmountable_walls": int((~site_of(sc).walls.mountable).sum()),
        "poses": len(site_of(sc).poses), "slots": len(site_of(sc).slots), "notes": list(plan.notes),
    }
    emit_json(args.json, summary)
    if args.json != "-":
        print(f"{out}: {len(sc.boundary.points)} boundary edges, {len(sc.obstacles)} obstacles, {len(sc.thin_walls)} thin walls, "
              f"{summary['unmountable_walls']} unmountable walls; {len(site_of(sc).poses)} poses, {len(site_of(sc).slots)} slots")
        if not args.quiet:
            for n in plan.notes:
                print(f"  note: {n}", file=sys.stderr)
    return EXIT_OK


def register(sub) -> None:
    s = sub.add_parser(
        "import", help="make a scenario from a DXF drawing or a ROS map",
        description="Import a floor plan: a DXF drawing (lines, polylines, arcs, circles, splines, blocks; units from "
                    "$INSUNITS) or a ROS map_server map.yaml with its PGM/PNG image. DXF: the rooms of the largest "
                    "connected drawing become one floor (or --room), wall material (two-line walls, columns) and shapes "
                    "inside obstacles, other lines thin walls, window, door and glass layers (by name) close rooms but "
                    "take no marker, and the notes say which entity became the outline and "
                    "why; maps: free space is traced into a boundary and obstacles.",
        epilog="examples:\n  markeropt import plan.dxf -o scenario.toml --layers WALLS --unmountable-layers WINDOWS\n"
               "  markeropt import map.yaml -o scenario.toml --tolerance 0.05 --template models/room1.toml",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("plan", help="plan.dxf or map.yaml")
    s.add_argument("-o", "--output", required=True, metavar="SCENARIO", help="scenario file to write (.toml or .json)")
    s.add_argument("--name", help="scenario name (default: the output file's stem)")
    s.add_argument("--template", metavar="SCENARIO", help="copy camera, markers, los and poses settings from this scenario")
    s.add_argument("--layers", metavar="A,B", help="DXF: read only these layers (default: the layers named as walls, "
                   "else all but furniture, hatch, dimension and text layers)")
    s.add_argument("--unmountable-layers", metavar="A,B", help="DXF: layers that close rooms and block sight but take no marker "
                   "(default without --layers: those whose names say window, door or glass — A-GLAZ, A-DOOR, A-WIND, "
                   "windows, doors_marker, Fenster, Tür, Glas …; a door layer's arcs are read as the door shut across "
                   "its opening; '' for none)")
    s.add_argument("--route", choices=("auto", "vector", "raster"), default=None,
                   help="DXF: read the lines as a plane arrangement (vector), drawn into 5 cm cells and read as a map "
                        "(raster), or the vector route and the raster one when it finds no room (auto, the default)")
    s.add_argument("--units", choices=sorted(UNITS, key=UNITS.get), metavar="UNIT",
                   help=f"DXF: drawing unit ({', '.join(sorted(UNITS, key=UNITS.get))}), overrides $INSUNITS")
    s.add_argument("--snap", type=float, metavar="M", help="DXF: ends closer than M metres join (default 0.001)")
    s.add_argument("--gap-m", metavar="M", help="DXF: a loose line end stopping less than M metres short of "
                   "another line is joined to it (default 0.01; 0: off)")
    s.add_argument("--tolerance", type=float, metavar="M",
                   help="map: Douglas-Peucker tolerance in metres (default: one cell); DXF: arc flattening tolerance (default 0.01)")
    s.add_argument("--min-obstacle", type=float, metavar="M2", help="map: holes smaller than this many m² are free (default: 4 cells)")
    s.add_argument("--seed", type=float, nargs=2, metavar=("X", "Y"), help="map: import the free region containing this point")
    s.add_argument("--room", metavar="all|K|X,Y",
                   help="DXF: the room to import: 'all' rooms as one floor (default), the K-th by area, or the one holding X,Y")
    s.add_argument("--mount-unknown", action="store_true",
                   help="map: markers also on edges along unknown cells (default: only along occupied cells)")
    s.add_argument("--json", metavar="FILE", help="write a summary as JSON ('-' for stdout)")
    s.set_defaults(func=cmd_import)
