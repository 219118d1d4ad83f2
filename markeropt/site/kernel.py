"""The exact interval kernel: for every pose and mountable face, the offsets where a marker is seen.

For a pose and a mountable face, the set of offsets o ∈ [m, W − m] at which a marker is seen is a
short union of closed intervals (docs/reference/visibility.md, paper eqs. 4–12). The rules below give
the seen *points* of the whole face; the marker model (docs/marker_model.md) then keeps the centres
whose whole marker, hung anywhere within the installation tolerance, is seen (:func:`_erode`):

1. *front / incidence*: (P − X)·n = h does not depend on o, so the front rule keeps a face whole or
   drops it; the incidence limit |u − o| ≤ h·tan θ (u the projection of P on the wall) is an interval;
2. *field of view* (eqs. 4–7): γA ≥ 0, γB ≥ 0 and γA + γB ≤ 1 are linear in o, the disc |X − P| ≤ R
   is an interval of o: together one interval;
3. *line of sight* (eqs. 8–11): every other wall j' blocks an open interval of o — the points X for
   which X lies beyond wall j' (0 < γP ≤ 1) and the ray P→X passes through the wall extended by ε at
   both ends (−ε < γW·W_j' < W_j' + ε). Both conditions are linear in o, so the shadow is an interval.

Line of sight does not depend on the heading, so shadows are computed once per *position* and shared
by all its headings; the field of view is applied per pose at the end.

Tolerance: every comparison allows ``TOL`` (1e-9 m) in favour of "seen"; results can differ from
another implementation only for configurations that sit on a boundary (docs/reference/visibility.md).
The point-wise reference of the same rules is :func:`markeropt.site.visibility.sees`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from markeropt.model.geometry import TOL, cross2
from markeropt.parallel import check_executor, executor_workers, map_ordered
from markeropt.site.culling import CULL_MARGIN_M, camera_reach, kernel_tasks
from markeropt.site.walls import Faces, Walls

if TYPE_CHECKING:
    from markeropt.model.scenario import Camera, MarkerSettings, SightSettings
    from markeropt.site.poses import Poses

__all__ = ["SeenIntervals", "KernelSite", "interval_kernel", "JUNCTION_M"]

#: How far (m) in front of another wall's line a marker still counts as sitting in that wall.
JUNCTION_M = 1e-7


@dataclass(frozen=True, eq=False)
class SeenIntervals:
    """Closed intervals [lo, hi] of offsets on face ``face`` seen from pose ``pose``.

    Sorted by (pose, face, lo); intervals of one (pose, face) are disjoint. Memory is proportional to
    the number of intervals, never to poses × slots.
    """

    pose: np.ndarray
    face: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    n_poses: int
    n_faces: int

    def __len__(self) -> int:
        return len(self.pose)

    def on_face(self, f: int) -> "SeenIntervals":
        keep = self.face == f
        return SeenIntervals(self.pose[keep], self.face[keep], self.lo[keep], self.hi[keep], self.n_poses, self.n_faces)

    def contains(self, face: int, offset: float) -> np.ndarray:
        """Poses that see a marker at ``offset`` on ``face`` — sorted unique pose indices."""
        keep = (self.face == face) & (self.lo <= offset + TOL) & (self.hi >= offset - TOL)
        return np.unique(self.pose[keep])



def _halfline_interval(alpha, beta, lo, hi, strict: bool):
    """Intersect [lo, hi] with {o : alpha + beta·o > 0} (strict) or ≥ 0, per element, allowing TOL.

    ``alpha`` and ``beta`` are scaled so that alpha + beta·o is a signed distance in metres; a
    constraint with beta ≈ 0 keeps everything or nothing. Returns the new (lo, hi); empty when lo > hi.
    """
    tol = -TOL if strict else TOL  # strict (blocking) conditions need a margin, closed ones get one
    flat = np.abs(beta) <= 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -(alpha + tol) / beta
    up = ~flat & (beta > 0)
    down = ~flat & (beta < 0)
    lo = np.where(up, np.maximum(lo, t), lo)
    hi = np.where(down, np.minimum(hi, t), hi)
    dead = flat & (alpha + tol <= 0) if strict else flat & (alpha + tol < 0)
    lo = np.where(dead, np.inf, lo)
    hi = np.where(dead, -np.inf, hi)
    return lo, hi


def _base_intervals(sc: "KernelSite", positions: np.ndarray):
    """Per (position, face): the offsets of the face allowed by the front/incidence rule and the
    range reach, before the view is cut by walls or the heading. Returns flat pair arrays."""
    faces, cam = sc.faces, sc.camera
    rel = positions[:, None, :] - faces.start[None, :, :]  # P − I_f, (N, F, 2)
    h = np.einsum("nfk,fk->nf", rel, faces.normal)  # (P − X)·n, the same for every o
    u = np.einsum("nfk,fk->nf", rel, faces.direction)  # P's projection along the face
    # the whole face: the marker's width is taken off the seen set before the margin clips it (_erode)
    lo = np.zeros(h.shape)
    hi = np.broadcast_to(faces.length, h.shape).copy()
    ok = h > TOL
    if cam.max_incidence_deg < 90.0:
        half = h * np.tan(np.radians(cam.max_incidence_deg))
        lo, hi = np.maximum(lo, u - half - TOL), np.minimum(hi, u + half + TOL)
    reach = camera_reach(sc)  # a triangle reaches R / cos(FOV/2) at its far corners, a disc R
    if np.isfinite(reach):  # cut the face to that reach
        tol = TOL if cam.range_model == "disc" else 1e-6  # the triangle's far edge is applied exactly later
        d2 = (reach + tol) ** 2 - h**2
        ok &= d2 >= 0
        half = np.sqrt(np.maximum(d2, 0.0))
        lo, hi = np.maximum(lo, u - half), np.minimum(hi, u + half)
    ok &= lo <= hi
    pos, face = np.nonzero(ok)
    return pos, face, lo[pos, face], hi[pos, face]


def _candidate_walls(sc: "KernelSite", P, face, b_lo, b_hi, cull: bool = True):
    """(pair, wall) elements that may cast a shadow: the wall's box, grown by ε and ``CULL_MARGIN_M``,
    meets the box of the triangle (P, X(lo), X(hi)) through which the pair's markers are seen.

    A wall outside it cannot cut a sight line P→X(o), o ∈ [lo, hi], so dropping it changes nothing.
    Returns the pair and wall indices, sorted by pair, then wall; every other wall when not ``cull``.
    """
    walls, faces = sc.walls, sc.faces
    if not cull:
        meet = np.ones((len(P), len(walls)), dtype=bool)
        meet[np.arange(len(P)), faces.wall[face]] = False
        return np.nonzero(meet)
    X0 = faces.start[face] + b_lo[:, None] * faces.direction[face]
    X1 = faces.start[face] + b_hi[:, None] * faces.direction[face]
    t_lo = np.minimum(np.minimum(X0, X1), P)
    t_hi = np.maximum(np.maximum(X0, X1), P)
    grow = sc.los.corner_clearance_m + CULL_MARGIN_M
    w_lo = np.minimum(walls.start, walls.end) - grow
    w_hi = np.maximum(walls.start, walls.end) + grow
    meet = (
        (w_lo[None, :, 0] <= t_hi[:, None, 0]) & (w_hi[None, :, 0] >= t_lo[:, None, 0])
        & (w_lo[None, :, 1] <= t_hi[:, None, 1]) & (w_hi[None, :, 1] >= t_lo[:, None, 1])
    )
    meet[np.arange(len(P)), faces.wall[face]] = False  # a marker's own wall never blocks (γP = 1)
    return np.nonzero(meet)


def _shadows(sc: "KernelSite", P, face, b_lo, b_hi, pi, wj):
    """Open intervals of offsets hidden by wall ``wj[i]`` for pair ``pi[i]`` (position P, face) — lo, hi.

    Eq. 8–9 as linear conditions on o, for X(o) = I_f + o·d_f:
    * X beyond the wall's line from P (0 < γP < 1): cross(d_j, X − Q1) has the sign opposite to P's;
    * the ray P→X strictly inside the cone from P over the extended wall E1 = Q1 − ε d_j,
      E2 = Q2 + ε d_j (−ε < γW W_j < W_j + ε).
    """
    walls, faces = sc.walls, sc.faces
    eps = sc.los.corner_clearance_m
    dj = walls.direction[wj]
    Q1 = walls.start[wj]
    E1 = Q1 - eps * dj
    E2 = walls.end[wj] + eps * dj
    fi = face[pi]
    I, d, Pn = faces.start[fi], faces.direction[fi], P[pi]
    lo, hi = b_lo[pi], b_hi[pi]
    # side of the wall's line: sP for the pose, α0 + β0·o for the marker point (signed distances)
    sP = cross2(dj, Pn - Q1)
    sign = np.where(sP > TOL, 1.0, np.where(sP < -TOL, -1.0, 0.0))  # P on the line: γP = 0, no block
    # X beyond the line, or on it (γP = 1): a marker sitting on another wall — at a T-junction — is
    # embedded in that wall and hidden from both sides (docs/visibility.md)
    # (the shadow reaches JUNCTION_M in front of the line: shadows are open sets, their ends stay seen)
    lo, hi = _halfline_interval(-sign * cross2(dj, I - Q1) + JUNCTION_M, -sign * cross2(dj, d), lo, hi, strict=False)
    lo = np.where(sign == 0.0, np.inf, lo)
    # cone: cross(E1 − P, X − P) and cross(X − P, E2 − P) share the sign of cross(E1 − P, E2 − P)
    a1, a2 = E1 - Pn, E2 - Pn
    kappa = np.sign(cross2(a1, a2))
    n1 = np.hypot(a1[..., 0], a1[..., 1])
    n2 = np.hypot(a2[..., 0], a2[..., 1])
    rel = I - Pn
    lo, hi = _halfline_interval(kappa * cross2(a1, rel) / n1, kappa * cross2(a1, d) / n1, lo, hi, strict=True)
    lo, hi = _halfline_interval(kappa * cross2(rel, a2) / n2, kappa * cross2(d, a2) / n2, lo, hi, strict=True)
    return lo, hi


def _subtract(pair_lo, pair_hi, rows, sh_lo, sh_hi):
    """[lo, hi] minus the union of open shadow intervals (pair ``rows[i]``: (sh_lo[i], sh_hi[i])), for
    every pair at once (event sweep).

    Returns (pair index, lo, hi) of the remaining closed intervals, sorted by pair then lo.
    """
    n = len(pair_lo)
    live = sh_lo < sh_hi
    rows, s_lo, s_hi = rows[live], sh_lo[live], sh_hi[live]
    # events: +1 at a shadow's start, −1 at its end; the pair's own ends bound the sweep
    ev_pair = np.concatenate([rows, rows, np.arange(n), np.arange(n)])
    ev_pos = np.concatenate([s_lo, s_hi, pair_lo, pair_hi])
    ev_delta = np.concatenate([np.ones(len(rows)), -np.ones(len(rows)), np.zeros(n), np.zeros(n)])
    # at equal positions, open before close so that touching shadows leave no gap of width zero
    order = np.lexsort((-ev_delta, ev_pos, ev_pair))
    ev_pair, ev_pos, ev_delta = ev_pair[order], ev_pos[order], ev_delta[order]
    depth = np.cumsum(ev_delta)  # every pair's deltas sum to 0, so the running sum resets per pair
    same = ev_pair[:-1] == ev_pair[1:]
    g_lo, g_hi = ev_pos[:-1], ev_pos[1:]
    keep = same & (depth[:-1] == 0) & (g_hi - g_lo > -TOL)
    keep &= (g_lo >= pair_lo[ev_pair[:-1]] - TOL) & (g_hi <= pair_hi[ev_pair[:-1]] + TOL)
    pid, g_lo, g_hi = ev_pair[:-1][keep], g_lo[keep], g_hi[keep]
    # Merge gaps that touch (several zero-width events at one point split one interval).
    if len(pid):
        new = np.ones(len(pid), dtype=bool)
        new[1:] = (pid[1:] != pid[:-1]) | (g_lo[1:] > g_hi[:-1] + TOL)
        start = np.flatnonzero(new)
        pid, g_lo, g_hi = pid[start], g_lo[start], np.maximum.reduceat(g_hi, start)
    return pid, g_lo, g_hi


def _fov_intervals(sc: "KernelSite", P, yaw, face, lo, hi):
    """Cut [lo, hi] on ``face`` to the field of view of pose (P, yaw) (eqs. 4–7), per element."""
    cam, faces = sc.camera, sc.faces
    I, d = faces.start[face], faces.direction[face]
    e1 = np.column_stack([np.cos(yaw), np.sin(yaw)])  # optical axis
    e2 = np.column_stack([-np.sin(yaw), np.cos(yaw)])
    rel = I - P
    xi0, xi1 = np.einsum("nk,nk->n", rel, e1), np.einsum("nk,nk->n", d, e1)  # ξ(o) = xi0 + xi1·o
    eta0, eta1 = np.einsum("nk,nk->n", rel, e2), np.einsum("nk,nk->n", d, e2)  # η(o)
    t = cam.half_fov_tan
    k = 1.0 / np.hypot(1.0, t)  # scale the wedge sides to signed distances
    # γA ≥ 0  ⟺  ξ·t + η ≥ 0 ;  γB ≥ 0  ⟺  ξ·t − η ≥ 0 (eq. 6 solved in the camera frame)
    lo, hi = _halfline_interval(k * (t * xi0 + eta0), k * (t * xi1 + eta1), lo, hi, strict=False)
    lo, hi = _halfline_interval(k * (t * xi0 - eta0), k * (t * xi1 - eta1), lo, hi, strict=False)
    if np.isfinite(cam.range_m) and cam.range_model == "triangle":
        # γA + γB ≤ 1  ⟺  ξ ≤ R (the far edge of the triangle)
        lo, hi = _halfline_interval(cam.range_m - xi0, -xi1, lo, hi, strict=False)
    return lo, hi


# ---------------------------------------------------------------------------------------------
# Streaming over positions, culling far walls, and the driver.
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class KernelSite:
    """What the kernel reads of a scenario — walls, faces, camera and rules — as plain arrays.

    This, not the scenario or its site (whose poses and visibility can be large), is what a task is sent.
    """

    walls: "Walls"
    faces: "Faces"
    camera: "Camera"
    markers: "MarkerSettings"
    los: "SightSettings"

    def restricted(self, wall_idx: np.ndarray) -> tuple["KernelSite", np.ndarray]:
        """The site with walls ``wall_idx`` (sorted) only, and the indices of the faces it keeps.

        Every computation on a wall or face is elementwise, so results on the kept faces are bit for
        bit those of the whole site as long as the dropped walls cast no shadow on them.
        """
        w, f = self.walls, self.faces
        face_idx = np.flatnonzero(np.isin(f.wall, wall_idx))
        remap = np.full(len(w), -1, dtype=np.int64)
        remap[wall_idx] = np.arange(len(wall_idx))
        walls = Walls(w.start[wall_idx], w.end[wall_idx], w.mountable[wall_idx], tuple(w.label[j] for j in wall_idx))
        faces = Faces(remap[f.wall[face_idx]], tuple(f.side[i] for i in face_idx), f.start[face_idx],
                      f.direction[face_idx], f.normal[face_idx], f.length[face_idx])
        return KernelSite(walls, faces, self.camera, self.markers, self.los), face_idx


def _block(site: KernelSite, cull: bool, P, ptr, k, xy, yaw):
    """Seen intervals of the poses at positions ``P``: pose ``k[j]`` (at ``xy[j]``, heading ``yaw[j]``)
    stands at position ``i`` for ``ptr[i] ≤ j < ptr[i+1]``. Returns (pose, face, lo, hi) of ``site``."""
    pos, face, b_lo, b_hi = _base_intervals(site, P)
    if len(pos) == 0:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64), np.empty(0), np.empty(0)
    Pp = P[pos]
    pi, wj = _candidate_walls(site, Pp, face, b_lo, b_hi, cull)
    sh_lo, sh_hi = _shadows(site, Pp, face, b_lo, b_hi, pi, wj)
    pid, s_lo, s_hi = _subtract(b_lo, b_hi, pi, sh_lo, sh_hi)
    # join every seen interval of (position, face) with every pose at that position
    p_of = pos[pid]
    count = ptr[p_of + 1] - ptr[p_of]
    rep = np.repeat(np.arange(len(pid)), count)
    j = np.repeat(ptr[p_of], count) + np.arange(len(rep)) - np.repeat(np.cumsum(count) - count, count)
    f = face[pid][rep]
    lo, hi = _fov_intervals(site, xy[j], yaw[j], f, s_lo[rep], s_hi[rep])
    lo, hi = _erode(site, f, lo, hi)
    keep = lo <= hi
    return k[j][keep], f[keep], lo[keep], hi[keep]


def _erode(site: "KernelSite", face, lo, hi):
    """The marker model (docs/marker_model.md): the centres λ whose whole span [λ − h, λ + h] is seen,
    h = :meth:`MarkerSettings.half_width <markeropt.model.scenario.MarkerSettings.half_width>` — each
    seen interval [lo, hi] becomes [lo + h, hi − h] (exact: the seen set of a pose on a face is the
    union of disjoint closed intervals, and a span lies in the union iff it lies in one of them) —
    then clipped to the placeable range [m, W − m] (the one point W/2 when W = 2m).

    Erosion comes first: clipping first would erode the margin too and lose every end slot."""
    mk = site.markers
    hw = mk.half_width()
    W = site.faces.length[face]
    a = np.minimum(mk.edge_margin_m, W / 2.0)
    b = np.maximum(W - mk.edge_margin_m, W / 2.0)
    return np.maximum(lo + hw, a), np.minimum(hi - hw, b)


def _run_blocks(site: KernelSite, blocks, cull: bool = True) -> tuple[np.ndarray, ...]:
    """One task: the blocks ``(wall indices or None, P, ptr, k, xy, yaw)`` in order, results concatenated."""
    parts = []
    for wall_idx, *arrays in blocks:
        sub, face_idx = (site, None) if wall_idx is None else site.restricted(wall_idx)
        pose, face, lo, hi = _block(sub, cull, *arrays)
        parts.append((pose, face if face_idx is None else face_idx[face], lo, hi))
    return _concat(parts)


def _concat(parts) -> tuple[np.ndarray, ...]:
    if not parts:
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64), np.empty(0), np.empty(0)
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))


def interval_kernel(site: KernelSite, poses: "Poses", *, executor=None, cull: bool = True) -> SeenIntervals:
    """The seen intervals of ``poses`` on the faces of ``site``: the body of
    :func:`markeropt.site.visibility.seen_intervals` (see there for the parameters and the cost)."""
    executor = check_executor(executor)
    faces = site.faces
    if len(faces) == 0 or len(poses) == 0:
        return SeenIntervals(*(np.empty(0, dtype=dt) for dt in (np.int64, np.int64, float, float)), len(poses), len(faces))
    tasks = kernel_tasks(site, poses, cull, executor_workers(executor))
    pose, face, lo, hi = _concat(map_ordered(_run_blocks, [(site, t, cull) for t in tasks], executor))
    order = np.lexsort((lo, face, pose))
    return SeenIntervals(pose[order], face[order], lo[order], hi[order], len(poses), len(faces))
