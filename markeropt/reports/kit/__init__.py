"""The marker kit: everything needed to install a layout — printable markers, tables, maps, a plan.

:func:`make_kit` writes into one folder:

- ``markers.pdf``: one page per marker at true scale (:mod:`.pdf`), and ``png/marker_<id>.png``;
- ``installation.csv`` and ``installation.md``: where each marker goes (:mod:`.maps`);
- ``plan.png`` and ``plan.svg``: the plan with the markers labelled by their ids;
- ``map.txt`` (fiducial_slam), ``tags.yaml`` (apriltag_ros), ``markers.json``.

Marker ``i`` of the layout gets id ``first_id + i``; its centre is mounted at ``[markers] height_m``.
"""
from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

import numpy as np

from markeropt.io.atomic import write_atomic
from markeropt.errors import MarkeroptError
from markeropt.site.markers import marker_on_face, resolve_markers, resolve_types
from markeropt.reports.kit.aruco import DICTIONARY_NAMES, Dictionary, get_dictionary
from markeropt.reports.kit.maps import WHYCON_INNER_RATIO, KitMarker, apriltag_tags_yaml, fiducial_map_txt, installation_csv, installation_markdown, kit_json
from markeropt.reports.kit.pdf import markers_pdf, page_size_mm
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["make_kit", "kit_markers", "Kit", "get_dictionary", "Dictionary", "DICTIONARY_NAMES"]


@dataclass(frozen=True)
class Kit:
    """What :func:`make_kit` wrote: the folder, the files by kind, the markers and the layout's coverage."""

    folder: Path
    files: dict
    markers: tuple[KitMarker, ...]
    coverage: float
    dictionary: str
    size_m: float
    quiet_zone_m: float

    def to_dict(self) -> dict:
        return {"folder": str(self.folder), "files": {k: str(v) for k, v in self.files.items()}, "markers": len(self.markers),
                "coverage": self.coverage, "dictionary": self.dictionary, "size_m": self.size_m, "quiet_zone_m": self.quiet_zone_m}


def kit_markers(sc: "Scenario", markers: Iterable, *, first_id: int = 0, where=None) -> tuple[KitMarker, ...]:
    """The layout's markers with ids, their walls and 3-D centres (height from ``[markers] height_m``)."""
    markers = list(markers)
    face, offset = resolve_markers(sc, markers, where=where)
    kinds = resolve_types(sc, markers, where=where)
    w = site_of(sc).walls
    out = []
    for i, (f, o, k) in enumerate(zip(face, offset, kinds)):
        m = marker_on_face(sc, int(f), float(o), None if k < 0 else sc.marker_types[k].name)
        out.append(KitMarker(
            id=first_id + i, wall=m.wall, wall_label=w.label[m.wall], face=m.face, offset_m=m.offset_m,
            wall_length_m=float(w.length[m.wall]), wall_start=tuple(map(float, w.start[m.wall])),
            wall_end=tuple(map(float, w.end[m.wall])), x=m.x, y=m.y, z=float(sc.markers.height_m), nx=m.nx, ny=m.ny, type=m.type,
        ))
    return tuple(out)


def whycon_image(side_px: int, quiet_px: float = 0.0) -> np.ndarray:
    """A WhyCon ring as a grey image: black between the inner and outer circle, white elsewhere;
    ``side_px`` is the outer diameter and ``quiet_px`` the white margin around it."""
    pad = int(round(quiet_px))
    n = side_px + 2 * pad
    c = (n - 1) / 2
    r = np.hypot(*np.mgrid[:n, :n] - c)
    R = side_px / 2
    return np.where((r <= R) & (r >= R * WHYCON_INNER_RATIO), 0, 255).astype(np.uint8)


def make_kit(sc: "Scenario", markers: Iterable, folder, *, dictionary: str = "4X4_50", size_m: float = 0.15,
             quiet_zone_m: float = 0.02, first_id: int = 0, page: str = "a4", variance: float = 0.0,
             png_px_per_cell: int = 40, where=None, advance=lambda n=1: None) -> Kit:
    """Write the marker kit of a layout into ``folder`` (created if missing; its parent must exist).

    Parameters
    ----------
    sc : the scenario the layout belongs to.
    markers : the layout's markers (:class:`~markeropt.site.markers.Marker`, or dicts as in a layout file).
    folder : output folder.
    dictionary : OpenCV dictionary name, e.g. ``"4X4_50"``, ``"6X6_250"``, ``"APRILTAG_36h11"``.
    size_m : printed side of a marker, black edge to black edge, metres.
    quiet_zone_m : white margin around the marker, metres (detectors need at least one cell's width).
    first_id : id of the layout's first marker; the others follow.
    page : ``"a4"``, ``"a3"``, ``"letter"`` or ``"fit"``.
    variance : the variance written to fiducial_slam's ``map.txt`` (0: surveyed, never updated).
    where : the layout file's name, for error messages.
    advance : called once per PDF page (progress).

    Raises
    ------
    MarkeroptError
        Unknown dictionary, ids beyond it, a marker too large for the page, a bad size, a layout
        that does not fit the scenario.
    """
    if not size_m > 0:
        raise MarkeroptError(f"must be > 0, not {1000 * size_m:g} mm", key="--size-mm")
    if not quiet_zone_m >= 0:
        raise MarkeroptError(f"must be ≥ 0, not {1000 * quiet_zone_m:g} mm", key="--quiet-zone-mm")
    if first_id < 0:
        raise MarkeroptError(f"must be ≥ 0, not {first_id}", key="--first-id")
    d = get_dictionary(dictionary)
    markers = list(markers)
    kms = kit_markers(sc, markers, first_id=first_id, where=where)
    if not kms:
        raise MarkeroptError("the layout has no markers", path=where, key="markers")
    d.check_id(kms[-1].id)
    page_size_mm(page, size_m, quiet_zone_m)  # fails before any work when the marker does not fit
    folder = Path(folder)
    if not folder.parent.exists():
        raise MarkeroptError(f"folder {str(folder.parent)!r} does not exist", key="-o")
    if folder.exists() and not folder.is_dir():
        raise MarkeroptError(f"{str(folder)!r} exists and is not a folder", key="-o")
    if (folder / "png").exists() and not (folder / "png").is_dir():
        raise MarkeroptError(f"{str(folder / 'png')!r} exists and is not a folder", key="-o")
    folder.mkdir(exist_ok=True)
    (folder / "png").mkdir(exist_ok=True)

    files = {}

    def put(kind, name, data):
        write_atomic(folder / name, data)
        files[kind] = folder / name

    put("pdf", "markers.pdf", markers_pdf(kms, d, size_m=size_m, quiet_m=quiet_zone_m, page=page, scenario=sc.name, advance=advance))
    from PIL import Image

    cell_m = size_m / d.cells
    for m in kms:
        buf = io.BytesIO()
        img = (whycon_image(d.cells * png_px_per_cell, quiet_zone_m / cell_m * png_px_per_cell) if m.whycon
               else d.image(m.id, png_px_per_cell, quiet_cells=quiet_zone_m / cell_m))
        dpi = png_px_per_cell / (cell_m / 0.0254)  # pixels per inch at true scale
        Image.fromarray(img).save(buf, format="PNG", dpi=(dpi, dpi))
        write_atomic(folder / "png" / f"marker_{m.id}.png", buf.getvalue())
    files["png"] = folder / "png"
    put("csv", "installation.csv", installation_csv(kms))
    put("markdown", "installation.md", installation_markdown(kms, scenario=sc.name, dictionary=d.name, size_m=size_m, quiet_m=quiet_zone_m))
    put("map_txt", "map.txt", fiducial_map_txt(kms, variance=variance))
    put("tags_yaml", "tags.yaml", apriltag_tags_yaml(kms, size_m, bundle=sc.name, family=d.family()))

    from markeropt.coverage.evaluate import evaluate_coverage
    from markeropt.reports.plotting import plot_layout, save_figure

    layout = [marker_on_face(sc, site_of(sc).faces.index(m.wall, m.face), m.offset_m, m.type) for m in kms]  # typed: own range
    cov = float(evaluate_coverage(sc, layout))
    put("json", "markers.json", json.dumps(
        kit_json(kms, scenario=sc.name, dictionary=d.name, size_m=size_m, quiet_m=quiet_zone_m, coverage=cov), indent=2) + "\n")
    for ext in ("png", "svg"):
        ax = plot_layout(sc, layout, labels=[m.id for m in kms],
                         title=f"{sc.name}: {len(kms)} markers ({d.name}), ids as printed; coverage {100 * cov:.1f} %")
        save_figure(ax, folder / f"plan.{ext}")
        files[f"plan_{ext}"] = folder / f"plan.{ext}"
    return Kit(folder, files, kms, cov, d.name, size_m, quiet_zone_m)
