"""``markeropt front``: the Pareto front coverage vs number of markers, each point's proof status."""
from __future__ import annotations

import sys

from markeropt.cli import signals
from markeropt.cli.common import EXIT_OK, add_time_limit_option, out_path, parse_range, time_limit_of, write_json
from markeropt.errors import MarkeroptError

__all__ = ["register", "cmd_front"]


def _targets(text: str | None) -> list[float]:
    if not text:
        return []
    try:
        out = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise MarkeroptError(f"must be a comma list of shares in (0, 1], not {text!r}", key="--targets") from None
    if not out or not all(0 < t <= 1 for t in out):
        raise MarkeroptError(f"must be a comma list of shares in (0, 1], not {text!r}", key="--targets")
    return out


def cmd_front(args) -> int:
    from markeropt.placement.pareto import pareto_front
    from markeropt.io.scenario_file import load_scenario

    Ms = parse_range(args.M)
    targets = _targets(args.targets)
    if args.min_views < 1:
        raise MarkeroptError(f"must be a whole number ≥ 1, not {args.min_views}", key="--min-views")
    if args.threads is not None and args.threads < 1:
        raise MarkeroptError(f"must be a whole number ≥ 1, not {args.threads}", key="--threads")
    json_path = out_path(args.json, "--json", stdout=True)
    plot_path = out_path(args.plot, "--plot", plot=True)
    time_limit = time_limit_of(args)
    sc = load_scenario(args.scenario)
    q = args.min_views
    out = sys.stderr if str(json_path) == "-" else sys.stdout  # with --json -, stdout is the JSON alone
    # the front is over the slots (both kinds of point compare on one problem): the header says so
    print("the front over the slots (layouts and bounds on the slots; `markeropt curve` polishes and bounds over "
          "continuous positions)", file=out)
    print(f"{'kind':<13}{'M':>3} {'target %':>9} {'coverage %':>11} {'bound':>9} {'status':<11} {'front':<6} {'time s':>7}", file=out)
    done, n = [], len(set(Ms)) + len(set(targets))

    def show(r):
        done.append(r)
        if r.objective == "min_markers":
            t, b = 100 * r.info["target_coverage"], "—" if r.bound is None else f"≥ {r.bound:g}"
            kind, front = "min_markers", "yes" if r.status == "optimal" else "?"
        else:
            t, b, kind, front = None, "—" if r.bound is None else f"{100 * r.bound:.3f}", "max_coverage", ""
        ts = "" if t is None else f"{t:9.3g}"
        print(f"{kind:<13}{r.M:3d} {ts:>9} {100 * r.coverage:11.3f} {b:>9} {r.status:<11} {front:<6} {r.runtime_s:7.2f}",
              file=out, flush=True)
        hb.touch()
        hb.say(f"solving point {len(done) + 1} of {n} of the front")
        signals.check()  # the first Ctrl-C / SIGTERM ends the front after this solve

    from markeropt.cli.progress import heartbeat

    try:
        with heartbeat(args, f"solving point 1 of {n} of the front") as hb:
            front = pareto_front(sc, Ms, targets, min_views=q, time_limit=time_limit, threads=args.threads, progress=show)
    except (KeyboardInterrupt, signals.Interrupted):
        if json_path:  # what was solved, without the front's verdicts (they need every point)
            write_json(json_path, {"scenario": sc.name, "min_views": q, "status": "interrupted",
                                   "points": [{"kind": "min_markers" if r.objective == "min_markers" else "max_coverage", "M": r.M,
                                               "coverage": r.coverage, "bound": r.bound, "status": r.status, "on_front": None}
                                              for r in done],
                                   "layouts": [r.to_dict() for r in done]})
        print(f"markeropt: {signals.name()} after {len(done)} of {n} solves"
              + (f"; they are in {json_path}" if json_path and str(json_path) != "-" else ""), file=sys.stderr)
        return signals.exit_code()
    _print_verdicts(front, targets, out)
    if json_path:
        write_json(json_path, front.to_dict())
    if plot_path:
        _plot_front(front, sc, q, plot_path)
    if any(p.status == "infeasible" for p in front.points):
        print("markeropt: some points are infeasible (the must-cover zones or the target cannot be met)", file=sys.stderr)
    return EXIT_OK


def _print_verdicts(front, targets, out) -> None:
    """What the front proves: the M on it, dominated, infeasible or undecided, and the fewest markers
    the curve implies for each target."""
    from markeropt.placement.pareto import implied_minimum

    on = [p.M for p in front.points if p.kind == "max_coverage" and p.on_front]
    unknown = [p.M for p in front.points if p.kind == "max_coverage" and p.on_front is None]
    off = [p.M for p in front.points if p.kind == "max_coverage" and p.on_front is False and p.status != "infeasible"]
    none = [p.M for p in front.points if p.kind == "max_coverage" and p.status == "infeasible"]
    print(f"on the front (proven: M − 1 cannot reach the coverage of M): M = {', '.join(map(str, on)) or '—'}", file=out)
    if none:
        print(f"infeasible (no layout meets the must-cover zones): M = {', '.join(map(str, none))}", file=out)
    if off:
        print(f"proven dominated (M markers do no better than M − 1): M = {', '.join(map(str, off))}", file=out)
    if unknown:
        print(f"not proven either way: M = {', '.join(map(str, unknown))}", file=out)
    for t in targets:
        M, proven = implied_minimum(front, t)
        if M is not None:
            print(f"from the curve: {100 * t:g} % needs {M} markers ({'proven' if proven else 'not proven'})", file=out)


def _plot_front(front, sc, q, plot_path) -> None:
    """The front's figure: the best coverage and its bound per M, the fewest-marker targets as stars."""
    from markeropt.reports.plotting import _mpl, save_figure
    from markeropt.cli.signals import holding

    plt = _mpl()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    cur = [p for p in front.points if p.kind == "max_coverage" and p.status != "infeasible"]
    ax.plot([p.M for p in cur], [100 * p.coverage for p in cur], "o-", label="best layout (coverage)")
    if all(p.bound is not None for p in cur) and cur:
        ax.plot([p.M for p in cur], [100 * p.bound for p in cur], "v--", ms=4, label="proven bound")
    pts = [p for p in front.points if p.kind == "min_markers" and p.status != "infeasible" and p.M > 0]
    for p in pts:
        ax.plot([p.M], [100 * p.target], "*", ms=12, color="C3" if p.certified else "C7")
        ax.axhline(100 * p.target, color="C3", lw=0.5, alpha=0.4)
    if pts:
        ax.plot([], [], "*", color="C3", ms=12, label="fewest markers for a target (red: certified, grey: not)")
    ax.set_xlabel("number of markers M")
    ax.set_ylabel(f"poses seeing ≥ {q} marker{'s' * (q > 1)} [%]")
    ax.set_title(f"{sc.name}: coverage vs number of markers (Pareto front)")
    ax.grid(alpha=0.3)
    ax.legend()
    with holding():
        save_figure(fig, plot_path)


def register(sub) -> None:
    s = sub.add_parser("front", help="Pareto front coverage vs markers",
                       description="Certified coverage for every M and the fewest markers for each target coverage; "
                                   "says which points are proven.",
                       epilog="example: markeropt front models/room1.toml --M 1:8 --targets 0.5,0.7 --time-limit 60 --json front.json")
    s.add_argument("scenario")
    s.add_argument("-M", "--M", dest="M", default="1:10", help="A:B or a comma list (default 1:10); -M and --M alike")
    s.add_argument("--targets", default=None, metavar="T,T", help="target coverages for the fewest-markers points, e.g. 0.5,0.8")
    s.add_argument("--min-views", type=int, default=1, metavar="Q", help="coverage by at least Q markers (default 1)")
    add_time_limit_option(s, "each solve ")
    s.add_argument("--threads", type=int, default=None)
    s.add_argument("--json", metavar="FILE", help="write the points and layouts ('-' for stdout)")
    s.add_argument("--plot", metavar="PNG", help="draw the front")
    s.set_defaults(func=cmd_front)
