"""Layout files (docs/reference/layout_file.md): the ``markers`` list of a saved layout, read with one
clear error per problem, and the sanity checks of a layout against its scenario. A layout is
written by :meth:`markeropt.Placement.to_json`."""
from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

from markeropt.errors import LayoutError

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["read_layout", "read_layout_file", "layout_problems"]


def read_layout_file(path) -> tuple[list[dict], dict]:
    """The ``markers`` list of a layout JSON file and the whole document (for its ``scenario`` name)."""
    path = Path(path)
    if path.is_dir():
        raise LayoutError("is a directory, not a layout file", path=path)
    if not path.is_file():
        raise LayoutError("file does not exist", path=path)
    try:
        data = json.loads(path.read_text(encoding="utf-8-sig"))  # a UTF-8 byte-order mark is accepted
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LayoutError(f"not a valid JSON layout: {exc}", path=path) from None
    except RecursionError:
        raise LayoutError("not a valid JSON layout: nested too deeply", path=path) from None
    if not isinstance(data, dict) or not isinstance(data.get("markers"), list):
        raise LayoutError("must be a JSON object with a list under 'markers'", path=path, key="markers")
    for i, m in enumerate(data["markers"]):
        if not isinstance(m, dict):
            raise LayoutError("each marker must be an object", path=path, key=f"markers[{i}]")
    return data["markers"], data


def read_layout(path) -> list[dict]:
    """The ``markers`` list of a layout JSON file (docs/reference/layout_file.md); other keys are ignored."""
    return read_layout_file(path)[0]


def _list(idx, most: int = 6) -> str:
    idx = [str(i) for i in idx]
    return ", ".join(idx[:most]) + (f" and {len(idx) - most} more" if len(idx) > most else "")


def layout_problems(sc: "Scenario", markers, doc: dict | None = None, where=None) -> list[str]:
    """What is odd about a layout that still resolves against ``sc``, one sentence each:

    - markers at the same place (same face, same offset): counted once by the coverage, printed twice;
    - markers on one face closer than ``[markers] min_separation_m`` (no solver places them so);
    - a layout file whose ``scenario`` names another scenario than ``sc``.
    """
    from markeropt.model.geometry import TOL
    from markeropt.site.markers import resolve_markers
    from markeropt.site.site import site_of

    out = []
    if doc is not None and isinstance(doc.get("scenario"), str) and doc["scenario"] != sc.name:
        out.append(f"the layout was saved for scenario {doc['scenario']!r}, not {sc.name!r}")
    face, off = resolve_markers(sc, markers, where=where)
    faces, sep = site_of(sc).faces, sc.markers.min_separation_m
    groups: dict[tuple[int, float], list[int]] = {}
    close = []
    order = sorted(range(len(face)), key=lambda i: (int(face[i]), float(off[i])))
    for a, b in zip(order, order[1:]):
        if face[a] != face[b]:
            continue
        d = abs(float(off[b]) - float(off[a]))
        if d <= 1e-9:
            groups.setdefault((int(face[a]), float(off[a])), [a]).append(b)
        elif d < sep - TOL:
            close.append((a, b, d))
    for (f, o), idx in groups.items():
        idx = sorted(set(idx))
        out.append(f"markers {_list(idx)} are identical (wall {int(faces.wall[f])} {faces.side[f]}, offset {o:g} m)")
    for a, b, d in close[:3]:
        out.append(f"markers {min(a, b)} and {max(a, b)} are {d:.3g} m apart on wall {int(faces.wall[face[a]])}, closer than "
                   f"[markers] min_separation_m = {sep:g} m")
    if len(close) > 3:
        out.append(f"{len(close) - 3} more pairs of markers are closer than min_separation_m")
    return out
