"""``markeropt curve``: solve for every M of a range and tabulate coverage, bound and gap (paper Figs. 8-9)."""
from __future__ import annotations

import sys

from markeropt.cli import signals
from markeropt.cli.common import (EXIT_OK, add_dask_option, add_time_limit_option, add_workers_option, check_seed, check_workers,
                                  out_path, parse_range, time_limit_of, write_json)
from markeropt.placement.options import METHOD_NAMES

__all__ = ["register", "cmd_curve"]


def _plot_curve(args, sc, rows, plot_path) -> None:
    """Draw coverage (and the proven bound) against M."""
    from markeropt.reports.plotting import _mpl, save_figure

    plt = _mpl()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ok = [r for r in rows if r["status"] != "infeasible"]  # no layout meets the must-cover zones: no point
    ax.plot([r["M"] for r in ok], [100 * r["coverage"] for r in ok], "o-", label=f"{args.method} layout")
    if ok and all(r["bound"] is not None for r in ok):
        scopes = {r["bound_scope"] for r in ok}
        over = f" (over {' / '.join(sorted(scopes))} positions)" if all(scopes) else ""
        ax.plot([r["M"] for r in ok], [100 * r["bound"] for r in ok], "v--", ms=4, label=f"proven bound{over}")
    ax.set_xlabel("number of markers M")
    ax.set_ylabel("coverage of poses [%]")
    ax.set_title(f"{sc.name}: coverage vs number of markers")
    ax.grid(alpha=0.3)
    ax.legend()
    save_figure(fig, plot_path)


def cmd_curve(args) -> int:
    from markeropt.placement.curve import coverage_curve
    from markeropt.parallel import dask_executor, process_executor
    from markeropt.io.scenario_file import load_scenario

    from markeropt.cli.progress import heartbeat
    from markeropt.errors import MarkeroptError

    Ms = parse_range(args.M)
    check_seed(args.seed)
    if args.threads is not None and args.threads < 1:
        raise MarkeroptError(f"must be a whole number ≥ 1, not {args.threads}", key="--threads")
    check_workers(args, "the values of M")
    json_path = out_path(args.json, "--json", stdout=True)
    plot_path = out_path(args.plot, "--plot", plot=True)
    time_limit = time_limit_of(args)
    sc = load_scenario(args.scenario)
    rows = []
    table = sys.stderr if str(json_path) == "-" else sys.stdout  # with --json -, stdout is the JSON alone
    print(f"{'M':>3} {'coverage %':>11} {'bound %':>9} {'gap %':>8} {'status':<11} {'over':<11} {'time s':>7}", file=table)

    with heartbeat(args, f"solving M = {Ms[0]} ({args.method}), 0 of {len(Ms)} done") as hb:
        def row(r):
            rows.append(r.to_dict())
            b = "" if r.bound is None else f"{100 * r.bound:9.3f}"
            g = "" if r.gap is None else f"{100 * r.gap:8.4f}"
            over = r.bound_scope or ""  # what the bound covers: "continuous" positions or the "slots"
            print(f"{r.M:3d} {100 * r.coverage:11.3f} {b:>9} {g:>8} {r.status:<11} {over:<11} {r.runtime_s:7.2f}",
                  file=table, flush=True)
            hb.touch()
            if len(rows) < len(Ms):
                hb.say(f"solving M = {Ms[len(rows)]} ({args.method}), {len(rows)} of {len(Ms)} done")
            signals.check()  # the first Ctrl-C / SIGTERM ends the sweep after this M, not just this M

        try:
            with dask_executor(args.dask) as on_dask, process_executor(args.workers) as local:
                executor = on_dask or local  # one task per M, on Dask or on --workers processes
                coverage_curve(sc, Ms, method=args.method, executor=executor, on_result=row,
                               time_limit=time_limit, threads=args.threads, seed=args.seed)
        except (KeyboardInterrupt, signals.Interrupted):
            pass
    status = "interrupted" if signals.received() is not None else "complete"
    if json_path:
        write_json(json_path, {"scenario": sc.name, "method": args.method, "status": status, "results": rows})
    if plot_path and rows:
        with signals.holding():
            _plot_curve(args, sc, rows, plot_path)
    if status == "interrupted":
        print(f"markeropt: {signals.name()} after {len(rows)} of {len(Ms)} values of M"
              + (f"; the partial curve is in {json_path}" if json_path and str(json_path) != "-" else ""), file=sys.stderr)
        return signals.exit_code()
    return EXIT_OK


def register(subparsers) -> None:
    s = subparsers.add_parser("curve", help="coverage vs number of markers",
                              description="Solve for every M and tabulate coverage and bound (paper Figs. 8-9). "
                                          "Ctrl-C or SIGTERM stops the sweep; the values so far are written.",
                              epilog="example: markeropt curve models/room1.toml --M 1:20 --time-limit 60 --plot curve.png")
    s.add_argument("scenario")
    s.add_argument("-M", "--M", dest="M", default="1:20", help="A:B or a comma list (default 1:20); -M and --M alike")
    s.add_argument("--method", default="milp", choices=METHOD_NAMES, help="milp (exact, default), greedy, sa")
    add_time_limit_option(s, "each M ")
    s.add_argument("--threads", type=int, default=None)
    s.add_argument("--seed", type=int, default=None)
    s.add_argument("--json", metavar="FILE", help='write {"scenario", "method", "status", "results"} (\'-\' for stdout)')
    s.add_argument("--plot", metavar="PNG", help="draw coverage and bound vs M")
    add_workers_option(s, "solve the values of M (on Ctrl-C the ones in flight are dropped and those done kept)")
    add_dask_option(s)
    s.set_defaults(func=cmd_curve)
