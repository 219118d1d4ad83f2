"""Figures of the flight study: trajectories over the layouts (paper Figs. 10–11) and the errors
along the trajectories (Figs. 12–13)."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..plotting import _mpl, plot_plan

if TYPE_CHECKING:
    from ..scenario import Scenario
    from .study import Study

__all__ = ["plot_study"]

COLORS = {"given": "tab:green", "random": "tab:red", "even": "tab:blue"}


def _draw_layout(sc: "Scenario", study: "Study", name: str, ax) -> None:
    plot_plan(sc, ax, poses=False, slots=False, title=f"{name} layout (M = {study.M})")
    for t in study.truths:
        ax.plot(t.xy[:, 0], t.xy[:, 1], "-", lw=1.0, color="0.35", zorder=4)
        step = max(1, len(t) // 12)  # camera heading arrows, as the paper draws them
        ax.quiver(t.xy[::step, 0], t.xy[::step, 1], np.cos(t.yaw[::step]), np.sin(t.yaw[::step]), color="tab:blue",
                  scale=25, width=0.004, zorder=5)
    c = COLORS.get(name, "k")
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
            ax.plot(t, m, color=COLORS.get(name), lw=1.3, label=name)
            ax.fill_between(t, np.maximum(m - s, 0), m + s, color=COLORS.get(name), alpha=0.15, lw=0)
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
    ax.bar(x - 0.2, [summ[n]["blind_fraction"] for n in names], 0.4, label="steps with no marker in view", color="0.6")
    lost = [summ[n]["lost_fraction"] for n in names]
    err = np.array([[l - summ[n]["lost_fraction_ci95"][0], summ[n]["lost_fraction_ci95"][1] - l] for n, l in zip(names, lost)]).T
    ax.bar(x + 0.2, lost, 0.4, yerr=err, capsize=3, color=[COLORS.get(n) for n in names],
           label=f"flights that lose track (> {study.settings.lost_m:g} m)")
    ax.set_xticks(x, names)
    ax.set_ylim(0, 1)
    ax.set_ylabel("fraction")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    for ax in axes[0][len(names):]:
        ax.axis("off")
    fig.suptitle(title or f"{sc.name}: EKF flights, {study.layouts[names[0]].runs} Monte-Carlo runs per layout")
    return fig
