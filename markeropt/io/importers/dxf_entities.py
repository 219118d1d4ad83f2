"""Read a DXF drawing's entities as point chains in metres: units, block references exploded, curves flattened.

LINE, LWPOLYLINE, POLYLINE, ARC, CIRCLE, ELLIPSE and SPLINE are flattened to segments within
``arc_tolerance_m``; block references (INSERT) are exploded (an entity on layer ``0`` inside a block
takes the INSERT's layer); an ARC on a door layer read as unmountable is a door swing, read as its two radii
(the leaf and the door shut across its opening). Everything else (TEXT, DIMENSION, HATCH, meshes, …) is skipped and counted.
Coordinates are converted to metres with ``$INSUNITS`` (or ``units=``). ezdxf's own log lines are
collected rather than printed.
"""
from __future__ import annotations

import contextlib
import logging
from collections import Counter

import numpy as np

from markeropt.errors import ScenarioError

__all__ = ["UNITS", "quiet_ezdxf", "units_factor", "pieces"]

#: Metres per drawing unit, by name (for ``units=``) — the $INSUNITS codes are converted by ezdxf.
UNITS = {"mm": 0.001, "cm": 0.01, "dm": 0.1, "m": 1.0, "km": 1000.0, "in": 0.0254, "ft": 0.3048, "yd": 0.9144}

_CURVES = ("LINE", "LWPOLYLINE", "POLYLINE", "ARC", "CIRCLE", "ELLIPSE", "SPLINE")


@contextlib.contextmanager
def quiet_ezdxf(messages: list):
    """Keep ezdxf's own log lines out of the command's output; collect them for one note."""
    lg = logging.getLogger("ezdxf")

    class _Collect(logging.Handler):
        def emit(self, record):
            messages.append(record.getMessage())

    h = _Collect(level=logging.WARNING)
    old = lg.propagate
    lg.addHandler(h)
    lg.propagate = False
    try:
        yield
    finally:
        lg.removeHandler(h)
        lg.propagate = old


def units_factor(doc, units, path) -> float:
    """Metres per drawing unit: ``units`` by name, else the drawing's ``$INSUNITS`` (unitless is refused)."""
    if units is not None:
        if units not in UNITS:
            raise ScenarioError(f"unknown unit {units!r} (use one of {', '.join(UNITS)})", path=path, key="--units")
        return UNITS[units]
    code = int(doc.header.get("$INSUNITS", 0) or 0)
    if code == 0:
        raise ScenarioError("the drawing is unitless ($INSUNITS = 0): say which unit it uses with --units mm|cm|m|in|ft",
                            path=path, key="$INSUNITS")
    from ezdxf import units as ezunits

    try:
        return float(ezunits.conversion_factor(code, ezunits.InsertUnits.Meters))
    except (KeyError, ValueError, TypeError):
        raise ScenarioError(f"unsupported $INSUNITS code {code}: pass --units", path=path, key="$INSUNITS") from None


def _entities(container, skipped: Counter, layer_of_parent=None, depth=0):
    """Yield (entity, effective layer) for the curve entities, exploding block references; count the rest."""
    for e in container:
        kind = e.dxftype()
        layer = e.dxf.get("layer", "0")
        if layer_of_parent is not None and layer == "0":
            layer = layer_of_parent
        if kind in _CURVES:
            yield e, layer
        elif kind == "INSERT":
            if depth >= 8:
                skipped["INSERT nested deeper than 8"] += 1
                continue
            try:
                yield from _entities(list(e.virtual_entities()), skipped, layer, depth + 1)
            except Exception:  # noqa: BLE001 - ezdxf raises various errors on broken blocks
                skipped[f"INSERT of a broken block ({e.dxf.get('name', '?')})"] += 1
        else:
            skipped[kind] += 1


def pieces(doc, factor, arc_tol, skipped: Counter, swing=None):
    """(points (n,2) in metres, closed, layer, description) for every usable entity.

    ``swing(layer)`` true: an ARC on that layer is a door swing, read as its two radii — the leaf drawn open
    and the door shut across its opening (start, centre, end) — not as the curve the leaf sweeps."""
    from ezdxf import path as ezpath

    out = []
    for e, layer in _entities(doc.modelspace(), skipped):
        kind = e.dxftype()
        desc = f"{kind} #{e.dxf.get('handle', '?')} on layer {layer}"
        try:
            if kind == "LINE":
                pts = np.array([(e.dxf.start.x, e.dxf.start.y), (e.dxf.end.x, e.dxf.end.y)], dtype=float)
                closed = False
            elif kind == "ARC" and swing is not None and swing(layer):
                c = e.ocs().to_wcs(e.dxf.center)
                pts = np.array([(v.x, v.y) for v in (e.start_point, c, e.end_point)], dtype=float)
                closed, desc = False, f"door swing {desc}"
            else:
                if kind == "POLYLINE" and (e.is_poly_face_mesh or e.is_polygon_mesh):
                    skipped["POLYLINE mesh"] += 1
                    continue
                closed = kind in ("CIRCLE",) or bool(e.closed if kind == "LWPOLYLINE" else e.is_closed if kind == "POLYLINE" else False)
                p = ezpath.make_path(e)
                pts = np.array([(v.x, v.y) for v in p.flattening(arc_tol / factor)], dtype=float).reshape(-1, 2)
        except Exception:  # noqa: BLE001 - a malformed entity: skip it, say so
            skipped[f"malformed {kind}"] += 1
            continue
        pts = pts * factor
        if len(pts) >= 2:
            keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-12]
            pts = pts[keep]
        if len(pts) >= 3 and np.hypot(*(pts[0] - pts[-1])) <= 1e-9:
            pts, closed = pts[:-1], True
        if len(pts) >= 2:
            out.append((pts, closed and len(pts) >= 3, layer, desc))
    return out
