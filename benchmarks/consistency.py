"""NEES/NIS consistency of the EKF on the study's own flights, and what makes it fail.

    /work/venv/bin/python benchmarks/consistency.py [--runs 50]

For each room: the five [[trajectory]] flights of models/ROOM.toml with the layout the study flew
(docs/img/layout_ROOM.json), N Monte-Carlo runs, the run-averaged NEES (6N dof) and NIS (Σn dof)
against their two-sided 95 % χ² bands on the steps with a marker in view
(``markeropt.localization.study.consistency_bands``). No run is left out.

Rows change one thing at a time, to find out why the filter is inconsistent:

* ``raw turns, old Q`` — the sampling and Q before this study: tangent yaw jumping to v/r where an
  arc begins, σ_a = 0.25 m/s², σ_α = 10 °/s² (Bar-Shalom's rule of thumb on the largest acceleration);
* ``default`` — the library's defaults: tangent yaw averaged over 2 s (yaw rate ramps), Q from
  the flights' RMS acceleration (``acceleration_rms``: σ_a = 0.1 m/s², σ_α = 8 °/s²);
* ``P0 / 100`` — the default with a 10× smaller initial error (2 cm, 0.1°): the first fixes
  are then linear;
* ``Q → 0`` — σ_a = 1e-4 m/s², σ_α = 1e-3 °/s²: exact on the spinning crossings (constant velocity
  and yaw rate), far too small at the corners of the other flights;
* ``bearing`` — the same marker measured as an angle instead of a pixel (R = (1 px / f)²);
* ``120 markers`` — 120 markers evenly spaced instead of the layout (≈ 12 in view per step):
  observability;
* ``120 markers, raw turns`` — the same without the turn window (yaw rate jumping to v/r);
* ``120 markers, P0 / 100`` — both.
"""
from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import markeropt as mo
from markeropt.layout import read_layout
from markeropt.localization import FilterSettings, even_layout, run_study, sample_trajectory
from markeropt.localization.study import consistency_bands

ROOT = Path(__file__).resolve().parents[1]
SMALL_P0 = tuple(v / 100 for v in FilterSettings().P0_diag)


def rows(sc):
    d = FilterSettings()
    f = sc.camera.focal_px
    return {
        "raw turns, old Q": (replace(d, sigma_a=0.25, sigma_alpha_deg=10.0), 0.0, None),
        "default": (d, None, None),
        "P0 / 100": (replace(d, P0_diag=SMALL_P0), None, None),
        "Q → 0": (replace(d, sigma_a=1e-4, sigma_alpha_deg=1e-3), None, None),
        "Q → 0, P0 / 100": (replace(d, sigma_a=1e-4, sigma_alpha_deg=1e-3, P0_diag=SMALL_P0), None, None),
        "bearing": (replace(d, measurement="bearing", R_px2=(1.0 / f) ** 2), None, None),
        "120 markers": (d, None, 120),
        "120 markers, raw turns": (d, 0.0, 120),
        "120 markers, P0 / 100": (replace(d, P0_diag=SMALL_P0), None, 120),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--per-flight", action="store_true", help="also print the default row per flight")
    args = ap.parse_args(argv)
    print(f"{args.runs} runs per flight; shares of in-view steps: NEES in / above / below its band, NIS in / above; lost = "
          f"position error > 1 m at some step")
    print(f"{'room':<6} {'setting':<22} {'NEES in':>8} {'above':>6} {'below':>6} {'NIS in':>7} {'above':>6} {'lost':>6}")
    for room in ("room1", "room2"):
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        layout = read_layout(ROOT / "docs" / "img" / f"layout_{room}.json")
        for name, (st, window, dense) in rows(sc).items():
            kw = {} if window is None else {"turn_window_s": window}
            truths = [sample_trajectory(t, st.dt, **kw) for t in sc.trajectories]
            markers = even_layout(sc, dense) if dense else layout
            lr = run_study(sc, markers, runs=args.runs, settings=st, truths=truths, layouts=("given",)).layouts["given"]
            c = consistency_bands(lr.nees, lr.nis, lr.n_seen)
            lost = lr.summary()["lost_fraction"]
            print(f"{room:<6} {name:<22} {c['nees_in']:8.3f} {c['nees_above']:6.3f} {c['nees_below']:6.3f} "
                  f"{c['nis_in']:7.3f} {c['nis_above']:6.3f} {lost:6.3f}")
            if args.per_flight and name in ("default", "Q → 0", "Q → 0, P0 / 100", "120 markers", "120 markers, raw turns",
                                            "120 markers, P0 / 100"):
                for j, g in enumerate(truths):
                    cj = consistency_bands(lr.nees[j:j + 1], lr.nis[j:j + 1], lr.n_seen[j:j + 1])
                    lj = float((lr.position_error[j].max(axis=1) > 1.0).mean())
                    print(f"{'':<6}   {g.name[:20]:<20} {cj['nees_in']:8.3f} {cj['nees_above']:6.3f} {cj['nees_below']:6.3f} "
                          f"{cj['nis_in']:7.3f} {cj['nis_above']:6.3f} {lj:6.3f}")


if __name__ == "__main__":
    main()
