"""What Pyomo's translation costs: the same covering model built in Pyomo vs passed to highspy as arrays.

    python -m benchmarks.model_build [models/room1.toml ...]

Per scenario, in one run: seconds to build the model (Pyomo components vs numpy arrays), and to hand
it to HiGHS and stop at once (a 1e-3 s time limit, so the figure is the translation, not the solve).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import pyomo.environ as pyo

import markeropt as mo
from markeropt.candidates.candidates import slot_candidates
from markeropt.formulations.cover import reduce_cover
from markeropt.solvers.highs_model import build_highs, build_pyomo

ROOT = Path(__file__).resolve().parent.parent


def main(paths, M: int = 5) -> None:
    print(f"{'scenario':<10} {'rows':>6} {'cols':>5} {'pyomo build s':>13} {'pyomo→HiGHS s':>14} {'arrays build s':>14} "
          f"{'arrays→HiGHS s':>15} {'ratio':>6}")
    for p in paths:
        sc = mo.load_scenario(p)
        model = reduce_cover(slot_candidates(sc))
        t = time.perf_counter()
        m = build_pyomo(model, M)
        tb_py = time.perf_counter() - t
        t = time.perf_counter()
        opt = pyo.SolverFactory("highs")
        opt.solve(m, timelimit=1e-3, load_solutions=False)
        ts_py = time.perf_counter() - t
        t = time.perf_counter()
        h, _ = build_highs(model, M)
        tb_np = time.perf_counter() - t
        t = time.perf_counter()
        h.setOptionValue("time_limit", 1e-3)
        h.run()
        ts_np = time.perf_counter() - t
        print(f"{sc.name:<10} {model.n_rows:6d} {model.n_cols:5d} {tb_py:13.2f} {ts_py:14.2f} {tb_np:14.3f} {ts_np:15.3f} "
              f"{(tb_py + ts_py) / (tb_np + ts_np):6.0f}×")


if __name__ == "__main__":
    main(sys.argv[1:] or [ROOT / "models" / "room1.toml", ROOT / "models" / "room2.toml"])
