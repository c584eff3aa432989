"""The rig design loop's trade-off plot: it draws the rounds and computes nothing."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from hydroqft.plotting._axes import caller_axes

__all__ = ["plot_rig_rounds"]


def plot_rig_rounds(rounds: Any, pass_rate: Any, mean_settling_time: Any, passed: Any, *,
                    chosen: int | None = None, title: str = "", ax: Any = None) -> Figure:
    """Pass rate on the rig against mean 2 % settling time, one point per design round.

    Parameters
    ----------
    rounds : array_like of int
        Round numbers (labels of the points).
    pass_rate : array_like of float
        Fraction of the sweep samples that pass (0 to 1), per round.
    mean_settling_time : array_like of float, s
        Mean 2 % settling time over the sweep, per round (NaN: none settled).
    passed : array_like of bool
        The round passes the rig (every sample and the worst case); drawn filled.
    chosen : int, optional
        Index of the kept round (circled).
    title : str
        Axes title.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into (default: a new figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if ax is None:
        fig = Figure(figsize=(5.0, 3.6), layout="constrained")
        ax = fig.subplots()
    else:
        ax = caller_axes(ax, 1)[0]
        fig = ax.figure
    r = np.asarray(rounds)
    x = np.asarray(mean_settling_time, dtype=float)
    y = 100.0 * np.asarray(pass_rate, dtype=float)
    ok = np.asarray(passed, dtype=bool)
    ax.plot(x, y, color="0.6", lw=0.8, zorder=1)
    if ok.any():
        ax.scatter(x[ok], y[ok], color="tab:green", zorder=2, label="passes the rig")
    if (~ok).any():
        ax.scatter(x[~ok], y[~ok], facecolor="none", edgecolor="tab:red", zorder=2,
                   label="fails on the rig")
    for xi, yi, ri in zip(x, y, r, strict=True):
        ax.annotate(f"{int(ri)}", (xi, yi), textcoords="offset points", xytext=(4, 4),
                    fontsize=8)
    if chosen is not None and 0 <= chosen < len(r):
        ax.scatter([x[chosen]], [y[chosen]], s=160, facecolor="none", edgecolor="k",
                   zorder=3, label="kept")
    finite = y[np.isfinite(y)]
    ax.set_ylim(max(0.0, float(finite.min()) - 5.0) if finite.size else 0.0, 102.0)
    ax.set_xlabel("mean 2 % settling time [s]")
    ax.set_ylabel("pass rate [%]")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig
