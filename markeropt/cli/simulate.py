"""``markeropt simulate``: fly the scenario's trajectories with a layout, random and even layouts."""
from __future__ import annotations

import argparse
import json
import sys

from markeropt.cli import signals
from markeropt.cli.common import EXIT_OK, add_dask_option, check_seed, out_path, write_json
from markeropt.errors import MarkeroptError

__all__ = ["register", "cmd_simulate"]

EPILOG = """example:
  markeropt solve models/room1.toml -M 10 --json layout.json
  markeropt simulate models/room1.toml --layout layout.json --runs 100 --json flights.json --plot flights.png

The default measurement is the markers' corners (--measurement corners) with a χ² gate and
re-initialisation from a one-marker PnP fix; --measurement pixel is the paper's filter (no gate, no
recovery, today's numbers).

--json writes {"layouts": {"given"|"random"|"even": {"mean_position_error_m", "mean_yaw_error_deg",
"blind_fraction", "lost_fraction" (flights that end lost), "ever_lost_fraction", "time_lost_fraction",
"recoveries", "runs", ... confidence intervals ...}}}; with --twin B also
"consistency_test": {"nees"|"nis": {"in_band_fraction", "twin_mean", "twin_q05", "p_value"}, "draws"}."""


def _g(v) -> str:
    """A number for the table; ``None`` (an overflowed filter's mean, null in JSON) prints as inf."""
    return "inf" if v is None else f"{v:.3g}"


def register(subparsers) -> None:
    s = subparsers.add_parser(
        "simulate", help="EKF flights with a layout vs random and even layouts",
        description="Fly every [[trajectory]] of the scenario with the EKF (paper §4.2): the --layout markers, "
                    "random layouts of the same M and evenly spaced markers, over Monte-Carlo noise seeds.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("scenario")
    s.add_argument("--layout", required=True, metavar="JSON", help="layout file (markeropt solve --json)")
    s.add_argument("--runs", type=int, default=50, help="Monte-Carlo runs per layout (default 50)")
    s.add_argument("--seed", type=int, default=0, help="seed of noise and random layouts (default 0)")
    s.add_argument("--imu", action="store_true", help="predict with IMU acceleration and gyro inputs (beyond the paper)")
    s.add_argument("--dt", type=float, default=1.0, metavar="S", help="sampling period Δt (default: the paper's 1 s)")
    s.add_argument("--iterations", type=int, default=1, metavar="K",
                   help="linearisations per update: 1 = the paper's EKF (default), K > 1 the iterated EKF")
    s.add_argument("--second-order", action="store_true",
                   help="the Gaussian second-order update: the bearing's curvature under the prior joins S (with K = 1)")
    s.add_argument("--measurement", choices=("corners", "pixel", "bearing", "implicit"), default=None,
                   help="corners: each marker's edges' pixels and heights (default); pixel: the paper's one pixel "
                        "per marker (eq. 25); bearing; implicit (= --implicit)")
    s.add_argument("--implicit", action="store_true",
                   help="fuse each pixel through its implicit equation f·x_C − z·z_C = 0 (linear in the position) "
                        "instead of z − h(s); implies --measurement implicit")
    s.add_argument("--gate", action=argparse.BooleanOptionalAction, default=None,
                   help="χ² gate (0.999) on each marker's innovation (default: on with corners, off otherwise)")
    s.add_argument("--recovery", action=argparse.BooleanOptionalAction, default=None,
                   help="re-initialise from the markers' PnP fix when every marker in view fails the gate "
                        "(default: on with corners; --no-recovery: the paper's filter, which never recovers)")
    s.add_argument("--min-side-px", type=float, default=12.0, metavar="PX",
                   help="corners: the detector needs the marker's shortest image side ≥ PX (default 12)")
    s.add_argument("--layouts", default="given,random,even", metavar="LIST",
                   help="comma-separated layouts to fly among given, random, even (default all three)")
    s.add_argument("--twin", type=int, default=0, metavar="B",
                   help="test consistency against B linear-Gaussian twins of every flight (what share of the in-view "
                        "steps a consistent filter keeps inside the χ² bands; needs --iterations 1)")
    s.add_argument("--particles", type=int, default=0, metavar="N",
                   help="fly the marginalised particle filter with N particles instead of the EKF (the pixels' exact "
                        "likelihood; docs/localization.md, Consistency)")
    s.add_argument("--lost-m", type=float, default=1.0, metavar="M", help="position error at which a flight has lost track (default 1 m)")
    s.add_argument("--json", metavar="FILE", help="write the numbers as JSON ('-' for stdout)")
    s.add_argument("--plot", metavar="PNG", help="draw trajectories, layouts and errors")
    add_dask_option(s)
    s.set_defaults(func=cmd_simulate)


def _check_args(args) -> None:
    """Refuse out-of-range or contradictory filter options before the scenario is loaded."""
    check_seed(args.seed)
    if args.runs < 1:
        raise MarkeroptError(f"must be a whole number ≥ 1, not {args.runs}", key="--runs")
    if not args.dt > 0:
        raise MarkeroptError(f"must be > 0, not {args.dt}", key="--dt")
    if args.iterations < 1:
        raise MarkeroptError(f"must be a whole number ≥ 1 (1: the paper's EKF), not {args.iterations}", key="--iterations")
    if args.second_order and args.iterations != 1:
        raise MarkeroptError(f"the second-order update is not iterated: needs --iterations 1, not {args.iterations}",
                             key="--second-order")
    if args.twin < 0:
        raise MarkeroptError(f"must be a whole number ≥ 0, not {args.twin}", key="--twin")
    if args.twin and args.iterations != 1:
        raise MarkeroptError(f"the iterated update's P is not its innovation's: needs --iterations 1, not {args.iterations}",
                             key="--twin")
    if args.particles < 0:
        raise MarkeroptError(f"must be a whole number ≥ 0 (0: the EKF), not {args.particles}", key="--particles")
    if args.particles:
        ekf_only = [flag for flag, on in (("--iterations", args.iterations != 1), ("--second-order", args.second_order),
                                          ("--twin", args.twin)) if on]
        if ekf_only:
            raise MarkeroptError(f"flies the particle filter, and {', '.join(ekf_only)} belongs to the EKF", key="--particles")
    if not args.lost_m > 0:
        raise MarkeroptError(f"must be > 0, not {args.lost_m}", key="--lost-m")
    if args.implicit and args.measurement not in (None, "implicit"):
        raise MarkeroptError(f"is the implicit pixel measurement, not --measurement {args.measurement}", key="--implicit")
    meas = _measurement(args)
    if args.particles and meas not in ("pixel", "implicit"):
        raise MarkeroptError(f"flies the particle filter on pixels, not --measurement {meas}", key="--particles")
    if meas != "corners":
        if args.recovery:
            raise MarkeroptError(f"re-initialises from a one-marker pose: needs --measurement corners, not {meas}",
                                 key="--recovery")
    elif args.second_order:
        raise MarkeroptError("the second-order update is for the one-pixel models: give --measurement pixel or implicit",
                             key="--second-order")
    if args.twin and meas == "corners" and args.recovery is not False:
        raise MarkeroptError("a re-initialisation is no Kalman update the twins can repeat: add --no-recovery "
                             "(or --measurement pixel)", key="--twin")
    if not args.min_side_px >= 0:
        raise MarkeroptError(f"must be ≥ 0, not {args.min_side_px}", key="--min-side-px")
    names = [n.strip() for n in args.layouts.split(",") if n.strip()]
    if not names or any(n not in ("given", "random", "even") for n in names) or len(set(names)) < len(names):
        raise MarkeroptError(f"must list distinct names among given, random, even, not {args.layouts!r}", key="--layouts")


def _measurement(args) -> str:
    """The measurement model the options ask for: --measurement, --implicit, or corners (pixel with --particles)."""
    if args.measurement is not None:
        return args.measurement
    if args.implicit:
        return "implicit"
    return "pixel" if args.particles else "corners"


def _load(args):
    """The scenario and the layout's markers; the layout must have a marker and the scenario a trajectory."""
    from markeropt.io.scenario_file import load_scenario
    from markeropt.io.layout_file import layout_problems, read_layout_file
    from markeropt.site.markers import resolve_markers

    sc = load_scenario(args.scenario)
    markers, doc = read_layout_file(args.layout)
    resolve_markers(sc, markers, where=args.layout)  # errors name the layout file
    for problem in layout_problems(sc, markers, doc, where=args.layout):  # as evaluate does: fly, but say so
        print(f"markeropt: warning: {args.layout}: {problem}", file=sys.stderr)
    if not markers:
        raise MarkeroptError("the layout has no marker", path=args.layout, key="markers")
    if not sc.trajectories:
        raise MarkeroptError("the scenario has no [[trajectory]] table to fly", path=sc.source, key="trajectory")
    return sc, markers


def _settings(args):
    """The filter the options ask for."""
    from markeropt.localization.simulate import FilterSettings

    return FilterSettings(dt=args.dt, imu=args.imu, lost_m=args.lost_m, iterations=args.iterations,
                          second_order=args.second_order, measurement=_measurement(args), particles=args.particles,
                          gate=args.gate, recovery=args.recovery, min_side_px=args.min_side_px)


def _mode(args) -> str:
    """The filter flown, in words, for the header line."""
    mode = "IMU-driven prediction" if args.imu else "constant-velocity model (paper)"
    meas = _measurement(args)
    mode += {"corners": ", marker corners", "pixel": ", one pixel per marker (paper)", "bearing": ", bearings",
             "implicit": ", implicit pixel equation"}[meas]
    st = _settings(args)
    if st.gating:
        mode += ", χ² gate"
    if st.recovering:
        mode += ", PnP recovery"
    if args.iterations > 1:
        mode += f", iterated EKF ({args.iterations} iterations)"
    if args.second_order:
        mode += ", second-order update"
    if args.particles:
        mode += f", marginalised particle filter ({args.particles} particles)"
    return mode


def _print_table(args, sc, markers, doc) -> None:
    """The header line, one row per layout and, with ``--twin``, one consistency row per layout, on stdout."""
    print(f"{sc.name}: M = {len(markers)}, {doc['runs']} runs, {_mode(args)}, Δt = {args.dt:g} s, lost = position error > {args.lost_m:g} m")
    print(f"  {'layout':<7} {'pos. error m (95% CI)':>24} {'median':>7} {'yaw error ° (95% CI)':>24} {'blind':>6} {'≥2 seen':>7} "
          f"{'lost':>6} {'t-lost':>6} {'recov':>6} {'runaway':>7}")
    for name, s in doc["layouts"].items():
        lo, hi = s["mean_position_error_ci95_m"]
        ylo, yhi = s["mean_yaw_error_ci95_deg"]
        pos = f"{_g(s['mean_position_error_m'])} [{_g(lo)}, {_g(hi)}]"
        yaw = f"{_g(s['mean_yaw_error_deg'])} [{_g(ylo)}, {_g(yhi)}]"
        print(f"  {name:<7} {pos:>24} {_g(s['median_position_error_m']):>7} {yaw:>24} {s['blind_fraction']:6.3f}"
              f" {s['two_or_more_in_view_fraction']:7.3f} {s['lost_fraction']:6.3f} {s['time_lost_fraction']:6.3f}"
              f" {s['recoveries']:6d} {s['runaway_restarts']:7d}")
    print("  lost: flights that end lost; t-lost: steps lost; recov: re-initialisations from a PnP fix; "
          "runaway: restarts of an estimate that left the plan or outran any flight")
    if args.twin:
        print(f"  consistency (in-view steps inside the 95 % χ² band; a consistent filter: mean and 5 % quantile of "
              f"{args.twin} twins; p one-sided)")
        for name, s in doc["layouts"].items():
            c = s["consistency_test"]
            cells = [f"{q.upper()} {_g(c[q]['in_band_fraction'])} vs {_g(c[q]['twin_mean'])} (5 %: {_g(c[q]['twin_q05'])}),"
                     f" p = {_g(c[q]['p_value'])}" for q in ("nees", "nis") if c[q] is not None]
            print(f"  {name:<7} " + ";  ".join(cells))


def cmd_simulate(args) -> int:
    from markeropt.localization.study import run_study
    from markeropt.cli.progress import heartbeat
    from markeropt.parallel import dask_executor

    json_path = out_path(args.json, "--json", stdout=True)
    plot_path = out_path(args.plot, "--plot", plot=True)
    _check_args(args)
    sc, markers = _load(args)
    settings = _settings(args)
    layouts = tuple(n.strip() for n in args.layouts.split(",") if n.strip())
    if not args.quiet:
        print(f"markeropt: {len(sc.trajectories)} trajectories × {args.runs} runs × {len(layouts)} layouts, "
              f"M = {len(markers)}", file=sys.stderr)
    with dask_executor(args.dask) as executor, heartbeat(args, f"flying, 0 of {args.runs} runs done") as hb:
        def progress(p):  # the heartbeat says how far the runs are
            hb.say(f"flying, {p['runs_done']} of {p['runs']} runs of each layout done")

        # the Monte-Carlo runs as tasks; Ctrl-C is only recorded meanwhile (an interrupt raised inside
        # CasADi's native code would come back as a SystemError) and ends the study after the task in hand,
        # keeping the runs every layout has flown
        with signals.holding():
            study = run_study(sc, markers, runs=args.runs, seed=args.seed, settings=settings, executor=executor,
                              twin_draws=args.twin, layouts=layouts, progress=progress,
                              stop=lambda: signals.received() is not None)
    doc = study.to_dict()
    doc["layout_file"] = str(args.layout)
    with signals.holding():  # a second Ctrl-C waits for the files
        if json_path:
            write_json(json_path, json.dumps(doc, indent=2))
        if plot_path:
            from markeropt.reports.figures_flight import plot_study
            from markeropt.reports.plotting import save_figure

            save_figure(plot_study(sc, study), plot_path)
    if str(json_path) == "-":  # the JSON is the result on stdout: the table goes to stderr
        from contextlib import redirect_stdout

        with redirect_stdout(sys.stderr):
            _print_table(args, sc, markers, doc)
    else:
        _print_table(args, sc, markers, doc)
    if study.status == "interrupted":
        print(f"markeropt: {signals.name()} after {study.runs} of {args.runs} runs of each layout"
              + (f"; the runs done are in {json_path}" if json_path and str(json_path) != "-" else ""), file=sys.stderr)
        return signals.exit_code()
    return EXIT_OK
