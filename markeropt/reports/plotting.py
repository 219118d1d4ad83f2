"""Figures of a scenario and a layout with matplotlib: the plan, poses, slots, markers, coverage heatmap."""
from __future__ import annotations

import io
from typing import TYPE_CHECKING, Iterable

import numpy as np

from markeropt.io.atomic import write_atomic
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["plot_plan", "plot_layout", "save_figure", "figure_size"]


def _mpl():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_plan(sc: "Scenario", ax=None, *, poses: bool = True, slots: bool = True, title: str | None = None,
              walls: bool = False):
    """Draw walls (mountable solid, unmountable dashed), face normals, poses and slots; ``walls``:
    each wall's number at its middle (the numbers layouts and ``unmountable_edges`` use)."""
    plt = _mpl()
    if ax is None:
        _, ax = plt.subplots(figsize=figure_size(sc))
    w = site_of(sc).walls
    lw = 2.2 if len(w) < 200 else 1.0
    for j in range(len(w)):
        (x0, y0), (x1, y1) = w.start[j], w.end[j]
        ax.plot([x0, x1], [y0, y1], color="black" if w.mountable[j] else "tab:gray", lw=lw if w.mountable[j] else 0.7 * lw,
                ls="-" if w.mountable[j] else "--", solid_capstyle="round", zorder=3)
    if walls:
        mid = (np.asarray(w.start) + np.asarray(w.end)) / 2.0
        size = 7 if len(w) < 100 else 4
        for j, (x, y) in enumerate(mid):
            ax.text(x, y, str(j), fontsize=size, ha="center", va="center", color="tab:purple", zorder=8,
                    bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.8))
    if sc.obstacles:
        for o in sc.obstacles:
            ax.fill(*o.array.T, color="0.85", zorder=1)
    for region in sc.interest:
        ax.fill(*np.asarray(region.points).T, color="gold", alpha=0.25, zorder=0, label=f"interest ×{region.weight:g}")
    if poses:
        p = site_of(sc).poses.positions
        ax.plot(p[:, 0], p[:, 1], ".", ms=1.5, color="tab:blue", alpha=0.5, zorder=2, label=f"{len(site_of(sc).poses)} poses")
    if slots and len(site_of(sc).slots):
        s = site_of(sc).slots
        ax.plot(s.xy[:, 0], s.xy[:, 1], "|", ms=4, color="tab:green", zorder=4, label=f"{len(s)} slots")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"{sc.name}: {len(w)} walls, {len(site_of(sc).faces)} mountable faces")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.9)
    return ax


def _aspect(sc) -> float:
    pts = sc.boundary.array
    span = pts.max(axis=0) - pts.min(axis=0)
    return float(np.clip(span[1] / span[0], 0.4, 1.6))


#: Inches of figure per metre of plan beyond a room's size, and the largest side, inches.
INCH_PER_M, MAX_INCH = 0.3, 40.0


def figure_size(sc: "Scenario") -> tuple[float, float]:
    """A plan figure's (width, height) in inches from the plan's extent: 8 inches wide up to a room's
    12 m, then 0.3 inch a metre (a 100 m floor: 30 inches, its rooms and numbers legible), the
    height by the plan's aspect (within 0.4–1.6 for rooms), neither side above 40 inches."""
    pts = sc.boundary.array
    span = np.maximum(pts.max(axis=0) - pts.min(axis=0), 1e-9)
    width = float(np.clip(INCH_PER_M * span[0] + 4.4, 8.0, MAX_INCH))
    aspect = float(span[1] / span[0]) if max(span) > 12.0 else _aspect(sc)
    scale = min(1.0, MAX_INCH / (width * aspect))  # a tall plan: both sides shrink together
    return width * scale, max(width * aspect * scale, 3.0)


def _points_per_metre(sc: "Scenario", ax) -> float:
    """Marker-size points per metre of plan on ``ax`` (for squares a grid cell wide)."""
    pts = sc.boundary.array
    span = max(float(np.ptp(pts[:, 0])), 1e-9)
    width_in = ax.figure.get_size_inches()[0] * ax.get_position().width
    return 72.0 * width_in / span


def coverage_grid(sc: "Scenario", views: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per position: the share of its (weighted) headings that see at least one marker."""
    poses = site_of(sc).poses
    w = poses.weight
    seen = np.bincount(poses.position, weights=w * (views > 0), minlength=len(poses.positions))
    tot = np.bincount(poses.position, weights=w, minlength=len(poses.positions))
    return poses.positions[:, 0], poses.positions[:, 1], seen / tot


def plot_layout(sc: "Scenario", markers: Iterable, ax=None, *, title: str | None = None, heatmap: bool = True,
                labels: Iterable | None = None):
    """Plan, markers (numbered, an arrow for the way each faces) and a heatmap of covered headings.

    ``labels`` replaces the markers' numbers (0, 1, ...) next to them, e.g. by their printed ids.
    """
    from markeropt.coverage.evaluate import evaluate_coverage

    plt = _mpl()
    markers = list(markers)
    if ax is None:
        _, ax = plt.subplots(figsize=figure_size(sc))
    ev = evaluate_coverage(sc, markers, detail=True)
    plot_plan(sc, ax, poses=False, slots=False, title=title)
    if heatmap:
        x, y, share = coverage_grid(sc, ev.views)
        g = sc.pose_settings.grid_m if sc.pose_settings.random is None and sc.pose_settings.file is None else None
        cell = (0.9 * g * _points_per_metre(sc, ax)) ** 2 if g else 6  # a square a grid cell wide
        sc_ = ax.scatter(x, y, c=share, cmap="viridis", vmin=0, vmax=1, s=cell, marker="s", zorder=1, linewidths=0)
        cb = plt.colorbar(sc_, ax=ax, fraction=0.035, pad=0.02)
        cb.set_label("share of headings that see a marker")
    labels = [str(i) for i in range(len(markers))] if labels is None else [str(v) for v in labels]
    xy = np.array([(m.x, m.y) if hasattr(m, "x") else (m["x"], m["y"]) for m in markers], dtype=float).reshape(-1, 2)
    n = np.array([(m.nx, m.ny) if hasattr(m, "nx") else (m["nx"], m["ny"]) for m in markers], dtype=float).reshape(-1, 2)
    arrow = _arrow_length(sc)
    for (mx, my), (nx, ny) in zip(xy, n):
        ax.plot(mx, my, "s", ms=7, color="tab:red", mec="white", zorder=6)
        ax.annotate("", xy=(mx + arrow * nx, my + arrow * ny), xytext=(mx, my),
                    arrowprops=dict(arrowstyle="->", color="tab:red", lw=1.5), zorder=6)
    for label, p in zip(labels, label_positions(xy, n, arrow)):
        ax.text(*p, label, fontsize=8, ha="center", va="center", color="tab:red", zorder=7,
                bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.75))
    ax.set_title(title or f"{sc.name}: {len(markers)} markers, coverage {100 * ev.coverage:.1f} %")
    return ax


def _arrow_length(sc: "Scenario") -> float:
    """The facing arrow's length, m: 4.5 % of the plan's diagonal (0.45 m in a 10 m room), so a floor's
    arrows and labels keep their size on the page."""
    pts = np.asarray(sc.boundary.points, dtype=float)
    return 0.045 * float(np.hypot(*np.ptp(pts, axis=0)))


def label_positions(xy: np.ndarray, normal: np.ndarray, arrow: float) -> np.ndarray:
    """Where each marker's label goes: in front of it, past its arrow's tip — inside the room it faces,
    so labels of markers back to back on a partition fall on their own sides and none runs off the
    plan into the title or the ticks — pushed further out along the marker's normal while it would
    sit within one arrow length of a label already placed."""
    out = np.empty_like(np.asarray(xy, dtype=float))
    for i, (p, nv) in enumerate(zip(xy, normal)):
        for k in range(8):
            q = p + (1.6 + 0.8 * k) * arrow * nv
            if i == 0 or np.hypot(*(out[:i] - q).T).min() >= arrow:
                break
        out[i] = q
    return out


def save_figure(fig_or_ax, path) -> None:
    """Save a figure (PNG, SVG or PDF by extension) atomically and close it."""
    plt = _mpl()
    fig = fig_or_ax.figure if hasattr(fig_or_ax, "figure") and not hasattr(fig_or_ax, "savefig") else fig_or_ax
    buf = io.BytesIO()
    fmt = str(path).rsplit(".", 1)[-1].lower()
    if fig.get_layout_engine() is None:  # a figure that brought its own layout keeps it
        fig.tight_layout()
    fig.savefig(buf, format=fmt, dpi=150)
    plt.close(fig)
    write_atomic(path, buf.getvalue())


def plot_slot_values(sc: "Scenario", values: np.ndarray, markers: Iterable = (), ax=None, *, title: str | None = None):
    """Each slot coloured by its marginal value (share of pose weight per marker at the LP optimum).

    ``values`` has one entry per slot of ``site_of(sc).slots`` (NaN for slots the reduced model dropped).
    """
    plt = _mpl()
    if ax is None:
        _, ax = plt.subplots(figsize=figure_size(sc))
    plot_plan(sc, ax, poses=False, slots=False, title=title)
    s = site_of(sc).slots
    share = 100 * np.asarray(values, dtype=float) / site_of(sc).poses.total_weight
    off = s.xy + 0.12 * s.normal  # draw just in front of the face, so both faces of a thin wall show
    dead = ~np.isfinite(share)
    ax.scatter(off[dead, 0], off[dead, 1], s=10, color="0.75", marker="o", zorder=4, label="dominated slot")
    pts = ax.scatter(off[~dead, 0], off[~dead, 1], c=share[~dead], cmap="magma", s=14, zorder=5)
    cb = plt.colorbar(pts, ax=ax, fraction=0.035, pad=0.02)
    cb.set_label("LP marginal value of a marker [% of pose weight]")
    for m in markers:
        ax.plot(m.x, m.y, "s", ms=7, color="tab:cyan", mec="black", zorder=6)
    ax.set_title(title or f"{sc.name}: where markers pay (LP duals)")
    return ax
