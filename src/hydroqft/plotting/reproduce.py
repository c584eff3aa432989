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

from ..units import PSI
from ._axes import caller_axes
from .rig import pair_style

__all__ = ["bode_family", "png_bytes", "scenario_overlay"]


def png_bytes(fig: Figure, dpi: int = 100) -> bytes:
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


#: panels of a scenario figure by control mode, as in the thesis's experiment figures:
#: (signal, set-point signal, scale, label); "pressures" draws p_i and p_o
_PANELS = {
    "force": (("f", "r_f", 1.0, "force [N]"), ("u", None, 1.0, "control signal [V]"),
              ("x", None, 1e3, "position [mm]"), ("pressures", None, 1.0, "pressure [psi]")),
    "position": (("x", "r_x", 1e3, "position [mm]"), ("v", None, 1e3, "velocity [mm/s]"),
                 ("u", None, 1.0, "control signal [V]"),
                 ("pressures", None, 1.0, "pressure [psi]")),
    "contact": (("f", "r_f", 1.0, "force [N]"), ("x", "r_x", 1e3, "position [mm]"),
                ("v", None, 1e3, "velocity [mm/s]"), ("u", None, 1.0, "control signal [V]")),
}
#: the disturbance force panel, added when a run has a non-zero disturbance
_DISTURBANCE = ("f_ext", None, 1.0, "disturbance force [N]")


def _has_disturbance(variants: dict[str, Any]) -> bool:
    for result in variants.values():
        for _, res in result.results:
            f = res.signals.get("f_ext")
            if f is not None and np.any(np.abs(np.asarray(f, dtype=float)) > 0):
                return True
    return False


def scenario_overlay(title: str, control: str, variants: dict[str, Any], *,
                     ax: Sequence[Axes] | None = None) -> Figure:
    """Thesis-controller vs hydroqft-controller runs of one scenario, overlaid, with the
    thesis's companion panels (control signal, velocity or position, chamber pressures,
    and the disturbance force when there is one).

    Parameters
    ----------
    title : str
        Title of the first panel.
    control : str
        The runs' control mode: ``"force"`` (force, control signal, position, pressures),
        ``"position"`` (position, velocity, control signal, pressures) or ``"contact"``
        (force, position, velocity, control signal).
    variants : dict of str to ScenarioResult
        Label -> the same runs under each controller pair; the labels ``"thesis G/F"``
        and ``"hydroqft"`` get :data:`~hydroqft.plotting.rig.PAIR_STYLES`.
    ax : sequence of matplotlib.axes.Axes, optional
        The caller's axes, one per panel (one more when a run has a disturbance force);
        by default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    panels = _PANELS.get(control, _PANELS["position"])
    if _has_disturbance(variants):
        panels = (*panels, _DISTURBANCE)
    if ax is not None:
        axes = caller_axes(ax, len(panels))
        fig = axes[0].figure
    else:
        fig = Figure(figsize=(7.2, 1.9 * len(panels) + 0.8))
        axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True))
    first_variant = next(iter(variants))
    for a, (sig, ref, scale, label) in zip(axes, panels, strict=True):
        for vname, result in variants.items():
            many = len(result.results) > 1
            for i, (run_label, res) in enumerate(result.results[:4]):
                st = pair_style(vname, i)
                name = f"{vname}: {run_label}" if many else vname
                if sig == "pressures":
                    if i > 0:
                        continue        # the first run's pressures only
                    for ch, alpha, w in (("p_i", 1.0, 1.2), ("p_o", 0.55, 0.9)):
                        if ch in res.signals:
                            a.plot(res.t, np.asarray(res[ch], dtype=float) / PSI,
                                   **{**st, "lw": w}, alpha=alpha,
                                   label=f"{vname}: {ch}" + (f" ({run_label})" if many else ""))
                    continue
                if sig in res.signals:
                    a.plot(res.t, np.asarray(res[sig], dtype=float) * scale, **st, label=name)
            if ref is not None and vname == first_variant:
                first = result.results[0][1]
                if ref in first.signals:
                    r = np.asarray(first[ref], dtype=float) * scale
                    if np.any(np.isfinite(r)):
                        a.plot(first.t, r, color="0.5", lw=0.9, ls=":", label="set-point")
        a.set_ylabel(label, fontsize=8)
        a.tick_params(labelsize=8)
        a.grid(True, lw=0.3)
    axes[0].legend(fontsize=8, frameon=False, ncol=2, loc="best")
    for a, (sig, *_rest) in zip(axes, panels, strict=True):
        if sig == "pressures":
            a.legend(fontsize=8, frameon=False, ncol=2, loc="best")
    axes[-1].set_xlabel("time [s]", fontsize=8)
    axes[0].set_title(title, fontsize=9)
    if ax is None:
        fig.tight_layout()
    return fig
