"""The first fix of every study flight: the filters' updates against the exact Bayesian posterior.

    /work/venv/bin/python benchmarks/first_fix_exact.py [--runs 400] [--draws 100000] [--seed 9]

For each [[trajectory]] of models/room1.toml and room2.toml whose first pose sees a marker of the
study's layout (docs/img/layout_ROOM.json), ``--runs`` first fixes: the initial estimate drawn
from the paper's P0 around the true state, the pixels of the markers in view with R = 1 px², then

* ``exact`` — :func:`markeropt.localization.exact_update.exact_update` (importance sampling over the
  pose, the rest by the prior's regression; its proposal centred on the ``implicit, 2nd`` update);
* ``implicit, 2nd`` — the library's implicit second-order update (the study's consistent option);
* ``EKF`` — the paper's update (z − h(s), one linearisation).

Printed per flight and update: the NEES's mean and variance over the runs (a χ²(6) variable has
6 and 12) and the probability that the mean of 50 runs — what the study's band test looks at — lies
inside its 95 % band [χ²₃₀₀(0.025), χ²₃₀₀(0.975)] / 50, by resampling the runs. For the exact
posterior E[NEES] = 6 whatever its shape; its variance, and so the band's hit rate, is that of a
Gaussian only if the posterior is one. ≈ 9 minutes with --draws 100000 (docs/localization.md).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from scipy import stats

import markeropt as mo
from markeropt.layout import read_layout
from markeropt.localization import FilterSettings, sample_trajectory
from markeropt.localization.exact_update import exact_update
from markeropt.localization.models import marker_pixel, wrap_angle
from markeropt.localization.simulate import make_filter, marker_set, visible_markers

ROOT = Path(__file__).resolve().parents[1]
UPDATES = {"implicit, 2nd": FilterSettings(measurement="implicit", second_order=True), "EKF": FilterSettings()}


def nees(m, C, s):
    e = m - s
    e[4] = wrap_angle(e[4])
    return float(e @ np.linalg.solve(C, e))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=400)
    ap.add_argument("--draws", type=int, default=100_000, help="importance samples per exact update")
    ap.add_argument("--seed", type=int, default=9)
    args = ap.parse_args(argv)
    lo, hi = stats.chi2.ppf([0.025, 0.975], 6 * 50) / 50
    boot = np.random.default_rng(args.seed)
    print(f"{args.runs} first fixes per flight; NEES mean / variance (χ²(6): 6 / 12) / P(mean of 50 runs inside its 95 % band)")
    print(f"{'room':<6} {'flight':<24} {'n':>2} " + " ".join(f"{name:>24}" for name in ("exact", *UPDATES)) + "  min ESS")
    for room in ("room1", "room2"):
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        ms = marker_set(sc, read_layout(ROOT / "docs" / "img" / f"layout_{room}.json"))
        pixel = marker_pixel(sc.camera.focal_px)
        filters = {name: make_filter(sc, st) for name, st in UPDATES.items()}
        P0, R = FilterSettings().P0, FilterSettings().R_px2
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


if __name__ == "__main__":
    main()
