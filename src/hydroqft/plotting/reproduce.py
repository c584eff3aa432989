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

from hydroqft.plotting._axes import caller_axes
from hydroqft.plotting.ident import plot_family_bode
from hydroqft.plotting.rig import pair_style
from hydroqft.units import PSI

__all__ = ["PANELS", "THESIS_COMPANIONS", "bode_family", "png_bytes", "scenario_overlay",
           "scenario_panels"]


def png_bytes(fig: Figure, dpi: int = 100) -> bytes:
    """The figure as PNG bytes, without a timestamp (same figure -> same bytes).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    dpi : int
        Resolution, dots per inch (default 100).

    Returns
    -------
    bytes
        The PNG file's content.
    """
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
        axes = caller_axes(ax, 2, figure)
    else:
        fig = figure if figure is not None else Figure(figsize=(6.4, 4.6))
        axes = fig.subplots(2, 1, sharex=True)
    fig = plot_family_bode(w, [tf.freqresp(w) for tf in tfs], title, ax=axes)
    if ax is None:
        fig.tight_layout()
    return fig


#: the panels: (signal, set-point signal, scale, label); "pressures" draws p_i and p_o
PANELS = {
    "force": ("f", "r_f", 1.0, "force [N]"),
    "position": ("x", "r_x", 1e3, "position [mm]"),
    "velocity": ("v", None, 1e3, "velocity [mm/s]"),
    "control": ("u", None, 1.0, "control signal [V]"),
    "pressures": ("pressures", None, 1.0, "pressure [psi]"),
    "pump pressure": ("p_s", None, 1.0 / PSI, "pump pressure [psi]"),
    "disturbance": ("f_ext", None, 1.0, "disturbance force [N]"),
}

#: the companion plots the thesis shows with each experiment figure (Figs. 4.21-4.22 with
#: 4.20, 5.8-5.10 with 5.7, 5.15-5.16 with 5.14, ...), by thesis figure number
THESIS_COMPANIONS: dict[str, tuple[str, ...]] = {
    "4.5": ("force", "pump pressure"),
    "4.7": ("force",),
    "4.8": ("force", "control"),
    "4.20": ("force", "position", "control"),
    "4.23": ("force",),
    "4.24": ("force", "control"),
    "4.26": ("force", "control"),
    "4.28": ("force", "control"),
    "5.7": ("position", "velocity", "control", "pump pressure"),
    "5.11": ("position",),
    "5.12": ("position", "control"),
    "5.14": ("position", "disturbance", "control"),
    "6.2": ("force", "position", "velocity", "control"),
    "6.3": ("force", "position"),
    "6.4": ("force", "position"),
}

#: panels of a scenario figure without a thesis figure, by control mode
_BY_MODE = {
    "force": ("force", "control", "position", "pressures"),
    "position": ("position", "velocity", "control", "pressures"),
    "contact": ("force", "position", "velocity", "control"),
}


def scenario_panels(control: str, variants: dict[str, Any],
                    thesis_figure: str | None = None) -> tuple[str, ...]:
    """The panels (keys of :data:`PANELS`) of a scenario figure.

    Parameters
    ----------
    control : str
        The runs' control mode (``force``, ``position`` or ``contact``).
    variants : dict of str to ScenarioResult
        The runs (a disturbance panel is added when one has a non-zero disturbance).
    thesis_figure : str, optional
        The thesis's figure number (e.g. ``"5.7"``): its companion plots
        (:data:`THESIS_COMPANIONS`); otherwise the panels of the control mode.

    Returns
    -------
    tuple of str
    """
    panels = THESIS_COMPANIONS.get(thesis_figure or "",
                                   _BY_MODE.get(control, _BY_MODE["position"]))
    if "disturbance" not in panels and _has_disturbance(variants):
        panels = (*panels, "disturbance")
    return panels


def _has_disturbance(variants: dict[str, Any]) -> bool:
    for result in variants.values():
        for _, res in result.results:
            f = res.signals.get("f_ext")
            if f is not None and np.any(np.abs(np.asarray(f, dtype=float)) > 0):
                return True
    return False


def scenario_overlay(title: str, control: str, variants: dict[str, Any], *,
                     thesis_figure: str | None = None,
                     ax: Sequence[Axes] | None = None,
                     styles: dict[str, str] | None = None) -> Figure:
    """Thesis-controller vs hydroqft-controller runs of one scenario, overlaid, with the
    thesis's companion panels (:func:`scenario_panels`: those of the thesis figure, e.g.
    velocity, control signal and pump pressure with Fig. 5.7; else by control mode; the
    disturbance force whenever there is one).

    Parameters
    ----------
    title : str
        Title of the first panel.
    control : str
        The runs' control mode: ``"force"``, ``"position"`` or ``"contact"``.
    variants : dict of str to ScenarioResult
        Label -> the same runs under each controller pair; the labels ``"thesis G/F"``
        and ``"hydroqft"`` get :data:`~hydroqft.plotting.rig.PAIR_STYLES`.
    thesis_figure : str, optional
        The thesis's figure number, which chooses the companion panels.
    ax : sequence of matplotlib.axes.Axes, optional
        The caller's axes, one per panel of :func:`scenario_panels`; by default a new
        figure.
    styles : dict of str to str, optional
        Label -> the key of :data:`~hydroqft.plotting.rig.PAIR_STYLES` it is drawn with
        (e.g. a controllers file's label drawn as ``"hydroqft"``); default the label.

    Returns
    -------
    matplotlib.figure.Figure
    """
    names = scenario_panels(control, variants, thesis_figure)
    panels = [PANELS[n] for n in names]
    if ax is not None:
        axes = caller_axes(ax, len(panels))
        fig = axes[0].figure
    else:
        fig = Figure(figsize=(7.6, 1.9 * len(panels) + 0.8))
        axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True))
    first_variant = next(iter(variants))
    for a, (sig, ref, scale, label) in zip(axes, panels, strict=True):
        for vname, result in variants.items():
            many = len(result.results) > 1
            for i, (run_label, res) in enumerate(result.results[:4]):
                st = pair_style((styles or {}).get(vname, vname), i)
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
    for a, (sig, *_rest) in zip(axes, panels, strict=True):
        if sig == "pressures" and a is not axes[0]:
            a.legend(fontsize=8, frameon=False, ncol=2, loc="best")
    axes[-1].set_xlabel("time [s]", fontsize=8)
    axes[0].set_title(title, fontsize=9)
    handles, labels = axes[0].get_legend_handles_labels()
    if ax is not None:
        axes[0].legend(fontsize=8, frameon=False, ncol=2, loc="best")
        return fig
    # the runs' legend below the panels, where it covers no curve
    w, h = fig.get_size_inches()
    extra = 0.2 * int(np.ceil(len(labels) / 2)) + 0.15
    fig.set_size_inches(w, h + extra)
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0.0, extra / (h + extra), 1.0, 1.0))
    return fig
