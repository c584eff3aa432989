"""Tracking models Tu, Tl from time-domain figures of merit (as the thesis built (4.22)).

The thesis chose its tracking bounds from step-response figures of merit (D'Azzo and
Houpis): an upper model ``Tu`` with a given peak overshoot and settling time, and an
overdamped lower model ``Tl`` with a dominant real pole, a faster real pole, and a high
frequency pole that widens the band at high frequency without changing the response.

:func:`tracking_models` builds both so that their step responses have *exactly* the asked
figures: the shapes are fixed (second-order underdamped ``Tu`` with the damping that gives
the overshoot; ``Tl`` with poles at ``a``, ``second_pole_ratio a`` and ``hf_pole_ratio a``)
and then scaled in frequency, which scales time, until the 2 % settling time of the
simulated step response equals the target.
"""

from __future__ import annotations

import math

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction, normalized

__all__ = ["settling_time", "step_figures", "tracking_models"]


def _step(tf: TransferFunction, t_end: float, n: int = 20001):
    from scipy import signal

    t = np.linspace(0.0, t_end, n)
    _, y = signal.step((tf.num_coeffs, tf.den_coeffs), T=t)
    return t, y


def settling_time(t: np.ndarray, y: np.ndarray, band: float = 0.02, final: float = 1.0
                  ) -> float:
    """Last time ``y`` is outside ``final (1 +- band)`` (linear interpolation).

    Parameters
    ----------
    t : numpy.ndarray, s
        Time points.
    y : numpy.ndarray
        Response at ``t`` (any unit, the same as ``final``).
    band : float
        Relative half-width of the settling band (0.02: 2 %).
    final : float
        Final value the response settles to.

    Returns
    -------
    float, s
        Settling time; 0 when ``y`` is always inside, ``inf`` when it is still
        outside at the last sample.
    """
    err = np.abs(y - final) > band * abs(final)
    if not np.any(err):
        return 0.0
    i = int(np.flatnonzero(err)[-1])
    if i + 1 >= t.size:
        return math.inf
    # interpolate the crossing of the band edge between samples i and i+1
    edge = final + np.sign(y[i] - final) * band * abs(final)
    y0, y1 = y[i] - edge, y[i + 1] - edge
    frac = y0 / (y0 - y1) if y0 != y1 else 0.0
    return float(t[i] + frac * (t[i + 1] - t[i]))


def step_figures(tf: TransferFunction, t_end: float) -> dict:
    """Figures of merit of the unit-step response on ``[0, t_end]``.

    Parameters
    ----------
    tf : TransferFunction
        A system with unit DC gain.
    t_end : float, s
        Length of the simulated response.

    Returns
    -------
    dict
        ``{"overshoot_percent": float (%), "settling_time": float (s, 2 %)}``.
    """
    t, y = _step(tf, t_end)
    return {"overshoot_percent": float(max(0.0, (y.max() - 1.0) * 100.0)),
            "settling_time": settling_time(t, y)}


def _scaled(shape, ts_target: float) -> TransferFunction:
    """``shape(w)`` (a TF with frequency scale ``w``) scaled so its settling time is ts."""
    base = shape(1.0)
    ts1 = step_figures(base, 60.0)["settling_time"]
    if not np.isfinite(ts1) or ts1 <= 0:
        raise HydroqftError("tracking model: could not measure the settling time of the shape")
    return shape(ts1 / ts_target)


def tracking_models(overshoot_percent: float = 5.0, settling_time: float = 1.0, *,
                    lower_settling_time: float | None = None, second_pole_ratio: float = 3.0,
                    hf_pole_ratio: float = 16.7) -> tuple[TransferFunction, TransferFunction]:
    """``(Tu, Tl)`` with the given step-response figures of merit.

    ``Tu``: peak overshoot ``overshoot_percent`` and 2 % settling time ``settling_time``
    (s).  ``Tl``: overdamped (no overshoot) with 2 % settling time ``lower_settling_time``
    (default ``1.5 x settling_time``), poles at ``a``, ``second_pole_ratio a`` and
    ``hf_pole_ratio a`` (the thesis's (4.22b) has its high-frequency pole at 80 = 16.7 x
    4.8).  Raises when ``|Tl| > |Tu|`` at some frequency (ask for a slower ``Tl``).

    Parameters
    ----------
    overshoot_percent : float, %
        Peak overshoot of ``Tu``, in (0, 100).
    settling_time : float, s
        2 % settling time of ``Tu``.
    lower_settling_time : float, s, optional
        2 % settling time of ``Tl`` (default ``1.5 x settling_time``).
    second_pole_ratio, hf_pole_ratio : float
        Second and high-frequency poles of ``Tl`` relative to its first pole.

    Returns
    -------
    Tu, Tl : TransferFunction
        Upper and lower tracking models (unit DC gain).
    """
    for name, v in (("overshoot_percent", overshoot_percent), ("settling_time", settling_time)):
        if not (isinstance(v, (int, float)) and np.isfinite(v)):
            raise HydroqftError(f"tracking_models: {name} must be a finite number")
    if not 0.0 < overshoot_percent < 100.0:
        raise HydroqftError("tracking_models: overshoot_percent must be in (0, 100); for "
                            "no overshoot use a small value such as 0.1")
    if settling_time <= 0:
        raise HydroqftError("tracking_models: settling_time must be > 0 s")
    ts_l = 1.5 * settling_time if lower_settling_time is None else float(lower_settling_time)
    if not (np.isfinite(ts_l) and ts_l > 0):
        raise HydroqftError("tracking_models: lower_settling_time must be > 0 s")
    if not (second_pole_ratio > 1.0 and hf_pole_ratio > second_pole_ratio):
        raise HydroqftError("tracking_models: need 1 < second_pole_ratio < hf_pole_ratio")
    lnm = math.log(overshoot_percent / 100.0)
    zeta = -lnm / math.sqrt(math.pi ** 2 + lnm ** 2)

    def tu_shape(w):
        return normalized(1.0, complex_poles=((w, zeta),))

    def tl_shape(w):
        return normalized(1.0, poles=(w, second_pole_ratio * w, hf_pole_ratio * w))

    Tu = _scaled(tu_shape, settling_time)
    Tl = _scaled(tl_shape, ts_l)
    grid = np.geomspace(1e-3, 1e4, 3000) / settling_time
    bad = np.abs(Tl.freqresp(grid)) > np.abs(Tu.freqresp(grid)) * (1.0 + 1e-9)
    if np.any(bad):
        raise HydroqftError(f"tracking_models: |Tl| > |Tu| at {grid[bad][0]:.3g} rad/s; "
                            "ask for a longer lower_settling_time or more overshoot")
    return Tu, Tl
