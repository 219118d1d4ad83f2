"""From a layout to the kit you print: PDF markers at true scale, installation table, robot maps.

    python examples/marker_kit.py [OUTPUT_FOLDER]
"""
import sys
import tempfile
from pathlib import Path

import markeropt as mo
from markeropt.reports.kit import make_kit

MODELS = Path(__file__).resolve().parent.parent / "models"
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="markeropt-"))
out.mkdir(parents=True, exist_ok=True)

sc = mo.load_scenario(MODELS / "room1.toml")
res = mo.solve_placement(sc, M=6, method="greedy")
kit = make_kit(sc, res.markers, out / "kit", dictionary="4X4_50", size_m=0.15, quiet_zone_m=0.02)
print(f"{len(kit.markers)} markers, coverage {100 * kit.coverage:.1f} %")
for kind, path in kit.files.items():
    print(f"  {kind:<10} {path}")
print((out / "kit" / "map.txt").read_text())
