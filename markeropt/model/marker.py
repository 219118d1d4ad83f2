"""One marker on a wall: the :class:`Marker` record of layouts (docs/reference/layout_file.md)."""
from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["Marker"]


@dataclass(frozen=True)
class Marker:
    """One marker: on wall ``wall`` (docs/reference/scenario.md numbering), face ``face``, ``offset_m`` from I_j.

    ``x, y`` is its position X_i (eq. 3) and ``nx, ny`` the unit normal it faces. ``type`` names
    its ``[[marker_type]]`` (its detection range), None for the camera's own range.
    """

    wall: int
    face: str
    offset_m: float
    x: float
    y: float
    nx: float
    ny: float
    type: str | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        if d["type"] is None:  # untyped layouts keep the keys of docs/reference/layout_file.md
            del d["type"]
        return d
