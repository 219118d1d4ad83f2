"""Import a ROS map_server map (map.yaml + map.pgm, made here) into a scenario.

    python examples/import_rosmap.py [OUTPUT_FOLDER]

The 5 cm grid has a 7 m x 5 m free room inside occupied walls, surrounded by unknown cells, and a
1 m x 0.5 m cabinet. Its outline becomes the boundary, the cabinet an obstacle.
"""
import sys
import tempfile
from pathlib import Path

import markeropt as mo
import numpy as np
from PIL import Image

from markeropt.io.importers import import_plan

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="markeropt-"))
out.mkdir(parents=True, exist_ok=True)

img = np.full((120, 160), 205, np.uint8)  # unknown (map_saver writes 205)
img[5:115, 5:155] = 0  # occupied
img[10:110, 10:150] = 254  # free: 140 x 100 cells = 7 m x 5 m
img[40:50, 60:80] = 0  # a cabinet
Image.fromarray(img).save(out / "map.pgm")
(out / "map.yaml").write_text(
    "image: map.pgm\nresolution: 0.05\norigin: [-2.0, -1.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
)
sc = import_plan(out / "map.yaml", out / "map.toml", tolerance_m=0.05)
print(f"wrote {out / 'map.toml'}")
print("  boundary:", sc.boundary.points)
print("  obstacles:", [o.points for o in sc.obstacles])
print(f"  {len(mo.site_of(sc).poses)} poses, {len(mo.site_of(sc).slots)} slots")
