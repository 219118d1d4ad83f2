"""The filters' updates against the exact Bayesian update of the same Gaussian prior.

    python -m research.exact_updates [--runs 400] [--draws 100000] [--seed 9]
    python -m research.exact_updates --along room1:2 --steps 21 22 23 24 26 28 30 --runs 200

For each [[trajectory]] of models/room1.toml and room2.toml whose first pose sees a marker of the
study's layout (docs/img/layout_ROOM.json), ``--runs`` first fixes: the initial estimate drawn
from the paper's P0 around the true state, the pixels of the markers in view with R = 1 px², then

* ``exact`` — :func:`research.exact_update.exact_update` (importance sampling over the
  pose, the rest by the prior's regression; its proposal centred on the ``implicit, 2nd`` update);
* ``implicit, 2nd`` — the library's implicit second-order update (the study's most consistent option);
* ``EKF`` — the paper's update (z − h(s), one linearisation).

Printed per flight and update: the NEES's mean and variance over the runs (a χ²(6) variable has
6 and 12) and the probability that the mean of 50 runs — what the study's band test looks at — lies
inside its 95 % band [χ²₃₀₀(0.025), χ²₃₀₀(0.975)] / 50, by resampling the runs. For the exact
posterior E[NEES] = 6 whatever its shape; its variance, and so the band's hit rate, is that of a
Gaussian only if the posterior is one. ≈ 9 minutes with the defaults (docs/localization.md).

``--along ROOM:J --steps K …`` flies trajectory J of ROOM with the study's layout and the IMU filter
with the implicit second-order update (``--runs`` runs, the study's seeds) and, at each step K,
compares three NEES means over the runs: the filter's prior (its prediction), its posterior, and
the exact update of that Gaussian prior by the same pixels. If the prior is right in its first two
moments (NEES ≈ 6) and the exact update of it is no better than the filter's, the update is not
what is wrong: the information is in the shape of the belief a Gaussian drops. ≈ 30 s per step
at 200 runs (more with two markers in view).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from scipy import stats

import markeropt as mo
from markeropt.io.layout_file import read_layout
from markeropt.localization import FilterSettings, sample_trajectory
from research.exact_update import exact_update
from markeropt.localization.models import marker_pixel, wrap_angle
from markeropt.localization.simulate import make_filter, marker_set, visible_markers

ROOT = Path(__file__).resolve().parents[1]
UPDATES = {"implicit, 2nd": FilterSettings(measurement="implicit", second_order=True), "EKF": FilterSettings(measurement="pixel")}


def nees(m, C, s):
    e = m - s
    e[4] = wrap_angle(e[4])
    return float(e @ np.linalg.solve(C, e))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=400)
    ap.add_argument("--draws", type=int, default=100_000, help="importance samples per exact update")
    ap.add_argument("--seed", type=int, default=9)
    ap.add_argument("--along", metavar="ROOM:J", help="step by step along trajectory J of ROOM instead")
    ap.add_argument("--steps", type=int, nargs="+", default=[21, 22, 23, 24, 26, 28, 30], metavar="K")
    args = ap.parse_args(argv)
    if args.along:
        return along(args.along, args.steps, args.runs, args.draws)
    lo, hi = stats.chi2.ppf([0.025, 0.975], 6 * 50) / 50
    boot = np.random.default_rng(args.seed)
    print(f"{args.runs} first fixes per flight; NEES mean / variance (χ²(6): 6 / 12) / P(mean of 50 runs inside its 95 % band)")
    print(f"{'room':<6} {'flight':<24} {'n':>2} " + " ".join(f"{name:>24}" for name in ("exact", *UPDATES)) + "  min ESS")
    for room in ("room1", "room2"):
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        ms = marker_set(sc, read_layout(ROOT / "docs" / "img" / f"layout_{room}.json"))
        pixel = marker_pixel(sc.camera.focal_px)
        filters = {name: make_filter(sc, st) for name, st in UPDATES.items()}
        P0, R = FilterSettings(measurement="pixel").P0, FilterSettings(measurement="pixel").R_px2
        for j, tr in enumerate(sc.trajectories):
            g = sample_trajectory(tr, 1.0)
            seen = visible_markers(sc, ms, g.xy[:1], g.yaw[:1])[0]
            if not seen.any():
                continue
            X, s0 = ms.xy[seen], g.s[0]
            out = {name: [] for name in ("exact", *UPDATES)}
            ess = []
            for r in range(args.runs):
                rng = np.random.default_rng([args.seed, r, j])
                x0 = s0 + np.linalg.cholesky(P0) @ rng.standard_normal(6)
                z = np.array([float(pixel.h(s0, Xi)) for Xi in X]) + math.sqrt(R) * rng.standard_normal(len(X))
                post = {}
                for name, ekf in filters.items():
                    ekf.reset(x0, P0)
                    ekf.update(z, X)
                    post[name] = (ekf.x.copy(), ekf.P.copy())
                m, C, n_eff = exact_update(pixel, x0, P0, z, X, R, post["implicit, 2nd"], draws=args.draws, rng=rng)
                ess.append(n_eff)
                out["exact"].append(nees(m, C, s0))
                for name, (mu, P) in post.items():
                    out[name].append(nees(mu, P, s0))
            cells = []
            for name, v in out.items():
                v = np.array(v)
                means = boot.choice(v, (4000, 50)).mean(axis=1)
                cells.append(f"{v.mean():6.2f} {v.var():7.1f} {np.mean((means >= lo) & (means <= hi)):6.3f}")
            print(f"{room:<6} {tr.name[:24]:<24} {len(X):>2} " + " ".join(f"{c:>24}" for c in cells) + f"  {min(ess):7.0f}",
                  flush=True)


def along(spec: str, steps, runs: int, draws: int) -> None:
    """NEES means of the filter's prior, its posterior and the exact update of its prior, per step."""
    room, j = spec.split(":")
    j = int(j)
    from research.update_prototypes import SETTINGS as st, Updates, _flight_inputs  # the study's flight, draw by draw

    sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
    ms = marker_set(sc, read_layout(ROOT / "docs" / "img" / f"layout_{room}.json"))
    g = sample_trajectory(sc.trajectories[j], st.dt)
    vis = visible_markers(sc, ms, g.xy, g.yaw)
    up = Updates(sc, st)
    pixel, ekf = marker_pixel(sc.camera.focal_px), up.ekf
    steps = [k for k in steps if vis[k].any()]
    out = {k: {"prior": [], "filter": [], "exact": []} for k in steps}
    for r in range(runs):
        rng = np.random.default_rng([0, r, j])  # the study's seeds
        x0, h, ptr, m_idx, us, Us = _flight_inputs(ms, g, rng, vis, up)
        ekf.reset(x0, st.P0)
        for k in range(max(steps) + 1):
            if k:
                ekf.U = Us[k - 1]
                ekf.predict(us[k - 1])
            prior = (ekf.x.copy(), ekf.P.copy())
            a, b = ptr[k], ptr[k + 1]
            z = h[a:b] + math.sqrt(st.R_px2) * rng.standard_normal(b - a)
            if b > a:
                X = ms.xy[m_idx[a:b]]
                ekf.update(z, X)
                if k in out:
                    post = (ekf.x.copy(), ekf.P.copy())
                    m, C, _ = exact_update(pixel, *prior, z, X, st.R_px2, post, draws=draws,
                                           rng=np.random.default_rng([1, r, k]))
                    for name, (mu, P) in (("prior", prior), ("filter", post), ("exact", (m, C))):
                        out[k][name].append(nees(mu, P, g.s[k]))
    print(f"{room} {g.name}: {runs} runs; NEES mean (± standard error) of the filter's prior, its update, the exact update of its prior")
    for k in steps:
        ranges = ", ".join(f"{np.hypot(*(ms.xy[i] - g.xy[k])):.2f}" for i in np.flatnonzero(vis[k]))
        cells = "  ".join(f"{name} {np.mean(v):5.2f} ± {np.std(v) / math.sqrt(len(v)):.2f}" for name, v in out[k].items())
        print(f"  step {k:3d}  markers at {ranges:<12} m   {cells}", flush=True)


if __name__ == "__main__":
    main()
