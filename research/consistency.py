"""NEES/NIS consistency of the EKF on the study's own flights, and what makes it fail.

    python -m research.consistency [--runs 50] [--per-flight] [--only ROW ...]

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
* ``120 markers, P0 / 100`` — both;
* ``IEKF k`` — the iterated update, k Gauss–Newton linearisations per update (``iterations``);
* ``batch 10, …`` — the first 10 steps estimated by the batch Gauss–Newton MAP over all their
  measurements (``first_fix_steps``, ``localization.first_fix``), then the IEKF;
* ``imu, …`` — the IMU-driven prediction (``--imu`` of the study: 100 Hz readings preintegrated),
  with the EKF, the IEKF, the batch;
* ``2nd order`` — the Gaussian second-order update (``second_order``): the bearing's curvature
  under the prior in the innovation and in S; with the paper's model and with the IMU.
* ``implicit`` — each pixel fused through its implicit equation f·x_C − z·z_C = 0
  (``measurement="implicit"``), linear in the position: alone, iterated, with the second-order
  update (which takes the position × yaw term into account), with the paper's model and the IMU;
* ``…, σ / 2``, ``…, σ / 10`` — the same with every uncertainty scaled down
  (``FilterSettings.scaled``: P0's standard deviations and the IMU's noise densities halved, or
  divided by 10; the IMU mode's extra Q is 0): how far the remaining
  inconsistency is the nonlinearity of the study's scale; ``…, gyro / 5`` — the gyro's noise alone
  divided by 5 (0.1 °/s/√Hz); ``…, IMU / 5`` — both of the IMU's noise densities divided by 5
  (0.01 m/s²/√Hz, 0.1 °/s/√Hz), P0 the paper's.

* ``imu, particles N``, ``particles N`` — the marginalised particle filter (``particles=N``,
  ``localization.particle``) instead of the EKF, with the IMU or the paper's model: a belief that
  is not Gaussian (JIT-compiled prediction, ≈ 0.1 s a step at N = 20 000: a quarter of an hour a room).

``--only ROW …`` runs some rows (names as printed), ``--rooms`` some rooms; docs/localization.md has the table.
``--components`` prints instead, for the rows given with ``--only``, per flight the RMS over runs
and in-view steps of each state component's normalised error eᵢ/√Pᵢᵢ (1 for a consistent filter);
``--steps ROOM:J`` the same step by step along one flight (trajectory J of ROOM), with the markers
in view, their ranges and the run-mean NEES. ``--worst`` adds, per row, the largest NEES and the
largest position error at an in-view step over all runs and flights (a diverged run shows there).
``--twin B`` tests each row that has a Kalman recursion to record (iterations 1, no batch first fix)
against B linear-Gaussian twins of every flight (``localization.twin``): the share of in-view steps
a consistent filter keeps inside the bands on the same flights (mean, 5 % quantile) and the
one-sided p-value of the row's share.
``--plot PNG`` draws, per room, the run-averaged NEES of every ``--only`` row along the five flights
laid end to end, with its 95 % band (log scale, clipped at 60; steps without a marker in every run
left out).
"""
from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
from pathlib import Path

import markeropt as mo
from markeropt.io.layout_file import read_layout
from markeropt.localization import FilterSettings, even_layout, run_study, sample_trajectory
from markeropt.localization.simulate import fly, make_filter, marker_set, visible_markers
from markeropt.localization.study import consistency_bands

ROOT = Path(__file__).resolve().parents[1]
SMALL_P0 = tuple(v / 100 for v in FilterSettings(measurement="pixel").P0_diag)


def rows(sc):
    d = FilterSettings(measurement="pixel")  # the paper's filter, as the published study
    f = sc.camera.focal_px
    imp2 = replace(d, imu=True, measurement="implicit", second_order=True)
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
        "IEKF 3": (replace(d, iterations=3), None, None),
        "IEKF 10": (replace(d, iterations=10), None, None),
        "IEKF 10, Q → 0": (replace(d, iterations=10, sigma_a=1e-4, sigma_alpha_deg=1e-3), None, None),
        "IEKF 10, 120 markers": (replace(d, iterations=10), None, 120),
        "batch 10, IEKF 10": (replace(d, iterations=10, first_fix_steps=10), None, None),
        "batch 10, IEKF, Q → 0": (replace(d, iterations=10, first_fix_steps=10, sigma_a=1e-4, sigma_alpha_deg=1e-3), None, None),
        "imu": (replace(d, imu=True), None, None),
        "imu, IEKF 10": (replace(d, imu=True, iterations=10), None, None),
        "imu, batch 10, IEKF 10": (replace(d, imu=True, iterations=10, first_fix_steps=10), None, None),
        "2nd order": (replace(d, second_order=True), None, None),
        "imu, 2nd order": (replace(d, imu=True, second_order=True), None, None),
        "imu, batch 10, 2nd": (replace(d, imu=True, second_order=True, first_fix_steps=10), None, None),
        "implicit, 2nd": (replace(d, measurement="implicit", second_order=True), None, None),
        "imu, implicit": (replace(d, imu=True, measurement="implicit"), None, None),
        "imu, implicit, IEKF 10": (replace(d, imu=True, measurement="implicit", iterations=10), None, None),
        "imu, implicit, 2nd": (imp2, None, None),
        "imu, implicit, 2nd, σ / 2": (imp2.scaled(0.5), None, None),
        "imu, implicit, 2nd, σ / 10": (imp2.scaled(0.1), None, None),
        "imu, implicit, 2nd, gyro / 5": (replace(imp2, gyro_noise_density_deg=d.gyro_noise_density_deg / 5), None, None),
        "imu, implicit, 2nd, IMU / 5": (replace(imp2, gyro_noise_density_deg=d.gyro_noise_density_deg / 5,
                                               acc_noise_density=d.acc_noise_density / 5), None, None),
        "imu, particles 5000": (replace(d, imu=True, particles=5000, jit=True), None, None),
        "imu, particles 20000": (replace(d, imu=True, particles=20000, jit=True), None, None),
        "particles 20000": (replace(d, particles=20000, jit=True), None, None),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--per-flight", action="store_true", help="also print some rows per flight")
    ap.add_argument("--only", nargs="+", metavar="ROW", help="run only these rows (names as printed)")
    ap.add_argument("--components", action="store_true", help="per-component normalised errors of the --only rows")
    ap.add_argument("--steps", metavar="ROOM:J", help="step by step along trajectory J of ROOM, for the --only rows")
    ap.add_argument("--worst", action="store_true", help="also the largest in-view NEES and position error of each row")
    ap.add_argument("--twin", type=int, default=0, metavar="B",
                    help="also test each row (iterations 1, no batch fix) against B linear-Gaussian twins per flight")
    ap.add_argument("--plot", metavar="PNG", help="the run-averaged NEES of the rows along the flights, with its band")
    ap.add_argument("--rooms", nargs="+", default=["room1", "room2"], choices=["room1", "room2"], help="rooms to run")
    args = ap.parse_args(argv)
    curves = {}  # (room, row) -> per flight (run-mean NEES with NaN where some run sees nothing)
    if args.components or args.steps:
        return components(args.runs, args.only or ["default"], args.steps)
    print(f"{args.runs} runs per flight; shares of in-view steps: NEES in / above / below its band, NIS in / above; lost = "
          f"position error > 1 m at some step")
    print(f"{'room':<6} {'setting':<28} {'NEES in':>8} {'above':>6} {'below':>6} {'NIS in':>7} {'above':>6} {'lost':>6}")
    for room in args.rooms:
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        layout = read_layout(ROOT / "docs" / "img" / f"layout_{room}.json")
        for name, (st, window, dense) in rows(sc).items():
            if args.only and name not in args.only:
                continue
            kw = {} if window is None else {"turn_window_s": window}
            truths = [sample_trajectory(t, st.dt, **kw) for t in sc.trajectories]
            markers = even_layout(sc, dense) if dense else layout
            twin = args.twin if st.iterations == 1 and not st.first_fix_steps and not st.particles else 0
            lr = run_study(sc, markers, runs=args.runs, settings=st, truths=truths, layouts=("given",),
                           twin_draws=twin).layouts["given"]
            c = consistency_bands(lr.nees, lr.nis, lr.n_seen)
            lost = lr.summary()["lost_fraction"]
            curves[room, name] = [np.where((n > 0).all(axis=0), np.mean(e, axis=0), np.nan) for e, n in zip(lr.nees, lr.n_seen)]
            print(f"{room:<6} {name:<28} {c['nees_in']:8.3f} {c['nees_above']:6.3f} {c['nees_below']:6.3f} "
                  f"{c['nis_in']:7.3f} {c['nis_above']:6.3f} {lost:6.3f}")
            if twin:
                t = lr.consistency_test()
                print(f"{'':<6}   a consistent filter ({twin} twins): " + ";  ".join(
                    f"{q.upper()} in {t[q]['twin_mean']:.3f} (5 %: {t[q]['twin_q05']:.3f}), p = {t[q]['p_value']:.3g}"
                    for q in ("nees", "nis")))
            if args.worst:
                seen = [n > 0 for n in lr.n_seen]
                worst_nees = max(np.nanmax(np.where(v, x, np.nan)) for x, v in zip(lr.nees, seen))
                worst_err = max(np.nanmax(np.where(v, x, np.nan)) for x, v in zip(lr.position_error, seen))
                print(f"{'':<6}   largest in-view NEES {worst_nees:.3g}, position error {worst_err:.3g} m")
            if args.per_flight and name in ("default", "Q → 0", "Q → 0, P0 / 100", "120 markers", "120 markers, raw turns",
                                            "120 markers, P0 / 100", "IEKF 10", "IEKF 10, Q → 0", "batch 10, IEKF 10",
                                            "batch 10, IEKF, Q → 0", "imu", "imu, IEKF 10", "imu, batch 10, IEKF 10",
                                            "2nd order", "imu, 2nd order", "imu, batch 10, 2nd", "imu, implicit, 2nd",
                                            "imu, implicit, 2nd, σ / 2", "imu, implicit, 2nd, gyro / 5",
                                            "imu, particles 5000", "imu, particles 20000", "particles 20000"):
                for j, g in enumerate(truths):
                    cj = consistency_bands(lr.nees[j:j + 1], lr.nis[j:j + 1], lr.n_seen[j:j + 1])
                    lj = float((lr.position_error[j].max(axis=1) > 1.0).mean())
                    print(f"{'':<6}   {g.name[:26]:<26} {cj['nees_in']:8.3f} {cj['nees_above']:6.3f} {cj['nees_below']:6.3f} "
                          f"{cj['nis_in']:7.3f} {cj['nis_above']:6.3f} {lj:6.3f}")
    if args.plot:
        plot_nees(curves, args.runs, args.plot)


def plot_nees(curves: dict, runs: int, path) -> None:
    """Run-averaged NEES along each room's flights laid end to end, one line per row, with the band."""
    from scipy import stats

    from markeropt.reports.plotting import _mpl, save_figure

    plt = _mpl()
    rooms = sorted({room for room, _ in curves})
    fig, axes = plt.subplots(len(rooms), 1, figsize=(12, 3.6 * len(rooms)), squeeze=False)
    lo, hi = stats.chi2.ppf([0.025, 0.975], 6 * runs) / runs
    for ax, room in zip(axes[:, 0], rooms):
        for name in [n for r, n in curves if r == room]:
            ax.semilogy(np.concatenate(curves[room, name]), lw=1.2, label=name)
        ends = np.cumsum([len(c) for c in curves[room, name]])
        for e in ends[:-1]:
            ax.axvline(e - 0.5, color="gray", lw=0.6, ls=":")
        ax.axhspan(lo, hi, color="0.5", alpha=0.2, label=f"95 % band, {runs} runs")
        ax.axhline(6.0, color="0.4", lw=0.8, ls="--")
        ax.set(title=f"{room}: run-averaged NEES at the steps every run sees a marker (flights end to end)",
               xlabel="step", ylabel="mean NEES (6 dof; clipped at 60)", ylim=(3.0, 60.0))
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8, loc="upper right")
    save_figure(fig, path)


def components(runs: int, names, steps: str | None = None) -> None:
    """Per flight (or per step of the flight ``steps`` = "ROOM:J"): RMS of eᵢ/√Pᵢᵢ over runs and
    in-view steps, for each state component."""
    print(f"{runs} runs per flight; RMS of e_i/sqrt(P_ii) over the in-view steps, state [x, y, vx, vy, psi, omega]")
    only_room, only_j = (steps.split(":")[0], int(steps.split(":")[1])) if steps else (None, None)
    for room in ("room1", "room2"):
        if only_room not in (None, room):
            continue
        sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
        layout = read_layout(ROOT / "docs" / "img" / f"layout_{room}.json")
        for name, (st, window, dense) in rows(sc).items():
            if name not in names:
                continue
            ms = marker_set(sc, even_layout(sc, dense) if dense else layout)
            kw = {} if window is None else {"turn_window_s": window}
            ekf = make_filter(sc, st)
            print(f"{room} {name}")
            for j, tr in enumerate(sc.trajectories):
                if only_j not in (None, j):
                    continue
                g = sample_trajectory(tr, st.dt, **kw)
                vis = visible_markers(sc, ms, g.xy, g.yaw)
                z, nees, sd = [], [], []
                for r in range(runs):  # the study's seeds (run_study)
                    f = fly(sc, ms, g, st, np.random.default_rng([0, r, j]), visible=vis, ekf=ekf)
                    sd.append(np.sqrt(np.einsum("kii->ki", f.P)))
                    z.append(f.error / sd[-1])
                    nees.append(f.nees)
                z, nees, sd = np.array(z), np.array(nees), np.nanmean(np.array(sd), axis=0)
                if steps is None:
                    rms = np.sqrt(np.nanmean(z[:, vis.any(axis=1)] ** 2, axis=(0, 1)))
                    print(f"   {g.name[:20]:<20} " + " ".join(f"{v:9.3g}" for v in rms))
                    continue
                print(f"   {g.name}: step, markers in view (range m), run-mean NEES, RMS e_i/sqrt(P_ii), "
                      f"run-mean posterior σ_x, σ_y [m]")
                for k in range(len(g)):
                    rng_m = np.hypot(*(ms.xy[vis[k]] - g.xy[k]).T)
                    rms = np.sqrt(np.nanmean(z[:, k] ** 2, axis=0))
                    print(f"   {k:3d} {vis[k].sum()} ({' '.join(f'{d:.1f}' for d in rng_m):<9}) {np.nanmean(nees[:, k]):7.2f}  "
                          + " ".join(f"{v:5.2f}" for v in rms) + f"   {sd[k, 0]:.3f} {sd[k, 1]:.3f}")


if __name__ == "__main__":
    main()
