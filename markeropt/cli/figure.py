"""``markeropt figure NAME SCENARIO``: the paper's figures for a scenario, as PNG and SVG.

Names: ``layout`` (plan + layout + coverage heatmap), ``landscape`` (Figs. 6–7: one marker's
coverage along every wall), ``curve`` (Figs. 8–9: coverage vs M). ``fig6``/``fig7`` are aliases of
``landscape``, ``fig8``/``fig9`` of ``curve``, ``fig10``/``fig11`` of ``trajectories`` (the flights
over the optimised and a random layout) and ``fig12``/``fig13`` of ``errors`` (the EKF's errors);
the paper's room 1 and room 2 are models/room1.toml and models/room2.toml.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from markeropt.cli.common import EXIT_OK, check_seed, out_path, parse_range
from markeropt.errors import MarkeroptError
from markeropt.placement.options import METHOD_NAMES
from markeropt.site.site import site_of

__all__ = ["register", "cmd_figure", "FIGURES"]

FIGURES = {"layout": "layout", "landscape": "landscape", "fig6": "landscape", "fig7": "landscape",
           "curve": "curve", "fig8": "curve", "fig9": "curve",
           "trajectories": "trajectories", "fig10": "trajectories", "fig11": "trajectories",
           "errors": "errors", "fig12": "errors", "fig13": "errors"}


def _targets(out: str) -> list[Path]:
    """``-o fig`` writes fig.png and fig.svg; ``-o fig.png`` (or .svg, .pdf) only that file."""
    p = Path(out)
    if p.suffix.lower() in (".png", ".svg", ".pdf"):
        return [out_path(out, "-o")]
    if p.suffix:
        raise MarkeroptError(f"unknown figure format {p.suffix!r} (use .png, .svg, .pdf, or no suffix for PNG and SVG)", key="-o")
    return [out_path(str(p.with_suffix(ext)), "-o") for ext in (".png", ".svg")]


def _save(fig, targets) -> None:
    from markeropt.reports.plotting import _mpl
    from markeropt.io.atomic import write_atomic
    import io

    for t in targets:
        buf = io.BytesIO()
        fig.savefig(buf, format=t.suffix[1:].lower(), dpi=150)
        write_atomic(t, buf.getvalue())
    _mpl().close(fig)


def _layout_markers(args, sc, data):
    """The markers of ``--layout FILE``, or of a fresh solve with ``-M N``; and a figure title."""
    from markeropt.io.layout_file import read_layout
    from markeropt.site.markers import marker_on_face, resolve_markers, resolve_types
    from markeropt.cli.progress import step, stdout_to_stderr

    if args.layout is not None:
        layout = read_layout(args.layout)
        face, off = resolve_markers(sc, layout, where=args.layout)
        kind = resolve_types(sc, layout, where=args.layout)  # typed markers keep their range
        return [marker_on_face(sc, int(f), float(o), None if k < 0 else sc.marker_types[k].name)
                for f, o, k in zip(face, off, kind)], None
    if args.M is not None and ":" not in args.M and "," not in args.M:
        from markeropt.placement.solve import solve_placement

        try:
            M = int(args.M)
        except ValueError:
            raise MarkeroptError(f"must be a whole number, not {args.M!r}", key="-M") from None
        with step(args, f"placing M = {M} markers ({args.method})"), stdout_to_stderr():
            res = solve_placement(sc, M, method=args.method, time_limit=args.time_limit, seed=args.seed)
        data["placement"] = res.to_dict()
        return list(res.markers), f"{sc.name}: M = {res.M} ({res.method}, {res.status}), coverage {100 * res.coverage:.1f} %"
    raise MarkeroptError(f"the {args.name} figure needs a layout file (--layout layout.json) or a number of markers (-M N)",
                         key="--layout")


def cmd_figure(args) -> int:
    from markeropt.cli.progress import bar, emit_json, step, stdout_to_stderr
    from markeropt.io.scenario_file import load_scenario

    kind = FIGURES[args.name]
    targets = _targets(args.output)
    out_path(args.json, "--json", stdout=True)
    check_seed(args.seed)
    sc = load_scenario(args.scenario)
    with step(args, f"poses and visibility of {sc.name} ({len(site_of(sc).poses)} poses, {len(site_of(sc).slots)} slots)"):
        site_of(sc).visibility  # noqa: B018
    data: dict = {"figure": kind, "scenario": sc.name, "files": [str(t) for t in targets]}
    if kind in ("layout", "trajectories", "errors"):
        markers, title = _layout_markers(args, sc, data)
    if kind == "layout":
        from markeropt.coverage.evaluate import evaluate_coverage
        from markeropt.reports.figures import figure_layout

        fig = figure_layout(sc, markers, title=title)
        data["coverage"] = float(evaluate_coverage(sc, markers))
    elif kind in ("trajectories", "errors"):
        from markeropt.reports.figures_flight import figure_errors, figure_trajectories
        from markeropt.localization import run_study

        runs = 1 if kind == "trajectories" else args.runs
        with step(args, f"flying {len(sc.trajectories)} trajectories x {runs} runs with the optimised and a random layout"):
            study = run_study(sc, markers, runs=runs, seed=args.seed or 0, layouts=("given", "random"))
        fig = (figure_trajectories if kind == "trajectories" else figure_errors)(sc, study)
        data["study"] = study.to_dict()
    elif kind == "landscape":
        from markeropt.reports.figures import figure_landscape, single_marker_landscape

        with step(args, "single-marker coverage at every slot"):
            ls = single_marker_landscape(sc, args.spacing)
        fig = figure_landscape(sc, args.spacing)
        s = site_of(ls.scenario).slots
        data["best"] = {"wall": int(s.wall[ls.best]), "offset_m": float(s.offset[ls.best]), "coverage": float(ls.coverage[ls.best])}
        data["slots"] = [{"wall": int(w), "offset_m": float(o), "coverage": float(c)} for w, o, c in zip(s.wall, s.offset, ls.coverage)]
    else:
        from markeropt.reports.figures import figure_curve

        if args.from_json:
            import json

            try:
                rows = json.loads(Path(args.from_json).read_text(encoding="utf-8"))["results"]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise MarkeroptError(f"not a `markeropt curve --json` file: {exc}", path=args.from_json) from None
        else:
            from markeropt.placement.solve import solve_placement

            Ms = parse_range(args.M or "1:20")
            rows = []
            with bar(args, f"solving M = {Ms[0]}..{Ms[-1]} ({args.method})", total=len(Ms)) as advance, stdout_to_stderr():
                for M in Ms:
                    rows.append(solve_placement(sc, M, method=args.method, time_limit=args.time_limit, seed=args.seed).to_dict())
                    advance()
        fig = figure_curve(sc.name, rows, target=args.target)
        data["results"] = [{k: r.get(k) for k in ("M", "coverage", "bound", "gap", "status", "method")} for r in rows]
    _save(fig, targets)
    emit_json(args.json, data)
    if args.json != "-":
        print(f"{kind} figure of {sc.name}: {', '.join(map(str, targets))}")
    return EXIT_OK


def register(sub) -> None:
    s = sub.add_parser(
        "figure", help="the paper's figures: layout, landscape (Figs. 6-7), curve (8-9), trajectories (10-11), errors (12-13)",
        description="Draw one figure for a scenario as PNG and SVG (or one format, by the suffix of -o).\n"
                    "  layout     plan, layout and coverage heatmap (--layout FILE or -M N)\n"
                    "  landscape  one marker's coverage at every slot of every wall (paper Figs. 6-7; alias fig6, fig7)\n"
                    "  curve      coverage vs number of markers, bound and gain per marker (Figs. 8-9; alias fig8, fig9)\n"
                    "  trajectories  the scenario's [[trajectory]] flights over the layout and a random one (Figs. 10-11)\n"
                    "  errors     EKF position and yaw errors, mean and variance over --runs runs (Figs. 12-13)",
        epilog="examples:\n  markeropt figure fig6 models/room1.toml -o figs/fig6\n"
               "  markeropt figure curve models/room1.toml --M 1:12 -o figs/fig8\n"
               "  markeropt figure layout models/room1.toml --layout layout.json -o figs/layout.png",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("name", choices=sorted(FIGURES), metavar="NAME", help=", ".join(sorted(FIGURES)))
    s.add_argument("scenario")
    s.add_argument("-o", "--output", required=True, metavar="PATH", help="PATH.png, PATH.svg, PATH.pdf, or PATH (PNG and SVG)")
    s.add_argument("--layout", metavar="FILE", help="layout: a layout JSON (markeropt solve --json)")
    s.add_argument("-M", "--M", dest="M", metavar="M", help="layout: number of markers to place; curve: A:B or a list (default 1:20)")
    s.add_argument("--method", default="milp", choices=METHOD_NAMES, help="how to place markers (milp, greedy, sa; default milp)")
    s.add_argument("--time-limit", type=float, default=None, metavar="S", help="per solve")
    s.add_argument("--seed", type=int, default=None)
    s.add_argument("--spacing", type=float, default=None, metavar="M", help="landscape: slot spacing (default: the scenario's)")
    s.add_argument("--from", dest="from_json", metavar="FILE", help="curve: draw from `markeropt curve --json FILE` instead of solving")
    s.add_argument("--runs", type=int, default=10, help="errors: Monte-Carlo runs per layout (default 10)")
    s.add_argument("--target", type=float, default=None, help="curve: a coverage target to draw (e.g. 0.8)")
    s.add_argument("--json", metavar="FILE", help="write the figure's data as JSON ('-' for stdout)")
    s.set_defaults(func=cmd_figure)
