"""Plots of virtual-rig runs in the style of the thesis's experiment figures.

:func:`plot_run` chooses the panels by the run's control mode:

=============  ==============================================================
``force``      force (measured, true, set-point, envelope; Figs 4.20, 5.7),
               control signal, position, pressures
``position``   position (measured, set-point, envelope), velocity, control
               signal, pressures
``contact``    (a) force, (b) position with the environment location x*,
               (c) velocity, (d) control signal shaded where the force loop is
               active (Fig. 6.2)
``open_loop``  velocity, position, control signal
=============  ==============================================================

Signals are SI inside hydroqft; the figures show mm, mm/s, psi, N and V.
Only the object API is used (:class:`matplotlib.figure.Figure`, no pyplot), so
plotting works without a display and never changes the global backend.  The
functions draw what the results carry (signals, the run's tracking envelope) and
compute nothing; each takes ``figure=`` (a figure to draw into) or ``ax=`` (the
caller's axes, one per panel) and returns the figure.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hydroqft._io import atomic_write_bytes
from hydroqft.controllers.modes import Mode
from hydroqft.plotting._axes import caller_axes
from hydroqft.units import MM, PSI

if TYPE_CHECKING:  # pragma: no cover
    from hydroqft.sim.result import TrackingEnvelope

__all__ = ["PAIR_STYLES", "pair_style", "plot_run", "plot_steady_velocity", "save_figure"]

_MODES = ("open_loop", "position", "force", "contact")
_SAVE_FORMATS = {".png": "png", ".svg": "svg"}

_MEAS = {"color": "k", "lw": 1.2}
_TRUE = {"color": "tab:blue", "lw": 0.6}
_SETPOINT = {"color": "tab:red", "lw": 0.9, "ls": "--", "drawstyle": "steps-post"}
_ENVELOPE = {"color": "0.35", "lw": 1.0, "ls": ":"}
_LIMIT = {"color": "0.5", "lw": 0.8, "ls": "--"}

#: the two controller pairs of a comparison, drawn the same way in every figure: the
#: thesis's G/F solid in dark colours, hydroqft's dashed in warm ones (one colour per run)
PAIR_STYLES: dict[str, dict[str, Any]] = {
    "thesis G/F": {"ls": "-", "lw": 1.3,
                   "colors": ("k", "tab:blue", "tab:green", "tab:purple")},
    "hydroqft": {"ls": "--", "lw": 1.3,
                 "colors": ("tab:red", "tab:orange", "tab:olive", "tab:pink")},
}


def pair_style(pair: str, index: int = 0) -> dict[str, Any]:
    """Line style (``color``, ``ls``, ``lw``) of a controller pair's ``index``-th run.

    Parameters
    ----------
    pair : str
        ``"thesis G/F"`` or ``"hydroqft"`` (a key of :data:`PAIR_STYLES`); any other
        label gets a dotted grey style.
    index : int, optional
        The run's position in the scenario (one colour per run, cycling).

    Returns
    -------
    dict
        Keyword arguments for ``Axes.plot``.
    """
    st = PAIR_STYLES.get(pair)
    if st is None:
        return {"color": "0.4", "ls": ":", "lw": 1.2}
    return {"color": st["colors"][index % len(st["colors"])], "ls": st["ls"], "lw": st["lw"]}


# ---------------------------------------------------------------- helpers
def _signal(result: Any, name: str) -> np.ndarray | None:
    """A channel as a float array, or None where the result does not have it."""
    value = result.signals.get(name)
    return None if value is None else np.asarray(value, dtype=float)


def _require(result: Any, name: str) -> np.ndarray:
    value = _signal(result, name)
    if value is None:
        raise KeyError(f"the result has no signal '{name}' needed for this plot; "
                       f"available: {', '.join(result.signals)}")
    return value


def _has_values(a: np.ndarray | None) -> bool:
    return a is not None and bool(np.any(np.isfinite(a)))


def _new_figure(figure: Figure | None, n_panels: int, height: float,
                ax: Axes | Sequence[Axes] | None = None) -> tuple[Figure, list[Axes]]:
    if ax is not None:
        axes = caller_axes(ax, n_panels, figure)
        for a in axes:
            a.grid(True, lw=0.3, color="0.85")
        return axes[0].figure, axes
    if figure is None:
        figure = Figure(figsize=(7.0, height), layout="constrained")
    elif not isinstance(figure, Figure):
        raise TypeError(f"figure must be a matplotlib.figure.Figure, not {type(figure).__name__}")
    else:
        figure.clear()
    axes = figure.subplots(n_panels, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, lw=0.3, color="0.85")
    return figure, list(axes)


def _envelope(envelope: TrackingEnvelope | Mapping[str, Any]
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, lower, upper) of a TrackingEnvelope or of a mapping with those keys."""
    def get(key: str) -> Any:
        return envelope[key] if isinstance(envelope, Mapping) else getattr(envelope, key)

    try:
        t, lower, upper = (np.asarray(get(k), dtype=float).ravel()
                           for k in ("t", "lower", "upper"))
    except (KeyError, AttributeError, TypeError) as exc:
        raise ValueError("envelope must be a TrackingEnvelope or a mapping with arrays 't', "
                         "'lower' and 'upper'") from exc
    if not (t.size == lower.size == upper.size) or t.size == 0:
        raise ValueError(f"envelope arrays 't', 'lower', 'upper' must have one equal, nonzero "
                         f"length (got {t.size}, {lower.size}, {upper.size})")
    return t, lower, upper


def _draw_envelope(ax: Axes, envelope: TrackingEnvelope | Mapping[str, Any] | None,
                   scale: float) -> None:
    if envelope is None:
        return
    t, lower, upper = _envelope(envelope)
    ax.plot(t, lower * scale, label="bounds $T_l$, $T_u$", **_ENVELOPE)
    ax.plot(t, upper * scale, **_ENVELOPE)


def _draw_control(ax: Axes, t: np.ndarray, u: np.ndarray, u_max: float | None) -> None:
    ax.plot(t, u, label="u", **_MEAS)
    if u_max is not None and np.isfinite(u_max) and u_max > 0:
        ax.axhline(u_max, label=r"$\pm u_{max}$", **_LIMIT)
        ax.axhline(-u_max, **_LIMIT)
    ax.set_ylabel("control signal [V]")


def _draw_pressures(ax: Axes, result: Any, t: np.ndarray) -> None:
    styles = {"p_i": ("$p_i$", "k", "-"), "p_o": ("$p_o$", "tab:blue", "--"),
              "p_s": ("$p_s$", "tab:red", ":")}
    for name, (label, color, ls) in styles.items():
        p = _signal(result, name)
        if p is not None:
            ax.plot(t, p / PSI, label=label, color=color, ls=ls, lw=1.0)
    ax.set_ylabel("pressure [psi]")


def _draw_force(ax: Axes, result: Any, t: np.ndarray,
                envelope: TrackingEnvelope | Mapping[str, Any] | None) -> None:
    f_meas = _signal(result, "f_meas")
    f_true = _signal(result, "f")
    if f_meas is None and f_true is None:
        raise KeyError("the result has neither 'f_meas' nor 'f' to plot the force")
    if f_meas is not None:
        ax.plot(t, f_meas, label="measured", **_MEAS)
    if f_true is not None:
        ax.plot(t, f_true, label="true", **_TRUE)
    r_f = _signal(result, "r_f")
    if _has_values(r_f):
        ax.plot(t, r_f, label="set-point", **_SETPOINT)
    _draw_envelope(ax, envelope, 1.0)
    ax.set_ylabel("force [N]")


def _draw_position(ax: Axes, result: Any, t: np.ndarray, *, setpoint: bool,
                   envelope: TrackingEnvelope | Mapping[str, Any] | None = None) -> None:
    ax.plot(t, _require(result, "x") / MM, label="x", **_MEAS)
    r_x = _signal(result, "r_x")
    if setpoint and _has_values(r_x):
        ax.plot(t, r_x / MM, label="set-point", **_SETPOINT)
    _draw_envelope(ax, envelope, 1.0 / MM)
    ax.set_ylabel("position [mm]")


def _draw_velocity(ax: Axes, result: Any, t: np.ndarray) -> None:
    ax.plot(t, _require(result, "v") / MM, label="v", **_MEAS)
    ax.set_ylabel("velocity [mm/s]")


def _shade_runs(ax: Axes, t: np.ndarray, active: np.ndarray, label: str) -> None:
    """Shade the sample-and-hold intervals [t_k, t_k+1) where ``active`` is true."""
    if t.size == 0 or not np.any(active):
        return
    edges = np.diff(np.concatenate(([0], active.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)  # exclusive
    dt = float(t[-1] - t[-2]) if t.size > 1 else 0.0
    for i, (k0, k1) in enumerate(zip(starts, stops, strict=True)):
        t1 = t[k1] if k1 < t.size else t[-1] + dt
        ax.axvspan(t[k0], t1, color="0.88", lw=0, zorder=0, label=label if i == 0 else None)


def _label_panels(axes: Sequence[Axes]) -> None:
    for i, ax in enumerate(axes):
        ax.text(0.01, 0.95, f"({chr(ord('a') + i)})", transform=ax.transAxes,
                ha="left", va="top", fontsize=9)


def _finish(fig: Figure, axes: Sequence[Axes], title: str | None, *,
            own_figure: bool = True) -> None:
    for ax in axes:
        if len(ax.get_legend_handles_labels()[1]) > 1:
            ax.legend(loc="best", fontsize=7, frameon=False)
    axes[-1].set_xlabel("time [s]")
    if title and own_figure:
        fig.suptitle(title, fontsize=10)
    elif title:  # the caller's axes: the title goes on the first panel, not their figure
        axes[0].set_title(title, fontsize=10)


# ---------------------------------------------------------------- public API
def plot_run(result: Any, *, envelope: TrackingEnvelope | Mapping[str, Any] | None = None,
             title: str | None = None, figure: Figure | None = None,
             ax: Sequence[Axes] | None = None) -> Figure:
    """Plot one run of the virtual rig; the panels depend on ``result.setup.control``.

    Parameters
    ----------
    result : SimulationResult
        The run; only ``result.signals`` and ``result.setup.control``, ``.name`` and
        ``.params.u_max`` / ``.params.environment_position`` are read.
    envelope : TrackingEnvelope or mapping, optional
        Tracking bounds to draw dotted around the response
        (:class:`hydroqft.sim.result.TrackingEnvelope`, or a mapping with the same
        arrays): ``t`` [s], ``lower`` and ``upper`` (the step responses of T_l and T_u,
        already scaled to the set-point), in SI units of the tracked quantity: N for
        force and contact runs (drawn on the force panel), m for position runs.  Not
        allowed for open-loop runs.
    title : str, optional
        Figure title; by default the run's name and control mode.
    figure : matplotlib.figure.Figure, optional
        Figure to draw into (it is cleared first); by default a new one.
    ax : sequence of matplotlib.axes.Axes, optional
        The caller's axes instead, one per panel (4, or 3 for open-loop runs); the
        title then goes on the first panel.

    Returns
    -------
    matplotlib.figure.Figure
    """
    setup = result.setup
    control = getattr(setup, "control", None)
    if control not in _MODES:
        raise ValueError(f"cannot plot control mode {control!r}; expected one of "
                         f"{', '.join(_MODES)}")
    if envelope is not None and control == "open_loop":
        raise ValueError("an open-loop run has no set-point to draw an envelope around")
    if envelope is not None:
        _envelope(envelope)  # validate before drawing anything
    params = getattr(setup, "params", None)
    u_max = getattr(params, "u_max", None)
    if title is None:
        name = getattr(setup, "name", None)
        label = control.replace("_", " ")
        title = f"{name} ({label})" if name else label

    t = _require(result, "t")
    u = _require(result, "u")
    if control == "force":
        fig, axes = _new_figure(figure, 4, 8.5, ax)
        _draw_force(axes[0], result, t, envelope)
        _draw_control(axes[1], t, u, u_max)
        _draw_position(axes[2], result, t, setpoint=False)
        _draw_pressures(axes[3], result, t)
    elif control == "position":
        fig, axes = _new_figure(figure, 4, 8.5, ax)
        _draw_position(axes[0], result, t, setpoint=True, envelope=envelope)
        _draw_velocity(axes[1], result, t)
        _draw_control(axes[2], t, u, u_max)
        _draw_pressures(axes[3], result, t)
    elif control == "contact":
        fig, axes = _new_figure(figure, 4, 8.5, ax)
        _draw_force(axes[0], result, t, envelope)
        _draw_position(axes[1], result, t, setpoint=True)
        x_star = getattr(params, "environment_position", None)
        if x_star is not None and np.isfinite(x_star):
            axes[1].axhline(x_star / MM, color="tab:green", lw=0.9, ls="-.",
                            label="environment $x^*$")
        _draw_velocity(axes[2], result, t)
        mode = _signal(result, "mode")
        if mode is not None:
            _shade_runs(axes[3], t, mode == Mode.FORCE, "force control")
        _draw_control(axes[3], t, u, u_max)
        _label_panels(axes)
    else:  # open loop
        fig, axes = _new_figure(figure, 3, 6.5, ax)
        _draw_velocity(axes[0], result, t)
        _draw_position(axes[1], result, t, setpoint=False)
        _draw_control(axes[2], t, u, u_max)
    _finish(fig, axes, title, own_figure=ax is None)
    return fig


def plot_steady_velocity(voltages: Any, velocities: Any,
                         fitted: tuple[Any, Any] | None = None, *, title: str | None = None,
                         label: str = "measured", figure: Figure | None = None,
                         ax: Axes | None = None) -> Figure:
    """Steady piston velocity against valve input (Fig. 2.4).

    Parameters
    ----------
    voltages : array_like, V
        Valve inputs of the measured (or simulated) points.
    velocities : array_like, m/s
        Steady velocities at those inputs (SI; shown in mm/s).
    fitted : (u, v) pair of array_like, optional
        Model curve, u in V and v in m/s, drawn as a line.
    title : str, optional
    label : str, optional
        Legend label of the points (``"measured"``; e.g. ``"virtual rig"`` for simulated
        runs).
    figure : matplotlib.figure.Figure, optional
        Figure to draw into (cleared first); by default a new one.
    ax : matplotlib.axes.Axes, optional
        The caller's axes instead (the title then goes on them).

    Returns
    -------
    matplotlib.figure.Figure
    """
    u = np.asarray(voltages, dtype=float).ravel()
    v = np.asarray(velocities, dtype=float).ravel()
    if u.shape != v.shape:
        raise ValueError(f"voltages and velocities must have equal length "
                         f"(got {u.size} and {v.size})")
    own_figure = ax is None
    fig, (ax,) = _new_figure(figure, 1, 4.5, ax)
    ax.plot(u, v / MM, ls="none", marker="o", mfc="none", color="k", label=label)
    if fitted is not None:
        try:
            uf, vf = (np.asarray(a, dtype=float).ravel() for a in fitted)
        except (TypeError, ValueError) as exc:
            raise ValueError("fitted must be a pair (u_array, v_array)") from exc
        if uf.shape != vf.shape:
            raise ValueError(f"fitted u and v must have equal length (got {uf.size} and "
                             f"{vf.size})")
        order = np.argsort(uf, kind="stable")
        ax.plot(uf[order], vf[order] / MM, color="tab:red", lw=1.0, label="model")
    ax.axhline(0.0, color="0.6", lw=0.5)
    ax.axvline(0.0, color="0.6", lw=0.5)
    ax.set_xlabel("input [V]")
    ax.set_ylabel("steady velocity [mm/s]")
    ax.legend(loc="best", fontsize=8, frameon=False)
    if title and own_figure:
        fig.suptitle(title, fontsize=10)
    elif title:
        ax.set_title(title, fontsize=10)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as PNG or SVG (chosen by the suffix of ``path``) atomically.

    The figure is rendered to memory first and then written with
    :func:`hydroqft._io.atomic_write_bytes`, so a failure never leaves a partial file.
    Returns the path written.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (rendered at 150 dpi; an SVG carries no creation date).
    path : str or os.PathLike
        Target file, ending in ``.png`` or ``.svg``.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ValueError
        ``path`` has another suffix.
    """
    target = Path(path)
    fmt = _SAVE_FORMATS.get(target.suffix.lower())
    if fmt is None:
        raise ValueError(f"cannot save a figure as '{target.suffix or target.name}'; "
                         f"use one of {', '.join(_SAVE_FORMATS)}")
    buf = io.BytesIO()
    # no creation date in the file, so that equal figures give equal bytes
    metadata = {"Date": None} if fmt == "svg" else None
    fig.savefig(buf, format=fmt, dpi=150, metadata=metadata)
    atomic_write_bytes(target, buf.getvalue())
    return target


def plot_scenario(scenario_result: Any, *, figure: Figure | None = None,
                  ax: Sequence[Axes] | None = None) -> Figure:
    """Overlay the runs of a multi-run scenario (e.g. Fig. 4.20: two stiffnesses).

    Top panel: the controlled quantity of every run (force, or position), with the
    first run's tracking envelope when the scenario asks for one; bottom panel: the
    control signals.

    Parameters
    ----------
    scenario_result : ScenarioResult
        The runs (``.results``), their envelopes (``.envelopes``, the first one is
        drawn) and the scenario (``.scenario.title``).
    figure : matplotlib.figure.Figure, optional
        Figure to draw into (cleared first); by default a new one.
    ax : sequence of two matplotlib.axes.Axes, optional
        The caller's axes instead (the title then goes on the first).

    Returns
    -------
    matplotlib.figure.Figure
    """
    scen = scenario_result.scenario
    results = scenario_result.results
    control = results[0][1].setup.control
    fig, axes = _new_figure(figure, 2, 6.0, ax)
    quantity = "force" if control in ("force",) else "position"
    for label, res in results:
        t = _require(res, "t")
        if quantity == "force":
            axes[0].plot(t, _require(res, "f_meas"), lw=1.2, label=label)
        else:
            axes[0].plot(t, _require(res, "x_meas") / MM, lw=1.2, label=label)
        axes[1].plot(t, _require(res, "u"), lw=0.9, label=label)
    env = scenario_result.envelopes[0]
    if env is not None:
        _draw_envelope(axes[0], env, 1.0 if quantity == "force" else 1.0 / MM)
    axes[0].set_ylabel("force [N]" if quantity == "force" else "position [mm]")
    axes[1].set_ylabel("control signal [V]")
    _finish(fig, axes, scen.title, own_figure=ax is None)
    return fig
