"""The paper's flight figures (Figs. 10–13) from a localisation study (:func:`markeropt.localization.run_study`).

- :func:`figure_trajectories` (Figs. 10–11): the trajectories with the camera's heading (blue
  arrows) over the optimised layout (left, green markers) and a random layout of the same M (right,
  red markers).
- :func:`figure_errors` (Figs. 12–13): mean and variance over the Monte-Carlo runs of the position
  and yaw errors along the trajectories, laid end to end, for both layouts.
- :func:`plot_study`: the whole study on one page — every layout with the trajectories, the errors
  along them, and the blind and lost fractions (``markeropt simulate --plot``).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from markeropt.reports.plotting import _aspect, _mpl, plot_plan

if TYPE_CHECKING:
    from markeropt.localization import Study
    from markeropt.model.scenario import Scenario

__all__ = ["figure_trajectories", "figure_errors", "plot_study", "LAYOUT_STYLE"]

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


def _color(name: str) -> str:
    return LAYOUT_STYLE.get(name, ("k",))[0]


def _draw_layout(sc: "Scenario", study: "Study", name: str, ax) -> None:
    plot_plan(sc, ax, poses=False, slots=False, title=f"{name} layout (M = {study.M})")
    for t in study.truths:
        ax.plot(t.xy[:, 0], t.xy[:, 1], "-", lw=1.0, color="0.35", zorder=4)
        step = max(1, len(t) // 12)  # camera heading arrows, as the paper draws them
        ax.quiver(t.xy[::step, 0], t.xy[::step, 1], np.cos(t.yaw[::step]), np.sin(t.yaw[::step]), color="tab:blue",
                  scale=25, width=0.004, zorder=5)
    c = _color(name)
    for m in study.layouts[name].markers:
        ax.plot(m.x, m.y, "s", ms=7, color=c, mec="k", mew=0.5, zorder=6)


def plot_study(sc: "Scenario", study: "Study", title: str | None = None):
    """Top: every layout with the trajectories and camera headings. Bottom: mean ± std over runs of
    the position and yaw errors along the trajectories (laid end to end), and blind/lost fractions."""
    plt = _mpl()
    names = list(study.layouts)
    fig, axes = plt.subplots(2, max(3, len(names)), figsize=(5.2 * max(3, len(names)), 9.5))
    for ax, name in zip(axes[0], names):
        _draw_layout(sc, study, name, ax)
    bounds = np.cumsum([0] + [len(t) for t in study.truths]) * study.settings.dt
    for name in names:
        pm, ps, ym, ys = study.layouts[name].mean_curves()
        t = np.arange(len(pm)) * study.settings.dt
        for ax, m, s in ((axes[1][0], pm, ps), (axes[1][1], ym, ys)):
            ax.plot(t, m, color=_color(name), lw=1.3, label=name)
            ax.fill_between(t, np.maximum(m - s, 0), m + s, color=_color(name), alpha=0.15, lw=0)
    for ax, lab in ((axes[1][0], "position error [m]"), (axes[1][1], "yaw error [deg]")):
        for b in bounds[1:-1]:
            ax.axvline(b, color="0.6", lw=0.7, ls=":")
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_ylim(bottom=0)
        ax.set_xlabel("time along the five trajectories, laid end to end [s]")
        ax.set_ylabel(lab + " (mean ± std over runs)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax = axes[1][2]
    summ = {n: study.layouts[n].summary() for n in names}
    x = np.arange(len(names))
    ax.bar(x - 0.27, [summ[n]["blind_fraction"] for n in names], 0.27, label="steps with no marker in view", color="0.6")
    for dx, key, hatch, label in ((0.0, "time_lost_fraction", "//", "steps lost"),
                                  (0.27, "lost_fraction", None, "flights that end lost")):
        val = [summ[n][key] for n in names]
        err = np.array([[max(0.0, v - summ[n][key + "_ci95"][0]), max(0.0, summ[n][key + "_ci95"][1] - v)]
                        for n, v in zip(names, val)]).T
        ax.bar(x + dx, val, 0.27, yerr=err, capsize=3, color=[_color(n) for n in names], hatch=hatch, edgecolor="k",
               lw=0.4, label=f"{label} (> {study.settings.lost_m:g} m)")
    ax.set_xticks(x, names)
    ax.set_ylim(0, 1)
    ax.set_ylabel("fraction")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    for ax in axes[0][len(names):]:
        ax.axis("off")
    fig.suptitle(title or f"{sc.name}: EKF flights, {study.layouts[names[0]].runs} Monte-Carlo runs per layout")
    return fig
