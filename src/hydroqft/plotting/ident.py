"""Plots of LTI-equivalent plant families in the style of the thesis's identification
figures: Bode plots of every member (Figs. 4.12, 4.14, 5.2) and acceptable input-output
pairs (Figs. 4.13, 4.15, 5.1).

Only the object API is used (:class:`matplotlib.figure.Figure`, no pyplot); write the
figures with :func:`hydroqft.plotting.rig.save_figure`.
"""

from __future__ import annotations

from collections.abc import Iterable
from itertools import islice
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

_UNITS = {"force": ("N", "V"), "force-experiment": ("N", "V"), "position": ("mm", "V"),
          "position-experiment": ("mm", "V"),
          "force-disturbance": ("N", "N"), "position-disturbance": ("mm", "N")}
_SCALE = {"N": 1.0, "mm": 1e3, "V": 1.0}


def plot_family_bode(omega: ArrayLike, response: ArrayLike, title: str, *,
                     ax: Any = None, unit: str | None = None,
                     box: tuple[ArrayLike, ArrayLike] | None = None,
                     box_label: str = "thesis's family box") -> Figure:
    """Magnitude (dB) and phase (deg) of every member of a family (Figs. 4.12, 4.14, 5.2).

    Parameters
    ----------
    omega : array_like, rad/s
        Frequencies.
    response : array_like, complex, shape (n_members, len(omega))
        Frequency response of each member, e.g. from
        :meth:`hydroqft.ident.equivalent.FamilyResult.frequency_response`.
    title : str
        Plot title (the member count is appended).
    ax : (matplotlib.axes.Axes, matplotlib.axes.Axes), optional
        Magnitude and phase axes to draw into (default: a new figure).
    unit : str, optional
        The members' unit (e.g. ``"N/V"``): the magnitude axis reads ``dB re 1 <unit>``.
    box : (array_like, array_like), dB, optional
        Lower and upper magnitude on ``omega`` of a reference box (the thesis's family:
        :func:`hydroqft.plotting.reproduce.family_box_db`), drawn over the members as a
        shaded band with black edges (gid ``"box"``).
    box_label : str
        The box's legend entry.

    Returns
    -------
    matplotlib.figure.Figure
    """
    w = np.asarray(omega, dtype=float)
    h = np.atleast_2d(np.asarray(response))
    if ax is None:
        fig = Figure(figsize=(6.4, 4.6))
        ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    else:
        ax_m, ax_p = ax
        fig = ax_m.figure
    for k, hk in enumerate(h):
        ax_m.semilogx(w, 20 * np.log10(np.abs(hk)), lw=0.6, color="tab:blue", alpha=0.6,
                      gid=f"member:{k}")
        ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(hk))), lw=0.6, color="tab:blue",
                      alpha=0.6)
    if box is not None:
        lo, hi = (np.asarray(b, dtype=float) for b in box)
        ax_m.fill_between(w, lo, hi, color="0.2", alpha=0.12, lw=0, gid="box")
        ax_m.semilogx(w, lo, color="k", lw=1.1, ls="--", label=box_label, gid="box:lower")
        ax_m.semilogx(w, hi, color="k", lw=1.1, ls="--", gid="box:upper")
        ax_m.plot([], [], lw=0.6, color="tab:blue", label="members")
        ax_m.legend(fontsize=7, frameon=False, loc="best")
    ax_m.set_ylabel("magnitude [dB]" if not unit else f"magnitude [dB re 1 {unit}]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_m.set_title(f"{title} ({len(h)} models)", fontsize=9)
    for a in (ax_m, ax_p):
        a.grid(True, which="both", lw=0.3)
    if ax is None:
        fig.tight_layout()
    return fig


def plot_family_pairs(family, *, figure: Figure | None = None) -> Figure:
    """Acceptable outputs (a) and the computed plant inputs (b) of the stored example
    pairs (``family.examples``).

    Parameters
    ----------
    family : FamilyResult
        An equivalent family whose ``examples`` hold ``t`` (s), ``y`` (N or m) and
        ``u`` (V, or N for a disturbance family) of each pair.
    figure : matplotlib.figure.Figure or None
        Figure to draw into (default: a new one).

    Returns
    -------
    matplotlib.figure.Figure
        Two panels over time (s): outputs in N or mm, inputs in V or N.
    """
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


def plot_identification(records: Iterable[tuple[str, Any, Any, Any]], *,
                        max_records: int = 6, figure: Figure | None = None) -> Figure:
    """Measured against fitted response, one panel per record.

    Parameters
    ----------
    records : iterable of (str, array_like s, array_like, array_like)
        ``(name, t, y_measured, y_fitted)`` per record, e.g. with ``y_fitted`` from
        :meth:`hydroqft.ident.GolubevEstimator.predict`; only the first ``max_records``
        are read (a lazy iterable computes no more than are drawn).
    max_records : int
        Panels at most.
    figure : matplotlib.figure.Figure, optional
        Figure to draw into (default: a new one).

    Returns
    -------
    matplotlib.figure.Figure
    """
    recs = list(islice(records, max_records))
    fig = figure if figure is not None else Figure(figsize=(8, 2.6 * len(recs)))
    axes = fig.subplots(len(recs), 1, squeeze=False)[:, 0]
    for ax, (name, t, y, y_fit) in zip(axes, recs, strict=True):
        ax.plot(t, y, color="k", lw=1.2, label="measured")
        ax.plot(t, y_fit, color="tab:red", lw=1.0, ls="--", label="fitted")
        ax.set_title(name, fontsize=8)
        ax.legend(fontsize=7, frameon=False)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    return fig
