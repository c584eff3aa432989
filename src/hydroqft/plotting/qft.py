"""QFT figures: Nichols chart with bounds, templates, closed-loop envelopes, time responses.

Matplotlib object API only (``Figure``), safe under ``Agg``; save with
:func:`hydroqft.plotting.rig.save_figure`.  Thesis figures: Nichols chart with
bounds and ``L0`` (Figs. 4.2, 4.16), closed-loop Bode envelopes (Figs. 4.3,
4.17), family time responses (Fig. 4.4).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.plotting._nichols_parts import design_colors, draw_bounds, nichols_xy
from hydroqft.plotting.rig import save_figure

__all__ = ["design_figure", "draw_nichols", "m_contour", "plot_closed_loop_envelopes",
           "plot_family_time_responses", "plot_margins", "plot_nichols", "plot_templates",
           "save_figure"]

#: default closed-loop |T| contours (dB); 2.92 dB is M = 1.4 of the thesis
DEFAULT_M_CONTOURS_DB = (0.5, 1.0, 20.0 * np.log10(1.4), 3.0, 6.0, -1.0, -3.0, -6.0, -12.0)


def m_contour(m_db: float, phases=None) -> tuple[np.ndarray, np.ndarray]:
    """Nichols-chart curve ``|L/(1+L)| = M`` (``M`` in dB): ``(phase_deg, gain_db)``.

    With ``L = g e^{j phi}``: ``(1 - M^2) g^2 - 2 M^2 cos(phi) g - M^2 = 0``.
    ``M > 1`` gives a closed curve around (-180 deg, 0 dB) (NaN-free, returned
    as one closed polyline); ``M < 1`` an open curve over all phases; ``M = 1``
    the line ``g = -1/(2 cos phi)``.

    Parameters
    ----------
    m_db : float, dB
        The closed-loop magnitude ``M``.
    phases : array_like or None, deg
        Phases of ``L`` to evaluate at (default 1441 points over -360..0 deg).

    Returns
    -------
    phase_deg : numpy.ndarray, deg
        Phases of the curve's points.
    gain_db : numpy.ndarray, dB
        Open-loop gains ``|L|`` on the curve (NaN where the curve has no point at
        that phase, ``M <= 1``); both empty when an ``M > 1`` curve has no point.
    """
    ph = np.linspace(-360.0, 0.0, 1441) if phases is None else np.asarray(phases, float)
    c = np.cos(np.radians(ph))
    m2 = 10.0 ** (m_db / 10.0)
    a = 1.0 - m2
    if abs(a) < 1e-12:
        with np.errstate(divide="ignore", invalid="ignore"):
            g = np.where(c < 0, -1.0 / (2.0 * c), np.nan)
        return ph, 20.0 * np.log10(g)
    disc = 4.0 * m2 * m2 * c * c + 4.0 * a * m2
    with np.errstate(invalid="ignore"):
        sq = np.sqrt(disc)
    g1 = (2.0 * m2 * c + sq) / (2.0 * a)
    g2 = (2.0 * m2 * c - sq) / (2.0 * a)
    if a > 0:  # M < 1: exactly one positive root
        g = np.where(g1 > 0, g1, g2)
        return ph, 20.0 * np.log10(g)
    ok = (disc >= 0) & (g1 > 0) & (g2 > 0)
    if not np.any(ok):
        return np.array([]), np.array([])
    # closed curve: one branch forward, the other back, joined
    x = np.concatenate([ph[ok], ph[ok][::-1], ph[ok][:1]])
    y = 20.0 * np.log10(np.concatenate([g1[ok], g2[ok][::-1], g1[ok][:1]]))
    return x, y


def _wrap(ph):
    """Phase (deg) into ``[-360, 0)``."""
    ph = np.asarray(ph, dtype=float)
    return ph - 360.0 * np.floor((ph + 360.0) / 360.0)


def _template_phase(values: np.ndarray, ref: complex) -> np.ndarray:
    """Phases of ``values`` kept within 180 deg of the (wrapped) phase of ``ref``."""
    p0 = float(_wrap(np.degrees(np.angle(ref))))
    ph = np.degrees(np.angle(values))
    return p0 + ((ph - p0 + 180.0) % 360.0 - 180.0)


def _new_axes(ax, figsize):
    if ax is not None:
        return ax
    return Figure(figsize=figsize).add_subplot(1, 1, 1)


def _draw_m_contours(ax, m_contours) -> None:
    """Closed-loop ``|T| = M`` contours, each annotated with its ``M`` (dB)."""
    for m in m_contours or ():
        x, y = m_contour(float(m))
        if x.size:
            ax.plot(x, y, color="0.75", lw=0.7, ls="--", gid=f"m_contour:{float(m):g}")
            k = int(np.nanargmax(y)) if m > 0 else int(np.argmin(np.abs(x + 90.0)))
            ax.annotate(f"{float(m):.3g} dB", (x[k], y[k]), fontsize=6, color="0.5")


def _draw_templates(ax, family_templates, design_omega, colors) -> None:
    """The family's templates at ``design_omega``, scattered in the frequency's colour."""
    if design_omega is None:
        raise HydroqftError("give design_omega (or bounds) to draw the family templates")
    tmpl = family_templates.templates(design_omega)
    for f, w in enumerate(design_omega):
        x = _template_phase(tmpl[f], tmpl[f][0])
        y = 20.0 * np.log10(np.abs(tmpl[f]))
        ax.plot(x, y, ls="none", marker=".", ms=3, color=colors[f], gid=f"template:{w:g}")


def _draw_L0(ax, L0, omega_L0, design_omega, colors) -> None:
    """``L0`` (a transfer function or samples), the design frequencies marked on it."""
    if isinstance(L0, TransferFunction):
        wl = np.geomspace(1e-3, 1e3, 1000) if omega_L0 is None else np.asarray(omega_L0)
        if design_omega is not None:
            wl = np.unique(np.concatenate([wl, design_omega]))
        L0, omega_L0 = L0.freqresp(wl), wl
    vals = np.atleast_1d(np.asarray(L0, dtype=complex))
    x, y = nichols_xy(vals)
    if omega_L0 is None:
        ax.plot(x, y, color="k", lw=1.5, marker="o", ms=4, label="L0", gid="L0")
        return
    wl = np.asarray(omega_L0, dtype=float)
    if wl.shape != vals.shape:
        raise HydroqftError("L0 needs one sample per frequency of omega_L0")
    ax.plot(x, y, color="k", lw=1.5, label="L0", gid="L0")
    if design_omega is None:
        return
    idx = np.searchsorted(wl, design_omega)
    for j, (i, w) in enumerate(zip(idx, design_omega, strict=True)):
        if i < wl.size and np.isclose(wl[i], w, rtol=1e-9, atol=0.0):
            ax.plot(x[i], y[i], marker="o", ms=5, color=colors[j], mec="k", ls="none",
                    gid=f"L0_marker:{w:g}")


def _finish_nichols(ax, ylim, title, note) -> None:
    """Axes limits, ticks, labels, grid, legend, title and note of :func:`draw_nichols`."""
    ax.set_xlim(-360.0, 0.0)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xticks(np.arange(-360, 1, 45))
    ax.set_xlabel("Open-loop phase (deg)")
    ax.set_ylabel("Open-loop gain (dB)")
    ax.grid(True, lw=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=7, frameon=False, ncol=2)
    if title:
        ax.set_title(title, fontsize=10)
    if note:
        ax.text(0.01, 0.01, note, transform=ax.transAxes, fontsize=6, va="bottom")


def draw_nichols(bounds=None, L0=None, design_omega=None, m_contours=DEFAULT_M_CONTOURS_DB,
                 family_templates=None, *, omega_L0=None, ylim=(-60.0, 60.0), ax=None,
                 title: str | None = None, note: str | None = None):
    """Nichols chart (x: phase of ``L`` deg, -360..0; y: dB) with QFT bounds and ``L0``.

    Parameters
    ----------
    bounds : BoundSet or None
        Its composite boundary at each frequency is drawn as curves across phases (one
        per interval edge, so multi-valued bounds give several curves), labelled by
        frequency.
    L0 : TransferFunction, array_like or None, complex
        ``L0`` samples on ``omega_L0`` (rad/s; the design frequencies among them are
        marked), samples alone (drawn with markers), or a transfer function (evaluated
        on ``omega_L0``, default 1e-3..1e3 rad/s, plus ``design_omega``).
    design_omega : array_like or None, rad/s
        Frequencies marked on ``L0`` and of the templates (default the bounds').
    m_contours : sequence of float, dB
        Closed-loop ``|T| = M`` contours.
    family_templates : PlantFamily or None
        Templates at ``design_omega`` scattered.
    omega_L0 : array_like or None, rad/s
        Frequencies of the ``L0`` samples.
    ylim : tuple of float or None, dB
        Gain axis limits.
    ax : matplotlib.axes.Axes or None
        Axes to draw into (default: a new figure's).
    title, note : str or None
        Axes title; a small note in the lower left corner.

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _new_axes(ax, (7.0, 5.5))
    _draw_m_contours(ax, m_contours)
    if design_omega is None and bounds is not None:
        design_omega = np.asarray(bounds.omega)
    colors = None
    if design_omega is not None:
        design_omega = np.atleast_1d(np.asarray(design_omega, dtype=float))
        colors = design_colors(design_omega.size)
    if bounds is not None:
        draw_bounds(ax, bounds, colors, lw=1.2, label=lambda w: f"B({w:g})",
                    mark_infeasible=True)
    if family_templates is not None:
        _draw_templates(ax, family_templates, design_omega, colors)
    if L0 is not None:
        _draw_L0(ax, L0, omega_L0, design_omega, colors)
    _finish_nichols(ax, ylim, title, note)
    return ax


def plot_nichols(bounds=None, L0=None, design_omega=None, m_contours=DEFAULT_M_CONTOURS_DB,
                 family_templates=None, *, omega_L0=None, ylim=(-60.0, 60.0),
                 figure: Figure | None = None, title: str | None = None) -> Figure:
    """:func:`draw_nichols` on a new (or the given) figure; returns the ``Figure``.

    Parameters
    ----------
    bounds : BoundSet or None
        QFT bounds drawn at each of their frequencies.
    L0 : TransferFunction, array_like or None, complex
        The nominal loop (see :func:`draw_nichols`).
    design_omega : array_like or None, rad/s
        Frequencies marked on ``L0`` and of the templates (default the bounds').
    m_contours : sequence of float, dB
        Closed-loop ``|T| = M`` contours.
    family_templates : PlantFamily or None
        Templates at ``design_omega`` scattered.
    omega_L0 : array_like or None, rad/s
        Frequencies of the ``L0`` samples.
    ylim : tuple of float or None, dB
        Gain axis limits.
    figure : matplotlib.figure.Figure or None
        Figure to draw into (default: a new one).
    title : str or None
        Axes title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure with one Nichols axes.
    """
    fig = figure if figure is not None else Figure(figsize=(7.0, 5.5))
    draw_nichols(bounds, L0, design_omega, m_contours, family_templates, omega_L0=omega_L0,
                 ylim=ylim, ax=fig.add_subplot(1, 1, 1), title=title)
    return fig


def plot_margins(rows, *, ax=None):
    """Worst-plant margin (dB) of each spec over frequency, 0 dB (the limit) marked.

    Parameters
    ----------
    rows : sequence of (str, array_like, array_like)
        ``(name, omega, margin_db)`` per spec: frequencies in rad/s and the margin in dB
        (negative = violated).
    ax : matplotlib.axes.Axes or None
        Axes to draw into (default: a new figure's).

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _new_axes(ax, (6.5, 4.5))
    for k, (name, w, m) in enumerate(rows):
        w = np.asarray(w, dtype=float)
        m = np.asarray(m, dtype=float)
        if w.size:
            ax.semilogx(w, np.where(np.isfinite(m), m, np.nan), color=f"C{k % 10}", lw=1.0,
                        label=name, gid=f"margin:{name}")
    ax.axhline(0.0, color="k", lw=0.8, ls="--", gid="limit")
    ax.set_xlabel("Frequency (rad/s)")
    ax.set_ylabel("Worst-plant margin (dB)")
    ax.grid(True, which="both", lw=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=7, frameon=False)
    return ax


def design_figure():
    """An empty figure for a design: ``(figure, (nichols_axes, margins_axes))``.

    Returns
    -------
    figure : matplotlib.figure.Figure
        A new 12 x 5 in figure.
    axes : tuple of matplotlib.axes.Axes
        ``(nichols_axes, margins_axes)``, side by side, for :func:`draw_nichols` and
        :func:`plot_margins`.
    """
    fig = Figure(figsize=(12.0, 5.0))
    return fig, (fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2))


def plot_templates(family, omega, *, figure: Figure | None = None,
                   title: str | None = None) -> Figure:
    """Plant templates ``P_k(j omega)`` on the Nichols chart, nominal plant marked.

    Parameters
    ----------
    family : PlantFamily
        The plants; its ``templates`` and ``nominal_response`` are evaluated.
    omega : float or array_like, rad/s
        Frequencies of the templates (one colour each).
    figure : matplotlib.figure.Figure or None
        Figure to draw into (default: a new one).
    title : str or None
        Axes title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure: phase (deg) against magnitude (dB), nominal plant marked ``x``.
    """
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    tmpl = family.templates(w)
    nom = family.nominal_response(w)
    fig = figure if figure is not None else Figure(figsize=(6.5, 5.0))
    ax = fig.add_subplot(1, 1, 1)
    for f, wf in enumerate(w):
        pts = np.concatenate([[nom[f]], tmpl[f]])
        ph = _template_phase(pts, nom[f])  # contiguous across the -360/0 seam
        db = 20.0 * np.log10(np.abs(pts))
        line = ax.plot(ph[1:], db[1:], ls="none", marker=".", ms=4, label=f"{wf:g} rad/s",
                       gid=f"template:{wf:g}")[0]
        ax.plot(ph[0], db[0], marker="x", ms=7, color=line.get_color(), ls="none",
                gid=f"nominal:{wf:g}")
    ax.set_xlabel("Phase (deg)")
    ax.set_ylabel("Magnitude (dB)")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=7, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def _mag_db(x, omega, name):
    if isinstance(x, TransferFunction):
        return 20.0 * np.log10(np.abs(x.freqresp(omega)))
    if x is None:
        return None
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 0:
        return np.full(omega.shape, 20.0 * np.log10(float(arr)))
    if arr.shape != omega.shape:
        raise HydroqftError(f"{name} needs one magnitude per frequency")
    return 20.0 * np.log10(arr)


def plot_closed_loop_envelopes(verification, Tu=None, Tl=None, *, omega=None,
                               figure: Figure | None = None,
                               title: str | None = None) -> Figure:
    """Bode magnitude of every ``|F T_k|`` against ``Tu``/``Tl`` (thesis Figs. 4.3, 4.17).

    ``verification``: a :class:`~hydroqft.qft.analysis.VerificationResult` with
    a tracking check (its ``|F T_k|`` and bounds are drawn; ``Tu``/``Tl`` then
    optional), or an ``(omega, magnitudes)`` pair with magnitudes ``(n_freq,
    n_plants)`` (linear, not dB) plus ``Tu``/``Tl`` (TFs or magnitudes).

    Parameters
    ----------
    verification : VerificationResult or tuple of array_like
        A verification with a tracking check, or ``(omega, magnitudes)``: frequencies
        in rad/s and linear magnitudes of shape ``(n_freq, n_plants)`` (or
        ``(n_freq,)``).
    Tu, Tl : TransferFunction, float, array_like or None
        Upper and lower tracking bounds: transfer functions, or linear magnitudes (one
        per frequency, or one for all); default the verification's own.
    omega : array_like or None, rad/s
        Not read: the frequencies come from ``verification``.
    figure : matplotlib.figure.Figure or None
        Figure to draw into (default: a new one).
    title : str or None
        Axes title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure: magnitude (dB) over frequency (rad/s).

    Raises
    ------
    HydroqftError
        The verification has no tracking spec, or the magnitudes do not align with
        the frequencies.
    """
    upper = lower = None
    if hasattr(verification, "checks"):
        tr = [c for c in verification.checks if c.kind == "tracking"]
        if not tr:
            raise HydroqftError("the verification has no tracking spec; pass (omega, |F T|)")
        c = tr[0]
        w, mag = c.omega, c.magnitude
        upper = 20.0 * np.log10(c.upper) if c.upper.size else None
        lower = 20.0 * np.log10(c.lower) if c.lower is not None and c.lower.size else None
    else:
        try:
            w, mag = verification
        except (TypeError, ValueError):
            raise HydroqftError("give a VerificationResult or an (omega, magnitudes) "
                                "pair") from None
    w = np.asarray(w, dtype=float)
    mag = np.asarray(mag, dtype=float)
    if mag.ndim == 1:
        mag = mag[:, None]
    if mag.shape[0] != w.size:
        raise HydroqftError("magnitudes must be (n_freq, n_plants) aligned with omega")
    if Tu is not None:
        upper = _mag_db(Tu, w, "Tu")
    if Tl is not None:
        lower = _mag_db(Tl, w, "Tl")
    fig = figure if figure is not None else Figure(figsize=(6.5, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    for k in range(mag.shape[1]):
        ax.semilogx(w, 20.0 * np.log10(mag[:, k]), color="C0", lw=0.8,
                    label="|F T_k|" if k == 0 else None, gid=f"closed_loop:{k}")
    if upper is not None:
        ax.semilogx(w, upper, color="k", ls="--", lw=1.3, label="Tu", gid="Tu")
    if lower is not None:
        ax.semilogx(w, lower, color="k", ls="-.", lw=1.3, label="Tl", gid="Tl")
    ax.set_xlabel("Frequency (rad/s)")
    ax.set_ylabel("Magnitude (dB)")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(loc="lower left", fontsize=8, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def plot_family_time_responses(responses, *, reference_step: float = 1.0,
                               disturbance_step: float = 1.0, unit: str = "N",
                               envelopes: Sequence | None = None,
                               figure: Figure | None = None,
                               title: str | None = None) -> Figure:
    """Step-input and step-disturbance responses of every plant (thesis Fig. 4.4).

    ``responses``: a :class:`~hydroqft.qft.analysis.FamilyStepResponses` (unit
    steps, scaled here by ``reference_step`` / ``disturbance_step``, e.g. 1000 N).
    ``envelopes``: optional ``(Tu, Tl)`` transfer functions whose step
    responses are drawn on the reference panel.

    Parameters
    ----------
    responses : FamilyStepResponses
        Unit step responses of every plant: ``t`` (s), ``reference`` and
        ``disturbance`` of shape ``(n_plants, n_t)``.
    reference_step : float
        Size of the reference step, in ``unit`` (e.g. 1000 N).
    disturbance_step : float
        Size of the disturbance step (N for a disturbance force).
    unit : str
        Unit of the output shown on the axes (default ``"N"``).
    envelopes : tuple of TransferFunction or None
        ``(Tu, Tl)`` whose step responses are drawn on the reference panel.
    figure : matplotlib.figure.Figure or None
        Figure to draw into (default: a new one).
    title : str or None
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure: (a) step input responses, (b) step disturbance responses, over
        time (s).
    """
    t = np.asarray(responses.t, dtype=float)
    fig = figure if figure is not None else Figure(figsize=(6.5, 6.0))
    ax_r = fig.add_subplot(2, 1, 1)
    ax_d = fig.add_subplot(2, 1, 2, sharex=ax_r)
    for k, y in enumerate(np.asarray(responses.reference)):
        ax_r.plot(t, reference_step * y, color="C0", lw=0.8,
                  label="F T_k" if k == 0 else None, gid=f"reference:{k}")
    for k, y in enumerate(np.asarray(responses.disturbance)):
        ax_d.plot(t, disturbance_step * y, color="C3", lw=0.8,
                  label="P2_k/(1+L_k)" if k == 0 else None, gid=f"disturbance:{k}")
    if envelopes is not None:
        Tu, Tl = envelopes
        ax_r.plot(t, reference_step * Tu.step(t), "k--", lw=1.2, label="Tu", gid="Tu")
        ax_r.plot(t, reference_step * Tl.step(t), "k-.", lw=1.2, label="Tl", gid="Tl")
    ax_r.set_ylabel(f"(a) step input response ({unit})")
    ax_d.set_ylabel(f"(b) step disturbance response ({unit})")
    ax_d.set_xlabel("Time (s)")
    for ax in (ax_r, ax_d):
        ax.grid(True, lw=0.3)
        ax.legend(loc="best", fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
