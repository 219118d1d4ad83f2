"""``markeropt curve``: solve for every M of a range and tabulate coverage, bound and gap (paper Figs. 8-9)."""
from __future__ import annotations

from markeropt.cli.common import EXIT_OK, add_dask_option, out_path, parse_range, write_json

__all__ = ["register", "cmd_curve"]


def _plot_curve(args, sc, rows, plot_path) -> None:
    """Draw coverage (and the proven bound) against M."""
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


def cmd_curve(args) -> int:
    from markeropt.placement.curve import coverage_curve
    from markeropt.parallel import dask_executor
    from markeropt.io.scenario_file import load_scenario

    Ms = parse_range(args.M)
    json_path = out_path(args.json, "--json")
    plot_path = out_path(args.plot, "--plot")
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
        write_json(json_path, {"scenario": sc.name, "method": args.method, "results": rows})
    if plot_path:
        _plot_curve(args, sc, rows, plot_path)
    return EXIT_OK


def register(subparsers) -> None:
    s = subparsers.add_parser("curve", help="coverage vs number of markers",
                              description="Solve for every M and tabulate coverage and bound (paper Figs. 8-9).",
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
