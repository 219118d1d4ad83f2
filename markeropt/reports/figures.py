"""The paper's result figures (Figs. 6–9) for any scenario, as matplotlib figures.

- :func:`figure_layout`: plan, a layout and the coverage heatmap (the layouts of Figs. 10–11).
- :func:`figure_floor`: the same for a floor solved part by part, each part numbered on the plan
  and its markers, coverage and bound in a table beside it.
- :func:`figure_landscape`: the single-marker landscape (Figs. 6–7): the share of poses one marker
  covers (M = 1, eq. 13) at every slot of every wall — on the plan and unrolled along the walls.
- :func:`figure_curve`: coverage vs number of markers M (Figs. 8–9), with the proven bound when the
  solves carry one, and the gain of each added marker (the paper's argument for choosing M).

Every figure has a title, axis units and a legend; save it with
:func:`markeropt.reports.plotting.save_figure` (PNG, SVG or PDF by extension).

Each figure is drawn under the scenario's own marker model (by default the whole marker); the paper's
figures are of the paper's point model, docs/marker_model.md — pass ``mo.paper_model(sc)`` to
reproduce them (examples/paper_figures.py does).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

from markeropt.coverage.evaluate import coverage_matrix, evaluate_coverage
from markeropt.reports.plotting import _aspect, _mpl, figure_size, plot_layout, plot_plan
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["Landscape", "single_marker_landscape", "figure_layout", "figure_floor", "figure_landscape", "figure_curve",
           "curve_rows"]


@dataclass(frozen=True, eq=False)
class Landscape:
    """Coverage of one marker at each slot: ``coverage[s]`` = Σ weights of poses seeing slot s / Σ weights.

    ``along`` is the slot's position on the walls unrolled face after face (metres); ``face_start``
    the unrolled position where each face begins.
    """

    scenario: "Scenario"
    coverage: np.ndarray
    along: np.ndarray
    face_start: np.ndarray

    @property
    def best(self) -> int:
        """The slot of largest single-marker coverage: the exact optimum for M = 1 over the slots."""
        return int(np.argmax(self.coverage))


def single_marker_landscape(sc: "Scenario", spacing_m: float | None = None) -> Landscape:
    """Single-marker coverage at every slot (optionally at a finer ``spacing_m`` than the scenario's)."""
    if spacing_m is not None:
        sc = dataclasses.replace(sc, markers=dataclasses.replace(sc.markers, slot_spacing_m=float(spacing_m)))
    A = coverage_matrix(sc).astype(np.float64)
    w = site_of(sc).poses.weight
    cov = (A.T @ w) / w.sum()
    slots, faces = site_of(sc).slots, site_of(sc).faces
    face_start = np.concatenate([[0.0], np.cumsum(faces.length)])
    along = face_start[slots.face] + slots.offset
    return Landscape(sc, np.asarray(cov).ravel(), along, face_start)


def _face_label(sc, f: int) -> str:
    j = int(site_of(sc).faces.wall[f])
    thin = j >= len(site_of(sc).walls) - len(sc.thin_walls)
    return f"{j}{site_of(sc).faces.side[f][0].upper()}" if thin else str(j)


def figure_landscape(sc: "Scenario", spacing_m: float | None = None, *, title: str | None = None):
    """Figs. 6–7: the share of poses covered by one marker, on the plan (top) and along the walls (bottom),
    under ``sc``'s marker model (the paper's figures: ``mo.paper_model(sc)``)."""
    plt = _mpl()
    ls = single_marker_landscape(sc, spacing_m)
    sc2 = ls.scenario
    slots, faces = site_of(sc2).slots, site_of(sc2).faces
    pct = 100 * ls.coverage
    fig = plt.figure(figsize=(10, 4.0 + 7.5 * _aspect(sc) * 0.8))
    gs = fig.add_gridspec(2, 1, height_ratios=[2.2 * _aspect(sc), 1.0])
    ax = fig.add_subplot(gs[0])
    plot_plan(sc2, ax, poses=False, slots=False, title="")
    inward = slots.xy + 0.12 * slots.normal  # draw a face's slots just off the wall, on its side
    pts = ax.scatter(inward[:, 0], inward[:, 1], c=pct, cmap="plasma", vmin=0, vmax=max(pct.max(), 1e-9), s=14, zorder=5,
                     linewidths=0)
    b = ls.best
    ax.plot(*inward[b], marker="*", ms=16, color="tab:green", mec="black", zorder=6, ls="none")
    cb = fig.colorbar(pts, ax=ax, fraction=0.035, pad=0.02)
    cb.set_label("poses covered by one marker at this slot [%]")
    ax.set_title(title or f"{sc.name}: share of the {len(site_of(sc2).poses)} poses covered by one marker (M = 1)\n"
                 f"best slot (star): wall {int(slots.wall[b])}, offset {slots.offset[b]:.2f} m, {pct[b]:.1f} % of the poses")

    ax2 = fig.add_subplot(gs[1])
    for f in range(len(faces)):
        lo, hi = slots.face_ptr[f], slots.face_ptr[f + 1]
        ax2.plot(ls.along[lo:hi], pct[lo:hi], "-", color="tab:purple", lw=1.4, label="coverage along the walls" if f == 0 else None)
        ax2.axvline(ls.face_start[f], color="0.8", lw=0.6, zorder=0)
        if hi > lo:
            ax2.text(0.5 * (ls.face_start[f] + ls.face_start[f + 1]), 1.0, _face_label(sc2, f), transform=ax2.get_xaxis_transform(),
                     ha="center", va="bottom", fontsize=7, color="0.35")
    ax2.plot(ls.along[b], pct[b], "*", ms=12, color="tab:green", mec="black", label="best single slot")
    ax2.set_xlim(0, ls.face_start[-1])
    ax2.set_ylim(0, max(pct.max() * 1.1, 1))
    ax2.set_xlabel("position along the mountable wall faces, unrolled in wall order [m] (labels: wall numbers)")
    ax2.set_ylabel("covered poses [%]")
    ax2.grid(alpha=0.3, axis="y")
    ax2.legend(loc="lower right", fontsize=8, framealpha=0.9, numpoints=1)
    fig.tight_layout()
    return fig


def figure_layout(sc: "Scenario", markers: Iterable, *, title: str | None = None, labels: Sequence | None = None):
    """The plan with a layout and the heatmap of the share of headings that see a marker."""
    markers = list(markers)
    ev = evaluate_coverage(sc, markers, detail=True)
    ax = plot_layout(sc, markers, labels=labels,
                     title=title or f"{sc.name}: {len(markers)} markers cover {100 * ev.coverage:.1f} % of the poses")
    return ax.figure


#: Parts listed one by one in :func:`figure_floor`'s table (the rest in one row).
FLOOR_ROWS = 20


def figure_floor(sc: "Scenario", markers: Iterable, parts: Sequence[dict], *, title: str | None = None,
                 first: int = FLOOR_ROWS):
    """A floor solved part by part: the plan with the layout and its heatmap, each part's number at
    its middle, and beside it a table of the parts (``parts``: the rows of a result's
    ``info["decomposition"]["parts"]``, heaviest first) — walls, slots, weight, markers, coverage
    and bound over the slots, the ``first`` heaviest one by one, the rest together."""
    plt = _mpl()
    markers = list(markers)
    w, h = figure_size(sc)
    fig = plt.figure(figsize=(w + 6.0, max(h, 0.25 * min(len(parts), first) + 2.0)), layout="constrained")
    grid = fig.add_gridspec(1, 2, width_ratios=[w, 6.0])
    ax, tab = fig.add_subplot(grid[0]), fig.add_subplot(grid[1])
    ev = evaluate_coverage(sc, markers, detail=True)
    plot_layout(sc, markers, ax, title=title or f"{sc.name}: {len(markers)} markers cover {100 * ev.coverage:.1f} % "
                f"of the poses, {len(parts)} parts")
    for i, r in enumerate(parts[:first]):
        if "xy" in r:
            ax.text(*r["xy"], f"P{i}", fontsize=8, ha="center", va="center", color="tab:purple", zorder=8,
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="tab:purple", alpha=0.85))
    head = ["part", "walls", "slots", "weight %", "markers", "coverage %", "bound %"]
    cells = [[f"P{i}", len(r["walls"]), r["slots"], f"{100 * r['weight']:.2f}", r["markers"], f"{100 * r['coverage']:.2f}",
              f"{100 * r['bound']:.2f}"] for i, r in enumerate(parts[:first])]
    rest = parts[first:]
    if rest:
        cells.append([f"{len(rest)} more", sum(len(r["walls"]) for r in rest), sum(r["slots"] for r in rest),
                      f"{100 * sum(r['weight'] for r in rest):.2f}", sum(r["markers"] for r in rest),
                      f"{100 * sum(r['coverage'] for r in rest):.2f}", f"{100 * sum(r['bound'] for r in rest):.2f}"])
    tab.axis("off")
    table = tab.table(cellText=[[str(c) for c in row] for row in cells], colLabels=head, loc="upper center",
                      cellLoc="right", colLoc="right")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    tab.set_title("each part over the slots (coverage and bound: shares of the whole floor)", fontsize=9)
    return fig


def curve_rows(results) -> list[dict]:
    """Rows {M, coverage, bound, status, method} from Placements or their ``to_dict()`` (``markeropt curve --json``)."""
    rows = []
    for r in results:
        d = r.to_dict() if hasattr(r, "to_dict") else dict(r)
        rows.append({k: d.get(k) for k in ("M", "coverage", "bound", "gap", "status", "method", "runtime_s")})
    return sorted(rows, key=lambda d: d["M"])


def figure_curve(name: str, results, *, title: str | None = None, target: float | None = None):
    """Figs. 8–9: coverage vs M (top) and the coverage each added marker gains (bottom).

    ``results``: Placements or dicts with ``M``, ``coverage``, ``bound`` (None for heuristics) and
    ``status``. A point is filled when its status is ``optimal`` (proven), hollow otherwise; an
    ``infeasible`` M (no layout meets the must-cover zones) is a cross on the axis, outside the curve.
    """
    plt = _mpl()
    rows = curve_rows(results)
    none = [r["M"] for r in rows if r["status"] == "infeasible"]
    rows = [r for r in rows if r["status"] != "infeasible"]
    M = np.array([r["M"] for r in rows])
    cov = np.array([100 * r["coverage"] for r in rows])
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    method = ", ".join(sorted({str(r["method"]) for r in rows}))
    ax.plot(M, cov, "-", color="tab:blue", lw=1.5, zorder=2)
    proven = np.array([r["status"] == "optimal" for r in rows])
    if proven.any():
        ax.plot(M[proven], cov[proven], "o", color="tab:blue", label=f"layout found ({method}), proven optimal", zorder=3)
    if (~proven).any():
        ax.plot(M[~proven], cov[~proven], "o", mfc="white", color="tab:blue", label=f"layout found ({method}), not proven", zorder=3)
    has_bound = np.array([r["bound"] is not None for r in rows])
    if has_bound.any() and not np.all(proven[has_bound]):
        ax.plot(M[has_bound], [100 * r["bound"] for r, h in zip(rows, has_bound) if h], "v--", ms=4, color="tab:orange",
                label="proven upper bound")
    if none:
        ax.plot(none, np.zeros(len(none)), "x", color="tab:red", clip_on=False, zorder=3,
                label="no layout meets the must-cover zones (infeasible)")
    if target is not None:
        ax.axhline(100 * target, color="0.5", ls=":", lw=1, label=f"target {100 * target:g} %")
    ax.set_ylabel("coverage of poses [%]")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title or f"{name}: coverage vs number of markers")
    # coverage gained per added marker since the previous M (0 markers cover nothing)
    gain = np.diff(np.r_[0.0, cov]) / np.diff(np.r_[0, M]) if len(M) else np.empty(0)
    consecutive = len(M) > 0 and M[0] == 1 and np.all(np.diff(M) == 1)  # never after an infeasible M
    ax2.bar(M, gain, color="tab:green", width=0.7,
            label="gain of the M-th marker" if consecutive else "gain per added marker since the previous M")
    ax2.set_xlabel("number of markers M")
    ax2.set_ylabel("gain [% points per marker]")
    ax2.grid(alpha=0.3, axis="y")
    ax2.legend(loc="upper right", fontsize=8)
    ticks = np.union1d(M, none).astype(int)
    ax2.set_xticks(ticks if len(ticks) <= 25 else ticks[:: max(1, len(ticks) // 20)])
    fig.tight_layout()
    return fig
