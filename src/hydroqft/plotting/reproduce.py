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

__all__ = ["PANELS", "THESIS_COMPANIONS", "bode_family", "family_box_db", "family_unit",
           "png_bytes", "scenario_overlay", "scenario_panels"]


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


def family_unit(kind: str) -> str:
    """The unit of a family's members, by its kind.

    Parameters
    ----------
    kind : str
        ``"force"``, ``"position"`` (from the valve voltage), ``"force-disturbance"``,
        ``"position-disturbance"`` (from the disturbance force), a ``-experiment`` or
        other suffix of either.

    Returns
    -------
    str
        ``"N/V"``, ``"m/V"``, ``"N/N"`` or ``"m/N"``.
    """
    out = "N" if kind.startswith("force") else "m"
    return f"{out}/{'N' if 'disturbance' in kind else 'V'}"


def _span(r: Any) -> tuple[float, float]:
    lo, hi = (float(r), float(r)) if np.isscalar(r) else (float(r[0]), float(r[-1]))
    return min(lo, hi), max(lo, hi)


def family_box_db(kind: str, ranges: dict[str, Any], omega: Any
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Least and largest Bode magnitude over a box of the thesis's coefficients: the
    envelope of every member of the box, exact per frequency.

    Tracking families ``alpha_1/((s + alpha_2)(s + alpha_3))``: ``|j w + a|`` over
    ``a in [lo, hi]`` is least at ``a`` nearest 0 and largest at an end. Disturbance
    families ``alpha_1/(s^2 + alpha_2 s + alpha_3)``: ``|s^2 + alpha_2 s + alpha_3|^2 =
    (alpha_3 - w^2)^2 + alpha_2^2 w^2`` is a sum of one term per coefficient, each least
    at the value nearest ``w^2`` (``alpha_3``) or 0 (``alpha_2``), largest at an end.

    Parameters
    ----------
    kind : str
        The family's kind (``"...-disturbance"``: the disturbance form).
    ranges : dict
        ``alpha_1``, ``alpha_2``, ``alpha_3`` -> ``[lo, hi]`` (or one number).
    omega : array_like, rad/s
        Frequencies.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray), dB
        Lower and upper magnitude on ``omega``.
    """
    w = np.asarray(omega, dtype=float)
    (k_lo, k_hi), b, c = (_span(ranges[f"alpha_{i}"]) for i in (1, 2, 3))
    if "disturbance" in kind:
        near3 = np.clip(w ** 2, *c) - w ** 2
        far3 = np.maximum(np.abs(c[0] - w ** 2), np.abs(c[1] - w ** 2))
        near2 = min(abs(v) for v in (np.clip(0.0, *b), *b))
        far2 = max(abs(v) for v in b)
        d_min = np.sqrt(near3 ** 2 + (near2 * w) ** 2)
        d_max = np.sqrt(far3 ** 2 + (far2 * w) ** 2)
    else:
        def ends(r: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
            near = abs(float(np.clip(0.0, *r)))
            far = max(abs(r[0]), abs(r[1]))
            return np.hypot(w, near), np.hypot(w, far)

        (b_near, b_far), (c_near, c_far) = ends(b), ends(c)
        d_min, d_max = b_near * c_near, b_far * c_far
    with np.errstate(divide="ignore"):
        return 20 * np.log10(k_lo / d_max), 20 * np.log10(k_hi / d_min)


def bode_family(tfs: list, title: str, omega: np.ndarray | None = None, *,
                figure: Figure | None = None, ax: Sequence[Axes] | None = None,
                kind: str | None = None, thesis_box: dict[str, Any] | None = None
                ) -> Figure:
    """Bode magnitude and phase of every transfer function of ``tfs`` (Figs. 4.1, 4.12),
    the magnitude in dB of the members' unit (:func:`family_unit` of ``kind``) and, with
    ``thesis_box``, the envelope of the thesis's family box drawn over it
    (:func:`family_box_db`).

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
    kind : str, optional
        The family's kind (``"force"``, ``"position-disturbance"``, ...): the unit.
    thesis_box : dict, optional
        The thesis's ranges of ``alpha_1..3`` for this family (needs ``kind``).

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
    box = None
    if kind is not None and thesis_box and all(f"alpha_{i}" in thesis_box for i in (1, 2, 3)):
        box = family_box_db(kind, thesis_box, w)
    fig = plot_family_bode(w, [tf.freqresp(w) for tf in tfs], title, ax=axes,
                           unit=None if kind is None else family_unit(kind), box=box,
                           box_label="thesis's family box (envelope over its alpha ranges)")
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
    if "pump pressure" in panels and constant_signal(variants, "p_s") is not None:
        panels = tuple(p for p in panels if p != "pump pressure")   # said in the title
    return panels


def constant_signal(variants: dict[str, Any], signal: str) -> float | None:
    """The value of ``signal`` when it is the same constant in every run, else None.

    Parameters
    ----------
    variants : dict of str to ScenarioResult
        The runs.
    signal : str
        A signal name (e.g. ``"p_s"``, Pa).

    Returns
    -------
    float or None
        The constant (the signal's unit), or None when it varies, is missing or there
        are no runs.
    """
    vals = []
    for result in variants.values():
        for _, res in result.results:
            if signal not in res.signals:
                return None
            vals.append(np.asarray(res[signal], dtype=float))
    if not vals:
        return None
    allv = np.concatenate(vals)
    ref = float(allv[0])
    return ref if np.all(np.abs(allv - ref) <= 1e-9 * max(abs(ref), 1.0)) else None


#: the controlled signal of each mode: where the tracking envelope is drawn
_CONTROLLED = {"force": "f", "position": "x"}


def _draw_envelope(a: Axes, variants: dict[str, Any], sig: str, control: str,
                   scale: float) -> None:
    """The first run's Tu/Tl envelope (the sweep's pass/fail band) on the controlled
    signal's panel, when its scenario has one."""
    if _CONTROLLED.get(control) != sig:
        return
    first = next(iter(variants.values()))
    env = next(iter(getattr(first, "envelopes", ()) or ()), None)
    if env is None:
        return
    t = np.asarray(env.t, dtype=float)
    lo, hi = (np.asarray(v, dtype=float) * scale for v in (env.lower, env.upper))
    a.fill_between(t, lo, hi, color="tab:green", alpha=0.13, lw=0, gid="envelope",
                   label="Tu/Tl envelope (the sweep's pass/fail band)")
    for y, g in ((lo, "envelope:lower"), (hi, "envelope:upper")):
        a.plot(t, y, color="tab:green", lw=0.7, alpha=0.8, gid=g)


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
                     styles: dict[str, str] | None = None,
                     note: str | None = None) -> Figure:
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
    note : str, optional
        A line under the title (e.g. which design the hydroqft runs use).

    The controlled signal's panel shows the Tu/Tl envelope of the first run when the
    scenario has one (what the robustness sweep's pass/fail checks); a pump pressure
    that is constant in every run is said in the title instead of a flat panel.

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
        _draw_envelope(a, variants, sig, control, scale)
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
    lines = [title] + ([note] if note else [])
    p_s = constant_signal(variants, "p_s")
    if p_s is not None and "pump pressure" in THESIS_COMPANIONS.get(thesis_figure or "", ()):
        lines.append(f"pump pressure constant {p_s / PSI:.4g} psi in every run (no panel)")
    axes[0].set_title("\n".join(lines), fontsize=9)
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
