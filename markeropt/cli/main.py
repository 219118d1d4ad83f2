"""The ``markeropt`` command line: ``info``, ``solve``, ``curve``, ``evaluate``.

``main(argv) -> int`` is callable from tests. Results go to stdout, progress and messages to stderr;
a bad input prints one line ``markeropt: error: FILE: KEY: problem`` and exits with status 2.
Output files are written atomically (temporary file, then rename).
"""
from __future__ import annotations

import argparse
import importlib
import json
import logging
import math
import sys
from pathlib import Path

import numpy as np

from markeropt.errors import MarkeroptError
from markeropt.site.site import site_of

log = logging.getLogger("markeropt")

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_NOT_OPTIMAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def _out_path(p: str | None, flag: str) -> Path | None:
    """Check an output path before any work is done: its folder must exist."""
    if p is None:
        return None
    path = Path(p)
    if not path.parent.exists() and str(path.parent) != "":
        raise MarkeroptError(f"folder {str(path.parent)!r} does not exist", key=flag)
    return path


def _progress_printer(args):
    """A progress callback that prints incumbent, bound and gap to stderr (rich when available)."""
    if args.quiet:
        return None
    try:
        from rich.console import Console

        console = Console(stderr=True, highlight=False)
        emit = console.print
    except ImportError:  # pragma: no cover - rich is a dependency
        def emit(s):
            print(s, file=sys.stderr)

    def progress(d):
        tw = args._total_weight
        if getattr(args, "target", None) is not None:  # fewest markers: incumbent and bound are counts
            lower = math.ceil(d["bound"] - 1e-6) if math.isfinite(d["bound"]) else "—"
            emit(f"  {d['time']:7.1f} s  markers {d['incumbent']:g}  proven ≥ {lower}  nodes {d['nodes']}")
            return
        emit(
            f"  {d['time']:7.1f} s  incumbent {100 * d['incumbent'] / tw:7.3f} %  bound {100 * min(d['bound'] / tw, 1):7.3f} %"
            f"  gap {100 * d['gap']:7.3f} %  nodes {d['nodes']}"
        )

    return progress


def _write_json(path: Path, data) -> None:
    from markeropt.io.atomic import write_atomic

    write_atomic(path, (data if isinstance(data, str) else json.dumps(data, indent=2)) + "\n")


# ------------------------------------------------------------------------------------------ info
def cmd_info(args) -> int:
    from markeropt.io.scenario_file import load_scenario

    plot = _out_path(args.plot, "--plot")
    sc = load_scenario(args.scenario)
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
    if args.json:
        _write_json(_out_path(args.json, "--json"), info)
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

        save_figure(plot_plan(sc), plot)
        print(f"  plan written to {plot}")
    return EXIT_OK


# ----------------------------------------------------------------------------------------- solve
def cmd_solve(args) -> int:
    from markeropt.placement.solve import solve_placement
    from markeropt.io.scenario_file import load_scenario

    json_path = _out_path(args.json, "--json")
    plot_path = _out_path(args.plot, "--plot")
    value_path = _out_path(args.plot_value, "--plot-value")
    if args.budget is not None and args.target is not None:
        raise MarkeroptError("a budget maximises coverage; --target asks for the fewest markers: give one", key="--budget")
    if args.M is None and args.target is None and args.budget is None:
        raise MarkeroptError("give either -M N (maximise coverage), --target SHARE (fewest markers) or --budget B (marker types)", key="-M")
    if args.M is not None and args.target is not None:
        raise MarkeroptError("give either -M N (maximise coverage) or --target SHARE (fewest markers)", key="-M")
    if args.target is not None and not 0 < args.target <= 1:
        raise MarkeroptError(f"must be a share of the pose weight in (0, 1], not {args.target:g}", key="--target")
    if args.min_views < 1:
        raise MarkeroptError(f"must be a whole number ≥ 1, not {args.min_views}", key="--min-views")
    if args.objective != "coverage" and args.min_views < 2:
        raise MarkeroptError(f"{args.objective} combines coverage with coverage by ≥ Q markers: give --min-views Q ≥ 2",
                             key="--objective")
    if args.budget is not None and (args.min_views != 1 or args.objective != "coverage"):
        raise MarkeroptError("a budget maximises plain coverage: not combined with --min-views or --objective", key="--budget")
    if value_path and args.budget is not None:  # before the solve, not after it
        raise MarkeroptError("the LP slot values are for a fixed M, not a budget", key="--plot-value")
    if not args.redundancy_weight > 0:
        raise MarkeroptError(f"must be > 0, not {args.redundancy_weight:g}", key="--redundancy-weight")
    sc = load_scenario(args.scenario)
    args._total_weight = site_of(sc).poses.total_weight * (1 + args.redundancy_weight if args.objective == "weighted" else 1)
    if args.budget is not None:
        ask = f"budget {args.budget:g}" + (f", at most {args.M} markers" if args.M else "")
    else:
        ask = f"M = {args.M}" if args.target is None else f"fewest markers for {100 * args.target:g} %"
    if not args.quiet:
        print(f"markeropt: {args.method} on {sc.name}: {len(site_of(sc).poses)} poses, {len(site_of(sc).slots)} slots, {ask}", file=sys.stderr)
    extra = {"solver": args.solver} if args.method == "milp" else {}
    if args.objective == "weighted":
        extra["redundancy_weight"] = args.redundancy_weight
    from markeropt.parallel import dask_executor

    with dask_executor(args.dask) as executor:
        res = solve_placement(
            sc, args.M, budget=args.budget, method=args.method, time_limit=args.time_limit, threads=args.threads,
            seed=args.seed, progress=_progress_printer(args) if args.method == "milp" else None, min_views=args.min_views,
            objective=args.objective, target_coverage=args.target, executor=executor, **extra,
        )
    if json_path:
        _write_json(json_path, res.to_json())
    if plot_path:
        from markeropt.reports.plotting import plot_layout, save_figure

        what = ask if args.target is None else f"M = {res.M}"
        save_figure(plot_layout(sc, res.markers, title=f"{sc.name}, {what} ({res.method}, {res.status})"), plot_path)
    if value_path:
        from markeropt.candidates.candidates import slot_candidates
        from markeropt.formulations.cover import reduce_cover
        from markeropt.formulations.cover_cvxpy import slot_values
        from markeropt.reports.plotting import plot_slot_values, save_figure

        model = reduce_cover(slot_candidates(sc))
        v = slot_values(model, max(1, res.M))
        per_slot = np.full(len(site_of(sc).slots), np.nan)
        per_slot[model.columns] = v.value
        save_figure(plot_slot_values(sc, per_slot, res.markers, title=f"{sc.name}, M = {res.M}: LP value of each slot "
                                     f"(LP bound {100 * v.lp_bound / model.total_weight:.2f} %)"), value_path)
    print(res)
    if res.objective != "coverage":
        cov = ", ".join(f"≥{k}: {100 * v:.3f} %" for k, v in res.info.get("coverage_by_views", {}).items())
        if cov:
            print(f"  coverage by views {cov}")
        if "minimal" in res.info:
            print(f"  {res.info['minimal']}")
    if res.status not in ("optimal", "heuristic"):
        print(f"  note: {res.message}")
    if args.budget is not None:
        print(f"  spent {res.info['cost']:g} of the budget {args.budget:g}: " + ", ".join(f"{k} × {v}" for k, v in res.info["types"].items()))
    for i, m in enumerate(res.markers):
        kind = f"  {m.type}" if m.type is not None else ""
        print(f"  marker {i:2d}: wall {m.wall:3d} {m.face:<5} offset {m.offset_m:6.3f} m  at ({m.x:.3f}, {m.y:.3f})  facing ({m.nx:+.2f}, {m.ny:+.2f}){kind}")
    if res.status == "interrupted":
        return EXIT_INTERRUPTED
    if res.status == "infeasible":
        print(f"markeropt: infeasible: {res.message}", file=sys.stderr)
        return EXIT_ERROR
    return EXIT_OK


# ----------------------------------------------------------------------------------------- curve
def _parse_range(text: str) -> list[int]:
    try:
        if ":" in text:
            a, b = text.split(":")
            out = list(range(int(a), int(b) + 1))
        else:
            out = [int(v) for v in text.split(",")]
    except ValueError:
        raise MarkeroptError(f"must be A:B or a comma list of whole numbers, not {text!r}", key="--M") from None
    if not out or min(out) < 1:
        raise MarkeroptError(f"must name numbers of markers ≥ 1, not {text!r}", key="--M")
    return out


def cmd_curve(args) -> int:
    from markeropt.placement.curve import coverage_curve
    from markeropt.parallel import dask_executor
    from markeropt.io.scenario_file import load_scenario

    Ms = _parse_range(args.M)
    json_path = _out_path(args.json, "--json")
    plot_path = _out_path(args.plot, "--plot")
    sc = load_scenario(args.scenario)
    rows = []
    print(f"{'M':>3} {'coverage %':>11} {'bound %':>9} {'gap %':>8} {'status':<11} {'time s':>7}")

    def row(r):
        rows.append(r.to_dict())
        b = "" if r.bound is None else f"{100 * r.bound:9.3f}"
        g = "" if r.gap is None else f"{100 * r.gap:8.4f}"
        print(f"{r.M:3d} {100 * r.coverage:11.3f} {b:>9} {g:>8} {r.status:<11} {r.runtime_s:7.2f}", flush=True)

    with dask_executor(args.dask) as executor:  # one task per M on Dask
        coverage_curve(sc, Ms, method=args.method, executor=executor, on_result=row,
                       time_limit=args.time_limit, threads=args.threads, seed=args.seed)
    if json_path:
        _write_json(json_path, {"scenario": sc.name, "method": args.method, "results": rows})
    if plot_path:
        from markeropt.reports.plotting import _mpl, save_figure

        plt = _mpl()
        fig, ax = plt.subplots(figsize=(7, 4.5))
        ok = [r for r in rows if r["status"] != "infeasible"]  # no layout meets the must-cover zones: no point
        ax.plot([r["M"] for r in ok], [100 * r["coverage"] for r in ok], "o-", label=f"{args.method} layout")
        if ok and all(r["bound"] is not None for r in ok):
            ax.plot([r["M"] for r in ok], [100 * r["bound"] for r in ok], "v--", ms=4, label="proven bound")
        ax.set_xlabel("number of markers M")
        ax.set_ylabel("coverage of poses [%]")
        ax.set_title(f"{sc.name}: coverage vs number of markers")
        ax.grid(alpha=0.3)
        ax.legend()
        save_figure(fig, plot_path)
    return EXIT_OK


# -------------------------------------------------------------------------------------- evaluate
def cmd_evaluate(args) -> int:
    from markeropt.coverage.evaluate import evaluate_coverage
    from markeropt.site.markers import read_layout, resolve_markers, resolve_types
    from markeropt.io.scenario_file import load_scenario

    json_path = _out_path(args.json, "--json")
    sc = load_scenario(args.scenario)
    markers = read_layout(args.layout)
    resolve_markers(sc, markers, where=args.layout)  # errors name the layout file
    resolve_types(sc, markers, where=args.layout)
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

        fine = fine_coverage(sc, markers, args.fine, seed=args.seed, min_views=args.min_views, confidence=args.confidence)
        out["fine"] = fine.to_dict()
    if json_path:
        _write_json(json_path, out)
    views = "" if args.min_views == 1 else f" with ≥ {args.min_views} markers each"
    print(f"{sc.name}: {len(markers)} markers cover {100 * ev.coverage:.3f} %{views} ({ev.covered_weight:g} of {ev.total_weight:g})")
    for z in out.get("zones", []):
        print(f"  must-cover {z['zone']} ({z['name']}): {100 * z['coverage']:.3f} % sees ≥ {z['min_views']}, "
              f"required {100 * z['min_coverage']:g} %: {'met' if z['satisfied'] else 'NOT met'}")
    if fine is not None:
        print(f"  on {fine.n} random poses (seed {fine.seed}): {100 * fine.coverage:.3f} %, {100 * fine.confidence:g} % CI "
              f"[{100 * fine.low:.3f}, {100 * fine.high:.3f}] %; grid − fine = {100 * (ev.coverage - fine.coverage):+.3f} points")
    return EXIT_OK


def add_dask_option(s) -> None:
    s.add_argument("--dask", metavar="ADDRESS", default=None,
                   help="run the parts that split cleanly on the Dask scheduler at ADDRESS (tcp://host:8786); same results")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="markeropt", description="Certified-optimal placement of visual markers on floor plans.")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("info", help="summarise a scenario", description="Walls, faces, poses and slots of a scenario.",
                       epilog="example: markeropt info models/room1.toml --plot plan.png")
    s.add_argument("scenario")
    s.add_argument("--walls", action="store_true", help="list every wall")
    s.add_argument("--plot", metavar="PNG", help="draw the plan with poses and slots")
    s.add_argument("--json", metavar="FILE", help="write the summary as JSON")
    s.set_defaults(func=cmd_info)

    s = sub.add_parser("solve", help="place M markers", description="Place M markers; MILP results carry HiGHS's proven bound.",
                       epilog="example: markeropt solve models/room1.toml -M 10 --json layout.json --plot layout.png")
    s.add_argument("scenario")
    s.add_argument("-M", type=int, default=None, help="number of markers (or --target; with --budget: an optional cap)")
    s.add_argument("--min-views", type=int, default=1, metavar="Q", help="maximise the weight of poses seeing at least Q markers (default 1)")
    s.add_argument("--objective", default="coverage", choices=("coverage", "weighted", "lexicographic"),
                   help="with --min-views Q ≥ 2: coverage≥Q alone (default), coverage + λ·coverage≥Q (weighted), "
                        "or optimal coverage first, then coverage≥Q (lexicographic)")
    s.add_argument("--redundancy-weight", type=float, default=1.0, metavar="λ", help="λ of --objective weighted (default 1)")
    s.add_argument("--target", type=float, default=None, metavar="SHARE",
                   help="instead of -M: the fewest markers whose coverage (≥ Q views) reaches SHARE, e.g. 0.8 (certified)")
    s.add_argument("--budget", type=float, default=None, metavar="B",
                   help="choose marker types ([[marker_type]]) and positions with total cost ≤ B instead of a fixed M")
    s.add_argument("--method", default="milp", help="milp (exact, default), greedy, sa")
    s.add_argument("--time-limit", type=float, default=None, metavar="S", help="stop after S seconds with the best layout and its bound")
    s.add_argument("--threads", type=int, default=None, help="solver threads (HiGHS MIP)")
    s.add_argument("--solver", default="branch-and-cut", choices=("branch-and-cut", "highs"),
                   help="exact solver of the milp method: our branch-and-Benders-cut on HiGHS LPs (default) or HiGHS's MIP")
    s.add_argument("--seed", type=int, default=None, help="seed of randomised methods")
    s.add_argument("--json", metavar="FILE", help="write the layout (docs/reference/layout_file.md format)")
    s.add_argument("--plot", metavar="PNG", help="draw the layout with a coverage heatmap")
    s.add_argument("--plot-value", metavar="PNG", help="draw each slot's marginal value from the LP relaxation's duals (cvxpy)")
    add_dask_option(s)
    s.set_defaults(func=cmd_solve)

    s = sub.add_parser("curve", help="coverage vs number of markers", description="Solve for every M and tabulate coverage and bound (paper Figs. 8-9).",
                       epilog="example: markeropt curve models/room1.toml --M 1:20 --plot curve.png")
    s.add_argument("scenario")
    s.add_argument("--M", default="1:20", help="A:B or a comma list (default 1:20)")
    s.add_argument("--method", default="milp")
    s.add_argument("--time-limit", type=float, default=None, metavar="S", help="per M")
    s.add_argument("--threads", type=int, default=None)
    s.add_argument("--seed", type=int, default=None)
    s.add_argument("--json", metavar="FILE")
    s.add_argument("--plot", metavar="PNG")
    add_dask_option(s)
    s.set_defaults(func=cmd_curve)

    s = sub.add_parser("evaluate", help="coverage of a saved layout", description="Coverage of the markers in a layout JSON file.",
                       epilog="example: markeropt evaluate models/room1.toml layout.json --fine 100000 --json out.json")
    s.add_argument("scenario")
    s.add_argument("layout")
    s.add_argument("--json", metavar="FILE", help='write {"coverage", "covered_weight", "total_weight"[, "fine"]}')
    s.add_argument("--min-views", type=int, default=1, metavar="Q", help="count the poses that see at least Q markers (default 1)")
    s.add_argument("--fine", type=int, default=None, metavar="N",
                   help="also evaluate on N fresh random poses and report that coverage with a confidence interval")
    s.add_argument("--seed", type=int, default=0, help="seed of the --fine sample (default 0)")
    s.add_argument("--confidence", type=float, default=0.95, help="level of the --fine interval (default 0.95)")
    s.set_defaults(func=cmd_evaluate)

    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return p


#: Modules whose ``register(subparsers)`` adds further subcommands (each sets ``func`` to its handler).
COMMAND_MODULES: tuple[str, ...] = ("markeropt.cli.importer", "markeropt.cli.kit", "markeropt.cli.figure", "markeropt.cli.simulate",
                                      "markeropt.cli.front")


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="markeropt: %(message)s")
    try:
        return args.func(args)
    except MarkeroptError as exc:
        print(f"markeropt: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("markeropt: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
