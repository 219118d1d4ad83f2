"""ArUco / AprilTag marker images from OpenCV's predefined dictionaries (``cv2.aruco``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from markeropt.errors import MarkeroptError

__all__ = ["Dictionary", "get_dictionary", "DICTIONARY_NAMES", "APRILTAG_ROS_FAMILIES"]

#: The names accepted for ``dictionary`` (with or without the ``DICT_`` prefix, any case).
DICTIONARY_NAMES = (
    "4X4_50", "4X4_100", "4X4_250", "4X4_1000", "5X5_50", "5X5_100", "5X5_250", "5X5_1000",
    "6X6_50", "6X6_100", "6X6_250", "6X6_1000", "7X7_50", "7X7_100", "7X7_250", "7X7_1000",
    "ARUCO_ORIGINAL", "APRILTAG_16h5", "APRILTAG_25h9", "APRILTAG_36h10", "APRILTAG_36h11", "ARUCO_MIP_36h12",
)


#: The AprilTag families apriltag_ros detects (its ``tag_family`` parameter), of those OpenCV prints.
APRILTAG_ROS_FAMILIES = ("tag16h5", "tag25h9", "tag36h11")


def _cv2():
    try:
        import cv2
    except ImportError:  # pragma: no cover - the kit extra installs it
        raise MarkeroptError("the marker kit needs OpenCV with the aruco module: pip install 'markeropt[kit]'") from None
    if not hasattr(cv2, "aruco"):  # pragma: no cover
        raise MarkeroptError("this OpenCV has no aruco module: pip install opencv-contrib-python-headless")
    return cv2


@dataclass(frozen=True)
class Dictionary:
    """A predefined marker dictionary: ``bits`` × ``bits`` data cells inside a one-cell black border."""

    name: str  # canonical, e.g. "DICT_4X4_50"
    bits: int
    size: int  # number of markers (valid ids are 0 .. size-1)

    @property
    def cells(self) -> int:
        """Cells along one side of a printed marker, the black border included."""
        return self.bits + 2

    def cv(self):
        """The ``cv2.aruco.Dictionary``."""
        cv2 = _cv2()
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.name))

    def family(self) -> str | None:
        """The AprilTag family name (``tag36h11``), or None for ArUco dictionaries.

        Not every family is one apriltag_ros detects: see :attr:`apriltag_ros_family`."""
        if self.name.startswith("DICT_APRILTAG_"):
            return "tag" + self.name[len("DICT_APRILTAG_"):].lower()
        return None

    @property
    def apriltag_ros_family(self) -> str | None:
        """The family as apriltag_ros names it, or None when apriltag_ros cannot detect these markers
        (ArUco dictionaries, and OpenCV's ``APRILTAG_36h10``, which apriltag_ros does not have)."""
        f = self.family()
        return f if f in APRILTAG_ROS_FAMILIES else None

    def cells_of(self, marker_id: int) -> np.ndarray:
        """(cells, cells) bool array, True where the marker is black, row 0 at the top."""
        self.check_id(marker_id)
        cv2 = _cv2()
        img = cv2.aruco.generateImageMarker(self.cv(), int(marker_id), self.cells, borderBits=1)
        return img < 128

    def image(self, marker_id: int, px_per_cell: int, quiet_cells: float = 0.0) -> np.ndarray:
        """8-bit image (0 black, 255 white) with a white quiet zone of ``quiet_cells`` cells around it."""
        cells = np.kron(self.cells_of(marker_id), np.ones((px_per_cell, px_per_cell), dtype=bool))
        pad = int(round(quiet_cells * px_per_cell))
        return np.pad(np.where(cells, 0, 255).astype(np.uint8), pad, constant_values=255)

    def check_id(self, marker_id: int) -> None:
        if not 0 <= int(marker_id) < self.size:
            raise MarkeroptError(f"marker id {marker_id} is not in {self.name} (ids 0..{self.size - 1}); "
                                 f"choose a larger dictionary or a smaller --first-id", key="--dictionary")


def get_dictionary(name: str) -> Dictionary:
    """Resolve ``"4x4_50"``, ``"DICT_4X4_50"``, ``"apriltag_36h11"``, ... to a :class:`Dictionary`."""
    cv2 = _cv2()
    key = str(name).strip().upper()
    key = key if key.startswith("DICT_") else "DICT_" + key
    match = next((n for n in dir(cv2.aruco) if n.upper() == key and n.startswith("DICT_")), None)
    if match is None:
        raise MarkeroptError(f"unknown dictionary {name!r} (use one of {', '.join(DICTIONARY_NAMES)})", key="--dictionary")
    canonical = "DICT_" + next((n for n in DICTIONARY_NAMES if n.upper() == key[5:]), key[5:])
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, match))
    return Dictionary(name=canonical, bits=int(d.markerSize), size=int(d.bytesList.shape[0]))
