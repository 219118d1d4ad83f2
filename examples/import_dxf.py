"""Import a DXF floor plan (made here with ezdxf), then place markers in it.

    python examples/import_dxf.py [OUTPUT_FOLDER]

The drawing is in millimetres ($INSUNITS = 4): an outline polyline on layer WALLS, a pillar drawn
as four lines, a partition, and a window on layer WINDOWS lying on the west wall.
"""
import sys
import tempfile
from pathlib import Path

import ezdxf

import markeropt as mo
from markeropt.io.importers import import_plan

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="markeropt-"))
out.mkdir(parents=True, exist_ok=True)

doc = ezdxf.new(units=4)  # millimetres
msp = doc.modelspace()
doc.layers.add("WALLS")
doc.layers.add("WINDOWS")
msp.add_lwpolyline([(0, 0), (8000, 0), (8000, 6000), (0, 6000)], close=True, dxfattribs={"layer": "WALLS"})
pillar = [(3000, 3000), (3500, 3000), (3500, 3500), (3000, 3500)]
for a, b in zip(pillar, pillar[1:] + pillar[:1]):
    msp.add_line(a, b, dxfattribs={"layer": "WALLS"})
msp.add_line((5000, 0), (5000, 3500), dxfattribs={"layer": "WALLS"})
msp.add_line((0, 1500), (0, 4500), dxfattribs={"layer": "WINDOWS"})
doc.saveas(out / "plan.dxf")

sc = import_plan(out / "plan.dxf", out / "plan.toml", layers=["WALLS"], unmountable_layers=["WINDOWS"])
print(f"wrote {out / 'plan.toml'}: {len(mo.site_of(sc).walls)} walls ({int((~mo.site_of(sc).walls.mountable).sum())} unmountable), "
      f"{len(sc.obstacles)} obstacle(s), {len(sc.thin_walls)} thin wall(s)")
for j in range(len(mo.site_of(sc).walls)):
    print(f"  wall {j:2d} {mo.site_of(sc).walls.label[j]:<20} {mo.site_of(sc).walls.start[j]} -> {mo.site_of(sc).walls.end[j]}  mountable={mo.site_of(sc).walls.mountable[j]}")
res = mo.solve_placement(mo.load_scenario(out / "plan.toml"), M=4, method="greedy")
print(res)
