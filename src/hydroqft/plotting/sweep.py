"""Sweep plots (matplotlib object API): they draw a sweep table and compute nothing.

Every function takes ``ax=`` (the caller's axes: one Axes, or one per panel) and
returns the figure drawn into.  Ranking parameters by their influence on a metric
is :func:`hydroqft.sweep.influence.influence`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hydroqft.errors import HydroqftError
from hydroqft.plotting._axes import caller_axes

__all__ = ["plot_histograms", "plot_metric_vs_parameters", "plot_pass_fail_map"]

_FIXED = ("sample", "passed", "failed", "error")


def _figure(nrows: int, ncols: int, width: float = 3.2, height: float = 2.6) -> tuple[Any, Any]:
    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _panels(n: int, ax: Any) -> tuple[Any, list[Axes]]:
    """(figure, n axes in panel order): the caller's, or a new figure's grid of them
    (unused cells of the grid hidden)."""
    if ax is not None:
        axes = caller_axes(ax, n)
        return axes[0].figure, axes
    fig, grid = _figure(*_grid(n))
    for a in list(grid.flat)[n:]:
        a.set_visible(False)
    return fig, list(grid.flat)[:n]


def _grid(n: int) -> tuple[int, int]:
    ncols = min(n, 4)
    return (n + ncols - 1) // ncols, ncols


def _check(table: pd.DataFrame, cols: Sequence[str]) -> None:
    missing = [c for c in cols if c not in table.columns]
    if missing:
        raise HydroqftError(f"sweep table has no column {', '.join(map(repr, missing))}")


def plot_histograms(table: pd.DataFrame, metrics: Sequence[str] | None = None,
                    bins: int = 40, *, ax: Any = None) -> Any:
    """One histogram per metric.

    Parameters
    ----------
    table : pandas.DataFrame
        A sweep table.
    metrics : sequence of str, optional
        The metric columns; by default every float column that varies.
    bins : int
        Histogram bins.
    ax : sequence of matplotlib.axes.Axes, optional
        The caller's axes, one per metric; by default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if metrics is None:
        metrics = [c for c in table.columns if c not in _FIXED
                   and pd.api.types.is_float_dtype(table[c])
                   and table[c].nunique(dropna=True) > 1]
    _check(table, metrics)
    if not metrics:
        raise HydroqftError("no metric to plot")
    fig, axes = _panels(len(metrics), ax)
    for a, m in zip(axes, metrics, strict=True):
        a.hist(table[m].dropna().to_numpy(), bins=bins, color="tab:blue", alpha=0.8)
        a.set_xlabel(m)
        a.set_ylabel("samples")
    return fig


def plot_metric_vs_parameters(table: pd.DataFrame, metric: str,
                              names: Sequence[str], *, ax: Any = None) -> Any:
    """Scatter of ``metric`` against each parameter, failed samples in red.

    Parameters
    ----------
    table : pandas.DataFrame
        A sweep table.
    metric : str
        The metric column (y axis).
    names : sequence of str
        The parameter columns, one panel each (x axis).
    ax : sequence of matplotlib.axes.Axes, optional
        The caller's axes, one per parameter; by default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    _check(table, [metric, *names])
    fig, axes = _panels(len(names), ax)
    ok = table["passed"].to_numpy(dtype=bool) if "passed" in table else \
        np.ones(len(table), dtype=bool)
    for a, n in zip(axes, names, strict=True):
        a.scatter(table[n][ok], table[metric][ok], s=4, color="tab:blue", label="passed")
        a.scatter(table[n][~ok], table[metric][~ok], s=4, color="tab:red", label="failed")
        a.set_xlabel(n)
        a.set_ylabel(metric)
    axes[0].legend(fontsize="small")
    return fig


def plot_pass_fail_map(table: pd.DataFrame, parameters: Sequence[str], *,
                       metric: str | None = None, ax: Axes | None = None) -> Any:
    """Pass/fail map of the samples over two parameters.

    Parameters
    ----------
    table : pandas.DataFrame
        A sweep table with a ``passed`` column.
    parameters : pair of str
        The parameter columns on the x and y axes (e.g. the two most influential,
        ``influence(table, metric, names).index[:2]``).
    metric : str, optional
        The metric those parameters were chosen for, named in the title.
    ax : matplotlib.axes.Axes, optional
        The caller's axes; by default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    parameters = list(parameters)
    if len(parameters) != 2:
        raise HydroqftError(f"a pass/fail map needs two parameters, got {len(parameters)}")
    _check(table, ["passed", *parameters])
    if ax is None:
        fig, grid = _figure(1, 1, 5.0, 4.0)
        ax = grid[0, 0]
    else:
        (ax,) = caller_axes(ax, 1)
        fig = ax.figure
    ok = table["passed"].to_numpy(dtype=bool)
    x, y = table[parameters[0]].to_numpy(), table[parameters[1]].to_numpy()
    ax.scatter(x[ok], y[ok], s=6, color="tab:green", label="passed")
    ax.scatter(x[~ok], y[~ok], s=6, color="tab:red", marker="x", label="failed")
    ax.set_xlabel(parameters[0])
    ax.set_ylabel(parameters[1])
    ax.set_title(f"pass/fail ({metric}: most influential parameters)" if metric
                 else "pass/fail")
    ax.legend(fontsize="small")
    return fig
