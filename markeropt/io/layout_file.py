"""Layout files (docs/reference/layout_file.md): the ``markers`` list of a saved layout, read with one
clear error per problem. A layout is written by :meth:`markeropt.Placement.to_json`."""
from __future__ import annotations

import json
from pathlib import Path

from markeropt.errors import LayoutError

__all__ = ["read_layout"]


def read_layout(path) -> list[dict]:
    """The ``markers`` list of a layout JSON file (docs/reference/layout_file.md); other keys are ignored."""
    path = Path(path)
    if not path.is_file():
        raise LayoutError("file does not exist", path=path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LayoutError(f"not a valid JSON layout: {exc}", path=path) from None
    if not isinstance(data, dict) or not isinstance(data.get("markers"), list):
        raise LayoutError("must be a JSON object with a list under 'markers'", path=path, key="markers")
    for i, m in enumerate(data["markers"]):
        if not isinstance(m, dict):
            raise LayoutError("each marker must be an object", path=path, key=f"markers[{i}]")
    return data["markers"]
