"""Figure of a calibration: measured vs fitted outputs and residuals, per record.

Draws :class:`hydroqft.ident.calibrate.CalibrationResult` (read by attribute; nothing
is computed here beyond the difference that is plotted).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from hydroqft.plotting._axes import caller_axes

__all__ = ["plot_calibration"]

_LABELS = {"u": ("u", "V", 1.0), "x": ("x", "mm", 1e3), "f": ("f", "N", 1.0),
           "p_i": ("p_i", "MPa", 1e-6), "p_o": ("p_o", "MPa", 1e-6)}


def plot_calibration(result: Any, *, max_records: int = 8,
                     figure: Figure | None = None, ax: Any = None) -> Figure:
    """Measured against fitted outputs (left) and residuals (right), one row per record
    and channel; below them the profile likelihoods (Delta J against the parameter, the
    95 % threshold dashed), two per row.

    Parameters
    ----------
    result : CalibrationResult
        The calibration (its ``records``: name, t in s, measured and fitted channels in SI,
        fit %; its ``profiles``: values in SI, Delta J, threshold, verdict).
    max_records : int, optional
        Records drawn at most (default 8).
    figure : matplotlib.figure.Figure, optional
        Figure to draw into (default: a new one).
    ax : sequence of matplotlib.axes.Axes, optional
        The caller's axes instead, two per row (fit, residual; the profiles two per
        row), row by row; the figure's layout is left to the caller.

    Returns
    -------
    matplotlib.figure.Figure
    """
    rows = [(rec, c) for rec in result.records[:max_records] for c in rec.measured
            if c in rec.fitted]
    profiles = list(getattr(result, "profiles", {}).values())
    n_prof = (len(profiles) + 1) // 2
    n_rows = max(len(rows), 1) + n_prof
    if ax is not None:
        axes = np.array(caller_axes(ax, 2 * n_rows, figure), dtype=object).reshape(n_rows, 2)
        fig = axes[0, 0].figure
    else:
        fig = figure if figure is not None else Figure(figsize=(10, 2.2 * n_rows))
        axes = fig.subplots(n_rows, 2, squeeze=False)
    for (ax, axr), (rec, c) in zip(axes, rows, strict=False):
        label, unit, k = _LABELS[c]
        ax.plot(rec.t, rec.measured[c] * k, color="k", lw=1.0, label="measured")
        ax.plot(rec.t, rec.fitted[c] * k, color="tab:red", lw=1.0, ls="--", label="model")
        ax.set_ylabel(f"{label} [{unit}]")
        ax.set_title(f"{rec.name}: fit {rec.fit_percent[c]:.1f} %"
                     + ("" if getattr(rec, "used", True) else " (left out of the fit)"),
                     fontsize=8)
        ax.legend(fontsize=7, frameon=False)
        axr.plot(rec.t, (rec.measured[c] - rec.fitted[c]) * k, color="tab:blue", lw=0.8)
        axr.axhline(0.0, color="0.6", lw=0.6)
        axr.set_ylabel(f"residual [{unit}]")
    last = max(len(rows), 1) - 1
    axes[last, 0].set_xlabel("time [s]")
    axes[last, 1].set_xlabel("time [s]")
    prof_axes = [ax for row in axes[last + 1:] for ax in row]
    for ax, prof in zip(prof_axes, profiles, strict=False):
        ax.plot(prof.values, prof.cost_increase, "o-", color="tab:purple", ms=3, lw=1.0)
        ax.axhline(prof.threshold, color="0.4", ls="--", lw=0.8, label="95 % threshold")
        for v in (prof.lower, prof.upper):
            if v is not None:
                ax.axvline(v, color="tab:green", lw=0.8)
        ax.set_xlabel(f"{prof.symbol} [SI]")
        ax.set_ylabel("Delta J")
        ax.set_title(f"profile of {prof.symbol}: {prof.verdict}", fontsize=8)
        ax.legend(fontsize=7, frameon=False)
    for ax in prof_axes[len(profiles):]:
        ax.set_visible(False)
    if ax is None:
        fig.tight_layout()
    return fig
