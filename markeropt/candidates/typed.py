"""Marker types as candidates: every (slot, type) pair is a column of the budgeted covering model.

A type changes only the camera's detection range for markers of that type, so the pose × slot
incidence is computed once per type — the interval kernel run on :attr:`Site.type_scenarios <markeropt.site.Site.type_scenarios>`
over the same slots — and the T blocks are laid side by side: column ``t·S + s`` is slot s holding
a marker of type t. At most one marker per slot, and the minimum separation holds across types.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from markeropt.candidates.candidates import Candidates
from markeropt.coverage.evaluate import SlotRuns, slot_runs
from markeropt.errors import SolverError
from markeropt.site.markers import Marker, marker_on_face
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import MarkerType, Scenario

__all__ = ["TypedCandidates", "typed_candidates"]


@dataclass(frozen=True, eq=False)
class TypedCandidates(Candidates):
    """Candidates (slot, type): ``slot[c]`` and ``type_index[c]`` (into ``types``) of each column."""

    slot: np.ndarray = None
    type_index: np.ndarray = None
    types: tuple["MarkerType", ...] = ()

    @property
    def cost(self) -> np.ndarray:
        """(C,) price of each candidate: its type's cost."""
        return np.array([t.cost for t in self.types], dtype=float)[self.type_index]

    def marker(self, sc: "Scenario", c: int) -> Marker:
        return marker_on_face(sc, int(self.face[c]), float(self.offset[c]), self.types[self.type_index[c]].name)


def _typed_conflicts(slot_conflicts: np.ndarray, S: int, T: int) -> np.ndarray:
    """Pairs of columns that cannot both hold a marker: the same slot in two types, and two slots
    too close (min separation) in any two types."""
    pairs = []
    for ta in range(T):
        for tb in range(T):
            if len(slot_conflicts):
                pairs.append(np.column_stack([ta * S + slot_conflicts[:, 0], tb * S + slot_conflicts[:, 1]]))
            if ta < tb:
                s = np.arange(S)
                pairs.append(np.column_stack([ta * S + s, tb * S + s]))
    return np.concatenate(pairs).astype(np.int64) if pairs else np.empty((0, 2), dtype=np.int64)


def typed_candidates(sc: "Scenario") -> TypedCandidates:
    """The slots × the scenario's marker types as candidates (type-major order)."""
    types = sc.marker_types
    if not types:
        raise SolverError("the scenario declares no [[marker_type]] (name, range_m, cost)", path=sc.source, key="marker_type")
    slots = site_of(sc).slots
    S, T = len(slots), len(types)
    runs = [slot_runs(site_of(sc).type_scenarios[t.name]) for t in types]
    return TypedCandidates(
        face=np.tile(slots.face, T),
        offset=np.tile(slots.offset, T),
        runs=SlotRuns(
            pose=np.concatenate([r.pose for r in runs]),
            first=np.concatenate([r.first + t * S for t, r in enumerate(runs)]),
            stop=np.concatenate([r.stop + t * S for t, r in enumerate(runs)]),
            n_poses=len(site_of(sc).poses),
            n_slots=S * T,
        ),
        weight=site_of(sc).poses.weight,
        conflicts=_typed_conflicts(slots.conflicts(sc.markers.min_separation_m), S, T),
        kind="typed slots",
        slot=np.tile(np.arange(S), T),
        type_index=np.repeat(np.arange(T), S),
        types=types,
    )
