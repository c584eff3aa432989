"""Sweep plots (matplotlib object API; matplotlib is imported only when plotting)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..errors import HydroqftError

__all__ = ["influence", "plot_histograms", "plot_metric_vs_parameters", "plot_pass_fail_map"]

_FIXED = ("sample", "passed", "failed", "error")


def _figure(nrows: int, ncols: int, width: float = 3.2, height: float = 2.6) -> tuple[Any, Any]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _grid(n: int) -> tuple[int, int]:
    ncols = min(n, 4)
    return (n + ncols - 1) // ncols, ncols


def _check(table: pd.DataFrame, cols: Sequence[str]) -> None:
    missing = [c for c in cols if c not in table.columns]
    if missing:
        raise HydroqftError(f"sweep table has no column {', '.join(map(repr, missing))}")


def influence(table: pd.DataFrame, metric: str, names: Sequence[str]) -> pd.Series:
    """``|Spearman correlation|`` of each parameter with ``metric``, largest first
    (NaN correlations, e.g. of a constant parameter, count as 0)."""
    _check(table, [metric, *names])
    y = table[metric]
    corr = {n: table[n].corr(y, method="spearman") for n in names}
    s = pd.Series(corr, dtype=float).abs().fillna(0.0)
    return s.sort_values(ascending=False, kind="stable")


def plot_histograms(table: pd.DataFrame, metrics: Sequence[str] | None = None,
                    bins: int = 40) -> Any:
    """One histogram per metric (default: every numeric metric that varies)."""
    if metrics is None:
        metrics = [c for c in table.columns if c not in _FIXED
                   and pd.api.types.is_float_dtype(table[c])
                   and table[c].nunique(dropna=True) > 1]
    _check(table, metrics)
    if not metrics:
        raise HydroqftError("no metric to plot")
    fig, axes = _figure(*_grid(len(metrics)))
    for ax, m in zip(axes.flat, metrics, strict=False):
        ax.hist(table[m].dropna().to_numpy(), bins=bins, color="tab:blue", alpha=0.8)
        ax.set_xlabel(m)
        ax.set_ylabel("samples")
    for ax in list(axes.flat)[len(metrics):]:
        ax.set_visible(False)
    return fig


def plot_metric_vs_parameters(table: pd.DataFrame, metric: str,
                              names: Sequence[str]) -> Any:
    """Scatter of ``metric`` against each parameter, failed samples in red."""
    _check(table, [metric, *names])
    fig, axes = _figure(*_grid(len(names)))
    ok = table["passed"].to_numpy(dtype=bool) if "passed" in table else \
        np.ones(len(table), dtype=bool)
    for ax, n in zip(axes.flat, names, strict=False):
        ax.scatter(table[n][ok], table[metric][ok], s=4, color="tab:blue", label="passed")
        ax.scatter(table[n][~ok], table[metric][~ok], s=4, color="tab:red", label="failed")
        ax.set_xlabel(n)
        ax.set_ylabel(metric)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize="small")
    return fig


def plot_pass_fail_map(table: pd.DataFrame, metric: str, names: Sequence[str]) -> Any:
    """Pass/fail map on the two parameters most correlated (Spearman) with ``metric``."""
    if len(names) < 2:
        raise HydroqftError("a pass/fail map needs at least two parameters")
    top = list(influence(table, metric, names).index[:2])
    fig, axes = _figure(1, 1, 5.0, 4.0)
    ax = axes[0, 0]
    ok = table["passed"].to_numpy(dtype=bool)
    x, y = table[top[0]].to_numpy(), table[top[1]].to_numpy()
    ax.scatter(x[ok], y[ok], s=6, color="tab:green", label="passed")
    ax.scatter(x[~ok], y[~ok], s=6, color="tab:red", marker="x", label="failed")
    ax.set_xlabel(top[0])
    ax.set_ylabel(top[1])
    ax.set_title(f"pass/fail ({metric}: most influential parameters)")
    ax.legend(fontsize="small")
    return fig
