"""``markeropt solve``: place M markers (or the fewest for a target, or typed markers within a budget) and print the layout."""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from markeropt.cli import signals
from markeropt.cli.common import (EXIT_ERROR, EXIT_OK, add_dask_option, add_time_limit_option, add_workers_option, check_seed,
                                  check_workers, out_path, time_limit_of, write_json)
from markeropt.errors import MarkeroptError
from markeropt.placement.options import METHOD_NAMES, MILP_SOLVERS
from markeropt.site.site import site_of

__all__ = ["register", "cmd_solve", "progress_printer"]


def progress_printer(args, hb=None):
    """A progress callback that prints incumbent, bound and gap to stderr (rich when available): the
    first report of each phase, then one line at most every few seconds on a terminal, every 30 s
    off one (``MARKEROPT_PROGRESS_S``); ``hb``, a :class:`~markeropt.cli.progress.Heartbeat`, hears
    of each report."""
    if args.quiet:
        return None
    from markeropt.cli.progress import progress_interval

    every = progress_interval()
    shown = {"phase": object(), "at": -math.inf}
    try:
        from rich.console import Console

        console = Console(stderr=True, highlight=False)
        emit = console.print
    except ImportError:  # pragma: no cover - rich is a dependency
        def emit(s, soft_wrap=True):
            print(s, file=sys.stderr)

    def progress(d):
        if hb is not None:
            hb.touch()
            hb.say(f"solving ({args.method}): incumbent {100 * d['incumbent'] / args._total_weight:.3f} %, "
                   f"nodes {d['nodes']}" if getattr(args, "target", None) is None else f"solving ({args.method})")
        now = time.perf_counter()
        if d.get("phase") == shown["phase"] and now - shown["at"] < every:
            return  # the heartbeat speaks if nothing else does
        shown.update(phase=d.get("phase"), at=now)
        tw = args._total_weight
        if getattr(args, "target", None) is not None:  # fewest markers: incumbent and bound are counts
            lower = math.ceil(d["bound"] - 1e-6) if math.isfinite(d["bound"]) else "—"
            emit(f"  {d['time']:7.1f} s  markers {d['incumbent']:g}  proven ≥ {lower}  nodes {d['nodes']}")
            return
        phase = f"{d['phase']:<10} " if d.get("phase") else ""  # what the bound is over: the slots, then continuous
        emit(
            f"  {d['time']:6.1f} s  {phase}incumbent {100 * d['incumbent'] / tw:7.3f} %  bound {100 * min(d['bound'] / tw, 1):7.3f} %"
            f"  gap {100 * d['gap']:6.3f} %  nodes {d['nodes']}", soft_wrap=True
        )

    return progress


def _check_args(args, value_path) -> None:
    """Refuse contradictory or out-of-range options before the scenario is loaded."""
    check_workers(args, "the visibility and a floor's parts")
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
    if args.M is not None and args.M < 1:
        raise MarkeroptError(f"must be a number of markers ≥ 1, not {args.M}", key="-M")
    if args.M is not None and args.budget is None and args.min_views > args.M:
        raise MarkeroptError(f"no pose can see {args.min_views} of {args.M} markers: --min-views must be ≤ -M", key="--min-views")
    check_seed(args.seed)
    if args.threads is not None and args.threads < 1:
        raise MarkeroptError(f"must be a whole number ≥ 1, not {args.threads}", key="--threads")
    if args.objective != "coverage" and args.min_views < 2:
        raise MarkeroptError(f"{args.objective} combines coverage with coverage by ≥ Q markers: give --min-views Q ≥ 2",
                             key="--objective")
    if args.budget is not None and (args.min_views != 1 or args.objective != "coverage"):
        raise MarkeroptError("a budget maximises plain coverage: not combined with --min-views or --objective", key="--budget")
    if value_path and args.budget is not None:  # before the solve, not after it
        raise MarkeroptError("the LP slot values are for a fixed M, not a budget", key="--plot-value")
    if not args.redundancy_weight > 0:
        raise MarkeroptError(f"must be > 0, not {args.redundancy_weight:g}", key="--redundancy-weight")


def _ask(args) -> str:
    """What is asked, in words: ``M = 10``, ``fewest markers for 80 %`` or ``budget 12``."""
    if args.budget is not None:
        return f"budget {args.budget:g}" + (f", at most {args.M} markers" if args.M else "")
    return f"M = {args.M}" if args.target is None else f"fewest markers for {100 * args.target:g} %"


def _solve(args, sc, hb=None):
    """Run the placement the options ask for (on Dask with ``--dask``)."""
    from markeropt.parallel import dask_executor, process_executor
    from markeropt.placement.solve import solve_placement

    extra = {"solver": args.solver} if args.method == "milp" and args.solver is not None else {}
    if args.decompose != "auto":  # the milp path of -M says if it takes it
        extra["decompose"] = args.decompose == "on"
    if args.objective == "weighted":
        extra["redundancy_weight"] = args.redundancy_weight
    # the visibility's blocks and a floor's independent parts as tasks, on Dask or on --workers processes
    with dask_executor(args.dask) as on_dask, process_executor(args.workers) as local:
        executor = on_dask or local
        return solve_placement(
            sc, args.M, budget=args.budget, method=args.method, time_limit=args._time_limit, threads=args.threads,
            seed=args.seed, progress=progress_printer(args, hb) if args.method == "milp" else None, min_views=args.min_views,
            objective=args.objective, target_coverage=args.target, executor=executor, **extra,
        )


def _plot_slot_values(sc, res, value_path) -> None:
    """Draw each slot's LP value (from the relaxation's duals) with the layout."""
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


def _print_parts(res, first: int = 8) -> None:
    """A floor solved part by part: one line per part (the heaviest ``first``), then what the rest adds up to."""
    dec = res.info.get("decomposition") or {}
    rows = dec.get("parts") or []
    if not rows:
        return
    if dec.get("double_counted"):  # a part split by the poses seen from both sides (open doorways)
        kind = (f"parts (closed walls and doors between most; the poses seen across a cut, "
                f"{100 * dec['double_counted']:.2f} % of the weight, counted in each: the split-pose bound)")
    else:
        kind = "independent parts (closed walls and doors between them)"
    print(f"  {len(rows)} {kind}, {dec.get('rounds', 0)} rounds, {dec.get('part_solves', 0)} part solves; over the slots:")
    print(f"    {'part':>4} {'walls':>5} {'slots':>5} {'weight %':>8} {'markers':>7} {'coverage %':>10} {'bound %':>8}")
    for i, r in enumerate(rows[:first]):
        print(f"    {i:4d} {len(r['walls']):5d} {r['slots']:5d} {100 * r['weight']:8.3f} {r['markers']:7d} "
              f"{100 * r['coverage']:10.3f} {100 * r['bound']:8.3f}")
    rest = rows[first:]
    if rest:
        print(f"    … {len(rest)} more parts: weight {100 * sum(r['weight'] for r in rest):.3f} %, "
              f"{sum(r['markers'] for r in rest)} markers, coverage {100 * sum(r['coverage'] for r in rest):.3f} %")


def _print_result(args, res) -> None:
    """The result, its coverage by views, spending and one line per marker, on stdout."""
    print(res)
    _print_parts(res)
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


def cmd_solve(args) -> int:
    from markeropt.io.scenario_file import load_scenario

    from markeropt.cli.progress import heartbeat

    json_path = out_path(args.json, "--json", stdout=True)
    plot_path = out_path(args.plot, "--plot", plot=True)
    value_path = out_path(args.plot_value, "--plot-value", plot=True)
    _check_args(args, value_path)
    args._time_limit = time_limit_of(args)
    sc = load_scenario(args.scenario)
    args._total_weight = site_of(sc).poses.total_weight * (1 + args.redundancy_weight if args.objective == "weighted" else 1)
    ask = _ask(args)
    if not args.quiet:
        print(f"markeropt: {args.method} on {sc.name}: {len(site_of(sc).poses)} poses, {len(site_of(sc).slots)} slots, {ask}", file=sys.stderr)
    try:
        with heartbeat(args, f"solving {ask} ({args.method})") as hb:
            res = _solve(args, sc, hb)
    except KeyboardInterrupt:  # before the solver had a layout (its start, or a method without one): nothing to keep
        print(f"markeropt: {signals.name()} before a layout was found: nothing written", file=sys.stderr)
        return signals.exit_code()
    interrupted = res.status == "interrupted" or signals.received() is not None
    if json_path:
        write_json(json_path, res.to_json())
    with signals.holding():
        if plot_path:
            from markeropt.reports.plotting import plot_layout, save_figure

            what = ask if args.target is None else f"M = {res.M}"
            title = f"{sc.name}, {what} ({res.method}, {res.status})"
            parts = (res.info.get("decomposition") or {}).get("parts")
            if parts:  # a floor solved part by part: its parts on the plan and their table beside it
                from markeropt.reports.figures import figure_floor

                save_figure(figure_floor(sc, res.markers, parts, title=title), plot_path)
            else:
                save_figure(plot_layout(sc, res.markers, title=title), plot_path)
    if value_path and not interrupted:
        with heartbeat(args, "LP value of every slot (cvxpy)"):
            _plot_slot_values(sc, res, value_path)
    if str(json_path) == "-":  # the JSON is the result on stdout: the text goes to stderr
        from contextlib import redirect_stdout

        with redirect_stdout(sys.stderr):
            _print_result(args, res)
    else:
        _print_result(args, res)
    if interrupted:
        return signals.exit_code()
    if res.status == "infeasible":
        print(f"markeropt: infeasible: {res.message}", file=sys.stderr)
        return EXIT_ERROR
    return EXIT_OK


def register(subparsers) -> None:
    s = subparsers.add_parser("solve", help="place M markers", description="Place M markers; MILP results carry the exact solver's proven bound (by default SCIP's tree with our Benders cuts).",
                              epilog="example: markeropt solve models/room1.toml -M 10 --time-limit 60 --json layout.json --plot layout.png\n"
                                     "(default time limit 300 s: the best layout so far and its bound; --time-limit none for no limit)")
    s.add_argument("scenario")
    s.add_argument("-M", "--M", dest="M", type=int, default=None,
                   help="number of markers (or --target; with --budget: an optional cap); -M and --M alike")
    s.add_argument("--min-views", type=int, default=1, metavar="Q", help="maximise the weight of poses seeing at least Q markers (default 1)")
    s.add_argument("--objective", default="coverage", choices=("coverage", "weighted", "lexicographic"),
                   help="with --min-views Q ≥ 2: coverage≥Q alone (default), coverage + λ·coverage≥Q (weighted), "
                        "or optimal coverage first, then coverage≥Q (lexicographic)")
    s.add_argument("--redundancy-weight", type=float, default=1.0, metavar="λ", help="λ of --objective weighted (default 1)")
    s.add_argument("--target", type=float, default=None, metavar="SHARE",
                   help="instead of -M: the fewest markers whose coverage (≥ Q views) reaches SHARE, e.g. 0.8 (certified)")
    s.add_argument("--budget", type=float, default=None, metavar="B",
                   help="choose marker types ([[marker_type]]) and positions with total cost ≤ B instead of a fixed M")
    s.add_argument("--method", default="milp", choices=METHOD_NAMES, help="milp (exact, default), greedy, sa")
    add_time_limit_option(s)
    s.add_argument("--threads", type=int, default=None, help="solver threads: the LP solver's in SCIP and our branch-and-cut (their tree search is sequential), HiGHS MIP's own")
    s.add_argument("--solver", default=None, choices=MILP_SOLVERS,
                   help="exact solver of the milp method: our Benders cuts in SCIP's tree (scip, the default for -M and --budget), "
                        "our branch-and-Benders-cut on HiGHS LPs (branch-and-cut, the default for the other objectives), "
                        "or HiGHS's MIP (highs)")
    s.add_argument("--seed", type=int, default=None, help="seed of randomised methods")
    s.add_argument("--json", metavar="FILE", help="write the layout (docs/reference/layout_file.md format; '-' for stdout)")
    s.add_argument("--plot", metavar="PNG", help="draw the layout with a coverage heatmap")
    s.add_argument("--plot-value", metavar="PNG", help="draw each slot's marginal value from the LP relaxation's duals (cvxpy)")
    s.add_argument("--decompose", choices=("auto", "on", "off"), default="auto",
                   help="a floor whose rooms a camera cannot see across: auto (default) tries the whole model for "
                        "a short while, then solves part by part, M shared exactly; on: part by part at once; off: whole")
    add_workers_option(s, "run the visibility's blocks and a floor's independent parts (milp)")
    add_dask_option(s)
    s.set_defaults(func=cmd_solve)
