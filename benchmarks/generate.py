"""Seeded generator of large warehouse and office instances, written as ordinary scenario files.

    python -m benchmarks.generate warehouse --walls 400 --poses 100000 --seed 1 -o wh.toml
    python -m benchmarks.generate office --walls 2000 --poses 1000000 -o office.toml

* **warehouse**: a rectangular hall with rows of pallet racks (rectangular obstacles, 4 walls each,
  the short ends unmountable) separated by 3 m aisles and 3 m cross aisles; rack lengths and
  positions are jittered by the seed. WhyCon camera (13.181 m range, 60° incidence), as
  models/warehouse.toml.
* **office**: bands of two rows of rooms on either side of a 2 m corridor; rooms are closed by thin
  walls (corridor walls with a 1 m doorway per room, partitions between rooms, a back wall between
  bands); room widths and door positions are jittered by the seed. ArUco camera (4.4 m), as
  models/office.toml.

``walls`` sets the number of wall segments (about: 10 → 2,000), ``poses`` the number of poses
(about: 10^3 → 10^6) through the pose grid's spacing. Every instance goes through
:func:`markeropt.io.scenario_file.scenario_from_dict` (the file format's validation) and is saved with
:func:`markeropt.io.scenario_file.save_scenario`, so it loads back equal.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import markeropt as mo
import numpy as np

from markeropt.io.scenario_file import save_scenario, scenario_from_dict

__all__ = ["warehouse", "office", "generate", "KINDS"]

HEADINGS = 8


def _grid_for(free_area: float, poses: int, headings: int = HEADINGS) -> float:
    """Pose grid spacing that puts about ``poses`` poses on ``free_area`` m² (rounded to 1 mm)."""
    return max(0.005, round(math.sqrt(free_area * headings / max(1, poses)), 3))


def _r(x: float) -> float:
    return round(float(x), 3)


def warehouse(walls: int = 100, poses: int = 10_000, seed: int = 0) -> dict:
    """A hall with ≈ (walls − 4)/4 racks in rows; about ``poses`` poses. Returns the file's dict."""
    rng = np.random.default_rng([seed, 1])
    n = max(1, round((walls - 4) / 4))
    cols = max(1, round(math.sqrt(n / 4)))
    rows = math.ceil(n / cols)
    bay_w, bay_h, depth = 17.0, 4.2, 1.2  # a 14 m rack bay plus its 3 m cross aisle; rack + 3 m aisle
    W, H = 3.0 + cols * bay_w, 3.0 + rows * bay_h
    racks, area = [], 0.0
    for i in range(n):
        r, c = divmod(i, cols)
        length = rng.uniform(8.0, 14.0)
        x0 = 3.0 + c * bay_w + rng.uniform(0.0, 14.0 - length)
        y0 = 3.0 + r * bay_h
        pts = [[_r(x0), _r(y0)], [_r(x0 + length), _r(y0)], [_r(x0 + length), _r(y0 + depth)], [_r(x0), _r(y0 + depth)]]
        racks.append({"points": pts, "unmountable_edges": [1, 3]})  # rack ends carry safety signs
        area += length * depth
    return {
        "name": f"warehouse-{walls}w-{poses}p-s{seed}",
        "description": f"generated warehouse {W:g} x {H:g} m, {n} racks (benchmarks/generate.py, seed {seed})",
        "camera": {"fov_deg": 94.0, "range_m": 13.181, "range_model": "triangle", "max_incidence_deg": 60.0},
        "markers": {"edge_margin_m": 0.2, "min_separation_m": 0.5, "slot_spacing_m": 1.0, "height_m": 2.5},
        "poses": {"grid_m": _grid_for(0.8 * (W * H - area), poses), "headings": HEADINGS, "clearance_m": 0.5},
        "boundary": [{"points": [[0.0, 0.0], [_r(W), 0.0], [_r(W), _r(H)], [0.0, _r(H)]]}],
        "obstacle": racks,
    }


def office(walls: int = 100, poses: int = 10_000, seed: int = 0) -> dict:
    """Bands of rooms along corridors, ≈ ``walls`` thin walls; about ``poses`` poses."""
    rng = np.random.default_rng([seed, 2])
    rooms = max(2, round((walls - 4) / 3.0))  # per room: 2 corridor-wall pieces, ≈ 1 partition
    per_row = max(1, round(math.sqrt(rooms / 2)))
    bands = max(1, math.ceil(rooms / (2 * per_row)))
    widths = rng.uniform(3.0, 5.0, size=per_row)
    xs = np.concatenate([[0.0], np.cumsum(widths)])
    W, band_h, room_d = float(xs[-1]), 10.0, 4.0
    H = bands * band_h
    thin = []
    for b in range(bands):
        y0 = b * band_h
        for side, y_wall in ((0, y0 + room_d), (1, y0 + band_h - room_d)):
            for i in range(per_row):
                a, e = xs[i], xs[i + 1]
                door = a + rng.uniform(0.4, e - a - 1.4)
                thin += [{"from": [_r(a), _r(y_wall)], "to": [_r(door), _r(y_wall)]},
                         {"from": [_r(door + 1.0), _r(y_wall)], "to": [_r(e), _r(y_wall)]}]
                if i + 1 < per_row:  # partition to the next room, from the corridor wall to the back
                    y_back = y0 if side == 0 else y0 + band_h
                    thin.append({"from": [_r(e), _r(y_wall)], "to": [_r(e), _r(y_back)]})
        if b + 1 < bands:  # back wall between this band's north rooms and the next band's south rooms
            thin.append({"from": [0.0, _r(y0 + band_h)], "to": [_r(W), _r(y0 + band_h)]})
    return {
        "name": f"office-{walls}w-{poses}p-s{seed}",
        "description": f"generated office {W:.1f} x {H:g} m, {2 * bands * per_row} rooms (benchmarks/generate.py, seed {seed})",
        "camera": {"fov_deg": 94.0, "range_m": 4.4, "range_model": "triangle", "max_incidence_deg": 70.0},
        "markers": {"edge_margin_m": 0.1, "min_separation_m": 0.3, "slot_spacing_m": 0.5, "height_m": 1.5},
        "poses": {"grid_m": _grid_for(0.75 * W * H, poses), "headings": HEADINGS, "clearance_m": 0.3},
        "boundary": [{"points": [[0.0, 0.0], [_r(W), 0.0], [_r(W), _r(H)], [0.0, _r(H)]]}],
        "wall": thin,
    }


KINDS = {"warehouse": warehouse, "office": office}


def generate(kind: str, walls: int, poses: int, seed: int = 0, path=None):
    """The validated Scenario of a generated instance; saved as TOML (or JSON) when ``path`` is given."""
    sc = scenario_from_dict(KINDS[kind](walls, poses, seed), path)
    if path is not None:
        save_scenario(sc, path)
    return sc


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.generate", description=__doc__.split("\n\n")[0])
    p.add_argument("kind", choices=sorted(KINDS))
    p.add_argument("--walls", type=int, default=100)
    p.add_argument("--poses", type=int, default=10_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", required=True, help="scenario file to write (.toml or .json)")
    a = p.parse_args(argv)
    sc = generate(a.kind, a.walls, a.poses, a.seed, Path(a.output))
    print(f"{a.output}: {len(mo.site_of(sc).walls)} walls, {len(mo.site_of(sc).faces)} faces, {len(mo.site_of(sc).slots)} slots, {len(mo.site_of(sc).poses)} poses")


if __name__ == "__main__":
    main()
