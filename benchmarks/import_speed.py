"""How long the ROS-map importer takes on a large synthetic map (100 m x 100 m at 5 cm, 2000 x 2000 cells).

    python benchmarks/import_speed.py

Prints the time of read_rosmap (classification, contour tracing, simplification, validity checks) and
what it found. The map: an outer wall, 200 random rectangular boxes and a circular ring wall; seed 0.
"""
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

from markeropt.io.importers.rosmap import read_rosmap


def make_map(folder: Path, n: int = 2000, boxes: int = 200, seed: int = 0, ring: bool = True) -> Path:
    """The synthetic map: an outer wall, ``boxes`` random boxes (merging where they touch) and, with ``ring``,
    a circular ring wall; written as big.pgm / big.yaml in ``folder``."""
    rng = np.random.default_rng(seed)
    img = np.full((n, n), 205, np.uint8)
    img[20:-20, 20:-20] = 0
    img[25:-25, 25:-25] = 254
    for _ in range(boxes):
        r, c = rng.integers(50, n - 100, 2)
        h, w = rng.integers(5, 60, 2)
        img[r:r + h, c:c + w] = 0
    yy, xx = np.mgrid[0:n, 0:n]
    d2 = (yy - n / 2) ** 2 + (xx - n / 2) ** 2
    if ring:
        img[(d2 < (0.15 * n) ** 2) & (d2 > (0.14 * n) ** 2)] = 0
    Image.fromarray(img).save(folder / "big.pgm")
    (folder / "big.yaml").write_text("image: big.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                                     "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return folder / "big.yaml"


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        path = make_map(Path(tmp))
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            plan = read_rosmap(path)
            times.append(time.perf_counter() - t0)
        print(f"read_rosmap on 2000 x 2000 cells: best of 3 {min(times):.2f} s; "
              f"{len(plan.obstacles)} obstacles, boundary of {len(plan.boundary.points)} corners")
