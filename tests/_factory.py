"""Build small scenarios for tests from plain dicts (the file format of docs/reference/scenario_file.md)."""
from __future__ import annotations

import copy

from markeropt.io.scenario_file import scenario_from_dict

BOX = {
    "name": "box",
    "camera": {"fov_deg": 94.0, "range_m": 4.4},
    "poses": {"grid_m": 0.5, "headings": 8, "clearance_m": 0.3},
    "boundary": [{"points": [[0, 0], [6, 0], [6, 4], [0, 4]]}],
}


def scenario(extra: dict | None = None, path=None, **tables):
    """BOX with ``extra`` merged in (tables replaced key by key)."""
    d = copy.deepcopy(BOX)
    for k, v in {**(extra or {}), **tables}.items():
        if isinstance(v, dict) and isinstance(d.get(k), dict):
            d[k] = {**d[k], **v}
        else:
            d[k] = v
    return scenario_from_dict(d, path)


def micro(K: int = 6, seed: int = 1):
    """A triangular room (3 walls) with K random poses: small enough for SCIP's continuous MINLP."""
    return scenario_from_dict({
        "name": "micro",
        "camera": {"fov_deg": 94.0, "range_m": 3.0},
        "markers": {"slot_spacing_m": 0.5},
        "poses": {"random": K, "seed": seed, "clearance_m": 0.3},
        "boundary": [{"points": [[0, 0], [4, 0], [3.2, 3]]}],
    })
