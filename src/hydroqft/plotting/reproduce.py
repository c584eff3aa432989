"""Figures of the reproduce report (matplotlib object API only, PNG bytes).

Each plotting function takes ``ax=`` (the caller's axes, one per panel) and returns
the figure drawn into.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ._axes import caller_axes

__all__ = ["bode_family", "png_bytes", "scenario_overlay"]


def png_bytes(fig: Figure, dpi: int = 80) -> bytes:
    """The figure as PNG bytes, without a timestamp (same figure -> same bytes)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def bode_family(tfs: list, title: str, omega: np.ndarray | None = None, *,
                figure: Figure | None = None, ax: Sequence[Axes] | None = None) -> Figure:
    """Bode magnitude and phase of every transfer function of ``tfs`` (Figs. 4.1, 4.12).

    Parameters
    ----------
    tfs : list of TransferFunction
        The family; each is evaluated with its ``freqresp`` on ``omega``.
    title : str
        Title of the magnitude panel (the number of models is appended).
    omega : array_like, rad/s, optional
        Frequency grid; by default 300 points from 0.01 to 1000 rad/s.
    figure : matplotlib.figure.Figure, optional
        Figure to add the two panels to; by default a new one.
    ax : pair of matplotlib.axes.Axes, optional
        The caller's (magnitude, phase) axes instead.

    Returns
    -------
    matplotlib.figure.Figure
    """
    w = np.geomspace(1e-2, 1e3, 300) if omega is None else omega
    if ax is not None:
        ax_m, ax_p = caller_axes(ax, 2, figure)
        fig = ax_m.figure
    else:
        fig = figure if figure is not None else Figure(figsize=(6.4, 4.6))
        ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    for k, tf in enumerate(tfs):
        h = tf.freqresp(w)
        ax_m.semilogx(w, 20 * np.log10(np.abs(h)), lw=0.6, color="tab:blue", alpha=0.6,
                      gid=f"member:{k}")
        ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(h))), lw=0.6, color="tab:blue",
                      alpha=0.6)
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [rad/s]")
    ax_m.set_title(f"{title} ({len(tfs)} models)", fontsize=9)
    for a in (ax_m, ax_p):
        a.grid(True, which="both", lw=0.3)
    if ax is None:
        fig.tight_layout()
    return fig


_PANELS = {"force": (("f", "r_f", 1.0, "force [N]"),),
           "position": (("x", "r_x", 1e3, "position [mm]"),),
           "contact": (("f", "r_f", 1.0, "force [N]"), ("x", "r_x", 1e3, "position [mm]"))}


def scenario_overlay(title: str, control: str, variants: dict[str, Any], *,
                     ax: Sequence[Axes] | None = None) -> Figure:
    """Thesis-controller vs hydroqft-controller runs of one scenario, overlaid.

    Parameters
    ----------
    title : str
        Title of the first panel.
    control : str
        The runs' control mode: ``"force"`` (force panel), ``"position"`` (position
        panel) or ``"contact"`` (both).
    variants : dict of str to ScenarioResult
        Label -> the same runs under each controller pair.
    ax : sequence of matplotlib.axes.Axes, optional
        The caller's axes, one per panel; by default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    panels = _PANELS.get(control, _PANELS["position"])
    if ax is not None:
        axes = caller_axes(ax, len(panels))
        fig = axes[0].figure
    else:
        fig = Figure(figsize=(6.8, 2.4 * len(panels) + 0.6))
        axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True))
    styles = ({"color": "k", "lw": 1.0}, {"color": "tab:red", "lw": 1.0, "ls": "--"})
    colors = ("k", "tab:blue", "tab:green", "tab:purple")
    for a, (sig, ref, scale, label) in zip(axes, panels, strict=True):
        for (vname, result), style in zip(variants.items(), styles, strict=False):
            for i, (run_label, res) in enumerate(result.results[:4]):
                st = dict(style)
                if len(result.results) > 1 and vname == next(iter(variants)):
                    st["color"] = colors[i % len(colors)]
                a.plot(res.t, np.asarray(res[sig]) * scale, **st,
                        label=f"{vname}: {run_label}" if len(result.results) > 1 else vname)
            if vname == next(iter(variants)):
                first = result.results[0][1]
                if ref in first.signals:
                    r = np.asarray(first[ref], dtype=float) * scale
                    if np.any(np.isfinite(r)):
                        a.plot(first.t, r, color="0.5", lw=0.7, ls=":", label="set-point")
        a.set_ylabel(label)
        a.grid(True, lw=0.3)
        a.legend(fontsize=6, frameon=False, ncol=2)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(title, fontsize=8)
    if ax is None:
        fig.tight_layout()
    return fig
