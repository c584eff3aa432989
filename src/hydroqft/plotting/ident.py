"""Plots of LTI-equivalent plant families in the style of the thesis's identification
figures: Bode plots of every member (Figs. 4.12, 4.14, 5.2) and acceptable input-output
pairs (Figs. 4.13, 4.15, 5.1).

Only the object API is used (:class:`matplotlib.figure.Figure`, no pyplot); write the
figures with :func:`hydroqft.plotting.rig.save_figure`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

_UNITS = {"force": ("N", "V"), "force-experiment": ("N", "V"), "position": ("mm", "V"),
          "position-experiment": ("mm", "V"),
          "force-disturbance": ("N", "N"), "position-disturbance": ("mm", "N")}
_SCALE = {"N": 1.0, "mm": 1e3, "V": 1.0}


def plot_family_bode(family, *, omega=None, figure: Figure | None = None) -> Figure:
    """Magnitude (dB) and phase (deg) of every member of ``family``."""
    from hydroqft.plotting.reproduce import bode_family

    if omega is None:
        hi = 1e4 if family.kind.endswith("disturbance") else 1e3
        omega = np.logspace(-2, np.log10(hi), 400)
    return bode_family(family.transfer_functions, f"{family.kind} family",
                       np.asarray(omega, dtype=float), figure=figure)


def plot_family_pairs(family, *, figure: Figure | None = None) -> Figure:
    """Acceptable outputs (a) and the computed plant inputs (b) of the stored example
    pairs (``family.examples``)."""
    fig = figure or Figure(figsize=(7.0, 6.0))
    ax_y, ax_u = fig.subplots(2, 1, sharex=True)
    y_unit, u_unit = _UNITS.get(family.kind, ("", ""))
    for k, ex in enumerate(family.examples):
        ax_y.plot(ex["t"], np.asarray(ex["y"]) * _SCALE.get(y_unit, 1.0), lw=0.8,
                  gid=f"output:{k}")
        ax_u.plot(ex["t"], np.asarray(ex["u"]) * _SCALE.get(u_unit, 1.0), lw=0.8,
                  gid=f"input:{k}")
    dist = family.kind.endswith("disturbance")
    ax_y.set_ylabel(f"(a) acceptable output ({y_unit})")
    ax_u.set_ylabel(f"(b) {'disturbance force' if dist else 'valve input'} ({u_unit})")
    ax_u.set_xlabel("time (s)")
    for ax in (ax_y, ax_u):
        ax.grid(True, lw=0.3)
    fig.tight_layout()
    return fig


def plot_identification(estimator, records, *, max_records: int = 6,
                        figure: Figure | None = None) -> Figure:
    """Measured against fitted response of a fitted :class:`GolubevEstimator`, one panel per
    record (the first ``max_records``); ``records``: ``(name, t, u, y)`` tuples."""
    from hydroqft.ident.golubev import _simulate

    recs = list(records)[:max_records]
    fig = figure if figure is not None else Figure(figsize=(8, 2.6 * len(recs)))
    axes = fig.subplots(len(recs), 1, squeeze=False)[:, 0]
    for ax, (name, t, u, y) in zip(axes, recs, strict=True):
        ax.plot(t, y, color="k", lw=1.2, label="measured")
        ax.plot(t, _simulate(estimator.num_, estimator.den_, u, t), color="tab:red", lw=1.0,
                ls="--", label="fitted")
        ax.set_title(name, fontsize=8)
        ax.legend(fontsize=7, frameon=False)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    return fig
