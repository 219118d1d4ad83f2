"""Slots: the discretised marker positions on which the MILP chooses (docs/reference/scenario.md, "Slots").

On each mountable face, n = ceil((W − 2m)/s − 1e-9) + 1 points evenly spaced from o = m to o = W − m
(one point at W/2 when W = 2m). The paper's λ (eq. 3) is o/W.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from markeropt.model.geometry import TOL

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario
    from markeropt.site.walls import Faces

__all__ = ["Slots", "make_slots", "slot_offsets"]


@dataclass(frozen=True, eq=False)
class Slots:
    """S slots, grouped by face: slots of face f are ``face_ptr[f]:face_ptr[f+1]``, in offset order.

    Attributes
    ----------
    face : (S,) face index; wall : (S,) wall index j.
    offset : (S,) metres from I_j; xy : (S, 2) positions X; normal : (S, 2) unit normals.
    face_ptr : (F+1,) CSR pointer into the slots by face.
    """

    face: np.ndarray
    wall: np.ndarray
    offset: np.ndarray
    xy: np.ndarray
    normal: np.ndarray
    face_ptr: np.ndarray

    def __len__(self) -> int:
        return len(self.face)

    def conflicts(self, min_separation: float) -> np.ndarray:
        """Pairs (a, b), a < b, of slots on the same face closer than ``min_separation`` — (n, 2)."""
        pairs = []
        for f in range(len(self.face_ptr) - 1):
            lo, hi = self.face_ptr[f], self.face_ptr[f + 1]
            off = self.offset[lo:hi]
            # offsets are sorted, so each slot conflicts with a contiguous run after it
            end = np.searchsorted(off, off + min_separation - TOL, side="left")
            for a in range(len(off)):
                pairs.extend((lo + a, lo + b) for b in range(a + 1, end[a]))
        return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def slot_offsets(length: float, margin: float, spacing: float) -> np.ndarray:
    """Offsets of the slots on a face of length W (docs/reference/scenario.md); empty when W < 2m."""
    span = length - 2.0 * margin
    if span < -TOL:
        return np.empty(0)
    if span <= TOL:
        return np.array([length / 2.0])
    n = int(np.ceil(span / spacing - 1e-9)) + 1
    return np.linspace(margin, length - margin, n)


def make_slots(sc: "Scenario", faces: "Faces") -> Slots:
    """The slots of every face of ``faces`` (the scenario's mountable faces)."""
    m, s = sc.markers.edge_margin_m, sc.markers.slot_spacing_m
    per_face = [slot_offsets(float(w), m, s) for w in faces.length]
    counts = np.array([len(o) for o in per_face], dtype=np.int64)
    face = np.repeat(np.arange(len(faces), dtype=np.int64), counts)
    offset = np.concatenate(per_face) if per_face else np.empty(0)
    return Slots(
        face=face,
        wall=faces.wall[face],
        offset=offset,
        xy=faces.point(face, offset).reshape(-1, 2),
        normal=faces.normal[face].reshape(-1, 2),
        face_ptr=np.concatenate([[0], np.cumsum(counts)]),
    )
