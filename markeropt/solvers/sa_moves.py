"""The state and the moves of simulated annealing (:mod:`markeropt.solvers.sa`): which poses see a
marker (a stabbing query on the seen intervals), and the proposals along a face and between faces.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from markeropt.errors import SolverError
from markeropt.model.geometry import TOL
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario
    from markeropt.site.visibility import SeenIntervals

__all__ = ["Stabber"]


class Stabber:
    """Which poses see a marker at offset o on face f: a stabbing query on the seen intervals.

    Intervals are sorted by (face, lo). Those containing o (within ``TOL``, as
    :func:`markeropt.coverage.evaluate.marker_views` counts) have lo ≤ o + TOL and lo ≥ o − TOL − span_f, with
    span_f the face's longest interval, so a query scans only that window. Cost O(log n + window).
    """

    def __init__(self, iv: "SeenIntervals"):
        order = np.lexsort((iv.lo, iv.face))
        self.lo, self.hi, self.pose = iv.lo[order], iv.hi[order], iv.pose[order]
        face = iv.face[order]
        self.ptr = np.searchsorted(face, np.arange(iv.n_faces + 1))
        self.span = np.zeros(iv.n_faces)
        np.maximum.at(self.span, face, self.hi - self.lo)
        # A pose's intervals on one face are disjoint, but two can touch within TOL: then a point may
        # stab both, and the pose must still be counted once. Mark the faces where that can happen.
        self.dup = np.zeros(iv.n_faces, dtype=bool)
        by_pose = np.lexsort((iv.lo, iv.face, iv.pose))
        p, f, lo, hi = iv.pose[by_pose], iv.face[by_pose], iv.lo[by_pose], iv.hi[by_pose]
        close = (p[1:] == p[:-1]) & (f[1:] == f[:-1]) & (lo[1:] <= hi[:-1] + 2 * TOL)
        self.dup[f[1:][close]] = True

    def __call__(self, f: int, o: float) -> np.ndarray:
        """Pose indices (unique) that see a marker at offset ``o`` on face ``f``."""
        a, b = self.ptr[f], self.ptr[f + 1]
        lo = self.lo[a:b]
        i0 = a + int(np.searchsorted(lo, o - TOL - self.span[f] - 1e-12, side="left"))
        i1 = a + int(np.searchsorted(lo, o + TOL, side="right"))
        poses = self.pose[i0:i1][self.hi[i0:i1] >= o - TOL]
        return np.unique(poses) if self.dup[f] else poses


class _Moves:
    """Proposals for one scenario: positions continuous on the faces, or restricted to the slots."""

    def __init__(self, sc: "Scenario", positions: str, step: float):
        faces = site_of(sc).faces
        self.m = sc.markers.edge_margin_m
        self.sep = sc.markers.min_separation_m
        self.length = faces.length
        short = faces.length < 2 * self.m  # within TOL of 2m (shorter faces do not exist): one position, W/2
        self.lo = np.where(short, faces.length / 2, self.m)
        self.hi = np.where(short, faces.length / 2, faces.length - self.m)
        span = np.maximum(self.hi - self.lo, 0.0)
        self.slots = positions == "slots"
        if self.slots:
            sl = site_of(sc).slots
            self.ptr, self.off = sl.face_ptr, sl.offset
            counts = np.diff(sl.face_ptr)
            self.pick = counts / counts.sum()  # a jump lands on a uniformly random slot
            self.sigma = np.maximum(1.0, step * counts)  # in slots
        else:
            # a jump lands on a uniformly random point of the mountable wall length (walls of length 2m
            # have one position: give them the weight of one slot spacing so that they are reachable)
            size = np.maximum(span, sc.markers.slot_spacing_m)
            self.pick = size / size.sum()
            self.sigma = np.maximum(step * span, self.sep)  # in metres
        self.cum = np.cumsum(self.pick)

    def random_point(self, u_face: float, u_pos: float) -> tuple[int, float]:
        f = min(int(np.searchsorted(self.cum, u_face * self.cum[-1], side="right")), len(self.cum) - 1)
        if self.slots:
            n = self.ptr[f + 1] - self.ptr[f]
            return f, float(self.off[self.ptr[f] + min(int(u_pos * n), n - 1)])
        return f, float(self.lo[f] + u_pos * (self.hi[f] - self.lo[f]))

    def along(self, f: int, o: float, z: float) -> float:
        if self.slots:
            base, n = self.ptr[f], self.ptr[f + 1] - self.ptr[f]
            i = int(np.searchsorted(self.off[base : base + n], o - TOL))
            k = int(round(z * self.sigma[f])) or (1 if z >= 0 else -1)
            j = _reflect(i + k, 0, n - 1)
            return float(self.off[base + int(round(j))])
        return float(_reflect(o + z * self.sigma[f], self.lo[f], self.hi[f]))

    def feasible(self, face: np.ndarray, offset: np.ndarray, i: int, f: int, o: float) -> bool:
        """Is marker i at (f, o) at least the minimum separation from every other marker on face f?

        ``i`` may be ``len(face)`` (a marker not yet placed)."""
        same = face == f
        if i < len(same):
            same[i] = False
        return not np.any(np.abs(offset[same] - o) < self.sep - TOL)


def _reflect(x: float, lo: float, hi: float) -> float:
    """Fold x back into [lo, hi] (a reflecting boundary keeps the walk symmetric)."""
    if hi <= lo:
        return lo
    w = hi - lo
    y = (x - lo) % (2 * w)
    return lo + (y if y <= w else 2 * w - y)


def _initial(moves: _Moves, M: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random feasible layout: markers dropped one by one at random points, far enough apart."""
    face = np.full(M, -1, dtype=np.int64)
    offset = np.full(M, np.nan)
    for i in range(M):
        for _ in range(1000):
            f, o = moves.random_point(rng.random(), rng.random())
            if moves.feasible(face[:i], offset[:i], i, f, o):
                face[i], offset[i] = f, o
                break
        else:
            raise SolverError(f"could not place {M} markers at the minimum separation apart", key="M")
    return face, offset
