"""The plane arrangement of a drawing's segments: split where they cross, merged where they repeat, faces walked.

All segments are split where they cross, touch or overlap and merged where they repeat (duplicated
outline lines on several layers), ends within ``snap_m`` joining. The closed faces of the resulting
plane graph are the shapes of the drawing; edges bounding no face (dangling chains, bridges) are set
apart as loose edges.
"""
from __future__ import annotations

from collections import defaultdict

import numpy as np

from markeropt.model.geometry import signed_area

__all__ = ["close_gaps", "node", "Arrangement", "loop_srcs", "face_srcs", "describe"]


def _cuts(a: np.ndarray, b: np.ndarray, snap: float) -> list[list[float]]:
    """Per segment a→b, the parameters t in [0, 1] where it is to be split: its ends, the ends of other
    segments lying on it (T-junctions, collinear overlaps) and proper crossings."""
    n = len(a)
    d = b - a
    L2 = np.einsum("ij,ij->i", d, d)
    cuts = [[0.0, 1.0] for _ in range(n)]
    lo, hi = np.minimum(a, b) - snap, np.maximum(a, b) + snap
    step = max(1, 4_000_000 // max(n, 1))
    for s in range(0, n, step):
        i = np.arange(s, min(n, s + step))
        box = np.all((lo[i, None] <= hi[None]) & (lo[None] <= hi[i, None]), axis=-1)
        ii, jj = np.nonzero(box)
        ii = i[ii]
        keep = ii != jj
        ii, jj = ii[keep], jj[keep]
        if not len(ii):
            continue
        # ends of segment j lying on segment i (T-junctions, collinear overlaps)
        for end in (a, b):
            p = end[jj]
            t = np.einsum("ij,ij->i", p - a[ii], d[ii]) / L2[ii]
            foot = a[ii] + np.clip(t, 0, 1)[:, None] * d[ii]
            on = (np.hypot(*(p - foot).T) <= snap) & (t > 0) & (t < 1)
            for k, tt in zip(ii[on], t[on]):
                cuts[k].append(float(tt))
        # proper crossings
        den = d[ii, 0] * d[jj, 1] - d[ii, 1] * d[jj, 0]
        ok = np.abs(den) > 1e-12 * np.sqrt(L2[ii] * L2[jj])
        ii, jj, den = ii[ok], jj[ok], den[ok]
        w = a[jj] - a[ii]
        t = (w[:, 0] * d[jj, 1] - w[:, 1] * d[jj, 0]) / den
        u = (w[:, 0] * d[ii, 1] - w[:, 1] * d[ii, 0]) / den
        cross = (t > 0) & (t < 1) & (u > 0) & (u < 1)
        for k, tt in zip(ii[cross], t[cross]):
            cuts[k].append(float(tt))
    return cuts


def close_gaps(segs: np.ndarray, snap: float, gap: float) -> tuple[np.ndarray, int]:
    """Move each loose end that lies within ``gap`` of another segment onto that segment — drawings often stop a
    line a few millimetres short of the wall it meets, which leaves a room open. Returns (the segments, how
    many ends moved).

    A *dangling* end (no other segment within ``snap``) moves onto the nearest segment. A *junction* of ends
    that no segment passes through (only ends meet there: a door swing's radii at a hinge drawn 5 mm off the
    jamb, a door-opening line under the swing's radius) moves as a whole, each end onto the nearest segment
    whose foot is inside that segment or at one of its joined (not dangling) ends — never onto another loose
    end, so that a wall joint near a partition's loose end stays put. Ends are judged at their drawn
    positions, so moves do not chain; segments shorter than ``3·gap`` keep their ends."""
    segs = np.array(segs, float)
    n = len(segs)
    if gap <= snap or n < 2:
        return segs, 0
    a, b = segs[:, 0], segs[:, 1]
    ends = np.vstack([a, b])
    ii, jj, dist, t, foot = _end_pairs(a, b, gap)
    L = np.sqrt(np.einsum("ij,ij->i", b - a, b - a))
    near = dist <= snap
    joined = np.zeros(2 * n, bool)  # some other segment within snap
    joined[ii[near]] = True
    far_a = np.hypot(*(ends[ii] - a[jj]).T) > snap
    far_b = np.hypot(*(ends[ii] - b[jj]).T) > snap
    passed = np.zeros(2 * n, bool)  # another segment passes through (T-junction, crossing): no gap
    passed[ii[near & far_a & far_b]] = True
    at_a, at_b = t * L[jj] <= snap, (1 - t) * L[jj] <= snap
    onto_joined = (~at_a & ~at_b) | (at_a & joined[jj]) | (at_b & joined[jj + n])
    own = np.r_[np.arange(n), np.arange(n)]
    ok = (dist > snap) & (L[own[ii]] >= 3 * gap) & ~passed[ii] & (~joined[ii] | onto_joined)
    ii, dist, foot = ii[ok], dist[ok], foot[ok]
    order = np.lexsort((dist, ii))
    k, first = np.unique(ii[order], return_index=True)
    moved = ends.copy()
    moved[k] = foot[order[first]]
    return np.stack([moved[:n], moved[n:]], axis=1), len(k)


def _end_pairs(a: np.ndarray, b: np.ndarray, gap: float):
    """(end index ii (ends a then b), segment jj, distance, parameter t of the foot on jj, foot) for every end
    and other segment within ``gap`` of it."""
    n = len(a)
    d = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    lo, hi = np.minimum(a, b) - gap, np.maximum(a, b) + gap
    ends = np.vstack([a, b])
    owner = np.r_[np.arange(n), np.arange(n)]
    out = []
    step = max(1, 4_000_000 // n)
    for s in range(0, 2 * n, step):
        P, own = ends[s:s + step], owner[s:s + step]
        box = np.all((lo[None] <= P[:, None]) & (P[:, None] <= hi[None]), axis=-1)
        box[np.arange(len(P)), own] = False
        ii, jj = np.nonzero(box)
        t = np.clip(np.einsum("ij,ij->i", P[ii] - a[jj], d[jj]) / L2[jj], 0.0, 1.0)
        foot = a[jj] + t[:, None] * d[jj]
        dist = np.hypot(*(P[ii] - foot).T)
        keep = dist <= gap
        out.append((ii[keep] + s, jj[keep], dist[keep], t[keep], foot[keep]))
    return tuple(np.concatenate(c) for c in zip(*out))


def node(segs: np.ndarray, src: np.ndarray, snap: float):
    """Split segments where they cross, touch or overlap; merge ends within ``snap``; drop duplicates.

    Returns (vertices (m, 2), edges (k, 2) vertex ids, edge_src (k,) index of the segment each came from).
    """
    n = len(segs)
    a, b = segs[:, 0], segs[:, 1]
    d = b - a
    cuts = _cuts(a, b, snap)
    key_of: dict = {}
    verts: list = []

    def vid(p):
        k = (round(p[0] / snap), round(p[1] / snap))
        if k not in key_of:
            key_of[k] = len(verts)
            verts.append((float(p[0]), float(p[1])))
        return key_of[k]

    # ends first, so a vertex sits at a drawn end rather than at a computed crossing
    for k in range(n):
        vid(a[k]), vid(b[k])
    seen, edges, esrc = set(), [], []
    for k in range(n):
        ts = sorted(set(cuts[k]))
        ids = [vid(a[k] + t * d[k]) for t in ts]
        for u_, v_ in zip(ids[:-1], ids[1:]):
            if u_ == v_:
                continue
            e = (min(u_, v_), max(u_, v_))
            if e in seen:
                continue
            seen.add(e)
            edges.append((u_, v_))
            esrc.append(int(src[k]))
    return np.array(verts, float).reshape(-1, 2), np.array(edges, int).reshape(-1, 2), np.array(esrc, int)


class Arrangement:
    """The planar graph of the noded segments: faces by half-edge walking, dangles and bridges set apart."""

    def __init__(self, V, E, src):
        self.V, self.src = V, src
        alive = np.ones(len(E), bool)
        self.loose: list[int] = []  # edges that bound no face (dangling chains, bridges)
        self.E = E
        while True:
            alive = self._peel(alive)
            self._faces(alive)
            bridge = [e for e in np.flatnonzero(alive) if self.face[2 * e] == self.face[2 * e + 1]]
            if not bridge:
                break
            alive[bridge] = False
            self.loose.extend(int(e) for e in bridge)
        self.alive = alive

    def _peel(self, alive):
        """Take the dangling chains off (edges ending at a vertex of degree 1) into ``loose``."""
        deg = np.bincount(self.E[alive].ravel(), minlength=len(self.V))
        inc = defaultdict(list)
        for e in np.flatnonzero(alive):
            for v in self.E[e]:
                inc[int(v)].append(int(e))
        stack = [v for v in range(len(self.V)) if deg[v] == 1]
        while stack:
            v = stack.pop()
            if deg[v] != 1:
                continue
            e = next(e for e in inc[v] if alive[e])
            alive[e] = False
            self.loose.append(e)
            for w in self.E[e]:
                deg[w] -= 1
                if deg[w] == 1:
                    stack.append(int(w))
        return alive

    def _faces(self, alive):
        """Walk the faces of the living edges: next half-edge, face per half-edge, cycles and signed areas."""
        E, V = self.E, self.V
        ids = np.flatnonzero(alive)
        h_org = np.empty(2 * len(E), int)
        h_org[0::2], h_org[1::2] = E[:, 0], E[:, 1]
        h_dst = np.empty(2 * len(E), int)
        h_dst[0::2], h_dst[1::2] = E[:, 1], E[:, 0]
        hs = np.r_[2 * ids, 2 * ids + 1]
        vec = V[h_dst[hs]] - V[h_org[hs]]
        ang = np.arctan2(vec[:, 1], vec[:, 0])
        order = np.lexsort((ang, h_org[hs]))
        hs_sorted = hs[order]
        org_sorted = h_org[hs_sorted]
        start = np.searchsorted(org_sorted, org_sorted, side="left")
        end = np.searchsorted(org_sorted, org_sorted, side="right")
        pos = np.empty(2 * len(E), int)
        pos[hs_sorted] = np.arange(len(hs_sorted))
        nxt = np.full(2 * len(E), -1)
        for h in hs:
            t = h ^ 1  # twin: leaves h's destination
            p = pos[t]
            s, e = start[p], end[p]
            q = p - 1 if p > s else e - 1  # the half-edge just clockwise of the twin
            nxt[h] = hs_sorted[q]
        self.h_org, self.nxt = h_org, nxt
        face = np.full(2 * len(E), -1)
        cycles = []
        for h in hs:
            if face[h] >= 0:
                continue
            cyc, g = [], h
            while face[g] < 0:
                face[g] = len(cycles)
                cyc.append(g)
                g = nxt[g]
            cycles.append(cyc)
        self.face, self.cycles = face, cycles
        self.area = np.array([signed_area(V[h_org[c]]) for c in cycles]) if cycles else np.zeros(0)

    def ring(self, cycle) -> np.ndarray:
        """The points of a cycle of half-edges."""
        return self.V[self.h_org[cycle]]

    def perimeter(self, f) -> float:
        """The perimeter of face ``f``."""
        p = self.ring(self.cycles[f])
        return float(np.sum(np.hypot(*(np.roll(p, -1, axis=0) - p).T)))

    def components(self):
        """Edge components (union-find over the living edges): the component id of each face."""
        parent = list(range(len(self.V)))

        def find(x):
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        for e in np.flatnonzero(self.alive):
            u, v = (find(int(x)) for x in self.E[e])
            parent[u] = v
        comp_of_face = np.array([find(int(self.h_org[c[0]])) for c in self.cycles], int)
        return comp_of_face

    def region_loops(self, faces: set) -> list[np.ndarray]:
        """The boundary of the union of ``faces``: loops (CCW outer, CW holes), vertex ids."""
        bset = {h for f in faces for h in self.cycles[f] if self.face[h ^ 1] not in faces}
        if not bset:
            return []
        # at the end of h, turn to the first boundary half-edge clockwise of the twin
        out = defaultdict(list)
        for h in bset:
            out[int(self.h_org[h])].append(h)
        loops, used = [], set()
        for h0 in sorted(bset):
            if h0 in used:
                continue
            loop, h = [], h0
            while h not in used:
                used.add(h)
                loop.append(int(self.h_org[h]))
                g = self.nxt[h]
                while g not in bset:  # rotate clockwise around the vertex until a boundary half-edge
                    g = self.nxt[g ^ 1]
                h = g
            loops.append(np.array(loop))
        return loops


def loop_srcs(arr, loop) -> list[int]:
    """Source segments of the edges along a loop of vertex ids."""
    out = []
    idx = {}
    for e in np.flatnonzero(arr.alive):
        u, v = arr.E[e]
        idx[(int(u), int(v))] = idx[(int(v), int(u))] = int(e)
    for u, v in zip(loop, np.roll(loop, -1)):
        e = idx.get((int(u), int(v)))
        if e is not None:
            out.append(int(arr.src[e]))
    return out


def face_srcs(arr, f) -> list[int]:
    """Source segments of the edges around face ``f``."""
    return [int(arr.src[h // 2]) for h in arr.cycles[f]]


def describe(srcs, descs) -> str:
    """The entity the source segments ``srcs`` came from, or a loop of several entities."""
    ents = list(dict.fromkeys(descs[s] for s in srcs))
    if len(ents) == 1:
        return ents[0]
    return f"a loop of {len(srcs)} segments from {len(ents)} entities ({ents[0]}, ...)"
