"""``[poses] path_weight``: the poses a flight takes count more (docs/localization.md, the layout study)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import markeropt as mo
from markeropt.errors import ScenarioError
from markeropt.io.scenario_file import save_scenario, scenario_from_dict

from _factory import BOX


def _box(**poses):
    d = {**BOX, "poses": {**BOX["poses"], **poses},
         "trajectory": [{"name": "east", "waypoints": [[1.0, 2.0], [5.0, 2.0]], "yaw": "tangent"}]}
    return scenario_from_dict(d)


def test_poses_near_the_path_looking_along_it_count_path_weight_times():
    """Mutation guarded: the heading ignored (every pose near the leg weighted) or the radius ignored."""
    sc = _box(path_weight=4.0, path_radius_m=0.3, path_heading_deg=30.0)
    p = mo.site_of(sc).poses
    d = np.hypot(np.maximum(0, np.maximum(1.0 - p.xy[:, 0], p.xy[:, 0] - 5.0)), p.xy[:, 1] - 2.0)
    near = d <= 0.3
    look = np.abs((p.yaw + np.pi) % (2 * np.pi) - np.pi) <= math.radians(30) + 1e-12  # heading east
    np.testing.assert_array_equal(p.weight, np.where(near & look, 4.0, 1.0))
    assert (near & look).any() and (near & ~look).any()  # both kinds of pose exist: the check bites


def test_off_by_default_and_saved_only_when_set(tmp_path):
    plain = _box()
    np.testing.assert_array_equal(mo.site_of(plain).poses.weight, 1.0)
    sc = _box(path_weight=3.0)
    save_scenario(sc, tmp_path / "s.toml")
    assert "path_weight = 3.0" in (tmp_path / "s.toml").read_text()
    assert mo.load_scenario(tmp_path / "s.toml") == sc
    save_scenario(plain, tmp_path / "p.toml")
    assert "path_weight" not in (tmp_path / "p.toml").read_text()


@pytest.mark.parametrize("key, value", [("path_weight", 0), ("path_radius_m", -1.0), ("path_heading_deg", -5)])
def test_bad_values_name_the_key(key, value):
    with pytest.raises(ScenarioError, match=f"poses.{key}"):
        _box(**{key: value})
