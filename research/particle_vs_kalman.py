"""The particle filter against the EKF where the EKF is all but exact, and the particles' prediction timed.

    python -m research.particle_vs_kalman [--particles 2000] [--scale 0.01 0.1] [--flight 0]

Near the linear regime (every uncertainty × ``--scale``, ``FilterSettings.scaled``) the EKF with the
IMU model is the Kalman filter of an almost linear problem, so the marginalised particle filter
(``localization.particle``) should match it. Along one of room 1's flights (same noise: the
particles draw from ``rng.spawn``) it prints, every third step from step 20 on, the ratio of each
state component's variance to the EKF's and the difference of the means in the EKF's σ: how far
the particles drift from the exact answer as resampling thins the yaw's spread
(docs/localization.md, The marginalised particle filter). Then the particles' prediction
(the EKF's CasADi prediction mapped over them) per call, on CasADi's virtual machine and JIT-compiled,
side by side in one run.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import markeropt as mo
from markeropt.io.layout_file import read_layout
from markeropt.localization import FilterSettings, sample_trajectory
from markeropt.localization.ekf_functions import Buffered, predict_function
from markeropt.localization.models import imu_driven
from markeropt.localization.simulate import fly, marker_set

ROOT = Path(__file__).resolve().parents[1]


def compare(particles: int, scale: float, flight: int) -> None:
    sc = mo.load_scenario(ROOT / "models" / "room1.toml")
    ms = marker_set(sc, read_layout(ROOT / "docs" / "img" / "layout_room1.json"))
    base = FilterSettings(imu=True, measurement="implicit").scaled(scale)
    g = sample_trajectory(sc.trajectories[flight], base.dt)
    pf = fly(sc, ms, g, replace(base, particles=particles), np.random.default_rng(1))
    kf = fly(sc, ms, g, base, np.random.default_rng(1))
    vp, vk = np.einsum("kii->ki", pf.P), np.einsum("kii->ki", kf.P)
    print(f"room1 {g.name}, uncertainties × {scale:g}, {particles} particles: per state [x, y, vx, vy, psi, omega]")
    for k in range(20, len(g), 3):
        print(f"  step {k:3d}  variance / EKF's {np.array2string(vp[k] / vk[k], precision=2)}"
              f"  mean − EKF's, in σ {np.array2string((pf.x[k] - kf.x[k]) / np.sqrt(vk[k]), precision=2)}")
    ratio = vp[20:, 4] / vk[20:, 4]
    off = np.abs(pf.x[20:, 4] - kf.x[20:, 4]) / np.sqrt(vk[20:, 4])
    print(f"  yaw from step 20 on: variance / EKF's {ratio.min():.2f}–{ratio.max():.2f}, mean up to {off.max():.2f} σ off")


def time_prediction(particles: int = 20_000, repeat: int = 10) -> None:
    out = {}
    for jit in (False, True):
        b = Buffered(predict_function(imu_driven(1.0), jit).map("p", "serial", particles, [2, 3, 4], []))
        b.args[0][:] = np.random.default_rng(0).random(b.args[0].size)
        b.run()
        t = time.perf_counter()
        for _ in range(repeat):
            b.run()
        out[jit] = (time.perf_counter() - t) / repeat
    print(f"prediction of {particles} particles: virtual machine {out[False] * 1e3:.1f} ms, JIT {out[True] * 1e3:.1f} ms, "
          f"ratio {out[False] / out[True]:.1f}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--scale", type=float, nargs="+", default=[0.01, 0.1])
    ap.add_argument("--flight", type=int, default=0, help="index of room 1's [[trajectory]] (0: the west loop)")
    args = ap.parse_args(argv)
    for s in args.scale:
        compare(args.particles, s, args.flight)
    time_prediction()


if __name__ == "__main__":
    main()
