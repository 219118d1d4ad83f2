"""Time to certify: markeropt's MILP pipeline vs the textbook model, side by side on the same instance.

    python -m benchmarks.milp [--rooms room1,room2] [--M 1:20] [--time-limit 60] [--json out.json]
    python -m benchmarks.milp --levers [--rooms room1,room2] [--M 6,8,10] [--time-limit 20]
    python -m benchmarks.milp --engines [--rooms room1,room2] [--M 1:20] [--time-limit 60] [--json benchmarks/engines.json]
    python -m benchmarks.milp --engines --table [--json benchmarks/engines.json]
    python -m benchmarks.milp --engines --engine-list scip --M 1:20 --time-limit 60 --json benchmarks/slots_scip.json
    python -m benchmarks.milp --scip-settings [--settings "old;new;new, windows of 4"] [--rooms room1,room2] [--M 6,8,10] [--time-limit 60] [--json benchmarks/scip_settings.json]

Textbook: the covering model of paper eqs. 12–13 over the slots exactly as written — one row per
pose, no reductions, no start — handed to HiGHS's MIP solver. markeropt: ``solve_placement``
(exact reductions, greedy + swap start, multi-cut branch-and-Benders-cut with HiGHS node LPs).
Both get the same time limit and gap tolerance (1e-6) in the same run. Printed per M: status,
coverage, proven bound, seconds, and the speed ratio where both certify. Targets (issue 3): every
M = 1..20 certified in ≤ 60 s per solve, ≥ 10× faster than textbook wherever textbook finishes.

``--levers``: branch_and_cut on the same reduced model, old setting (greedy + swap start, relative
gap only) against new (multi-start swap start, integrality prune), in one run; the new side's time
includes its multi-start. Printed: start quality, status, gap, seconds, nodes, and the ratios
new/old of time, nodes and final gap.

``--engines``: ``solve_placement(sc, M, solver=...)`` with solver="scip" (the Benders cuts in SCIP's
tree, solvers/scip_bc.py), "branch-and-cut" (our tree, HiGHS node LPs) and "highs" (HiGHS's MIP), one
after the other on each instance, same limit, in one run. Printed per engine: status, seconds (time
to certify when optimal), nodes, final proven gap over the slots. With ``--json`` the rows are
merged into that file by (room, M), so the instances can be run in chunks; ``--table`` prints the
file as the markdown table of docs/placement.md without solving.

``--scip-settings``: solver="scip" with its first settings (SCIP's own separators, heuristics and
reliability branching, 512 θ's) against the present ones, and the present ones with windows of 4
slots, same model and start, in one run.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import markeropt as mo
from markeropt.candidates.candidates import slot_candidates
from markeropt.formulations.cover import reduce_cover
from markeropt.solvers.highs import solve_cover_highs

ROOT = Path(__file__).resolve().parent.parent


def textbook(sc, M, time_limit):
    model = reduce_cover(slot_candidates(sc), aggregate=False, dominance=False)
    out = solve_cover_highs(model, M, start=None, time_limit=time_limit, mip_rel_gap=1e-6)
    return {"status": out.status, "coverage": out.objective / model.total_weight,
            "bound": min(1.0, out.bound / model.total_weight), "time_s": out.runtime_s}


def ours(sc, M, time_limit):
    import time

    t = time.perf_counter()
    r = mo.solve_placement(sc, M, time_limit=time_limit)
    return {"status": r.status, "coverage": r.coverage, "bound": r.bound, "time_s": time.perf_counter() - t,
            "nodes": r.nodes, "certificate": r.info["solver"]}


def levers(rooms, Ms, time_limit, threads=None):
    import time

    import numpy as np

    from markeropt.solvers.benders import branch_and_cut
    from markeropt.solvers.greedy import MULTI_STARTS, greedy_swap, multi_start_swap, swap_search

    print(f"{'room':<6} {'M':>2} | {'greedy':>7} {'multi':>7} {'ms s':>5} | {'old':<10} {'gap %':>7} {'s':>6} {'nodes':>6} | "
          f"{'new':<10} {'gap %':>7} {'s':>6} {'nodes':>6} | {'t new/old':>9} {'n new/old':>9} {'gap new/old':>11}")
    rows = []
    for room in rooms:
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        model = reduce_cover(slot_candidates(sc))
        W = model.total_weight
        for M in Ms:
            def heur(x):
                return swap_search(model, np.argsort(-x)[:M], max_rounds=20)

            greedy = greedy_swap(model, M)
            t = time.perf_counter()
            multi = multi_start_swap(model, M, starts=MULTI_STARTS, start=greedy)
            t_ms = time.perf_counter() - t
            res = {}
            for name, start, integral, extra in (("old", greedy, False, 0.0), ("new", multi, None, t_ms)):
                out = branch_and_cut(model, M, start=start, time_limit=max(0.05, time_limit - extra), heuristic=heur,
                                     integral=integral, threads=threads)
                gap = max(0.0, (out.bound - out.objective) / out.objective)
                res[name] = {"status": out.status, "coverage": out.objective / W, "bound": out.bound / W, "gap": gap,
                             "time_s": out.runtime_s + extra, "nodes": out.nodes}
            o, n = res["old"], res["new"]

            def ratio(a, b):
                return a / b if b > 0 else (1.0 if a == 0 else float("inf"))

            r = {"room": room, "M": M, "greedy": model.covered_weight(greedy) / W, "multi_start": model.covered_weight(multi) / W,
                 "multi_start_s": t_ms, **res, "time_ratio": ratio(n["time_s"], o["time_s"]),
                 "nodes_ratio": ratio(n["nodes"], o["nodes"]), "gap_ratio": ratio(n["gap"], o["gap"])}
            rows.append(r)
            print(f"{room:<6} {M:2d} | {100 * r['greedy']:7.3f} {100 * r['multi_start']:7.3f} {t_ms:5.1f} | "
                  f"{o['status']:<10} {100 * o['gap']:7.3f} {o['time_s']:6.1f} {o['nodes']:6d} | "
                  f"{n['status']:<10} {100 * n['gap']:7.3f} {n['time_s']:6.1f} {n['nodes']:6d} | "
                  f"{r['time_ratio']:9.2f} {r['nodes_ratio']:9.2f} {r['gap_ratio']:11.2f}", flush=True)
    return rows


ENGINES = ("scip", "branch-and-cut", "highs")


SCIP_SETTINGS = {"old": {"scip_defaults": True, "n_groups": 512}, "new": {}, "new, windows of 4": {"window": 4},
                 # a count per wall segment (a window longer than any face), branched on before the windows of 8
                 "new, face counts": {"window": (8, 1_000_000)}}


def scip_settings(rooms, Ms, time_limit, names=tuple(SCIP_SETTINGS), path=None):
    """solver="scip" with its first settings (SCIP's separators, heuristics and reliability branching,
    512 θ's) against the present ones (those off, one strong-branching sample, 32 θ's) and the present
    ones with windows of 4 slots instead of 8, on the same reduced model and start, one after the
    other: status, gap, nodes, seconds, and each time over the first setting's (``names``: which of
    :data:`SCIP_SETTINGS`, in order). With ``path`` the rows so far are written there after each instance."""
    import time

    from markeropt.solvers.greedy import MULTI_STARTS, greedy_swap, multi_start_swap
    from markeropt.solvers.scip_bc import scip_branch_and_cut

    settings = {k: SCIP_SETTINGS[k] for k in names}
    first = names[0]
    print(f"{'room':<6} {'M':>2} | " + " | ".join(f"{k[:10]:<10} {'gap %':>7} {'nodes':>6} {'s':>6} {'t/1st':>5}"
                                                for k in settings))
    rows = []
    for room in rooms:
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        cand = slot_candidates(sc)
        model = reduce_cover(cand)
        for M in Ms:
            start = multi_start_swap(model, M, starts=MULTI_STARTS, start=greedy_swap(model, M))
            row = {"room": room, "M": M, "time_limit": time_limit}
            for name, kw in settings.items():
                t = time.perf_counter()
                out = scip_branch_and_cut(model, M, start=start, time_limit=time_limit, faces=cand.face[model.columns], **kw)
                row[name] = {"status": out.status, "gap": out.gap, "nodes": out.nodes, "time_s": time.perf_counter() - t,
                             "coverage": out.objective / model.total_weight,
                             "bound": min(1.0, out.bound / model.total_weight)}
                row[name]["time_ratio"] = row[name]["time_s"] / row[first]["time_s"]
            rows.append(row)
            if path is not None:
                Path(path).write_text(json.dumps(rows, indent=2) + "\n")
            print(f"{room:<6} {M:2d} | " + " | ".join(
                f"{row[k]['status']:<10} {100 * row[k]['gap']:7.3f} {row[k]['nodes']:6d} {row[k]['time_s']:6.1f} "
                f"{row[k]['time_ratio']:5.2f}" for k in settings), flush=True)
    return rows


def engines(rooms, Ms, time_limit, threads=None, path=None, which=ENGINES):
    """The engines side by side on the slot MILP (``polish=False``: what each engine certifies); with
    ``path`` each instance's row is merged into that file as soon as it is done (a long run keeps
    what it measured). ``which``: the engines to run."""
    import time

    print(f"{'room':<6} {'M':>2} | " + " | ".join(f"{e:<14} {'status':<10} {'s':>6} {'nodes':>7} {'gap %':>7}" for e in which))
    rows = []
    for room in rooms:
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        for M in Ms:
            row = {"room": room, "M": M, "time_limit": time_limit}
            for e in which:
                t = time.perf_counter()
                r = mo.solve_placement(sc, M, solver=e, time_limit=time_limit, threads=threads, polish=False)
                slot_cov = r.coverage  # the slot layout the bound is about
                row[e] = {"status": r.status, "time_s": time.perf_counter() - t, "nodes": r.nodes,
                          "coverage": slot_cov, "bound": r.bound,
                          "gap": max(0.0, (r.bound - slot_cov) / slot_cov) if r.bound is not None else None}
            rows.append(row)
            if path is not None:
                merge_rows(path, [row])
            print(f"{room:<6} {M:2d} | " + " | ".join(
                f"{'':<14} {row[e]['status']:<10} {row[e]['time_s']:6.1f} {row[e]['nodes'] or 0:7d} {100 * row[e]['gap']:7.3f}"
                for e in which), flush=True)
    return rows


def engines_table(rows):
    """The rows as the markdown table of docs/placement.md."""
    which = [e for e in ENGINES if rows and e in rows[0]]
    head = "| room | M | " + " | ".join(f"{e} status | {e} s | {e} nodes | {e} gap %" for e in which) + " |"
    lines = [head, "|" + "---|" * (2 + 4 * len(which))]
    for r in sorted(rows, key=lambda r: (r["room"], r["M"])):
        cells = []
        for e in which:
            o = r[e]
            st = f"**{o['status']}**" if o["status"] == "optimal" else o["status"]
            cells += [st, f"{o['time_s']:.1f}", str(o["nodes"]), f"{100 * o['gap']:.3f}"]
        lines.append(f"| {r['room']} | {r['M']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def merge_rows(path, rows):
    old = json.loads(Path(path).read_text()) if Path(path).exists() else []
    keys = {(r["room"], r["M"]) for r in rows}
    merged = [r for r in old if (r["room"], r["M"]) not in keys] + rows
    merged.sort(key=lambda r: (r["room"], r["M"]))
    Path(path).write_text(json.dumps(merged, indent=2) + "\n")
    return merged


def parse_m(text):
    a, _, b = text.partition(":")
    return list(range(int(a), int(b) + 1)) if b else [int(v) for v in text.split(",")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rooms", default="room1,room2")
    ap.add_argument("--M", default="1:20")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--json")
    ap.add_argument("--levers", action="store_true", help="old vs new branch-and-cut settings, side by side")
    ap.add_argument("--threads", type=int, help="HiGHS threads for the node LPs (--levers)")
    ap.add_argument("--engines", action="store_true", help="scip vs branch-and-cut vs highs, side by side")
    ap.add_argument("--engine-list", default=",".join(ENGINES), help="--engines: which of them (default all three)")
    ap.add_argument("--scip-settings", action="store_true", help="solver='scip': first settings vs present, side by side")
    ap.add_argument("--settings", default=";".join(SCIP_SETTINGS),
                    help=f"--scip-settings: which, separated by ';', the first the reference ({'; '.join(SCIP_SETTINGS)})")
    ap.add_argument("--table", action="store_true", help="--engines: print the --json file as a markdown table")
    args = ap.parse_args(argv)
    if args.engines:
        path = args.json or str(ROOT / "benchmarks" / "engines.json")
        if not args.table:
            engines(args.rooms.split(","), parse_m(args.M), args.time_limit, args.threads, path=path,
                    which=tuple(args.engine_list.split(",")))
        print(engines_table(json.loads(Path(path).read_text())))
        return
    if args.scip_settings:
        names = tuple(n.strip() for n in args.settings.split(";"))
        unknown = [n for n in names if n not in SCIP_SETTINGS]
        if unknown:
            ap.error(f"--settings: unknown {'; '.join(unknown)}; known: {'; '.join(SCIP_SETTINGS)}")
        scip_settings(args.rooms.split(","), parse_m(args.M), args.time_limit, names, path=args.json)
        return
    if args.levers:
        rows = levers(args.rooms.split(","), parse_m(args.M), args.time_limit, args.threads)
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=2))
        return
    rows = []
    print(f"{'room':<6} {'M':>2} | {'textbook':<10} {'cov %':>7} {'bound %':>7} {'s':>6} | {'markeropt':<10} {'cov %':>7} "
          f"{'bound %':>7} {'s':>6} {'by':<14} | ratio")
    for room in args.rooms.split(","):
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        for M in parse_m(args.M):
            t, o = textbook(sc, M, args.time_limit), ours(sc, M, args.time_limit)
            both = t["status"] == o["status"] == "optimal"
            ratio = t["time_s"] / o["time_s"] if both else None
            rows.append({"room": room, "M": M, "textbook": t, "markeropt": o, "ratio": ratio})
            r = f"{ratio:6.1f}×" if ratio else ("  ≥ %.1f×" % (t["time_s"] / o["time_s"]) if o["status"] == "optimal" else "    —")
            print(f"{room:<6} {M:2d} | {t['status']:<10} {100 * t['coverage']:7.3f} {100 * t['bound']:7.3f} {t['time_s']:6.1f} | "
                  f"{o['status']:<10} {100 * o['coverage']:7.3f} {100 * o['bound']:7.3f} {o['time_s']:6.1f} {o['certificate']:<14} | {r}",
                  flush=True)
    ok = [r for r in rows if r["markeropt"]["status"] == "optimal" and r["markeropt"]["time_s"] <= args.time_limit]
    print(f"\ncertified within {args.time_limit:g} s: {len(ok)} of {len(rows)} solves")
    for r in rows:
        if r not in ok:
            o = r["markeropt"]
            print(f"  missed: {r['room']} M = {r['M']}: {o['status']}, gap {100 * (o['bound'] - o['coverage']) / o['coverage']:.3f} % after {o['time_s']:.0f} s")
    ratios = [r["ratio"] for r in rows if r["ratio"]]
    if ratios:
        print(f"speed ratio where both certify: min {min(ratios):.1f}×, max {max(ratios):.1f}× (target ≥ 10×)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
