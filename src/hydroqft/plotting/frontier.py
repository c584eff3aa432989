"""The performance frontier: margin against sample rate, one line per structure."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from hydroqft.plotting._axes import caller_axes

__all__ = ["plot_frontier"]


def plot_frontier(result, ax=None):
    """Least margin over the required one (dB) against the sample rate (Hz), one line per
    controller structure; above the limit that holds for any controller, shaded.

    Parameters
    ----------
    result : hydroqft.qft.frontier.FrontierResult
    ax : matplotlib.axes.Axes or None
        Default: a new 7 x 4.5 in figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if ax is None:
        fig = Figure(figsize=(7.0, 4.5))
        ax = fig.add_subplot(1, 1, 1)
    else:
        ax = caller_axes(ax, 1)[0]
        fig = ax.figure
    rates = np.array([m.sample_rate for m in result.limits])
    order = np.argsort(rates)
    lim = np.array([m.uniform_db for m in result.limits])[order]
    vals = [p.over_required_db for p in result.points]
    finite = [v for v in [*vals, *lim] if np.isfinite(v)]
    top = max(finite, default=1.0) + 2.0
    ax.fill_between(rates[order], np.minimum(lim, top), top, color="0.85",
                    label="no controller (limit)")
    ax.plot(rates[order], np.minimum(lim, top), color="0.4", lw=1)
    for st in dict.fromkeys(p.structure for p in result.points):
        pts = sorted((p.sample_rate, p.over_required_db) for p in result.points
                     if p.structure == st)
        ax.plot([r for r, _ in pts], [v for _, v in pts], marker="o",
                label=f"design(), structure {st}")
    ax.axhline(0.0, color="k", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_xlabel("sample rate (Hz)")
    ax.set_ylabel("least margin over required (dB)")
    ax.set_title(f"{result.name}: performance frontier")
    ax.legend(fontsize=8)
    return fig
