"""Candidate marker positions and what each pose sees of them — the input of every formulation.

A :class:`Candidates` set is a list of positions on faces, sorted by (face, offset), with the runs
of consecutive candidates each pose sees. The default set is the slots of docs/reference/scenario.md; other issues add
other sets (the exact arrangement cells) with the same shape, so every formulation takes either.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from markeropt.coverage.evaluate import SlotRuns, coverage_matrix, slot_runs
from markeropt.site.markers import Marker, marker_on_face
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["Candidates", "slot_candidates"]


@dataclass(frozen=True, eq=False)
class Candidates:
    """C candidate positions (sorted by face, then offset) and the pose × candidate incidence.

    Attributes
    ----------
    face, offset : (C,) face index and offset (m) of each candidate.
    runs : pose k sees candidates ``runs.first[r] ≤ c < runs.stop[r]`` for each run r of pose k.
    weight : (K,) pose weights.
    conflicts : (n, 2) pairs of candidates closer than the minimum separation on one face.
    kind : "slots" or another generator's name.
    """

    face: np.ndarray
    offset: np.ndarray
    runs: SlotRuns
    weight: np.ndarray
    conflicts: np.ndarray
    kind: str = "slots"

    def __len__(self) -> int:
        return len(self.face)

    @property
    def n_poses(self) -> int:
        return len(self.weight)

    @property
    def total_weight(self) -> float:
        return float(self.weight.sum())

    def matrix(self) -> sp.csr_matrix:
        """K × C 0/1 matrix: A[k, c] = 1 when pose k sees candidate c."""
        return coverage_matrix(None, self.runs)

    def marker(self, sc: "Scenario", c: int) -> Marker:
        return marker_on_face(sc, int(self.face[c]), float(self.offset[c]))


def slot_candidates(sc: "Scenario") -> Candidates:
    """The slots of docs/reference/scenario.md as candidates, with the runs from the exact interval kernel."""
    slots = site_of(sc).slots
    return Candidates(
        face=slots.face,
        offset=slots.offset,
        runs=slot_runs(sc),
        weight=site_of(sc).poses.weight,
        conflicts=slots.conflicts(sc.markers.min_separation_m),
    )
