"""How the choice of Q (the paper gives none) changes the flight study — on layouts that are not the
one under test (random and even), so that Q is not tuned to the certified layout.

    python -m research.q_sensitivity [--room room1] [--M 10] [--runs 10]

Prints, for every (σ_a, σ_α) of the white-acceleration Q, the fraction of flights that lose track
(> 1 m) and the median position error, for the random and the even layout, constant-velocity model.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import markeropt as mo
from markeropt.localization import FilterSettings, even_layout, run_study, sample_trajectory

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--room", default="room1")
    ap.add_argument("--M", type=int, default=10)
    ap.add_argument("--runs", type=int, default=10)
    args = ap.parse_args(argv)
    sc = mo.load_scenario(ROOT / "models" / f"{args.room}.toml")
    truths = [sample_trajectory(t) for t in sc.trajectories]
    markers = even_layout(sc, args.M)  # only its M matters for the random layouts
    print(f"{args.room}, M = {args.M}, {args.runs} runs: lost fraction / median position error [m]")
    print(f"{'σ_a m/s²':>9} {'σ_α °/s²':>9} {'random':>16} {'even':>16}")
    for sa in (0.05, 0.1, 0.25, 0.5):
        for sal in (2.0, 4.0, 8.0, 16.0):
            st = run_study(sc, markers, runs=args.runs, settings=FilterSettings(measurement="pixel", sigma_a=sa, sigma_alpha_deg=sal), truths=truths,
                           layouts=("random", "even"))
            cells = []
            for name in ("random", "even"):
                s = st.layouts[name].summary()
                cells.append(f"{s['lost_fraction']:.2f} / {s['median_position_error_m']:6.2f}")
            print(f"{sa:9.2f} {sal:9.1f} {cells[0]:>16} {cells[1]:>16}", flush=True)


if __name__ == "__main__":
    main()
