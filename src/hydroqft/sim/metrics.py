"""Step-response figures of merit and tracking-envelope checks on sampled signals.

All functions take plain numpy arrays (``t`` strictly increasing, seconds).
Crossing times (rise, settling) are linearly interpolated between samples, so
they are accurate to O(dt^2) for smooth responses; peak values are sample values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hydroqft.lti.transfer import TransferFunction

__all__ = [
    "envelope_violation",
    "segment_metrics",
    "step_metrics",
    "tracking_envelope",
]


def _check_ty(t, y) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.ndim != 1:
        raise ValueError("t and y must be 1-D arrays")
    if t.size != y.size:
        raise ValueError(f"t and y must have the same length ({t.size} != {y.size})")
    if t.size < 2:
        raise ValueError("need at least 2 samples")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError("t and y must be finite")
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    return t, y


def _first_crossing(t: np.ndarray, p: np.ndarray, level: float, start: int = 0) -> float:
    """First time p reaches ``level`` (p increasing direction), interpolated; NaN if never."""
    idx = np.flatnonzero(p[start:] >= level)
    if idx.size == 0:
        return math.nan
    i = start + int(idx[0])
    if i == 0 or p[i - 1] >= level:
        return float(t[i])
    frac = (level - p[i - 1]) / (p[i] - p[i - 1])
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def step_metrics(
    t,
    y,
    r: float,
    y0: float | None = None,
    t0: float = 0.0,
    settle_band: float = 0.02,
) -> dict:
    """Figures of merit of a step from ``y0`` to set-point ``r`` applied at ``t0``.

    Only samples with ``t >= t0`` are used.  Steps may go up or down; all
    quantities are measured in the direction of the step.

    Parameters
    ----------
    t : array_like, s
        Sample times, increasing.
    y : array_like, unit of the response (m or N)
        Response, same length as ``t``.
    r : float, unit of ``y``
        Set-point.
    y0 : float, optional, unit of ``y``
        Value before the step; the first sample with ``t >= t0`` by default.
    t0 : float, optional, s
        Time of the step (default 0).
    settle_band : float, optional, -
        Settling band as a fraction of the step size (default 0.02).

    Returns
    -------
    dict of str to float
        ``rise_time`` (s)
            10 %-90 % rise time; NaN if 90 % is never reached.
        ``settling_time`` (s)
            Time from ``t0`` after which ``|y - r| <= settle_band*|r - y0|`` for the
            rest of the record (interpolated entry time); 0 if always inside; NaN if
            the last sample is outside the band.
        ``overshoot_percent`` (%)
            ``max(0, max(sign*(y - r))) / |r - y0| * 100`` with ``sign`` the step
            direction.
        ``steady_state_error`` (unit of ``y``)
            ``r - mean(y over the last 5 % of the samples)`` (at least one sample),
            signed.
        ``final_value`` (unit of ``y``)
            That mean.
        ``peak_value`` (unit of ``y``) / ``peak_time`` (s)
            Extreme sample in the step direction and its time measured from ``t0``.
    """
    t, y = _check_ty(t, y)
    r = float(r)
    t0 = float(t0)
    settle_band = float(settle_band)
    if not (math.isfinite(r) and math.isfinite(t0)):
        raise ValueError("r and t0 must be finite")
    if not (math.isfinite(settle_band) and settle_band > 0):
        raise ValueError(f"settle_band must be > 0, got {settle_band}")
    mask = t >= t0 - 1e-12 * max(1.0, abs(t0))
    if np.count_nonzero(mask) < 2:
        raise ValueError("fewer than 2 samples at or after t0")
    t, y = t[mask], y[mask]
    y0 = float(y[0]) if y0 is None else float(y0)
    if not math.isfinite(y0):
        raise ValueError("y0 must be finite")
    step = r - y0
    if step == 0:
        raise ValueError("r must differ from y0")
    sgn = 1.0 if step > 0 else -1.0
    mag = abs(step)
    p = (y - y0) / step  # normalised progress, 0 -> 1

    t10 = _first_crossing(t, p, 0.1)
    rise = math.nan
    if not math.isnan(t10):
        i10 = int(np.flatnonzero(p >= 0.1)[0])
        t90 = _first_crossing(t, p, 0.9, start=max(i10 - 1, 0))
        if not math.isnan(t90):
            rise = t90 - t10

    err = np.abs(y - r)
    band = settle_band * mag
    outside = np.flatnonzero(err > band)
    if outside.size == 0:
        settling = 0.0 if t[0] <= t0 else float(t[0] - t0)
    elif outside[-1] == t.size - 1:
        settling = math.nan
    else:
        j = int(outside[-1])
        frac = (err[j] - band) / (err[j] - err[j + 1]) if err[j] != err[j + 1] else 1.0
        settling = float(t[j] + frac * (t[j + 1] - t[j]) - t0)

    excursion = sgn * (y - r)
    overshoot = max(0.0, float(np.max(excursion))) / mag * 100.0
    ipk = int(np.argmax(sgn * y))
    ntail = max(1, int(math.ceil(0.05 * y.size)))
    final = float(np.mean(y[-ntail:]))
    return {
        "rise_time": float(rise),
        "settling_time": float(settling),
        "overshoot_percent": float(overshoot),
        "steady_state_error": float(r - final),
        "final_value": final,
        "peak_value": float(y[ipk]),
        "peak_time": float(t[ipk] - t0),
    }


def envelope_violation(t, y, lower, upper, tol: float = 0.0) -> dict:
    """How far ``y`` leaves the band ``[lower - tol, upper + tol]``.

    Parameters
    ----------
    t : array_like, s
        Sample times, increasing.
    y : array_like, unit of the response
        Response, same length as ``t``.
    lower, upper : array_like or float, unit of ``y``
        The band, arrays like ``y`` or scalars.
    tol : float, optional, unit of ``y``
        Tolerance added on both sides (default 0).

    Returns
    -------
    dict of str to float
        ``max_above`` (``max(y - upper - tol, 0)``), ``max_below``
        (``max(lower - tol - y, 0)``), ``max_violation`` (the larger), all in the
        unit of ``y``; ``time_outside`` (s) and ``fraction_outside`` (of the record
        duration, -), both time-weighted with midpoint-rule sample weights.
    """
    t, y = _check_ty(t, y)
    lower = np.broadcast_to(np.asarray(lower, dtype=float), y.shape)
    upper = np.broadcast_to(np.asarray(upper, dtype=float), y.shape)
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise ValueError("lower and upper must be finite")
    tol = float(tol)
    if not (math.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be >= 0, got {tol}")
    above = y - upper - tol
    below = lower - tol - y
    out = (above > 0) | (below > 0)
    w = np.empty_like(t)
    w[1:-1] = 0.5 * (t[2:] - t[:-2])
    w[0] = 0.5 * (t[1] - t[0])
    w[-1] = 0.5 * (t[-1] - t[-2])
    duration = float(t[-1] - t[0])
    time_out = float(np.sum(w[out]))
    max_above = max(0.0, float(np.max(above)))
    max_below = max(0.0, float(np.max(below)))
    return {
        "max_above": max_above,
        "max_below": max_below,
        "max_violation": max(max_above, max_below),
        "time_outside": time_out,
        "fraction_outside": time_out / duration,
    }


def tracking_envelope(
    tu: TransferFunction,
    tl: TransferFunction,
    t,
    amplitude: float,
    t0: float = 0.0,
    y0: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """QFT tracking envelope ``(lower, upper)`` for a step of ``amplitude`` at ``t0``.

    ``upper = y0 + amplitude * step_Tu(t - t0)`` and ``lower = y0 + amplitude *
    step_Tl(t - t0)`` (both equal ``y0`` before ``t0``).  For a negative
    amplitude the two curves swap roles (the Tu curve is then the lower one),
    so ``lower <= upper`` wherever the Tu step response lies above the Tl one.

    Parameters
    ----------
    tu : TransferFunction, -
        Upper tracking model T_u.
    tl : TransferFunction, -
        Lower tracking model T_l.
    t : array_like, s
        Sample times.
    amplitude : float, unit of the tracked quantity (m or N)
        Step size.
    t0 : float, optional, s
        Time of the step (default 0).
    y0 : float, optional, unit of ``amplitude``
        Value before the step (default 0).

    Returns
    -------
    lower : ndarray, unit of ``amplitude``
        Lower edge of the envelope at ``t``.
    upper : ndarray, unit of ``amplitude``
        Upper edge of the envelope at ``t``.
    """
    t = np.asarray(t, dtype=float)
    amplitude = float(amplitude)
    if not math.isfinite(amplitude):
        raise ValueError("amplitude must be finite")
    tau = t - float(t0)
    yu = float(y0) + amplitude * tu.step(tau)
    yl = float(y0) + amplitude * tl.step(tau)
    if amplitude >= 0:
        return yl, yu
    return yu, yl


def segment_metrics(
    t,
    y,
    segments: Sequence[tuple[float, float, float, float]],
    settle_band: float = 0.02,
) -> list[dict]:
    """:func:`step_metrics` for each ``(t_start, t_end, y_start_value, target)`` segment.

    Each segment uses only samples with ``t_start <= t <= t_end``, ``t0 =
    t_start`` and ``y0 = y_start_value``.

    Parameters
    ----------
    t : array_like, s
        Sample times, increasing.
    y : array_like, unit of the response (m or N)
        Response, same length as ``t``.
    segments : sequence of (float, float, float, float)
        ``(t_start (s), t_end (s), y_start_value, target)``, the last two in the
        unit of ``y``.
    settle_band : float, optional, -
        Settling band as a fraction of each step (default 0.02).

    Returns
    -------
    list of dict
        One :func:`step_metrics` dict per segment.
    """
    t, y = _check_ty(t, y)
    results = []
    for k, seg in enumerate(segments):
        try:
            t_start, t_end, y_start, target = (float(v) for v in seg)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"segment {k} must be (t_start, t_end, y_start_value, target)"
            ) from exc
        if not t_end > t_start:
            raise ValueError(f"segment {k}: t_end must be > t_start")
        m = (t >= t_start) & (t <= t_end)
        if np.count_nonzero(m) < 2:
            raise ValueError(f"segment {k}: fewer than 2 samples in [{t_start}, {t_end}]")
        results.append(
            step_metrics(t[m], y[m], target, y0=y_start, t0=t_start, settle_band=settle_band)
        )
    return results
