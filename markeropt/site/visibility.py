"""When a marker is seen (docs/reference/visibility.md, paper eqs. 4–12) — the one place that decides it.

Two implementations of the same three rules:

* :func:`sees` — the rules evaluated literally at given marker points, with the paper's weights
  γA, γB (eq. 6) and γP, γW (eq. 8). Vectorised over poses; the reference for tests and the baseline
  of the visibility benchmark.
* :func:`seen_intervals` — the exact interval kernel (:mod:`markeropt.site.kernel`): for a pose and a
  mountable face, the set of offsets at which a marker is seen, as a short union of closed intervals.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from markeropt.model.geometry import TOL, cross2
from markeropt.site.kernel import KernelSite, SeenIntervals, interval_kernel
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario
    from markeropt.site.poses import Poses

__all__ = ["SeenIntervals", "seen_intervals", "sees", "sees_typed", "markers_seen"]


def sees(sc: "Scenario", xy, normal, own_wall, poses: "Poses | None" = None) -> np.ndarray:
    """Boolean (K, n) matrix: does pose k see a marker at ``xy[i]`` facing ``normal[i]`` on ``own_wall[i]``?

    The literal point test of docs/reference/visibility.md (front, eqs. 4–7, eqs. 8–11), one marker at a time, vectorised
    over poses and walls. Dense in poses × markers: meant for tests and as the benchmark's baseline.
    """
    site = site_of(sc)
    poses = site.poses if poses is None else poses
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    normal = np.atleast_2d(np.asarray(normal, dtype=float))
    own_wall = np.atleast_1d(np.asarray(own_wall))
    cam, eps = sc.camera, sc.los.corner_clearance_m
    P, psi = poses.xy, poses.yaw
    R = cam.range_m
    finite = np.isfinite(R)
    Rg = R if finite else 1.0  # the wedge of eq. 6 does not depend on R; use 1 when R is infinite
    t = cam.half_fov_tan
    c, s = np.cos(psi), np.sin(psi)
    # eqs. 4–5: corners A and B of the visibility triangle
    A = P + np.column_stack([Rg * c - Rg * t * s, Rg * s + Rg * t * c])
    B = P + np.column_stack([Rg * c + Rg * t * s, Rg * s - Rg * t * c])
    walls = site.walls
    I, T = walls.start, walls.end
    Wj = walls.length  # eq. 10
    cos_theta = np.cos(np.radians(cam.max_incidence_deg))
    out = np.zeros((len(P), len(xy)), dtype=bool)
    for i, (X, n) in enumerate(zip(xy, normal)):
        D = X - P
        dist = np.hypot(D[:, 0], D[:, 1])
        # rule 1: front face, incidence limit
        h = D @ -n  # (P − X)·n
        ok = h > TOL
        if cam.max_incidence_deg < 90.0:
            ok &= h >= dist * cos_theta - TOL
        # rule 2, eq. 6: X − P = γA (A − P) + γB (B − P), solved by Cramer's rule
        a, b = A - P, B - P
        det = cross2(a, b)
        gamma_a = cross2(D, b) / det
        gamma_b = cross2(a, D) / det
        ok &= (gamma_a >= -TOL / Rg) & (gamma_b >= -TOL / Rg)  # eq. 7, flags a and b
        if finite and cam.range_model == "triangle":
            ok &= gamma_a + gamma_b <= 1.0 + TOL / R  # eq. 7, flag c
        elif finite:
            ok &= dist <= R + TOL
        # rule 3, eq. 8: P + γP (X − P) = I_j + γW (T_j − I_j), for every wall at once
        E = T - I  # (L, 2)
        den = cross2(D[:, None, :], E[None, :, :])  # (K, L); 0 when parallel
        rel = I[None, :, :] - P[:, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            gamma_p = cross2(rel, E[None, :, :]) / den
            gamma_w = cross2(rel, D[:, None, :]) / den
        along = gamma_w * Wj[None, :]
        parallel = np.abs(den) <= TOL * np.hypot(*E.T)[None, :] * np.maximum(dist, TOL)[:, None]
        # eq. 9 with strict inequalities: r, s, t, u all zero means the wall cuts the sight line
        blocks = (
            ~parallel
            & (gamma_p * dist[:, None] > TOL)
            & ((1.0 - gamma_p) * dist[:, None] >= -TOL)  # γP = 1: X on another wall (docs/visibility.md)
            & (along > -eps + TOL)
            & (along < Wj[None, :] + eps - TOL)
        )
        blocks[:, own_wall[i]] = False  # γP = 1 on the marker's own wall (eq. 11 never counts it)
        ok &= ~blocks.any(axis=1)  # v_ik (eq. 11)
        out[:, i] = ok
    return out


def sees_typed(sc: "Scenario", xy, normal, own_wall, kind, poses: "Poses | None" = None) -> np.ndarray:
    """:func:`sees` for markers of several types: marker i is seen within the range of
    ``sc.marker_types[kind[i]]`` (:attr:`Site.type_scenarios`), or the camera's own when ``kind[i]``
    is −1."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    normal = np.atleast_2d(np.asarray(normal, dtype=float))
    own_wall, kind = np.atleast_1d(np.asarray(own_wall)), np.atleast_1d(np.asarray(kind))
    site = site_of(sc)
    out = np.zeros((len(site.poses if poses is None else poses), len(xy)), dtype=bool)
    for t in np.unique(kind):
        view = sc if t < 0 else site.type_scenarios[sc.marker_types[t].name]
        k = kind == t
        out[:, k] = sees(view, xy[k], normal[k], own_wall[k], poses=poses)
    return out

def seen_intervals(sc: "Scenario", poses: "Poses | None" = None, *, executor=None, cull: bool = True) -> SeenIntervals:
    """The exact sets of offsets seen from every pose on every mountable face (docs/reference/visibility.md).

    Streams positions in blocks of about ``CHUNK_ELEMENTS`` pair × wall elements. With a finite
    range, positions are bucketed into a uniform grid (:func:`~markeropt.site.culling.wall_cells`) and each block only
    considers the walls within the camera's reach of its cell — a wall farther away can neither be
    seen nor cast a shadow on what is seen; then each (position, face) pair only the walls whose box
    meets the box of its sight triangle (``markeropt.site.kernel._candidate_walls``). Every value is computed by the
    same elementwise arithmetic, so the result is the same bit for bit; ``cull=False`` considers
    every wall for every pair (the reference, and the benchmark's baseline).

    Parameters
    ----------
    executor : concurrent.futures.Executor, optional
        Runs the blocks as tasks (e.g. ``distributed.Client(...).get_executor()``); each task is sent
        its positions, poses and the walls and faces only — never the scenario. Same result as serial.

    Returns
    -------
    SeenIntervals
        Closed intervals sorted by (pose, face, lo).

    Notes
    -----
    Cost O(N·F·L) for N positions, F faces, L walls (line of sight, shared by headings) plus
    O(K·F) for the field of view of K poses, with F and L those within reach when culling; memory
    O(block + number of intervals).
    """
    site = site_of(sc)
    return interval_kernel(site.kernel_site, site.poses if poses is None else poses, executor=executor, cull=cull)


def markers_seen(sc: "Scenario", face, offset, kind=None, poses: "Poses | None" = None, *, hung: bool = False) -> np.ndarray:
    """Boolean (K, n): does pose k see marker i at ``offset[i]`` on ``face[i]`` by the marker model
    (docs/marker_model.md)? By the interval kernel on ``poses`` (the scenario's by default), each
    marker of a ``[[marker_type]]`` (``kind[i]`` ≥ 0) with its type's range and size.

    ``hung=True``: the marker where it hangs — the installation tolerance left out (a flight's view
    of a marker on the wall; the placement counts with it)."""
    import dataclasses

    site = site_of(sc)
    poses = site.poses if poses is None else poses
    face = np.atleast_1d(np.asarray(face, dtype=np.int64))
    offset = np.atleast_1d(np.asarray(offset, dtype=float))
    kind = np.full(len(face), -1) if kind is None else np.atleast_1d(np.asarray(kind))
    out = np.zeros((len(poses), len(face)), dtype=bool)
    for t in np.unique(kind):
        view = sc if t < 0 else site.type_scenarios[sc.marker_types[t].name]
        mk = dataclasses.replace(view.markers, install_tolerance_m=0.0) if hung else view.markers
        iv = interval_kernel(KernelSite(site.walls, site.faces, view.camera, mk, view.los), poses)
        for i in np.flatnonzero(kind == t):
            out[iv.contains(int(face[i]), float(offset[i])), i] = True
    return out
