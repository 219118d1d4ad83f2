"""The site: everything derived from a scenario — walls and faces, poses, slots, zones, and the
visibility kernel that decides when a marker is seen (paper eqs. 4–12)."""
from markeropt.site.kernel import SeenIntervals
from markeropt.site.poses import Poses
from markeropt.site.site import Site, resident, site_of
from markeropt.site.slots import Slots
from markeropt.site.visibility import seen_intervals, sees, sees_typed
from markeropt.site.walls import Faces, Walls

__all__ = ["Site", "site_of", "resident", "Walls", "Faces", "Poses", "Slots", "SeenIntervals", "seen_intervals", "sees",
           "sees_typed"]
