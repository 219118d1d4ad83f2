"""Quickstart: load a scenario, place markers exactly (MILP) and heuristically, check the coverage.

    python examples/quickstart.py
"""
from pathlib import Path

import markeropt as mo

MODELS = Path(__file__).resolve().parent.parent / "models"

# a small room: HiGHS proves the optimum in a fraction of a second
sc = mo.load_scenario(MODELS / "ci" / "box4x3.toml")
print(f"{sc.name}: {len(mo.site_of(sc).poses)} poses, {len(mo.site_of(sc).slots)} slots on {len(mo.site_of(sc).faces)} mountable faces")
res = mo.solve_placement(sc, M=2)
print(res)  # status optimal: coverage equals the proven bound
assert res.status == "optimal" and res.bound is not None and res.coverage >= res.bound - 1e-6 * res.bound

# the coverage of a layout does not depend on how it was found
assert abs(mo.evaluate_coverage(sc, res.markers) - res.coverage) < 1e-12

# a larger room with the fast heuristic (no bound: status "heuristic")
room1 = mo.load_scenario(MODELS / "room1.toml")
greedy = mo.solve_placement(room1, M=10, method="greedy")
print(greedy)
for m in greedy.markers[:3]:
    print(f"  wall {m.wall} ({mo.site_of(room1).walls.label[m.wall]}), {m.face} face, {m.offset_m:.2f} m from its start")
