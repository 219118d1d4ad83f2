"""Where the root gap of the covering MILP comes from, and what two families of valid inequalities
close of it (issue 19, item 2; docs/placement.md, "Stronger bounds").

    python -m research.root_gap [--rooms room1,room2] [--M 6,8,10] [--rounds 30] [--json out.json]

The covering model over the slots (paper eqs. 12–13, reduced: formulations/cover.py) is

    max Σ_r w_r z_r   s.t.   z_r ≤ Σ_{c∈S_r} x_c,   Σ_c x_c ≤ M,   0 ≤ x, z ≤ 1,

whose LP value is the root bound of every engine (the group Benders cuts of solvers/benders.py are
tangents of the same concave function, so they converge to it). Per instance this prints:

1. **The root gap**: LP bound − best layout known (multi-start swap, 24 starts, or better when
   ``--best`` names a JSON of certified optima, as benchmarks/engines.json), in weight units and
   as a share of the best layout.
2. **Single-run rows are integral.** S_r of a row with one run is an interval of consecutive
   columns, and the budget row Σ x ≤ M is an interval too (all columns). A matrix whose rows are
   intervals is totally unimodular, and appending the unit columns of z (and the bounds) keeps it
   so. So the LP over the single-run rows alone has an integral optimal vertex: this is checked
   (largest distance of the simplex's x from an integer), and the gap of that LP is 0. What is
   left of the root gap is carried by rows that see two or more runs (two walls, or two stretches
   of one wall). Inequalities "specific to runs of consecutive slots" cannot tighten the
   single-run block: its LP is already its convex hull.
3. **Submodular inequalities** (Nemhauser & Wolsey 1981, the family Ahmed & Atamtürk,
   Math. Prog. 128 (2011), lift): with f(T) = Σ_r w_r [S_r ∩ T ≠ ∅] and ρ_j(S) = f(S ∪ {j}) − f(S),

       Σ_r w_r z_r ≤ f(S) + Σ_{j∉S} ρ_j(S) x_j − Σ_{j∈S} ρ_j(V ∖ {j}) (1 − x_j)

   is valid for every set S (at every 0/1 x, z at most the coverage). Separated at the LP point x̄
   from the sets S: the top-M columns of x̄, each one swap-improved (solvers/greedy.py), and the
   best layout known; ``--rounds`` rounds of LP + separation. Printed: the bound after the rounds,
   the share of the root gap they close, the cuts added.
4. **Capped submodular inequalities** (a lifting of 3 that the budget row makes strong): for any
   k, with ρ_(1) ≥ ρ_(2) ≥ … the sorted marginals outside S,

       Σ_r w_r z_r ≤ f(S) + Σ_{j∉S} min(ρ_j(S), ρ_(k)) x_j + Σ_{i<k} (ρ_(i) − ρ_(k))
                     − Σ_{j∈S} ρ_j(V ∖ {j}) (1 − x_j)

   is valid (for any T, Σ_{j∈T∖S} (ρ_j − ρ_(k))⁺ ≤ Σ_{i<k} (ρ_(i) − ρ_(k))). Each coefficient is
   at most ρ_(k), so with Σ x ≤ M an LP point spread thin over many columns is held to
   f(S) + (the k largest marginals) + ρ_(k)(M − k) instead of f(S) + Σ ρ_j x̄_j. Separated like 3,
   every k = 0..M tried, the most violated added.

Run time: about a minute per instance (room1 and room2, M = 6, 8, 10: ≈ 6 min on one core).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

import markeropt as mo
from markeropt.candidates.candidates import slot_candidates
from markeropt.formulations.cover import CoverModel, reduce_cover
from markeropt.solvers.greedy import greedy_swap, multi_start_swap, swap_search

ROOT = Path(__file__).resolve().parent.parent


def lp_bound(A: sp.csr_matrix, w: np.ndarray, M: int, cuts=()) -> tuple[float, np.ndarray, np.ndarray]:
    """The covering LP over the rows of ``A`` (plus cuts (a, b, const): Σ w z − a·x ≤ const).
    Returns (value, x, z) at the simplex's optimal vertex."""
    R, C = A.shape
    rows = [sp.hstack([-A, sp.identity(R)]), sp.csr_matrix(np.r_[np.ones(C), np.zeros(R)])]
    rhs = [np.zeros(R), [M]]
    for a, const in cuts:
        rows.append(sp.csr_matrix(np.r_[-a, w]))
        rhs.append([const])
    res = linprog(np.r_[np.zeros(C), -w], A_ub=sp.vstack(rows).tocsc(), b_ub=np.concatenate(rhs),
                  bounds=(0.0, 1.0), method="highs-ds")  # dual simplex: an optimal vertex
    if res.status != 0:
        raise RuntimeError(res.message)
    return -float(res.fun), res.x[:C], res.x[C:]


def marginals(A: sp.csr_matrix, w: np.ndarray, S) -> tuple[float, np.ndarray, np.ndarray]:
    """f(S); ρ_j(S) for every j (0 on S); ρ_j(V ∖ {j}) for every j: the weight of the rows that j alone
    sees (used for j in S: it is at most ρ_j(S ∪ T ∖ {j}) for every T, which keeps the cut valid)."""
    x = np.zeros(A.shape[1])
    x[np.asarray(S, dtype=np.int64)] = 1.0
    views = A @ x
    f = float(w[views > 0.5].sum())
    At = A.T.tocsr()
    gain = At @ (w * (views < 0.5))
    gain[x > 0.5] = 0.0
    deg = np.asarray(A.sum(axis=1)).ravel()
    only = At @ (w * (deg == 1))  # rows that column j alone sees: ρ_j(V ∖ {j})
    return f, gain, only


def nw_cut(A, w, S) -> tuple[np.ndarray, float]:
    """The submodular inequality of S as (a, const): Σ w z ≤ const + a·x."""
    f, gain, only = marginals(A, w, S)
    a = gain.copy()
    inS = np.zeros(A.shape[1], dtype=bool)
    inS[np.asarray(S, dtype=np.int64)] = True
    a[inS] = only[inS]
    return a, f - float(only[inS].sum())


def lifted_cuts(A, w, S, M) -> list[tuple[np.ndarray, float]]:
    """The capped pieces of the submodular inequality of S, one per k = 0..M."""
    f, gain, only = marginals(A, w, S)
    inS = np.zeros(A.shape[1], dtype=bool)
    inS[np.asarray(S, dtype=np.int64)] = True
    rho = np.sort(gain[~inS])[::-1]
    out = []
    for k in range(0, min(M, len(rho) - 1) + 1):
        a = np.minimum(gain, rho[k])
        a[inS] = only[inS]
        out.append((a, f - float(only[inS].sum()) + float(np.sum(rho[:k] - rho[k]))))
    return out


def separate(A, w, M, rounds, best_cols, family, x0) -> tuple[float, int]:
    """``rounds`` of LP + separation of ``family`` ("nw" or "lifted") from the LP point; (bound, cuts)."""
    cuts, x, value = [], x0, None
    tried = set()
    model = _model(A, w)
    for _ in range(rounds):
        sets = [np.argsort(-x)[:M], swap_search(model, np.argsort(-x)[:M], max_rounds=20), best_cols]
        added = 0
        for S in sets:
            key = tuple(sorted(map(int, S)))
            if key in tried:
                continue
            tried.add(key)
            pieces = [nw_cut(A, w, S)] if family == "nw" else lifted_cuts(A, w, S, M)
            viol = [(w @ _z(A, x) - const - a @ x, (a, const)) for a, const in pieces]
            v, cut = max(viol, key=lambda t: t[0])
            if v > 1e-6 * w.sum():
                cuts.append(cut)
                added += 1
        if not added:
            break
        value, x, _ = lp_bound(A, w, M, cuts)
    return value, len(cuts)


def _z(A, x):
    return np.minimum(1.0, A @ x)


def _model(A, w) -> CoverModel:
    """A CoverModel of (A, w) for swap_search: each non-zero one run of one column."""
    A = A.tocsr()
    row = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
    return CoverModel(weight=w, run_row=row, run_first=A.indices, run_stop=A.indices + 1,
                      columns=np.arange(A.shape[1]), conflicts=np.empty((0, 2), dtype=np.int64),
                      row_of_pose=np.arange(A.shape[0]), total_weight=float(w.sum()))


def study(room: str, M: int, rounds: int, best: dict) -> dict:
    sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
    model = reduce_cover(slot_candidates(sc))
    A, w, W = model.matrix().tocsr(), model.weight, model.total_weight
    t = time.perf_counter()
    best_cols = multi_start_swap(model, M, starts=24, start=greedy_swap(model, M))
    lb = model.covered_weight(best_cols)
    known = best.get((room, M))
    lb_known = max(lb, known * W) if known is not None else lb
    root, x0, _ = lp_bound(A, w, M)
    gap = root - lb_known
    n_runs = np.bincount(model.run_row, minlength=model.n_rows)
    single = n_runs == 1
    As, ws = A[single], w[single]
    v1, x1, _ = lp_bound(As, ws, M)
    frac = float(np.max(np.abs(x1 - np.round(x1)))) if len(x1) else 0.0
    ip1 = _model(As, ws).covered_weight(np.flatnonzero(x1 > 0.5))
    nw, n_nw = separate(A, w, M, rounds, best_cols, "nw", x0)
    lifted, n_lift = separate(A, w, M, rounds, best_cols, "lifted", x0)
    nw = root if nw is None else nw
    lifted = root if lifted is None else lifted
    row = {"room": room, "M": M, "rows": int(model.n_rows), "cols": int(model.n_cols),
           "multi_run_weight_share": float(w[~single].sum() / W), "best_layout": lb_known / W,
           "best_layout_certified": known is not None and known * W >= lb - 1e-9, "root_bound": root / W,
           "root_gap_weight": gap, "root_gap_rel": gap / lb_known,
           "single_run_lp": v1 / W, "single_run_x_fractionality": frac, "single_run_lp_minus_ip": (v1 - ip1),
           "nw_bound": nw / W, "nw_cuts": n_nw, "nw_gap_closed": (root - nw) / gap if gap > 0 else 0.0,
           "lifted_bound": lifted / W, "lifted_cuts": n_lift,
           "lifted_gap_closed": (root - lifted) / gap if gap > 0 else 0.0, "time_s": time.perf_counter() - t}
    print(f"{room} M={M:2d}: root {100 * root / W:.3f} %, best {100 * lb_known / W:.3f} %, root gap "
          f"{gap:.0f} w ({100 * gap / lb_known:.2f} %); single-run rows ({100 * (1 - row['multi_run_weight_share']):.0f} % "
          f"of the weight): LP − IP {row['single_run_lp_minus_ip']:.2g} w, x off integral by {frac:.1e}; "
          f"NW cuts close {100 * row['nw_gap_closed']:.2f} % ({n_nw} cuts), lifted {100 * row['lifted_gap_closed']:.2f} % "
          f"({n_lift} cuts); {row['time_s']:.0f} s", flush=True)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rooms", default="room1,room2")
    ap.add_argument("--M", default="6,8,10")
    ap.add_argument("--rounds", type=int, default=30)
    ap.add_argument("--best", help="JSON rows {room, M, <engine>: {status, coverage}} of certified optima")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    best = {}
    if args.best:
        for r in json.loads(Path(args.best).read_text()):
            for v in r.values():
                if isinstance(v, dict) and v.get("status") == "optimal":
                    best[(r["room"], r["M"])] = max(best.get((r["room"], r["M"]), 0.0), v["coverage"])
    rows = [study(room, M, args.rounds, best) for room in args.rooms.split(",") for M in map(int, args.M.split(","))]
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
