"""Reading one table of a scenario file with validation: every problem one message naming the key.

:class:`Table` wraps a parsed TOML/JSON table with the file and the key prefix
(``obstacle[1]``), so that a bad value is one :class:`~markeropt.errors.ScenarioError` such as
``room.toml: obstacle[1].points: …``.
"""
from __future__ import annotations

import math

from markeropt.errors import ScenarioError

__all__ = ["Table", "array_of_tables", "max_coordinate_m", "DEFAULT_MAX_COORDINATE_M"]

#: The largest |coordinate| a scenario may use unless ``MARKEROPT_MAX_COORDINATE_M`` says otherwise:
#: beyond it the geometry's tolerances (1e-9 m) are below double precision.
DEFAULT_MAX_COORDINATE_M = 1e6


def max_coordinate_m() -> float:
    """The coordinate limit in metres: ``MARKEROPT_MAX_COORDINATE_M`` or :data:`DEFAULT_MAX_COORDINATE_M`."""
    import os

    text = os.environ.get("MARKEROPT_MAX_COORDINATE_M", "").strip()
    try:
        value = float(text) if text else DEFAULT_MAX_COORDINATE_M
    except ValueError:
        raise ScenarioError(f"must be a number of metres, not {text!r}", key="MARKEROPT_MAX_COORDINATE_M") from None
    if not value > 0:
        raise ScenarioError(f"must be > 0, not {text!r}", key="MARKEROPT_MAX_COORDINATE_M")
    return value


class Table:
    """Reads one table of the file; every error names ``path`` and ``prefix.key``."""

    def __init__(self, data, path, prefix: str):
        self.path, self.prefix = path, prefix
        if not isinstance(data, dict):
            self.fail(None, f"must be a table, not {type(data).__name__}")
        self.data = data

    def key(self, k):
        return f"{self.prefix}.{k}" if self.prefix and k else (k or self.prefix)

    def fail(self, k, problem):
        raise ScenarioError(problem, path=self.path, key=self.key(k))

    def check_keys(self, allowed):
        for k in self.data:
            if k not in allowed:
                self.fail(k, f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def number(self, k, default, *, positive=False, nonneg=False, allow_inf=False, integer=False):
        if k not in self.data:
            return default
        v = self.data[k]
        if allow_inf and isinstance(v, str) and v.strip().lower() in ("inf", "infinity"):
            return math.inf
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(k, f"must be a number, not {v!r}")
        if integer and (not float(v).is_integer()):
            self.fail(k, f"must be a whole number, not {v!r}")
        v = int(v) if integer else float(v)
        if not math.isfinite(v) and not (allow_inf and v == math.inf):
            self.fail(k, f"must be finite, not {v!r}")
        if positive and not v > 0:
            self.fail(k, f"must be > 0, not {v!r}")
        if nonneg and v < 0:
            self.fail(k, f"must be ≥ 0, not {v!r}")
        return v

    def string(self, k, default, choices=None):
        if k not in self.data:
            return default
        v = self.data[k]
        if not isinstance(v, str):
            self.fail(k, f"must be a string, not {v!r}")
        if choices and v not in choices:
            self.fail(k, f"must be one of {', '.join(map(repr, choices))}, not {v!r}")
        return v

    def boolean(self, k, default):
        if k not in self.data:
            return default
        v = self.data[k]
        if not isinstance(v, bool):
            self.fail(k, f"must be true or false, not {v!r}")
        return v

    def point(self, k, required=True):
        if k not in self.data:
            if required:
                self.fail(k, "is required")
            return None
        v = self.data[k]
        if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
            self.fail(k, f"must be a point [x, y], not {v!r}")
        if not all(math.isfinite(c) for c in v):
            self.fail(k, "coordinates must be finite")
        limit = max_coordinate_m()
        if any(abs(c) > limit for c in v):
            self.fail(k, f"coordinate {max(v, key=abs):g} m is beyond ±{limit:g} m (a drawing in mm read as metres? "
                         "set MARKEROPT_MAX_COORDINATE_M to allow it)")
        return (float(v[0]), float(v[1]))

    def points(self, k, min_count=1):
        if k not in self.data:
            self.fail(k, "is required")
        v = self.data[k]
        if not isinstance(v, (list, tuple)):
            self.fail(k, f"must be a list of points [[x, y], ...], not {v!r}")
        sub = Table({str(i): p for i, p in enumerate(v)}, self.path, self.key(k))
        pts = tuple(sub.point(str(i)) for i in range(len(v)))
        if len(pts) < min_count:
            self.fail(k, f"needs at least {min_count} points, has {len(pts)}")
        return pts


def array_of_tables(data, key, path) -> list[Table]:
    v = data.get(key, [])
    if isinstance(v, dict):
        v = [v]
    if not isinstance(v, list):
        raise ScenarioError("must be an array of tables ([[...]])", path=path, key=key)
    return [Table(item, path, f"{key}[{i}]") for i, item in enumerate(v)]
