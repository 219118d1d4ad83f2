"""Printable markers: a PDF at true scale, one page per marker (matplotlib's PDF backend).

Each marker is drawn as vector cells (one filled path, so no seams between cells), ``size_m`` from
black edge to black edge, inside a white quiet zone of ``quiet_m`` and a thin grey cut line. Under
it: the id, the dictionary, the wall, the offset from the wall's start, the height and which way it
faces. A marker of type WhyCon is drawn as WhyCon's black ring instead (outer diameter ``size_m``,
inner diameter ``WHYCON_INNER_RATIO`` of it, white centre), one vector annulus. Print at 100 % ("actual size"), never "fit to page"; the page carries a 100 mm scale bar to
check the print with a ruler.
"""
from __future__ import annotations

import io

from markeropt.errors import MarkeroptError
from markeropt.reports.kit.maps import WHYCON_INNER_RATIO, facing_name

__all__ = ["PAGE_SIZES_MM", "page_size_mm", "markers_pdf"]

#: Page sizes (width, height) in millimetres; "fit" makes each page just large enough.
PAGE_SIZES_MM = {"a4": (210.0, 297.0), "a3": (297.0, 420.0), "letter": (215.9, 279.4), "fit": None}
_MARGIN_MM = 10.0  # page margin, typical printers cannot print closer to the edge
_TEXT_MM = 48.0  # height of the text block under the marker


def page_size_mm(page: str, size_m: float, quiet_m: float) -> tuple[float, float]:
    """Width and height of the page in mm; raises when the marker does not fit on it."""
    outer = 1000.0 * (size_m + 2 * quiet_m)
    need = (outer + 2 * _MARGIN_MM, outer + _TEXT_MM + 2 * _MARGIN_MM)
    if page not in PAGE_SIZES_MM:
        raise MarkeroptError(f"unknown page size {page!r} (use one of {', '.join(PAGE_SIZES_MM)})", key="--page")
    if PAGE_SIZES_MM[page] is None:
        return need
    w, h = PAGE_SIZES_MM[page]
    if need[0] > w + 1e-9 or need[1] > h + 1e-9:
        raise MarkeroptError(
            f"a {1000 * size_m:g} mm marker with a {1000 * quiet_m:g} mm quiet zone needs {need[0]:.0f} x {need[1]:.0f} mm, "
            f"more than {_page_name(page)} page ({w:g} x {h:g} mm): use --page fit, a larger page, or a smaller --size-mm",
            key="--page")
    return w, h


def _cells_path(cells, x0: float, y0: float, cell: float):
    """One compound path of the black cells (rows merged into runs), top row at y0 + n·cell."""
    from matplotlib.path import Path as MPath

    n = cells.shape[0]
    verts, codes = [], []
    for r in range(n):
        row = cells[r]
        c = 0
        while c < n:
            if not row[c]:
                c += 1
                continue
            c1 = c
            while c1 < n and row[c1]:
                c1 += 1
            xa, xb = x0 + c * cell, x0 + c1 * cell
            yb = y0 + (n - r) * cell
            ya = yb - cell
            verts += [(xa, ya), (xb, ya), (xb, yb), (xa, yb), (xa, ya)]
            codes += [MPath.MOVETO, MPath.LINETO, MPath.LINETO, MPath.LINETO, MPath.CLOSEPOLY]
            c = c1
    return MPath(verts, codes)


def _page(plt, dictionary, m, *, size_m, quiet_m, page_mm, scenario):
    from matplotlib.patches import PathPatch, Rectangle

    W, H = page_mm
    fig = plt.figure(figsize=(W / 25.4, H / 25.4))
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, W)
    ax.set_ylim(0, H)
    ax.set_axis_off()
    side = 1000.0 * size_m
    q = 1000.0 * quiet_m
    outer = side + 2 * q
    x_out = (W - outer) / 2
    y_out = H - _MARGIN_MM - outer
    # cut line just outside the quiet zone
    ax.add_patch(Rectangle((x_out, y_out), outer, outer, fill=False, ec="0.6", lw=0.4, ls=(0, (4, 3))))
    if m.whycon:  # one annulus path (outer circle, inner circle reversed): white centre, no seams
        from matplotlib.patches import Wedge

        r = side / 2
        ax.add_patch(Wedge((x_out + q + r, y_out + q + r), r, 0, 360, width=r * (1 - WHYCON_INNER_RATIO), fc="black", ec="none", lw=0))
        what = (f"WhyCon ring  ·  outer diameter {side:g} mm, inner {side * WHYCON_INNER_RATIO:.1f} mm  ·  quiet zone {q:g} mm")
    else:
        cells = dictionary.cells_of(m.id)
        cell = side / dictionary.cells
        ax.add_patch(PathPatch(_cells_path(cells, x_out + q, y_out + q, cell), fc="black", ec="none", lw=0))
        kind = "" if m.type is None or m.type.lower() == "aruco" else f"type {m.type}, printed as ArUco  ·  "
        what = f"{kind}{dictionary.name}  ·  {side:g} mm black edge to black edge  ·  quiet zone {q:g} mm"
    ax.text(W / 2, y_out + outer + 1.5, "TOP", ha="center", va="bottom", fontsize=7, color="0.4")
    y = y_out - 8
    facing = f"{facing_name(m.facing_deg)} ({m.facing_deg:.0f}° from +x), normal ({m.nx + 0.0:+.3f}, {m.ny + 0.0:+.3f})".replace("-0.000", "+0.000")
    lines = [
        (f"id {m.id}", 16, "bold"),
        (what, 8, "normal"),
        (f"wall {m.wall} ({m.wall_label}), face {m.face}: from ({m.wall_start[0]:g}, {m.wall_start[1]:g}) "
         f"to ({m.wall_end[0]:g}, {m.wall_end[1]:g})", 8, "normal"),
        (f"centre {m.offset_m:.3f} m from the wall's start ({m.wall_length_m - m.offset_m:.3f} m from its end), "
         f"{m.z:.2f} m above the floor", 8, "normal"),
        (f"at ({m.x:.3f}, {m.y:.3f}) m, facing {facing}", 8, "normal"),
        (f"scenario {scenario}  ·  print at 100 % (actual size)", 7, "normal"),
    ]
    for text, fs, weight in lines:
        ax.text(W / 2, y, text, ha="center", va="top", fontsize=fs, fontweight=weight, family="DejaVu Sans")
        y -= 6.5 if fs < 16 else 9
    # a 100 mm scale bar (or the largest that fits) to check the printed scale
    bar = 100.0 if W - 2 * _MARGIN_MM >= 100 else 50.0
    yb = max(_MARGIN_MM / 2, y - 4)
    ax.plot([W / 2 - bar / 2, W / 2 + bar / 2], [yb, yb], color="black", lw=0.8)
    for xb in (W / 2 - bar / 2, W / 2 + bar / 2):
        ax.plot([xb, xb], [yb - 1.5, yb + 1.5], color="black", lw=0.8)
    ax.text(W / 2, yb + 1.2, f"{bar:g} mm", ha="center", va="bottom", fontsize=6)
    return fig


def markers_pdf(markers, dictionary, *, size_m: float, quiet_m: float, page: str = "a4", scenario: str = "",
                advance=lambda n=1: None) -> bytes:
    """The PDF (bytes): one page per marker, at true scale (1 mm in the file is 1 mm on paper)."""
    from matplotlib.backends.backend_pdf import PdfPages

    from markeropt.reports.plotting import _mpl

    plt = _mpl()
    page_mm = page_size_mm(page, size_m, quiet_m)
    buf = io.BytesIO()
    with PdfPages(buf, metadata={"Title": f"markeropt markers: {scenario}", "Creator": "markeropt"}) as pdf:
        for m in markers:
            fig = _page(plt, dictionary, m, size_m=size_m, quiet_m=quiet_m, page_mm=page_mm, scenario=scenario)
            pdf.savefig(fig)  # no bbox_inches: the page must keep its exact size
            plt.close(fig)
            advance()
    return buf.getvalue()


def _page_name(page: str) -> str:
    """The page in words, with its article: "an A4", "a US Letter"."""
    name = {"letter": "US Letter"}.get(page, page.upper())
    return f"{'an' if name[0] in 'AEFHILMNORSX' else 'a'} {name}"
