"""``markeropt evaluate``: coverage of a saved layout, by zone and views, optionally on fresh random poses."""
from __future__ import annotations

import sys

from markeropt.cli import signals
from markeropt.cli.common import EXIT_OK, check_seed, out_path, write_json
from markeropt.errors import MarkeroptError
from markeropt.site.site import site_of

__all__ = ["register", "cmd_evaluate"]


def cmd_evaluate(args) -> int:
    from markeropt.coverage.evaluate import evaluate_coverage
    from markeropt.io.layout_file import layout_problems, read_layout_file
    from markeropt.cli.progress import heartbeat
    from markeropt.site.markers import resolve_markers, resolve_types
    from markeropt.io.scenario_file import load_scenario

    json_path = out_path(args.json, "--json", stdout=True)
    check_seed(args.seed)
    sc = load_scenario(args.scenario)
    markers, doc = read_layout_file(args.layout)
    resolve_markers(sc, markers, where=args.layout)  # errors name the layout file
    resolve_types(sc, markers, where=args.layout)
    for problem in layout_problems(sc, markers, doc, where=args.layout):
        print(f"markeropt: warning: {args.layout}: {problem}", file=sys.stderr)
    if args.min_views < 1:
        raise MarkeroptError(f"must be a whole number ≥ 1, not {args.min_views}", key="--min-views")
    if args.fine is not None and args.fine < 1:
        raise MarkeroptError(f"must be a number of poses ≥ 1, not {args.fine}", key="--fine")
    if not 0 < args.confidence < 1:
        raise MarkeroptError(f"must be in (0, 1), not {args.confidence}", key="--confidence")
    ev = evaluate_coverage(sc, markers, min_views=args.min_views, detail=True)
    out = {"coverage": ev.coverage, "covered_weight": ev.covered_weight, "total_weight": ev.total_weight}
    if args.min_views != 1 or sc.zones:
        from markeropt.coverage.zones import zone_report

        w = site_of(sc).poses.weight
        out.update(min_views=args.min_views, zones=zone_report(sc, ev.views),
                   coverage_by_views={k: float(w[ev.views >= k].sum()) / ev.total_weight for k in range(1, max(3, args.min_views) + 1)})
    fine = None
    if args.fine is not None:
        from markeropt.coverage.fine import fine_coverage

        try:
            with heartbeat(args, f"evaluating on {args.fine} random poses"):
                fine = fine_coverage(sc, markers, args.fine, seed=args.seed, min_views=args.min_views, confidence=args.confidence)
            out["fine"] = fine.to_dict()
        except KeyboardInterrupt:  # keep the grid's coverage, which is done
            out["fine"] = None
    sampled = None
    if args.sampled and not signals.received():
        from markeropt.coverage.sampled import evaluate_sampled

        with heartbeat(args, "checking by sampled points along each marker"):
            sampled = evaluate_sampled(sc, markers, min_views=args.min_views)
        out["sampled"] = {"coverage": sampled.coverage, "covered_weight": sampled.covered_weight,
                          "poses_only_sampled": int(((sampled.views >= args.min_views) & (ev.views < args.min_views)).sum()),
                          "poses_only_kernel": int(((ev.views >= args.min_views) & (sampled.views < args.min_views)).sum())}
    interrupted = signals.received() is not None
    if interrupted:
        out["status"] = "interrupted"
    if json_path:
        write_json(json_path, out)
    text = sys.stderr if str(json_path) == "-" else sys.stdout
    views = "" if args.min_views == 1 else f" with ≥ {args.min_views} markers each"
    print(f"{sc.name}: {len(markers)} markers cover {100 * ev.coverage:.3f} %{views} ({ev.covered_weight:g} of {ev.total_weight:g})",
          file=text)
    for z in out.get("zones", []):
        print(f"  must-cover {z['zone']} ({z['name']}): {100 * z['coverage']:.3f} % sees ≥ {z['min_views']}, "
              f"required {100 * z['min_coverage']:g} %: {'met' if z['satisfied'] else 'NOT met'}", file=text)
    if fine is not None:
        print(f"  on {fine.n} random poses (seed {fine.seed}): {100 * fine.coverage:.3f} %, {100 * fine.confidence:g} % CI "
              f"[{100 * fine.low:.3f}, {100 * fine.high:.3f}] %; grid − fine = {100 * (ev.coverage - fine.coverage):+.3f} points",
              file=text)
    if sampled is not None:
        sm = out["sampled"]
        print(f"  checked apart from the kernel (41 points along each marker, the point rules): {100 * sampled.coverage:.3f} %"
              f" ({sm['poses_only_kernel']} poses counted only by the kernel, {sm['poses_only_sampled']} only by the samples)",
              file=text)
    if interrupted:
        print(f"markeropt: {signals.name()} during --fine: the grid's coverage is written, the fine one is not", file=sys.stderr)
        return signals.exit_code()
    return EXIT_OK


def register(subparsers) -> None:
    s = subparsers.add_parser("evaluate", help="coverage of a saved layout", description="Coverage of the markers in a layout JSON file.",
                              epilog="example: markeropt evaluate models/room1.toml layout.json --fine 100000 --json out.json")
    s.add_argument("scenario")
    s.add_argument("layout")
    s.add_argument("--json", metavar="FILE", help='write {"coverage", "covered_weight", "total_weight"[, "fine", "sampled"]} (\'-\' for stdout)')
    s.add_argument("--min-views", type=int, default=1, metavar="Q", help="count the poses that see at least Q markers (default 1)")
    s.add_argument("--fine", type=int, default=None, metavar="N",
                   help="also evaluate on N fresh random poses and report that coverage with a confidence interval")
    s.add_argument("--sampled", action="store_true",
                   help="also check the coverage by an evaluation written apart from the kernel: 41 points along each "
                        "marker, each by the literal point rules (docs/marker_model.md)")
    s.add_argument("--seed", type=int, default=0, help="seed of the --fine sample (default 0)")
    s.add_argument("--confidence", type=float, default=0.95, help="level of the --fine interval (default 0.95)")
    s.set_defaults(func=cmd_evaluate)
