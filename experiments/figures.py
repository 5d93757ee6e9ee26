"""Static pictures of results: Table I beside the paper's, learning curves, a set's trajectory.

Drawn on matplotlib ``Figure`` objects (no pyplot state), so that any thread or process may
draw them; labels come from the metric declarations (``model.metrics``). Every line drawn is at
least one pixel wide at the resolution the figure is saved at (a thinner one fades out).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap, LogNorm
from matplotlib.figure import Figure

from swarm_forage.experiments.observe import Observed
from swarm_forage.model.metrics import get_metric, table_metrics
from swarm_forage.model.rules import MODES


def table1_figure(table: pd.DataFrame, path: Path) -> None:
    """Per metric: each policy's mean with its 95% CI, and the paper's value beside it."""
    metrics = [get_metric(m) for m in table_metrics()]
    fig = Figure(figsize=(5 * len(metrics), 4.8), layout="constrained")
    axes = fig.subplots(1, len(metrics), squeeze=False)[0]
    ys = range(len(table))
    for ax, metric in zip(axes, metrics, strict=True):
        name = metric.name
        ax.errorbar(
            table[f"{name}_mean"],
            ys,
            xerr=table[f"{name}_ci95"].fillna(0),
            fmt="o",
            color="tab:blue",
            capsize=4,
            label="this model (mean, 95% CI)",
        )
        if f"paper_{metric.reference}" in table:
            ax.scatter(
                table[f"paper_{metric.reference}"],
                ys,
                marker="D",
                color="tab:red",
                label="paper, Table I",
            )
        ax.set_yticks(list(ys), table["policy"])
        ax.invert_yaxis()
        ax.set_xlabel(metric.label)
        ax.grid(axis="x", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, frameon=False)
    fig.get_layout_engine().set(rect=(0, 0.07, 1, 0.93))
    fig.suptitle("Table I: this model beside Yogeswaran et al. (2013)")
    fig.savefig(path, dpi=120)


def learning_curves_figure(runs: pd.DataFrame, path: Path, sets: int | None = None) -> None:
    """The Table I metrics and run length by run number, one line per policy.

    ``runs`` has one row per run, or (with ``sets``, how many sets they average) one row per
    policy and run number already averaged over the sets.
    """
    metrics = [get_metric(m) for m in (*table_metrics(), "steps")]
    names = [m.name for m in metrics]
    curves = runs.groupby(["policy", "run"], sort=False)[names].mean().reset_index()
    fig = Figure(figsize=(4.75 * len(metrics), 4.5), layout="constrained")
    axes = fig.subplots(1, len(metrics), squeeze=False)[0]
    for ax, metric in zip(axes, metrics, strict=True):
        for policy, group in curves.groupby("policy", sort=False):
            ax.plot(group["run"], group[metric.name], label=policy, linewidth=1.4)
        ax.set_xlabel("run within the set")
        ax.set_ylabel(metric.label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize="small", ncol=2)
    if sets is None:
        sets = runs.groupby("policy")["set"].nunique().max()
    fig.suptitle(f"Learning curves (mean over {sets} sets)")
    fig.savefig(path, dpi=120)


def trajectory_figure(seen: Observed, title: str, path: Path) -> None:
    """Where the robots went (rounds spent per cell, by mode) and what they learned (the
    swarm's mean max-Q per cell for G = 0 and G = 1, with the map's puck cells marked)."""
    fig = Figure(figsize=(13, 7.4), layout="constrained")
    modes = list(MODES)
    axes = fig.subplot_mosaic([modes, ["q0", "q0", "q1", "q1"]])
    walls = np.where(seen.obstacle.T, 1.0, np.nan)
    extent = (-0.5, seen.obstacle.shape[0] - 0.5, -0.5, seen.obstacle.shape[1] - 0.5)

    def arena(ax: Axes, values: np.ndarray, label: str, cmap: str, norm=None) -> None:
        shown = np.ma.masked_where(seen.obstacle.T, values.T)
        image = ax.imshow(shown, origin="lower", cmap=cmap, norm=norm, extent=extent)
        ax.imshow(walls, origin="lower", cmap=ListedColormap(["dimgray"]), extent=extent)
        ax.contour(
            seen.home.T.astype(float),
            levels=[0.5],
            colors="white",
            linewidths=1.2,
            origin="lower",
            extent=extent,
        )
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(image, ax=ax, shrink=0.8, label=label)

    for k, mode in enumerate(modes):
        visits = seen.visits[k].astype(float)
        top = max(1.0, float(visits.max()))
        arena(axes[mode], visits, "robot-rounds", "magma", LogNorm(vmin=1, vmax=top, clip=True))
        share = visits.sum() / max(1, seen.visits.sum())
        axes[mode].set_title(f"{mode.lower()}\n{share:.1%} of robot-rounds")  # fits the panel
    for g in (0, 1):
        ax = axes[f"q{g}"]
        best = seen.q[:, :, :, g, :].max(axis=-1).mean(axis=0)
        arena(ax, best, "max Q (mean over robots)", "viridis")
        if len(seen.puck_cells):
            ax.scatter(*seen.puck_cells.T, s=36, facecolors="none", edgecolors="orange", lw=1.5)
        carrying = "carrying a puck" if g else "empty gripper"
        ax.set_title(f"final max Q, G = {g} ({carrying}); rings: puck cells")
    fig.suptitle(f"{title}: where the robots went, and what they learned")
    fig.savefig(path, dpi=110)
