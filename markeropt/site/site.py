"""The site of a scenario: every array derived from what the file says, computed once, on first use.

A :class:`~markeropt.model.scenario.Scenario` is frozen data — what the file says and nothing more.
Its :class:`Site` owns what follows from it: the numbered walls and the mountable faces
(:mod:`markeropt.site.walls`), the K poses (:mod:`markeropt.site.poses`), the slots
(:mod:`markeropt.site.slots`) and the exact seen intervals of every pose on every face
(:mod:`markeropt.site.kernel`). Nothing is written into the scenario.

>>> import markeropt as mo
>>> sc = mo.load_scenario("models/room1.toml")        # doctest: +SKIP
>>> site = mo.site_of(sc)                              # doctest: +SKIP
>>> len(site.poses), len(site.slots)                   # doctest: +SKIP

:func:`site_of` keeps one site per living scenario (by identity), so every layer that asks for the
poses of one scenario gets the same arrays; the site goes when its scenario goes, as a cached
attribute would.
"""
from __future__ import annotations

import dataclasses
import weakref
from typing import TYPE_CHECKING

from markeropt.site.kernel import KernelSite, SeenIntervals, interval_kernel
from markeropt.site.poses import Poses, make_poses
from markeropt.site.slots import Slots, make_slots
from markeropt.site.walls import Faces, Walls, make_faces, make_walls

if TYPE_CHECKING:
    from concurrent.futures import Executor

    from markeropt.model.scenario import Scenario

__all__ = ["Site", "site_of", "resident"]


class Site:
    """The derived arrays of one scenario, each computed on first access.

    Attributes
    ----------
    scenario : Scenario
        What the file says.
    walls : Walls
        All L wall segments (the paper's I and T).
    faces : Faces
        The F mountable faces.
    poses : Poses
        The K candidate poses with their weights.
    slots : Slots
        The discretised marker positions of the MILP.
    visibility : SeenIntervals
        The exact seen intervals of every pose on every face (paper eqs. 4–12).
    type_scenarios : dict of str to Scenario
        Per ``[[marker_type]]``, the scenario seen through that type's range and size; their sites share
        this site's walls, faces, poses and slots.

    Notes
    -----
    ``Site(sc)`` holds ``sc``; :func:`site_of` (what the library itself calls) holds it weakly, so
    the arrays live exactly as long as the scenario.
    """

    def __init__(self, scenario: "Scenario", *, walls=None, faces=None, poses=None, slots=None, _weak: bool = False):
        self._ref = weakref.ref(scenario) if _weak else (lambda: scenario)
        self._walls: Walls | None = walls
        self._faces: Faces | None = faces
        self._poses: Poses | None = poses
        self._slots: Slots | None = slots
        self._visibility: SeenIntervals | None = None
        self._types: dict | None = None

    @property
    def scenario(self) -> "Scenario":
        sc = self._ref()
        if sc is None:
            raise ReferenceError("the scenario of this site no longer exists: keep a reference to it, or use Site(scenario)")
        return sc

    @property
    def walls(self) -> Walls:
        if self._walls is None:
            self._walls = make_walls(self.scenario)
        return self._walls

    @property
    def faces(self) -> Faces:
        if self._faces is None:
            self._faces = make_faces(self.scenario, self.walls)
        return self._faces

    @property
    def poses(self) -> Poses:
        if self._poses is None:
            self._poses = make_poses(self.scenario, self.walls)
        return self._poses

    @property
    def slots(self) -> Slots:
        if self._slots is None:
            self._slots = make_slots(self.scenario, self.faces)
        return self._slots

    @property
    def kernel_site(self) -> KernelSite:
        """What the visibility kernel reads — walls, faces, camera and rules — as one small record."""
        sc = self.scenario
        return KernelSite(self.walls, self.faces, sc.camera, sc.markers, sc.los)

    @property
    def visibility(self) -> SeenIntervals:
        return self.ensure_visibility()

    def ensure_visibility(self, executor: "Executor | None" = None) -> SeenIntervals:
        """:attr:`visibility`, computed on ``executor`` (the kernel's blocks as tasks) if not yet known."""
        if self._visibility is None:
            self._visibility = interval_kernel(self.kernel_site, self.poses, executor=executor)
        return self._visibility

    @property
    def type_scenarios(self) -> dict[str, "Scenario"]:
        if self._types is None:
            sc = self.scenario
            out = {}
            for t in sc.marker_types:
                size = sc.markers.size_m if t.size_m is None else t.size_m
                if t.range_m == sc.camera.range_m and size == sc.markers.size_m:
                    out[t.name] = sc
                    continue
                sub = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, range_m=t.range_m),
                                          markers=dataclasses.replace(sc.markers, size_m=size), marker_types=())
                # what the range does not change is shared, not recomputed
                _register(sub, Site(sub, walls=self.walls, faces=self.faces, poses=self.poses, slots=self.slots, _weak=True))
                out[t.name] = sub
            self._types = out  # holds the typed scenarios, so their sites live as long as this one
        return self._types

    def __repr__(self) -> str:
        known = [k for k in ("walls", "faces", "poses", "slots", "visibility") if getattr(self, f"_{k}") is not None]
        return f"<Site of {self._ref().name if self._ref() else '?'!r}; computed: {', '.join(known) or 'nothing'}>"


_SITES: dict[int, Site] = {}


def _register(sc: "Scenario", site: Site) -> Site:
    _SITES[id(sc)] = site
    weakref.finalize(sc, _SITES.pop, id(sc), None)
    return site


def site_of(scenario: "Scenario | Site") -> Site:
    """The :class:`Site` of ``scenario`` — one per living scenario object; a site is returned as it is."""
    if isinstance(scenario, Site):
        return scenario
    site = _SITES.get(id(scenario))
    if site is not None and site._ref() is scenario:
        return site
    return _register(scenario, Site(scenario, _weak=True))


def resident(sc: "Scenario") -> "Scenario":
    """The scenario equal to ``sc`` that this process already holds, or ``sc``.

    A worker sent copies of one scenario by several tasks then computes its site (poses, visibility)
    once. Keyed by content and source file (relative pose files resolve against it); keeps the last
    two. A scenario whose site is already known here (the caller's own, in a serial run) is returned
    as it is and not held.
    """
    if id(sc) in _SITES and _SITES[id(sc)]._ref() is sc:
        return sc
    key = (sc, None if sc.source is None else str(sc.source))
    held = _RESIDENT.get(key)
    if held is None:
        while len(_RESIDENT) >= _RESIDENT_MAX:
            _RESIDENT.pop(next(iter(_RESIDENT)))
        _RESIDENT[key] = held = sc
    return held


#: Scenarios a worker holds for :func:`resident`, with their sites.
_RESIDENT: dict = {}
_RESIDENT_MAX = 2
