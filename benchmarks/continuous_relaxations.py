"""Going past the LP of the continuous bound (issue 28, item 5): one experiment each, gap closed in one run.

    python -m benchmarks.continuous_relaxations [--cases "models/room1.toml:6,8,10;models/room2.toml:8,10"]
                                                [--face-k 4] [--json benchmarks/continuous_relaxations.json]
    python -m benchmarks.continuous_relaxations --table benchmarks/continuous_relaxations.json

The continuous bound (markeropt/placement/continuous.py, docs/exact.md) is the covering MILP over the
maximal cells with the separation relaxed; at M ≥ 6 its LP relaxation is 2–4 % above the best layout
known and the tree barely moves it. For each case this measures, on that one LP (prefix form,
HiGHS's interior point method, as the library runs it):

* **separation rows** — the separation the relaxation drops, put back as clique rows: the cells that
  fit inside one window shorter than ``min_separation_m`` of a face take one marker between them
  (valid: two points in such a window are closer than the separation);
* **face rows** — what several markers on one face can add: each pose's cover split by face
  (v_rf ≤ Σ of its cells on face f, z_r ≤ Σ_f v_rf), and Σ_r w_r v_rf ≤ φ_f(n_f), φ_f the concave
  envelope of U_f(k), the best coverage k markers on face f alone reach (exact for k ≤ ``--face-k`` by
  HiGHS, its proven bound where a face's MILP stops; beyond, U(k) ≤ min(W_f, U(j) + U(k − j)));
* **one branching step** — the better child's LP bound after branching on the most fractional
  cell, on the most fractional face count n_f, or on the most fractional count of a 0.5 m window of
  cells (its LP bound is the max of the two children's);
* **the engine branching on faces** — SCIP's tree (solvers/scip_bc.py) on the cell MILP for
  ``--engine-time`` seconds with its window counts of 8 cells, against the same with a count per wall
  segment added and branched on first (``window=(8, 1_000_000)``); its bound after that time;
* **cheaper nodes** — one child of the cell branch solved four ways: the interior point method
  cold (prefix form), the same without the prefix form, dual simplex warm-started from the root's
  basis (the root solved with crossover for it), and the Lagrangian bound D_c(u) from the root's
  multipliers (no LP at all); time and bound of each.

"Gap closed" is (LP − bound) / (LP − best), with ``best`` the coverage of the best layout the
default path printed for that case (benchmarks/continuous.json, or a 60 s default solve here for a
case it lacks) — a reference level only: every bound here is an upper bound, whichever layout is best.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import markeropt as mo
from markeropt.formulations.cover import reduce_cover, restrict_columns
from markeropt.io.atomic import write_atomic
from markeropt.placement.continuous import relaxed_cells
from markeropt.solvers.highs_model import build_highs
from markeropt.solvers.lagrangian import column_bounds, lagrangian_bound

WINDOW_M = 0.5


def _lp(h, *, ipm: bool = True, crossover: bool = False, time_limit: float = 600.0):
    """Solve ``h``'s LP relaxation; (objective, primal col values, seconds)."""
    h.setOptionValue("output_flag", False)
    h.setOptionValue("solve_relaxation", True)
    h.setOptionValue("solver", "ipm" if ipm else "simplex")
    h.setOptionValue("run_crossover", "on" if crossover else "off")
    h.setOptionValue("presolve", "off")
    h.setOptionValue("time_limit", time_limit)
    h.setOptionValue("threads", 1)
    t = time.perf_counter()
    h.run()
    return h.getInfo().objective_function_value, np.asarray(h.getSolution().col_value), time.perf_counter() - t


def _add_rows(h, rows):
    """rows: iterable of (lo, hi, idx, val)."""
    for lo, hi, idx, val in rows:
        idx = np.asarray(idx, dtype=np.int32)
        h.addRow(float(lo), float(hi), len(idx), idx, np.asarray(val, dtype=float))


def _face_blocks(face: np.ndarray) -> dict[int, tuple[int, int]]:
    """face id → [first, stop) of its (consecutive) columns."""
    cut = np.flatnonzero(np.diff(face)) + 1
    first, stop = np.r_[0, cut], np.r_[cut, len(face)]
    return {int(face[a]): (int(a), int(b)) for a, b in zip(first, stop)}


def separation_rows(face, start, end, sep, y0):
    """Clique rows Y_b − Y_a ≤ 1 over the cells inside [start_i, start_i + sep) of each face."""
    rows = []
    for f, (a, b) in _face_blocks(face).items():
        for i in range(a, b):
            j = i + int(np.searchsorted(end[i:b], start[i] + sep - 1e-9, side="left"))  # cells wholly inside
            if j - i >= 2:
                rows.append((-np.inf, 1.0, [y0 + j, y0 + i], [1.0, -1.0]))
    return rows


def face_values(model, face_of_col, k_max: int, M: int, time_limit: float = 20.0) -> dict[int, np.ndarray]:
    """U_f(0..M): an upper bound on the best coverage of k markers on face f alone (exact by HiGHS
    for k ≤ k_max where it finishes), made subadditive and capped by the face's total."""
    out = {}
    for f, (a, b) in _face_blocks(face_of_col).items():
        keep = np.zeros(len(face_of_col), dtype=bool)
        keep[a:b] = True
        sub = restrict_columns(model, keep)
        U = np.zeros(M + 1)
        Wf = float(sub.weight.sum())
        for k in range(1, min(k_max, M) + 1):
            if k >= sub.n_cols:
                U[k:] = Wf
                break
            if k == 1:
                U[1] = float((sub.matrix().T @ sub.weight).max())
                continue
            h, _ = build_highs(sub, k)
            h.setOptionValue("output_flag", False)
            h.setOptionValue("time_limit", time_limit)
            h.setOptionValue("threads", 1)
            h.run()
            info = h.getInfo()
            U[k] = max(float(info.mip_dual_bound), float(info.objective_function_value))
        for k in range(2, M + 1):  # U(k) ≤ min over splits; fills k > k_max
            cap = min([U[j] + U[k - j] for j in range(1, k)] + [Wf])
            U[k] = cap if (k > k_max or U[k] == 0.0) else min(U[k], cap)
        out[f] = np.maximum.accumulate(np.minimum(U, Wf))
    return out


def _envelope(U: np.ndarray) -> list[tuple[float, float]]:
    """The concave envelope of the points (k, U[k]) as (slope, intercept) segments."""
    hull = []
    for k, u in enumerate(U):
        while len(hull) >= 2:
            (k1, u1), (k2, u2) = hull[-2], hull[-1]
            if (u2 - u1) * (k - k1) <= (u - u1) * (k2 - k1):
                hull.pop()
            else:
                break
        hull.append((k, u))
    return [((u2 - u1) / (k2 - k1), u1 - (u2 - u1) / (k2 - k1) * k1) for (k1, u1), (k2, u2) in zip(hull, hull[1:])]


def add_face_rows(h, layout, model, face_of_col, U):
    """The face rows (module docstring) added to ``h`` (prefix form): new columns v_rf."""
    import highspy

    z0, y0 = layout["z"], layout["Y"]
    blocks = _face_blocks(face_of_col)
    # split runs at face boundaries
    pieces = []  # (row, face, a, b)
    for r, a, b in zip(model.run_row, model.run_first, model.run_stop):
        while a < b:
            f = int(face_of_col[a])
            stop = min(b, blocks[f][1])
            pieces.append((int(r), f, int(a), int(stop)))
            a = stop
    pieces = np.array(pieces, dtype=np.int64)
    keys, inv = np.unique(pieces[:, 0] * (max(blocks) + 1) + pieces[:, 1], return_inverse=True)
    key_row, key_face = keys // (max(blocks) + 1), keys % (max(blocks) + 1)
    n0 = h.getNumCol()
    nv = len(keys)
    h.addVars(nv, np.zeros(nv), np.ones(nv))
    # v_k − Σ_pieces (Y_b − Y_a) ≤ 0, as one CSR block: [v_k, Y_b..., Y_a...]
    order = np.argsort(inv, kind="stable")
    counts = np.bincount(inv, minlength=nv)
    per = 1 + 2 * counts
    ptr = np.r_[0, np.cumsum(per)]
    idx = np.empty(ptr[-1], dtype=np.int32)
    val = np.empty(ptr[-1])
    idx[ptr[:-1]], val[ptr[:-1]] = n0 + np.arange(nv), 1.0
    sp = pieces[order]
    rank = np.arange(len(sp)) - np.r_[0, np.cumsum(counts)][inv[order]]
    pos = ptr[inv[order]] + 1 + 2 * rank
    idx[pos], val[pos] = y0 + sp[:, 3], -1.0
    idx[pos + 1], val[pos + 1] = y0 + sp[:, 2], 1.0
    h.addRows(nv, np.full(nv, -highspy.kHighsInf), np.zeros(nv), len(idx), ptr[:-1].astype(np.int32), idx, val)
    # z_r − Σ_f v_rf ≤ 0
    korder = np.argsort(key_row, kind="stable")
    kc = np.bincount(key_row, minlength=model.n_rows)
    ptr = np.r_[0, np.cumsum(1 + kc)]
    idx = np.empty(ptr[-1], dtype=np.int32)
    val = -np.ones(ptr[-1])
    idx[ptr[:-1]], val[ptr[:-1]] = z0 + np.arange(model.n_rows), 1.0
    rank = np.arange(nv) - np.r_[0, np.cumsum(kc)][key_row[korder]]
    idx[ptr[key_row[korder]] + 1 + rank] = n0 + korder
    R = model.n_rows
    h.addRows(R, np.full(R, -highspy.kHighsInf), np.zeros(R), len(idx), ptr[:-1].astype(np.int32), idx, val)
    # Σ_r w_r v_rf − slope·(Y_stop − Y_first) ≤ intercept, per envelope segment
    n_rows = 0
    for f, (a, b) in blocks.items():
        ks = np.flatnonzero(key_face == f)
        wk = model.weight[key_row[ks]]
        for slope, icpt in _envelope(U[f]):
            idx = np.r_[n0 + ks, y0 + b, y0 + a].astype(np.int32)
            h.addRow(-highspy.kHighsInf, icpt, len(idx), idx, np.r_[wk, -slope, slope])
            n_rows += 1
    return nv, n_rows


def _fractional_sets(face_of_col, start, x):
    """The most fractional cell, face count and 0.5 m window count: (kind, a, b) column ranges."""
    frac = lambda v: np.abs(v - np.floor(v) - 0.5)  # noqa: E731  0 = most fractional
    c = int(np.argmin(frac(x)))
    out = {"cell": (c, c + 1)}
    blocks = _face_blocks(face_of_col)
    fs = max(blocks.items(), key=lambda kv: -frac(x[kv[1][0]:kv[1][1]].sum()))
    out["face"] = fs[1]
    best, arg = 1.0, None
    P = np.r_[0.0, np.cumsum(x)]
    for f, (a, b) in blocks.items():
        i = np.arange(a, b)
        j = a + np.searchsorted(start[a:b], start[i] + WINDOW_M, side="left")
        v = frac(P[j] - P[i])
        k = int(np.argmin(v))
        if v[k] < best and j[k] - i[k] >= 2:
            best, arg = v[k], (int(i[k]), int(j[k]))
    out["window"] = arg
    return out


def _branch(model, M, y0, a, b, xsum, rows_extra=()):
    """Max of the two children's LP bounds for the dichotomy Σ_{a≤c<b} x_c ≤ ⌊s⌋ | ≥ ⌈s⌉."""
    vals, secs = [], 0.0
    for lo, hi in ((-np.inf, np.floor(xsum)), (np.ceil(xsum), np.inf)):
        h, _ = build_highs(model, M, prefix=True)
        _add_rows(h, list(rows_extra) + [(lo, hi, [y0 + b, y0 + a], [1.0, -1.0])])
        v, _, s = _lp(h)
        vals.append(v if h.getModelStatus().name in ("kOptimal",) else -np.inf)
        secs += s
    return max(vals), secs


SECTIONS = ("separation", "face_rows", "branch", "node", "engine")


def run_case(path: str, M: int, best: float, face_k: int, engine_time: float = 0.0, sections=SECTIONS) -> dict:
    sc = mo.load_scenario(path)
    W = float(mo.site_of(sc).poses.weight.sum())
    cand, cstart, cend = relaxed_cells(sc)
    model = reduce_cover(cand, dominance=False)
    assert np.array_equal(model.columns, np.arange(len(cand)))  # no dominance: every column kept, in order
    face, start, end = cand.face, cstart, cend
    h, layout = build_highs(model, M, prefix=True)
    y0 = layout["Y"]
    lp, col, t_lp = _lp(h)
    x = col[: model.n_cols]
    u = np.clip(np.abs(np.asarray(h.getSolution().row_dual[: model.n_rows])), 0, model.weight)
    D, g = lagrangian_bound(model, M, u)
    best_w = best * W
    closed = lambda b: (lp - b) / (lp - best_w) if lp > best_w else float("nan")  # noqa: E731
    row = {"model": path, "M": M, "cells": len(cand), "best": best, "lp": lp / W, "lp_s": round(t_lp, 2),
           "lagrangian": D / W}
    print(json.dumps(row), flush=True)

    sep = sc.markers.min_separation_m
    if "separation" in sections:
        row["separation"] = None  # no separation: nothing to put back
        if sep > 0:
            rows = separation_rows(face, start, end, sep, y0)
            h2, _ = build_highs(model, M, prefix=True)
            _add_rows(h2, rows)
            v, _, s = _lp(h2)
            row["separation"] = {"rows": len(rows), "bound": v / W, "closed": closed(v), "s": round(s, 2)}
        print(json.dumps({"separation": row["separation"]}), flush=True)
    if "face_rows" in sections:
        row["face_rows"] = _face_rows(cand, model, face, face_k, M, W, closed)
        print(json.dumps({"face_rows": row["face_rows"]}), flush=True)
    sets = _fractional_sets(face, start, x)
    if "branch" in sections:
        row["branch"] = _branching(model, M, y0, x, sets, W, closed)
        print(json.dumps({"branch": row["branch"]}), flush=True)
    if "node" in sections:
        row["node"] = _node(model, M, sets["cell"][0], D, g, W)
        print(json.dumps({"node": row["node"]}), flush=True)
    if "engine" in sections and engine_time > 0:
        row["engine"] = _engine(cand, model, M, D, g, best_w, engine_time, lp, W, closed)
        print(json.dumps({"engine": row["engine"]}), flush=True)
    return row


def _face_rows(cand, model, face, face_k, M, W, closed):
    t = time.perf_counter()
    U = face_values(model, face, face_k, M)
    t_faces = time.perf_counter() - t
    h3, lay3 = build_highs(model, M, prefix=True)
    nv, nr = add_face_rows(h3, lay3, model, face, U)
    v, _, s = _lp(h3)
    return {"faces": len(U), "new_columns": nv, "rows": nr, "bound": v / W, "closed": closed(v),
            "lp_s": round(s, 2), "face_mips_s": round(t_faces, 1)}


def _branching(model, M, y0, x, sets, W, closed):
    out = {}
    for kind, ab in sets.items():
        if ab is None:
            continue
        a, b = ab
        v, s = _branch(model, M, y0, a, b, float(x[a:b].sum()))
        out[kind] = {"columns": b - a, "value": float(x[a:b].sum()), "bound": v / W, "closed": closed(v),
                     "s": round(s, 2)}
    return out


def _node(model, M, c, D, g, W):
    """The child x_c = 1 of the most fractional cell, four ways (module docstring)."""
    nodes = {}
    h4, _ = build_highs(model, M, prefix=True)
    h4.changeColBounds(c, 1.0, 1.0)
    v, _, s = _lp(h4)
    nodes["ipm_prefix"] = {"bound": v / W, "s": round(s, 2)}
    h5, _ = build_highs(model, M, prefix=False)
    h5.changeColBounds(c, 1.0, 1.0)
    v, _, s = _lp(h5)
    nodes["ipm_plain"] = {"bound": v / W, "s": round(s, 2)}
    h6, _ = build_highs(model, M, prefix=True)
    _, _, s_root = _lp(h6, crossover=True)
    h6.changeColBounds(c, 1.0, 1.0)
    h6.setOptionValue("solver", "simplex")
    h6.setOptionValue("simplex_strategy", 1)  # dual simplex, from the root's basis
    t = time.perf_counter()
    h6.run()
    nodes["dual_simplex_warm"] = {"bound": h6.getInfo().objective_function_value / W,
                                  "s": round(time.perf_counter() - t, 2), "root_with_crossover_s": round(s_root, 2)}
    t = time.perf_counter()
    Dc = column_bounds(D, g, M)[c]
    nodes["lagrangian_parent_duals"] = {"bound": float(Dc) / W, "s": round(time.perf_counter() - t, 4)}
    return {"cell": c, **nodes}


def _engine(cand, model, M, D, g, best_w, engine_time, lp, W, closed):
    """SCIP on the columns reduced-cost fixing keeps (as the library runs it), with and without face
    counts. Its bound is the lesser of D(u) and the engine's over the kept columns (or the largest
    D_c of a dropped one), as continuous_bound reports it."""
    from markeropt.solvers.benders import integrality_margin
    from markeropt.solvers.greedy import greedy_swap
    from markeropt.solvers.scip_bc import scip_branch_and_cut

    Dc = column_bounds(D, g, M)
    keep = Dc >= best_w + 1.0 - integrality_margin(model.total_weight)
    dropped = float(Dc[~keep].max()) if (~keep).any() else 0.0
    out_all = {"time_limit": engine_time, "kept_columns": int(keep.sum())}
    if keep.sum() < M:  # fixing leaves too few columns to beat the best layout: D(u) and the dropped D_c decide
        return out_all
    sub_model = restrict_columns(model, keep)
    start_cols = greedy_swap(sub_model, M)
    for name, window in (("windows of 8", 8), ("windows of 8 + face counts", (8, 1_000_000))):
        t = time.perf_counter()
        out = scip_branch_and_cut(sub_model, M, start=start_cols, time_limit=engine_time,
                                  faces=cand.face[sub_model.columns], window=window, threads=1)
        b = max(min(D, max(float(out.bound), dropped)), best_w)
        out_all[name] = {"status": out.status, "bound": b / W, "closed": closed(b), "nodes": out.nodes,
                         "s": round(time.perf_counter() - t, 1)}
    return out_all


def table(report: dict) -> str:
    out = ["| case | cells | best | LP | separation rows | face rows | branch: cell | branch: face | branch: window |",
           "|---|---|---|---|---|---|---|---|---|"]

    def cell(d):
        return "—" if not d else f"{d['bound']:.5f} ({100 * d['closed']:.1f} %)"

    for r in report["rows"]:
        b = r["branch"]
        out.append(f"| {Path(r['model']).stem} M = {r['M']} | {r['cells']} | {r['best']:.5f} | {r['lp']:.5f} | "
                   f"{cell(r['separation'])} | {cell(r['face_rows'])} | {cell(b.get('cell'))} | {cell(b.get('face'))} | "
                   f"{cell(b.get('window'))} |")
    out += ["", "| case | child LP, IPM prefix | IPM plain | dual simplex warm | D_c(u), parent duals |",
            "|---|---|---|---|---|"]
    for r in report["rows"]:
        n = r["node"]
        out.append(f"| {Path(r['model']).stem} M = {r['M']} | " + " | ".join(
            f"{n[k]['bound']:.5f} in {n[k]['s']:g} s" for k in ("ipm_prefix", "ipm_plain", "dual_simplex_warm",
                                                                 "lagrangian_parent_duals")) + " |")
    engines = [r for r in report["rows"] if r.get("engine", {}).get("windows of 8")]
    if engines:
        out += ["", "| case | SCIP on the fixed cells | kept cells | windows of 8 | windows of 8 + face counts |", "|---|---|---|---|---|"]
        for r in engines:
            e = r["engine"]
            out.append(f"| {Path(r['model']).stem} M = {r['M']} | {e['time_limit']:g} s | {e['kept_columns']} | " + " | ".join(
                f"{e[k]['bound']:.5f} ({100 * e[k]['closed']:.1f} %, {e[k]['nodes']} nodes)"
                for k in ("windows of 8", "windows of 8 + face counts")) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="models/room1.toml:6,8,10;models/room2.toml:8,10")
    ap.add_argument("--face-k", type=int, default=4)
    ap.add_argument("--engine-time", type=float, default=120.0, help="seconds for each engine run (0: none)")
    ap.add_argument("--sections", default=",".join(SECTIONS), help=f"which experiments ({', '.join(SECTIONS)})")
    ap.add_argument("--reference", type=Path, default=Path("benchmarks/continuous.json"),
                    help="the run whose printed coverages are the reference level")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--table", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.table:
        print(table(json.loads(args.table.read_text())))
        return 0
    ref = {(r["model"], r["M"]): r["continuous"]["coverage"] for r in json.loads(args.reference.read_text())["rows"]}
    report = {"face_k": args.face_k, "window_m": WINDOW_M, "engine_time": args.engine_time, "rows": []}
    for part in args.cases.split(";"):
        path, ms = part.split(":")
        for M in map(int, ms.split(",")):
            best = ref.get((path, M))
            if best is None:  # not in the reference run: the default path's printed layout, here
                best = mo.solve_placement(mo.load_scenario(path), M, time_limit=60.0, threads=1).coverage
            report["rows"].append(run_case(path, M, best, args.face_k, args.engine_time,
                                          tuple(args.sections.split(","))))
            if args.json:
                write_atomic(args.json, json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
