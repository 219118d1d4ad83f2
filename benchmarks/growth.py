"""How cost grows on large sites: poses (10^3 → 10^6), walls (10 → 2,000) and M (docs/scaling.md).

    python -m benchmarks.growth            # the full run (about 15–25 min on 2 cores), writes everything
    python -m benchmarks.growth --quick    # a smaller sweep, to try the script
    python -m benchmarks.growth --only dask   # remeasure one part (M or dask), keep the rest

Every measurement runs in a fresh subprocess on an instance from :mod:`benchmarks.generate`, so its
peak memory (``ru_maxrss``, the whole process: Python, numpy and the scenario included) is its own:

* poses: pose generation; the visibility kernel (``seen_intervals``: culled, streamed); the sparse
  pose × slot coverage matrix; the size of the covering model after the exact reductions
  (``reduce_cover``: rows after aggregating identical rows, columns after dominance, non-zeros);
* walls: the same at 10^4 poses, with the unculled kernel (``cull=False``, every wall for every
  pair — the kernel before culling) timed in the same process, and the ratio;
* M: the time to certify (``solve_placement``, MILP, proven gap ≤ 1e-6, 60 s limit per M);
* ROS maps: ``markeropt import`` of a synthetic 100 m x 100 m map at 5 cm (benchmarks/import_speed.py's
  generator: an outer wall, 0 → 1,000 random boxes, the ring wall from 10 boxes on), 10 → ~3,500 walls, and
  ``load_scenario`` of the file written — the load-time validation every command pays (``--only rosmaps``);
* floor: the time to certify a floor of n rooms in a row (one room → 46, closed walls between them,
  M = 3 per room, 60 s limit) under the default and part by part and as one model
  (:func:`benchmarks.floor.growth`; ``--only floor``);
* Dask: the kernel on a LocalCluster with 1 and with 2 single-threaded worker processes, side by
  side, alternated, best of 2 each, and the speedup.

Writes benchmarks/growth.json, docs/img/growth_*.png and the tables of docs/scaling.md (between the
``growth:begin`` / ``growth:end`` marks). The machine's load average is recorded with each run:
timings on a shared machine are noisy, ratios measured side by side much less.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import markeropt as mo
from benchmarks import floor

ROOT = Path(__file__).resolve().parent.parent
JSON = ROOT / "benchmarks" / "growth.json"
M_SWEEP = [1, 2, 5, 10, 20, 40, 80, 160, 320]
POSES_SWEEP = [1_000, 10_000, 100_000, 1_000_000]
#: Rooms of the floor sweep (``--quick``: the first two).
FLOOR_ROOMS, FLOOR_QUICK = [1, 4, 16, 46], [1, 4]
DOC = ROOT / "docs" / "scaling.md"
IMG = ROOT / "docs" / "img"


def _child(kind: str, walls: int, poses: int, seed: int, M: int | None, unculled: bool, time_limit: float) -> dict:
    """One measurement, in this (fresh) process."""
    from benchmarks.generate import generate
    from markeropt.coverage.evaluate import coverage_matrix, slot_runs
    from markeropt.candidates.candidates import slot_candidates
    from markeropt.formulations.cover import reduce_cover
    from markeropt.site.visibility import seen_intervals

    out = {"kind": kind, "walls_asked": walls, "poses_asked": poses, "seed": seed, "load": os.getloadavg()[0]}
    t = time.perf_counter()
    sc = generate(kind, walls, poses, seed)  # validates and makes the poses
    out["t_poses"] = time.perf_counter() - t
    out.update(walls=len(mo.site_of(sc).walls), faces=len(mo.site_of(sc).faces), slots=len(mo.site_of(sc).slots), poses=len(mo.site_of(sc).poses),
               positions=len(mo.site_of(sc).poses.positions))
    t = time.perf_counter()
    iv = mo.site_of(sc).visibility  # the kernel, kept by the scenario's site: later steps reuse it
    out["t_visibility"] = time.perf_counter() - t
    out["intervals"] = len(iv)
    if unculled:
        t = time.perf_counter()
        ref = seen_intervals(sc, cull=False)
        out["t_visibility_unculled"] = time.perf_counter() - t
        out["identical"] = all(bool((getattr(ref, f) == getattr(iv, f)).all()) for f in ("pose", "face", "lo", "hi"))
        del ref
    t = time.perf_counter()
    runs = slot_runs(sc, iv)
    A = coverage_matrix(sc, runs)
    out["t_matrix"] = time.perf_counter() - t
    out["nnz"] = int(A.nnz)
    out["maxrss_matrix_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    del A
    t = time.perf_counter()
    model = reduce_cover(slot_candidates(sc))
    out["t_reduce"] = time.perf_counter() - t
    out["model"] = {k: model.stats[k] for k in ("rows_after_aggregation", "columns_after_dominance", "rows", "nonzeros", "runs")}
    if M is not None:
        res = mo.solve_placement(sc, M, method="milp", time_limit=time_limit)
        out.update(M=M, t_certify=res.runtime_s, status=res.status, gap=res.gap, coverage=res.coverage,
                   bound=res.bound, nodes=res.nodes)
    out["maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


ROSMAP_BOXES = [0, 10, 50, 200, 500, 1000]


def _rosmap_child(boxes: int) -> dict:
    """Import a synthetic ROS map with ``boxes`` boxes and load the scenario written, in this (fresh) process."""
    import tempfile

    from benchmarks.import_speed import make_map
    from markeropt.io.importers import import_plan
    from markeropt.io.scenario_file import load_scenario
    from markeropt.site.site import site_of

    out = {"boxes": boxes, "load_avg": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        path = make_map(Path(tmp), boxes=boxes, ring=boxes >= 10)
        t = time.perf_counter()
        sc = import_plan(path, Path(tmp) / "big.toml")
        out["t_import"] = time.perf_counter() - t
        t = time.perf_counter()
        sc = load_scenario(Path(tmp) / "big.toml")
        out["t_load"] = time.perf_counter() - t
    out.update(walls=len(site_of(sc).walls), obstacles=len(sc.obstacles), boundary_corners=len(sc.boundary.points),
               maxrss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return out


def rosmap_sweep(boxes_sweep=ROSMAP_BOXES) -> list[dict]:
    """Import and load time of ROS-like maps, 10 → ~3,500 walls, each in a fresh subprocess. The map covers
    1.69 M poses at the default grid, above the default limit: the children run with MARKEROPT_MAX_POSES raised."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "MARKEROPT_MAX_POSES": "100000000"}
    rows = []
    for boxes in boxes_sweep:
        p = subprocess.run([sys.executable, "-m", "benchmarks.growth", "--rosmap-child", str(boxes)], capture_output=True,
                           text=True, cwd=ROOT, env=env)
        if p.returncode != 0:
            raise RuntimeError(f"ROS map with {boxes} boxes failed:\n{p.stderr[-3000:]}")
        rows.append(json.loads(p.stdout.strip().splitlines()[-1]))
        r = rows[-1]
        print(f"  {boxes} boxes: {r['walls']} walls, {r['obstacles']} obstacles; import {r['t_import']:.2f} s, "
              f"load {r['t_load']:.2f} s (load average {r['load_avg']:.1f})", flush=True)
    return rows


def rosmap_table(rows) -> str:
    lines = ["| boxes | walls | obstacles | boundary corners | import s | load s | peak MB | load avg |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['boxes']} | {r['walls']:,} | {r['obstacles']} | {r['boundary_corners']} | {r['t_import']:.2f} | "
              f"{r['t_load']:.2f} | {r['maxrss_mb']:.0f} | {r['load_avg']:.1f} |" for r in rows]
    return "\n".join(lines)


def _measure(kind, walls, poses, seed=0, M=None, unculled=False, time_limit=60.0) -> dict:
    arg = json.dumps([kind, walls, poses, seed, M, unculled, time_limit])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run([sys.executable, "-m", "benchmarks.growth", "--child", arg], capture_output=True, text=True,
                       cwd=ROOT, env=env)
    if p.returncode != 0:
        raise RuntimeError(f"measurement {arg} failed:\n{p.stderr[-3000:]}")
    row = json.loads(p.stdout.strip().splitlines()[-1])
    print("  " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items() if k != "model")
          + f", model={row['model']}", flush=True)
    return row


def _dask_speedup(kind: str, walls: int, poses: int, repeats: int = 2) -> dict:
    """The kernel serially and on LocalClusters of 1 and 2 worker processes (1 thread each), alternated."""
    import numpy as np
    from distributed import Client, LocalCluster

    from benchmarks.generate import generate
    from markeropt.site.visibility import seen_intervals

    import dask

    sc = generate(kind, walls, poses, 0)
    ref = seen_intervals(sc)
    # Dask sets MALLOC_TRIM_THRESHOLD_ in its workers, which turns off glibc's adaptive mmap threshold:
    # every large numpy temporary becomes a fresh mmap (page faults), ~1.5× slower kernels here.
    # Leave the allocator as it is in the serial process (docs/scaling.md).
    dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None})
    # each worker in its own session: Linux autogroups by session, so LocalCluster's workers would
    # otherwise share one group's CPU on this shared machine (benchmarks/_own_session.py)
    clusters = {n: LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                silence_logs=50, preload=["benchmarks._own_session"]) for n in (1, 2)}
    clients = {n: Client(c) for n, c in clusters.items()}
    times = {"serial": [], 1: [], 2: []}
    cpu = {"serial": [], 1: [], 2: []}  # CPU seconds the computing processes got during each run
    loads = []

    def cpu_now(n):
        if n == "serial":
            return time.process_time()
        return sum(clients[n].run(time.process_time).values())

    try:
        for n in (1, 2):  # warm-up: workers import markeropt and build the scenario once
            seen_intervals(sc, executor=clients[n].get_executor())
        for _ in range(repeats):
            for n in ("serial", 1, 2):
                loads.append(os.getloadavg()[0])
                c = cpu_now(n)
                t = time.perf_counter()
                iv = seen_intervals(sc, executor=None if n == "serial" else clients[n].get_executor())
                times[n].append(time.perf_counter() - t)
                cpu[n].append(cpu_now(n) - c)
                assert all(np.array_equal(getattr(iv, f), getattr(ref, f)) for f in ("pose", "face", "lo", "hi"))
    finally:
        for c in clients.values():
            c.close()
        for c in clusters.values():
            c.close()
    best = {str(k): min(v) for k, v in times.items()}
    i = {k: int(np.argmin(v)) for k, v in times.items()}
    cores = {str(k): cpu[k][i[k]] / times[k][i[k]] for k in times}  # cores the run actually got
    out = {"kind": kind, "walls": len(mo.site_of(sc).walls), "poses": len(mo.site_of(sc).poses), "times": {str(k): v for k, v in times.items()},
           "cpu": {str(k): v for k, v in cpu.items()}, "cores_obtained": cores,
           "best": best, "speedup_1_to_2": best["1"] / best["2"], "load": loads, "identical": True}
    print(f"  dask: serial {best['serial']:.2f} s, 1 worker {best['1']:.2f} s, 2 workers {best['2']:.2f} s: "
          f"speedup 1 → 2 workers {out['speedup_1_to_2']:.2f}× (load average {min(loads):.1f}–{max(loads):.1f}; "
          f"cores obtained {cores['1']:.2f} with 1 worker, {cores['2']:.2f} with 2)", flush=True)
    return out


def run(quick: bool) -> dict:
    kinds = ("warehouse", "office")
    poses_sweep = [1_000, 10_000, 100_000] if quick else POSES_SWEEP
    walls_sweep = [10, 50, 200] if quick else [10, 50, 200, 500, 1000, 2000]
    M_sweep = [1, 5, 10] if quick else M_SWEEP
    res = {"started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()), "cpus": os.cpu_count(), "quick": quick}
    t0 = time.perf_counter()
    print("poses sweep (200 walls)", flush=True)
    res["poses"] = [_measure(k, 200, p, M=10) for k in kinds for p in poses_sweep]
    print("walls sweep (10^4 poses)", flush=True)
    res["walls"] = [_measure(k, w, 10_000, unculled=True) for k in kinds for w in walls_sweep]
    print("M sweep (200 walls, 10^4 poses)", flush=True)
    res["M"] = [_measure(k, 200, 10_000, M=M) for k in kinds for M in M_sweep]
    print("largest sites (2,000 walls, 10^6 poses)", flush=True)
    res["big"] = [] if quick else [_measure(k, 2000, 1_000_000, M=10) for k in kinds]
    print("floor: 1 → 46 rooms", flush=True)
    res["floor"] = floor.growth(FLOOR_QUICK if quick else FLOOR_ROOMS, 3, 60.0)
    print("Dask LocalCluster, 1 vs 2 workers", flush=True)
    res["dask"] = _dask_speedup("warehouse", 400, 50_000 if quick else 300_000)
    print("ROS maps: import and load, 10 → ~3,500 walls", flush=True)
    res["rosmaps"] = rosmap_sweep([0, 10, 200] if quick else ROSMAP_BOXES)
    res["elapsed_s"] = time.perf_counter() - t0
    return res



def _finish(fig, axes, name: str) -> None:
    """Log grid and legend on every panel, then save to docs/img/NAME."""
    from markeropt.reports.plotting import save_figure

    for ax in axes:
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    save_figure(fig, IMG / name)


def plots(res: dict) -> None:
    from markeropt.reports.plotting import _mpl, save_figure

    plt = _mpl()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for kind, mk, ls in (("warehouse", "o", "-"), ("office", "s", "--")):
        rows = [r for r in res["poses"] if r["kind"] == kind]
        K = [r["poses"] for r in rows]
        axes[0].loglog(K, [r["t_visibility"] for r in rows], mk + ls, color="C0", label=f"{kind}: visibility")
        axes[0].loglog(K, [r["t_poses"] for r in rows], mk + ls, color="C1", ms=4, label=f"{kind}: pose generation")
        axes[0].loglog(K, [r["t_matrix"] for r in rows], mk + ls, color="C3", ms=4, label=f"{kind}: coverage matrix")
        axes[0].loglog(K, [r["t_certify"] for r in rows], mk + ls, color="C2", mfc="none", label=f"{kind}: certify M = 10")
        axes[1].loglog(K, [r["maxrss_mb"] for r in rows], mk + ls, color="C0", label=f"{kind}: peak RSS")
        axes[2].loglog(K, [r["model"]["rows"] for r in rows], mk + ls, color="C0", label=f"{kind}: rows after reductions")
    K = [r["poses"] for r in res["poses"]]
    axes[2].loglog(sorted(K), sorted(K), ":", color="gray", lw=1)
    axes[0].set(xlabel="poses K", ylabel="seconds", title="time vs poses (200 walls)")
    axes[1].set(xlabel="poses K", ylabel="MB", title="peak memory of the process")
    axes[2].set(xlabel="poses K", ylabel="MILP rows", title="covering rows after aggregation (dotted: K)")
    _finish(fig, axes, "growth_poses.png")

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for kind, mk in (("warehouse", "o-"), ("office", "s-")):
        rows = [r for r in res["walls"] if r["kind"] == kind]
        L = [r["walls"] for r in rows]
        axes[0].loglog(L, [r["t_visibility"] for r in rows], mk, label=f"{kind}: culled kernel")
        axes[0].loglog(L, [r["t_visibility_unculled"] for r in rows], mk, mfc="none", alpha=0.6, label=f"{kind}: every wall")
        axes[1].loglog(L, [r["model"]["columns_after_dominance"] for r in rows], mk, label=f"{kind}: columns after dominance")
        axes[1].loglog(L, [r["slots"] for r in rows], mk, mfc="none", alpha=0.6, label=f"{kind}: slots")
    axes[0].set(xlabel="walls L", ylabel="seconds", title="visibility vs walls (10^4 poses)")
    axes[1].set(xlabel="walls L", ylabel="MILP columns", title="model columns vs walls")
    _finish(fig, axes, "growth_walls.png")

    fig, ax = plt.subplots(figsize=(6, 4.2))
    for kind, mk in (("warehouse", "o-"), ("office", "s-")):
        rows = [r for r in res["M"] if r["kind"] == kind]
        ax.semilogy([r["M"] for r in rows], [r["t_certify"] for r in rows], mk, label=kind)
        for r in rows:
            if r["status"] != "optimal":
                ax.annotate(r["status"], (r["M"], r["t_certify"]), fontsize=7)
    ax.set(xlabel="markers M", ylabel="seconds to certify (gap ≤ 1e-6)", title="time to certify vs M (200 walls, 10^4 poses)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    save_figure(fig, IMG / "growth_M.png")


def tables(res: dict) -> str:
    def f(v, d=2):
        return "—" if v is None else f"{v:.{d}f}"

    again = "".join(f"; {part} remeasured {when}" for part, when in res.get("reruns", []))
    lines = [f"Run of {res['started']} ({res['cpus']} cores, shared; {res['elapsed_s'] / 60:.1f} min in all{again}). "
             "Times in seconds, memory = peak RSS of the measuring process in MB.", "",
             "**Poses** (200 walls asked, and the largest sites: 2,000 walls; certify = MILP for M = 10, 60 s limit):", "",
             "| site | poses | positions | walls | slots | poses s | visibility s | matrix s | nnz | rows after aggregation | "
             "rows | columns | certify s | status | peak MB | load |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|"]
    for r in res["poses"] + res.get("big", []):
        m = r["model"]
        lines.append(f"| {r['kind']} | {r['poses']:,} | {r['positions']:,} | {r['walls']} | {r['slots']} | {f(r['t_poses'])} | "
                     f"{f(r['t_visibility'])} | {f(r['t_matrix'])} | {r['nnz']:,} | {m['rows_after_aggregation']:,} | "
                     f"{m['rows']:,} | {m['columns_after_dominance']:,} | {f(r['t_certify'])} | {r['status']} | "
                     f"{r['maxrss_mb']:.0f} | {r['load']:.1f} |")
    lines += ["", "**Walls** (10^4 poses asked; unculled = every wall for every pair, same process, same result):", "",
              "| site | walls | faces | slots | poses | visibility s | unculled s | ratio | identical | columns | rows | "
              "peak MB (incl. the unculled run) | load |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|"]
    for r in res["walls"]:
        m = r["model"]
        lines.append(f"| {r['kind']} | {r['walls']} | {r['faces']} | {r['slots']} | {r['poses']:,} | {f(r['t_visibility'])} | "
                     f"{f(r['t_visibility_unculled'])} | {r['t_visibility_unculled'] / r['t_visibility']:.1f}× | "
                     f"{'yes' if r['identical'] else 'NO'} | {m['columns_after_dominance']:,} | {m['rows']:,} | "
                     f"{r['maxrss_mb']:.0f} | {r['load']:.1f} |")
    lines += ["", "**M** (200 walls, 10^4 poses asked; 60 s limit per M):", "",
              "| site | M | certify s | status | gap | coverage % | bound % | nodes | load |",
              "|---|---:|---:|---|---:|---:|---:|---:|---:|"]
    for r in res["M"]:
        lines.append(f"| {r['kind']} | {r['M']} | {f(r['t_certify'])} | {r['status']} | {r['gap']:.1e} | "
                     f"{100 * r['coverage']:.3f} | {100 * r['bound']:.3f} | {r['nodes']} | {r['load']:.1f} |")
    if res.get("floor"):
        lines += ["", "**Floor** (n rooms of 6 × 5 m in a row, closed walls between them, M = 3 per room, 60 s limit; "
                  "a time is to certification over continuous positions, else the gaps left at the limit):", "",
                  floor.table({"growth": res["floor"]})]
    d = res["dask"]
    b = d["best"]
    lines += ["", f"**Dask** (warehouse, {d['walls']} walls, {d['poses']:,} poses; LocalCluster of single-threaded worker "
              f"processes; best of {len(d['times']['serial'])}, alternated; load average {min(d['load']):.1f}–{max(d['load']):.1f}):", "",
              "| serial s | 1 worker s | 2 workers s | speedup 1 → 2 workers | cores obtained, 1 worker | cores obtained, 2 workers |",
              "|---:|---:|---:|---:|---:|---:|",
              f"| {b['serial']:.2f} | {b['1']:.2f} | {b['2']:.2f} | {d['speedup_1_to_2']:.2f}× | "
              f"{d.get('cores_obtained', {}).get('1', float('nan')):.2f} | {d.get('cores_obtained', {}).get('2', float('nan')):.2f} |",
              "", "(cores obtained = CPU seconds of the worker processes during the run / its wall time: what the "
              "shared machine gave them; 2 workers can reach 2× only when they get 2 cores.)"]
    return "\n".join(lines) + "\n"


def write_doc(res: dict) -> None:
    text = DOC.read_text() if DOC.exists() else "<!-- growth:begin -->\n<!-- growth:end -->\n"
    a, b = text.index("<!-- growth:begin -->"), text.index("<!-- growth:end -->")
    text = text[: a + len("<!-- growth:begin -->")] + "\n" + tables(res) + text[b:]
    from markeropt.io.atomic import write_atomic

    write_atomic(DOC, text)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.growth")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--child", help=argparse.SUPPRESS)
    p.add_argument("--from-json", action="store_true", help="redraw plots and tables from benchmarks/growth.json")
    p.add_argument("--only", choices=("poses", "M", "dask", "big", "rosmaps", "floor"),
                   help="remeasure one part and update benchmarks/growth.json")
    p.add_argument("--rosmap-child", type=int, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.child:
        print(json.dumps(_child(*json.loads(a.child))))
        return
    if a.rosmap_child is not None:
        print(json.dumps(_rosmap_child(a.rosmap_child)))
        return
    if a.only == "rosmaps":  # its own part: the table printed (docs/scaling.md quotes it), the other parts untouched
        from markeropt.io.atomic import write_atomic

        res = json.loads(JSON.read_text()) if JSON.exists() else {}
        res["rosmaps"] = rosmap_sweep()
        res.setdefault("reruns", []).append(["rosmaps", time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())])
        write_atomic(JSON, json.dumps(res, indent=1) + "\n")
        print(rosmap_table(res["rosmaps"]))
        return
    if a.from_json or a.only:
        res = json.loads(JSON.read_text())
        if a.only == "dask":
            res["dask"] = _dask_speedup("warehouse", 400, 300_000)
        elif a.only == "poses":
            res["poses"] = [_measure(k, 200, p, M=10) for k in ("warehouse", "office") for p in POSES_SWEEP]
        elif a.only == "big":
            res["big"] = [_measure(k, 2000, 1_000_000, M=10) for k in ("warehouse", "office")]
        elif a.only == "floor":
            res["floor"] = floor.growth(FLOOR_ROOMS, 3, 60.0)
        elif a.only == "M":
            res["M"] = [_measure(k, 200, 10_000, M=M) for k in ("warehouse", "office") for M in M_SWEEP]
        if a.only:
            from markeropt.io.atomic import write_atomic

            res.setdefault("reruns", []).append([a.only, time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())])
            write_atomic(JSON, json.dumps(res, indent=1) + "\n")
    else:
        res = run(a.quick)
        from markeropt.io.atomic import write_atomic

        write_atomic(JSON, json.dumps(res, indent=1) + "\n")
    plots(res)
    write_doc(res)
    print(tables(res))


if __name__ == "__main__":
    main()
