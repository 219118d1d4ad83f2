"""The single-marker landscape (paper Fig. 6) and a layout heatmap for room 1, as PNG and SVG.

Room 1 is loaded under the paper's point model, docs/marker_model.md (``mo.paper_model``: a marker is
its centre, hung exactly), as the paper's figure is; ``markeropt figure fig6`` on the file draws the
scenario's own (by default whole-marker) model instead.

    python examples/paper_figures.py [OUTPUT_FOLDER]
"""
import sys
import tempfile
from pathlib import Path

import markeropt as mo
from markeropt.reports.figures import figure_landscape, figure_layout, single_marker_landscape
from markeropt.reports.plotting import save_figure

MODELS = Path(__file__).resolve().parent.parent / "models"
out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="markeropt-"))
out.mkdir(parents=True, exist_ok=True)

sc = mo.paper_model(mo.load_scenario(MODELS / "room1.toml"))  # the paper's point model, docs/marker_model.md
ls = single_marker_landscape(sc)
s = mo.site_of(sc).slots
print(f"best single marker: wall {s.wall[ls.best]}, offset {s.offset[ls.best]:.2f} m, covers {100 * ls.coverage[ls.best]:.2f} %")
for ext in ("png", "svg"):
    save_figure(figure_landscape(sc), out / f"fig6.{ext}")
res = mo.solve_placement(sc, M=10, method="greedy")
save_figure(figure_layout(sc, res.markers), out / "layout.png")
print(f"wrote {out}/fig6.png, fig6.svg, layout.png")
