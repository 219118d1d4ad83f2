"""Per-step time of markeropt's EKF against filterpy's ExtendedKalmanFilter on the same model and data.

    python -m benchmarks.ekf_speed [--runs 5] [--repeat 7] [--measurement pixel|corners]

The paper's model (constant velocity, one horizontal pixel per marker in view, R = 1 px², Δt = 1 s)
on room 1's five trajectories with a greedy M = 10 layout. Measurements are simulated once (docs/reference/visibility.md
visibility, seeded noise); every filter then consumes exactly the same sequence of
(z, marker positions) from the same initial estimate, and the estimates are compared step by step
along each flight; then once more with both filters given the same prior (x, P) before every step
of every flight, lost ones included (``lockstep``).

filterpy is run twice: with hand-written numpy h(x) and H(x) (its best case), and with the very
CasADi Functions markeropt uses, called the ordinary way. ``--measurement corners`` runs the same
comparison on the corner model (four numbers per marker, R = diag(½, ½, 2, 2) px², the detector's
rule for which markers are found; no gate, so that both filters fuse the same data). markeropt is run on CasADi's virtual
machine (default) and JIT-compiled (``jit=True``, needs a C compiler).
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter as FilterpyEKF

import markeropt as mo
from markeropt.localization import ExtendedKalmanFilter, FilterSettings, marker_set, sample_trajectory, visible_markers
from markeropt.localization.models import corner_noise, marker_edges
from markeropt.localization.simulate import _corner_readings, corner_detected

ROOT = Path(__file__).resolve().parents[1]


def make_sequences(runs: int, seed: int = 0, measurement: str = "pixel"):
    """(x0, P0, Q, list of (z, X) per step) for every run × trajectory, and the models."""
    sc = mo.load_scenario(ROOT / "models" / "room1.toml")
    layout = mo.solve_placement(sc, 10, method="greedy")
    ms = marker_set(sc, layout.markers)
    st = FilterSettings(measurement=measurement)
    process, meas = st.models(sc)
    seqs = []
    for r in range(runs):
        for j, tr in enumerate(sc.trajectories):
            g = sample_trajectory(tr, st.dt)
            rng = np.random.default_rng([seed, r, j])
            vis = visible_markers(sc, ms, g.xy, g.yaw)
            x0 = g.s[0] + np.linalg.cholesky(st.P0) @ rng.standard_normal(6)
            steps = []
            if measurement == "corners":
                vis = corner_detected(sc, ms, g, vis, st.min_side_px)
                edges = marker_edges(ms.xy, ms.normal, meas.size_m)
                for k in range(len(g)):
                    X = edges[vis[k]]
                    h = np.array([np.array(meas.h(g.s[k], m)).reshape(4) for m in X]).reshape(-1, 4)
                    steps.append((_corner_readings(h, math.sqrt(st.R_px2), rng).reshape(-1), X))
                seqs.append((x0, steps, g.xy))
                continue
            for k in range(len(g)):
                X = ms.xy[vis[k]]
                z = np.array([float(meas.h(g.s[k], m)) for m in X]) + math.sqrt(st.R_px2) * rng.standard_normal(len(X))
                steps.append((z, X))
            seqs.append((x0, steps, g.xy))
    return sc, st, process, meas, seqs


def numpy_model(focal: float):
    """h(x) and H(x) of eq. 25 for markers X (n, 2), written by hand for filterpy's best case."""

    def hx(x, X):
        dx, dy = X[:, 0] - x[0], X[:, 1] - x[1]
        c, s = math.cos(x[4]), math.sin(x[4])
        return focal * (s * dx - c * dy) / (c * dx + s * dy)

    def HJ(x, X):
        dx, dy = X[:, 0] - x[0], X[:, 1] - x[1]
        c, s = math.cos(x[4]), math.sin(x[4])
        zc, xc = c * dx + s * dy, s * dx - c * dy
        H = np.zeros((len(X), 6))
        H[:, 0] = focal * (-s * zc + c * xc) / zc**2
        H[:, 1] = focal * (c * zc + s * xc) / zc**2
        H[:, 4] = focal * ((c * dx + s * dy) * zc - xc * (-s * dx + c * dy)) / zc**2
        return H

    return hx, HJ


def numpy_corners(focal: float, size: float):
    """h(x) and H(x) of the corner model for markers X (n, 4) (edges l, r), by hand: per marker
    [u_l, u_r, h_l, h_r], u = f·x_C/z_C, h = f·s/z_C."""

    def frame(x, P):
        dx, dy = P[:, 0] - x[0], P[:, 1] - x[1]
        c, s = math.cos(x[4]), math.sin(x[4])
        return c, s, c * dx + s * dy, s * dx - c * dy

    def hx(x, X):
        out = np.empty((len(X), 4))
        for j, P in enumerate((X[:, :2], X[:, 2:])):
            _, _, zc, xc = frame(x, P)
            out[:, j], out[:, 2 + j] = focal * xc / zc, focal * size / zc
        return out.reshape(-1)

    def HJ(x, X):
        H = np.zeros((len(X), 4, 6))
        for j, P in enumerate((X[:, :2], X[:, 2:])):
            c, s, zc, xc = frame(x, P)
            dz = np.stack([-c * np.ones_like(zc), -s * np.ones_like(zc), -xc], axis=1)  # ∂z_C/∂(x, y, ψ)
            dxc = np.stack([-s * np.ones_like(zc), c * np.ones_like(zc), zc], axis=1)  # ∂x_C/∂(x, y, ψ)
            H[:, j, [0, 1, 4]] = focal * (dxc * zc[:, None] - xc[:, None] * dz) / zc[:, None] ** 2
            H[:, 2 + j, [0, 1, 4]] = -focal * size * dz / zc[:, None] ** 2
        return H.reshape(-1, 6)

    return hx, HJ


def casadi_model(meas):
    def hx(x, X):
        return np.concatenate([np.array(meas.h(x, m)).reshape(-1) for m in X])

    def HJ(x, X):
        return np.vstack([np.array(meas.H(x, m)).reshape(-1, 6) for m in X])

    return hx, HJ


def _hand_model(sc, meas):
    return numpy_corners(sc.camera.focal_px, meas.size_m) if meas.dim_z != 1 else numpy_model(sc.camera.focal_px)


def fly_markeropt(ekf, st, flight):
    """One flight with markeropt's filter: (time [s], estimates)."""
    x0, steps, _ = flight
    est = np.empty((len(steps), 6))
    t0 = time.perf_counter()
    ekf.reset(x0, st.P0)
    for k, (z, X) in enumerate(steps):
        if k:
            ekf.predict()
        ekf.update(z, X)
        est[k] = ekf.x
    return time.perf_counter() - t0, est


def fly_filterpy(f, st, flight, hx, HJ, eye):
    """The same flight with filterpy's ExtendedKalmanFilter (``f.F``, ``f.Q`` set)."""
    x0, steps, _ = flight
    est = np.empty((len(steps), 6))
    t0 = time.perf_counter()
    f.x, f.P = x0.copy(), st.P0.copy()
    for k, (z, X) in enumerate(steps):
        if k:
            f.predict()
        if len(z):
            f.update(z, HJ, hx, R=eye[len(X)], args=(X,), hx_args=(X,))
        est[k] = f.x
    return time.perf_counter() - t0, est


def make_cases(sc, st, process, meas):
    """name -> callable(flight) -> (time, estimates); one filter per case, reset per flight."""
    F = np.array(process.F(np.zeros(6), []))
    eye = {n: meas.noise_block(n, st.R_px2) for n in range(64)}
    cases = {}
    for name, jit in (("markeropt (CasADi VM)", False), ("markeropt (CasADi JIT)", True)):
        ekf = ExtendedKalmanFilter(process, meas, np.zeros(6), st.P0, st.Q, st.R_px2, jit=jit)
        cases[name] = lambda fl, ekf=ekf: fly_markeropt(ekf, st, fl)
    for name, (hx, HJ) in (("filterpy + numpy h, H", _hand_model(sc, meas)), ("filterpy + CasADi h, H", casadi_model(meas))):
        f = FilterpyEKF(dim_x=6, dim_z=1)
        f.F, f.Q = F, st.Q
        cases[name] = lambda fl, f=f, hx=hx, HJ=HJ: fly_filterpy(f, st, fl, hx, HJ, eye)
    return cases


def lockstep(process, meas, st, seqs, hx, HJ, kept) -> dict:
    """Both filters given the same prior (x, P) before every step of every flight — kept or lost —
    and compared after it: the step functions themselves, without the chaotic growth of rounding
    differences along a flight that has lost track.

    Per step: the relative difference d = max(max_i |Δx_i| / max(1, |x_i|), max |ΔP| / max(1, max |P|))
    and the condition number κ(S) of the innovation covariance. Two backward-stable evaluations
    (filterpy inverts S, CasADi solves with it) can differ by about κ(S)·ε, so d / (κ(S)·ε) is
    the difference in units of what rounding allows.
    """
    F = np.array(process.F(np.zeros(6), []))
    ours = ExtendedKalmanFilter(process, meas, np.zeros(6), st.P0, st.Q, st.R_px2)
    f = FilterpyEKF(dim_x=6, dim_z=1)
    f.F, f.Q = F, st.Q
    eps = np.finfo(float).eps
    d_all, kappa, on_kept = [], [], []
    for i, (x0, steps, _) in enumerate(seqs):
        ours.reset(x0, st.P0)
        for k, (z, X) in enumerate(steps):
            f.x, f.P = ours.x.copy(), ours.P.copy()
            if k:
                ours.predict()
                f.predict()
            ours.update(z, X)
            if len(z):
                try:
                    f.update(z, HJ, hx, R=meas.noise_block(len(X), st.R_px2), args=(X,), hx_args=(X,))
                except (np.linalg.LinAlgError, ValueError):  # a diverged flight's S is singular for filterpy's inverse
                    continue
            d = max(float((np.abs(ours.x - f.x) / np.maximum(1.0, np.abs(f.x))).max()),
                    float(np.abs(ours.P - f.P).max() / max(1.0, np.abs(f.P).max())))
            d_all.append(d)
            kappa.append(float(np.linalg.cond(f.S)) if len(z) else 1.0)
            on_kept.append(i in kept)
    d, kappa, on_kept = np.array(d_all), np.array(kappa), np.array(on_kept)
    return {"steps": len(d), "max": float(d.max()), "max_kept": float(d[on_kept].max()) if on_kept.any() else float("nan"),
            "within_1e9": int((d <= 1e-9).sum()), "kappa_max": float(kappa.max()),
            "max_over_kappa_eps": float((d / (kappa * eps)).max()),
            "kappa_where_over": float(kappa[d > 1e-9].min()) if (d > 1e-9).any() else float("nan")}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="Monte-Carlo runs (× 5 trajectories)")
    ap.add_argument("--repeat", type=int, default=7, help="timing repetitions (the fastest of each flight is kept)")
    ap.add_argument("--measurement", choices=("pixel", "corners"), default="pixel", help="the paper's pixel (default) or the corners")
    args = ap.parse_args(argv)
    sc, st, process, meas, seqs = make_sequences(args.runs, measurement=args.measurement)
    n_steps = sum(len(s) for _, s, _ in seqs)
    n_meas = sum(len(X) for _, s, _ in seqs for _, X in s)
    print(f"{len(seqs)} flights, {n_steps} steps, {n_meas} marker measurements (room1, greedy M = 10)")
    cases = make_cases(sc, st, process, meas)
    for fl in seqs:  # warm up: build, bind (and JIT-compile) the CasADi steps of every measurement count
        for name in ("markeropt (CasADi VM)", "markeropt (CasADi JIT)"):
            cases[name](fl)
    # each case flies all flights in a row (as a study does: its steps stay in the CPU caches),
    # the cases take turns, and the fastest time of each flight over the repetitions is kept: load
    # on the shared machine hits every case alike, and a preempted flight does not count
    best = {name: np.full(len(seqs), math.inf) for name in cases}
    ests = {name: [None] * len(seqs) for name in cases}
    for _ in range(args.repeat):
        for name, fn in cases.items():
            for i, fl in enumerate(seqs):
                t, ests[name][i] = fn(fl)
                best[name][i] = min(best[name][i], t)
    times = {name: float(b.sum()) / n_steps for name, b in best.items()}
    ref = ests["filterpy + numpy h, H"]
    # flights on which the filters keep track (position error < 1 m throughout): there the
    # estimates must agree to rounding; on flights that diverge, rounding differences grow chaotically
    kept = [i for i, (_, _, xy) in enumerate(seqs) if np.hypot(*(ref[i][:, :2] - xy).T).max() < 1.0]
    print(f"{len(kept)} of {len(seqs)} flights keep track (position error < 1 m at every step)")
    print("whole flights: the estimates of every filter against filterpy + numpy h, H, step by step along each flight")
    print(f"\n{'filter':<25} {'µs/step':>9} {'max |Δx|, kept flights':>23} {'all flights':>12}")
    for name in cases:
        d_kept = max((float(np.abs(ests[name][i] - ref[i]).max()) for i in kept), default=float("nan"))
        d_all = max(float(np.abs(a - b).max()) for a, b in zip(ests[name], ref))
        print(f"{name:<25} {1e6 * times[name]:9.2f} {d_kept:23.3e} {d_all:12.3e}")
    L = lockstep(process, meas, st, seqs, *_hand_model(sc, meas), set(kept))
    print(f"\none step from the same prior, markeropt vs filterpy + numpy h, H, every step of every flight ({L['steps']} steps):")
    print(f"  max relative |Δx|, |ΔP| = {L['max']:.3e} (flights that keep track: {L['max_kept']:.3e}); "
          f"≤ 1e-9 on {L['within_1e9']} of {L['steps']} steps")
    if L["within_1e9"] < L["steps"]:
        print(f"  the other steps have cond(S) ≥ {L['kappa_where_over']:.2e} (largest {L['kappa_max']:.2e})")
    print(f"  max of |Δ| / (cond(S)·ε) = {L['max_over_kappa_eps']:.3g}: the filters differ by at most that many units of rounding")
    base = times["filterpy + numpy h, H"]
    for name in ("markeropt (CasADi VM)", "markeropt (CasADi JIT)"):
        print(f"speed-up of {name} over filterpy + numpy h, H: {base / times[name]:.1f}×  "
              f"(over filterpy + CasADi h, H: {times['filterpy + CasADi h, H'] / times[name]:.1f}×)")


if __name__ == "__main__":
    main()
