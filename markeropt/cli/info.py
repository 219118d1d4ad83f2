"""``markeropt info``: summarise a scenario (walls, faces, poses, slots, camera, zones), optionally its plan."""
from __future__ import annotations

from markeropt.cli.common import EXIT_OK, out_path, write_json
from markeropt.site.site import site_of

__all__ = ["register", "cmd_info"]


def _summary(sc) -> dict:
    """The ``--json`` summary of scenario ``sc``."""
    w, f, p, s = site_of(sc).walls, site_of(sc).faces, site_of(sc).poses, site_of(sc).slots
    info = {
        "name": sc.name,
        "description": sc.description,
        "walls": len(w),
        "mountable_walls": int(w.mountable.sum()),
        "faces": len(f),
        "poses": len(p),
        "positions": len(p.positions),
        "total_weight": p.total_weight,
        "slots": len(s),
        "camera": {"fov_deg": sc.camera.fov_deg, "range_m": sc.camera.range_m, "range_model": sc.camera.range_model},
    }
    if sc.marker_types:  # only then: the summary of a scenario without types stays as it was
        info["marker_types"] = [{"name": t.name, "range_m": "inf" if t.range_m == float("inf") else t.range_m, "cost": t.cost}
                                for t in sc.marker_types]
    if sc.zones:
        info["zones"] = [{"name": z.name, "kind": z.kind} | ({"min_coverage": z.min_coverage, "min_views": z.min_views}
                                                            if z.kind == "must_cover" else {}) for z in sc.zones]
    return info


def cmd_info(args) -> int:
    from markeropt.io.scenario_file import load_scenario

    plot = out_path(args.plot, "--plot", plot=True)
    json_path = out_path(args.json, "--json", stdout=True)
    sc = load_scenario(args.scenario)
    w, f, p, s = site_of(sc).walls, site_of(sc).faces, site_of(sc).poses, site_of(sc).slots
    info = _summary(sc)
    if json_path:
        write_json(json_path, info)
        if str(json_path) == "-":
            return EXIT_OK
    print(f"{sc.name}: {sc.description}".rstrip(": "))
    print(f"  walls {len(w)} ({int(w.mountable.sum())} mountable), faces {len(f)}, slots {len(s)}")
    print(f"  poses {len(p)} at {len(p.positions)} positions, total weight {p.total_weight:g}")
    print(f"  camera: FOV {sc.camera.fov_deg:g}°, range {sc.camera.range_m:g} m ({sc.camera.range_model})")
    if sc.marker_types:
        print("  marker types: " + ", ".join(f"{t.name} (range {t.range_m:g} m, cost {t.cost:g})" for t in sc.marker_types))
    for i, z in enumerate(sc.zones):
        need = f": ≥ {100 * z.min_coverage:g} % of its pose weight sees ≥ {z.min_views}" if z.kind == "must_cover" else ""
        print(f"  zone[{i}] {z.name}: {z.kind.replace('_', '-')}{need}")
    if args.walls:
        for j in range(len(w)):
            faces = [f.side[i] for i in range(len(f)) if f.wall[i] == j]
            n = int(sum((s.wall == j)))
            print(f"  wall {j:3d} {w.label[j]:<22} length {w.length[j]:6.2f} m  faces {','.join(faces) or '-':<10} slots {n}")
    if plot:
        from markeropt.reports.plotting import plot_plan, save_figure

        save_figure(plot_plan(sc, walls=args.walls), plot)
        print(f"  plan written to {plot}")
    return EXIT_OK


def register(subparsers) -> None:
    s = subparsers.add_parser("info", help="summarise a scenario", description="Walls, faces, poses and slots of a scenario.",
                              epilog="example: markeropt info models/room1.toml --plot plan.png")
    s.add_argument("scenario")
    s.add_argument("--walls", action="store_true", help="list every wall (and, with --plot, number the walls on the plan)")
    s.add_argument("--plot", metavar="PNG", help="draw the plan with poses and slots")
    s.add_argument("--json", metavar="FILE", help="write the summary as JSON ('-' for stdout)")
    s.set_defaults(func=cmd_info)
