"""``markeropt kit``: the printable marker kit of a saved layout."""
from __future__ import annotations

import argparse

import sys

from markeropt.cli.common import EXIT_OK, out_folder, out_path
from markeropt.site.site import site_of

__all__ = ["register", "cmd_kit"]


def cmd_kit(args) -> int:
    from markeropt.errors import MarkeroptError
    from markeropt.reports.kit import make_kit
    from markeropt.io.layout_file import layout_problems, read_layout_file
    from markeropt.cli.progress import bar, emit_json, step
    from markeropt.io.scenario_file import load_scenario

    out_folder(args.output, "-o")
    out_path(args.json, "--json", stdout=True)
    if args.size_mm is not None and not args.size_mm > 0:
        raise MarkeroptError(f"must be > 0, not {args.size_mm:g}", key="--size-mm")
    markers, doc = read_layout_file(args.layout)
    with step(args, f"loading {args.scenario} and its visibility"):
        sc = load_scenario(args.scenario)
        problems = layout_problems(sc, markers, doc, where=args.layout)  # before the slow visibility
        if problems and not args.force:
            raise MarkeroptError(f"{problems[0]}" + (f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else "")
                                 + "; --force prints the kit anyway", path=args.layout, key="markers")
        for problem in problems:
            print(f"markeropt: warning: {args.layout}: {problem}", file=sys.stderr)
        site_of(sc).visibility  # noqa: B018 - the plan figure's heatmap needs it; timed here
    with bar(args, "writing marker pages", total=len(markers)) as advance:
        kit = make_kit(
            sc, markers, args.output, dictionary=args.dictionary,
            size_m=sc.markers.size_m if args.size_mm is None else args.size_mm / 1000.0,
            quiet_zone_m=args.quiet_zone_mm / 1000.0, first_id=args.first_id, page=args.page,
            variance=args.variance, where=args.layout, advance=advance,
        )
    emit_json(args.json, kit.to_dict())
    if args.json != "-":
        print(f"{kit.folder}/: {len(kit.markers)} markers ({kit.dictionary}, {1000 * kit.size_m:g} mm, ids "
              f"{kit.markers[0].id}..{kit.markers[-1].id}), coverage {100 * kit.coverage:.3f} %")
        for kind, path in kit.files.items():
            print(f"  {kind:<10} {path}")
    return EXIT_OK


def register(sub) -> None:
    s = sub.add_parser(
        "kit", help="printable markers, installation table and robot maps of a layout",
        description="Write the marker kit of a layout: markers.pdf (one page per marker at true scale, with its id, "
                    "wall, offset and facing), png/ images, installation.csv and .md, plan.png/.svg with the ids, "
                    "fiducial_slam map.txt, apriltag_ros tags.yaml and markers.json. The mounting height is the "
                    "scenario's [markers] height_m.",
        epilog="example:\n  markeropt solve models/room1.toml -M 10 --json layout.json\n"
               "  markeropt kit models/room1.toml layout.json -o kit/ --dictionary 4X4_50 --size-mm 150",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("scenario")
    s.add_argument("layout", help="layout JSON (markeropt solve --json)")
    s.add_argument("-o", "--output", required=True, metavar="FOLDER", help="folder to write (created if missing)")
    s.add_argument("--dictionary", default="4X4_50", help="OpenCV dictionary: 4X4_50, 5X5_100, 6X6_250, APRILTAG_36h11, ... (default 4X4_50)")
    s.add_argument("--size-mm", type=float, default=None,
                   help="printed marker side, black edge to black edge (default: the scenario's [markers] size_m, 0.15 m "
                        "unless it says otherwise — the side the localisation's corner model assumes)")
    s.add_argument("--quiet-zone-mm", type=float, default=20.0, help="white margin around each marker (default 20)")
    s.add_argument("--first-id", type=int, default=0, help="id of the layout's first marker (default 0)")
    s.add_argument("--page", default="a4", choices=["a4", "a3", "letter", "fit"], help="page size (default a4)")
    s.add_argument("--variance", type=float, default=0.0, help="variance written to map.txt (0: surveyed, fixed)")
    s.add_argument("--json", metavar="FILE", help="write a summary of the kit as JSON ('-' for stdout)")
    s.add_argument("--force", action="store_true",
                   help="print the kit even when markers are identical, closer than min_separation_m, or the layout "
                        "names another scenario (warnings instead of an error)")
    s.set_defaults(func=cmd_kit)
