"""The paper's flight figures (Figs. 10–13) from a localisation study (:func:`markeropt.localization.run_study`).

- :func:`figure_trajectories` (Figs. 10–11): the trajectories with the camera's heading (blue
  arrows) over the optimised layout (left, green markers) and a random layout of the same M (right,
  red markers).
- :func:`figure_errors` (Figs. 12–13): mean and variance over the Monte-Carlo runs of the position
  and yaw errors along the trajectories, laid end to end, for both layouts.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .plotting import _aspect, _mpl, plot_plan

if TYPE_CHECKING:
    from .localization import Study
    from .scenario import Scenario

__all__ = ["figure_trajectories", "figure_errors", "LAYOUT_STYLE"]

_FLOOR = 1e-4  # values below are drawn at the bottom of the log axes

#: How each layout of a study is drawn: colour and the name used in legends.
LAYOUT_STYLE = {"given": ("tab:green", "optimised"), "random": ("tab:red", "random"), "even": ("tab:blue", "evenly spaced")}


def figure_trajectories(sc: "Scenario", study: "Study", layouts=("given", "random"), *, title: str | None = None):
    """Figs. 10–11: the study's trajectories and camera headings over each layout, side by side."""
    plt = _mpl()
    layouts = [n for n in layouts if n in study.layouts]
    fig, axes = plt.subplots(1, len(layouts), figsize=(6.5 * len(layouts), 6.5 * _aspect(sc) + 0.8), squeeze=False)
    for ax, name in zip(axes[0], layouts):
        color, label = LAYOUT_STYLE.get(name, ("k", name))
        plot_plan(sc, ax, poses=False, slots=False, title=f"{label} layout, M = {study.M}")
        for k, t in enumerate(study.truths):
            ax.plot(t.xy[:, 0], t.xy[:, 1], "-", lw=1.1, color=f"C{k % 10}", zorder=4, label=t.name)
            step = max(1, len(t) // 15)
            ax.quiver(t.xy[::step, 0], t.xy[::step, 1], np.cos(t.yaw[::step]), np.sin(t.yaw[::step]), color="tab:blue",
                      scale=28, width=0.0035, zorder=5)
        mk = study.layouts[name].markers
        ax.plot([m.x for m in mk], [m.y for m in mk], "s", ms=8, color=color, mec="black", mew=0.6, zorder=6, ls="none",
                label=f"{label} markers")
    axes[0][0].plot([], [], marker=r"$\rightarrow$", color="tab:blue", ls="none", ms=10, label="camera heading")
    handles, labels = [], []
    for ax in axes[0]:  # one legend for all panels, under them, so that no trajectory is hidden
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), fontsize=8, numpoints=1, frameon=False)
    fig.suptitle(title or f"{sc.name}: the {len(study.truths)} trajectories with optimised and random markers")
    rows = -(-len(labels) // 5)
    fig.tight_layout(rect=(0, 0.035 + 0.04 * rows, 1, 0.96))
    return fig


def figure_errors(sc: "Scenario", study: "Study", layouts=("given", "random"), *, title: str | None = None):
    """Figs. 12–13: mean and variance over runs of the position and yaw errors along the trajectories."""
    plt = _mpl()
    layouts = [n for n in layouts if n in study.layouts]
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True)
    dt = study.settings.dt
    bounds = np.cumsum([0] + [len(t) for t in study.truths]) * dt
    for name in layouts:
        color, label = LAYOUT_STYLE.get(name, ("k", name))
        pm, ps, ym, ys = study.layouts[name].mean_curves()
        t = np.arange(len(pm)) * dt
        for ax, v in ((axes[0, 0], pm), (axes[0, 1], ps**2), (axes[1, 0], ym), (axes[1, 1], ys**2)):
            ax.plot(t, np.maximum(v, _FLOOR), color=color, lw=1.2, label=f"{label} layout")
    labels = (("mean position error [m]", "variance of the position error [m²]"),
              ("mean yaw error [deg]", "variance of the yaw error [deg²]"))
    for r in range(2):
        for c in range(2):
            ax = axes[r, c]
            for b in bounds[1:-1]:
                ax.axvline(b, color="0.6", lw=0.7, ls=":")
            ax.set_yscale("log")  # errors span decades once a filter runs blind
            ax.set_ylim(bottom=_FLOOR)
            ax.set_ylabel(labels[r][c])
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8, loc="upper left")
            if r == 1:
                ax.set_xlabel("time along the trajectories, laid end to end (dotted: next trajectory) [s]")
    runs = study.layouts[layouts[0]].runs if layouts else 0
    fig.suptitle(title or f"{sc.name}: EKF estimation errors over {runs} Monte-Carlo runs per layout (M = {study.M})")
    fig.tight_layout()
    return fig
