"""Choosing M: coverage against the number of markers, and what each added marker gains.

    python examples/choosing_m.py [OUTPUT_FOLDER]

Greedy layouts keep it fast; `markeropt figure curve SCENARIO` (MILP by default) gives certified
optima and their bounds instead.
"""
import sys
import tempfile
from pathlib import Path

import markeropt as mo
from markeropt.reports.figures import figure_curve
from markeropt.reports.plotting import save_figure

MODELS = Path(__file__).resolve().parent.parent / "models"
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="markeropt-"))
out.mkdir(parents=True, exist_ok=True)

sc = mo.load_scenario(MODELS / "lab_l.toml")
results = [mo.solve_placement(sc, M, method="greedy") for M in range(1, 9)]
previous = 0.0
for r in results:
    print(f"M = {r.M}: coverage {100 * r.coverage:6.2f} %  gain {100 * (r.coverage - previous):5.2f} points")
    previous = r.coverage
target = 0.5
enough = next((r.M for r in results if r.coverage >= target), None)
print(f"smallest M reaching {100 * target:g} %: {enough}")
save_figure(figure_curve(sc.name, results, target=target), out / "curve.png")
print(f"wrote {out / 'curve.png'}")
