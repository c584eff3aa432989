"""Gain and phase margins of a loop from its frequency response (the lpshape readout).

:func:`loop_margins` finds every gain crossover (``|L| = 1``) and phase crossover
(``L`` real and negative) of a loop response on a dense grid, refines each by Brent's
method on the response itself, and picks the margins as ``control.margin`` does: the
gain margin closest to 0 dB and the phase margin smallest in magnitude.  It works on
any response, so the exact delay ``e^{-jwT}`` and a sampled loop ``L(e^{jwT_s})`` (up to
the Nyquist frequency) are handled alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

__all__ = ["GRID_POINTS", "loop_margins"]

#: points of the search grid (log-spaced)
GRID_POINTS = 4000


def _crossings(f: Callable[[float], float], w: np.ndarray, v: np.ndarray) -> list[float]:
    idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
    return [float(brentq(f, w[i], w[i + 1], xtol=1e-12 * w[i], rtol=1e-13)) for i in idx]


def loop_margins(resp: Callable[[np.ndarray], np.ndarray], w_lo: float, w_hi: float,
                 points: int = GRID_POINTS) -> dict:
    """Gain margin, phase margin and their crossover frequencies of a loop.

    Parameters
    ----------
    resp : callable
        ``resp(omega)``: the loop's complex response at frequencies ``omega`` (rad/s).
    w_lo, w_hi : float, rad/s
        The band searched (a sampled loop: up to just below its Nyquist frequency).
    points : int
        Grid points (log-spaced) the crossings are bracketed on.

    Returns
    -------
    dict
        ``gain_margin_db`` (dB, ``None``: no phase crossover), ``phase_crossover``
        (rad/s, its frequency), ``phase_margin_deg`` (deg, ``None``: no gain
        crossover), ``gain_crossover`` (rad/s), and every crossing:
        ``gain_crossovers`` (rad/s), ``phase_crossovers`` (rad/s) with
        ``gain_margins_db`` and ``phase_margins_deg``.
    """
    w = np.geomspace(w_lo, w_hi, points)
    L = resp(w)

    def one(x: float) -> complex:
        return complex(resp(np.array([x]))[0])

    def mag(x: float) -> float:
        return abs(one(x)) - 1.0

    def arg(x: float) -> float:              # 0 where L is on the negative real axis
        return float(np.angle(-one(x)))

    wc = _crossings(mag, w, np.abs(L) - 1.0)
    a = np.angle(-L)
    # a phase crossing is where angle(-L) changes sign with L on the negative side
    # (not the jump of angle(-L) from +pi to -pi on the positive real axis)
    idx = np.nonzero((np.sign(a[:-1]) * np.sign(a[1:]) < 0)
                     & (np.abs(a[:-1] - a[1:]) < math.pi))[0]
    w180 = [float(brentq(arg, w[i], w[i + 1], xtol=1e-12 * w[i], rtol=1e-13)) for i in idx]
    w180 = [x for x in w180 if one(x).real <= 0]
    with np.errstate(divide="ignore"):
        gms = [float(-20.0 * np.log10(abs(one(x)))) for x in w180]
    pms = [float(np.remainder(np.angle(one(x), deg=True), 360.0) - 180.0) for x in wc]
    out = {"gain_margin_db": None, "phase_crossover": None, "phase_margin_deg": None,
           "gain_crossover": None, "gain_crossovers": wc, "phase_crossovers": w180,
           "gain_margins_db": gms, "phase_margins_deg": pms}
    if gms:
        i = int(np.argmin(np.abs(gms)))
        out["gain_margin_db"], out["phase_crossover"] = gms[i], w180[i]
    if pms:
        i = int(np.argmin(np.abs(pms)))
        out["phase_margin_deg"], out["gain_crossover"] = pms[i], wc[i]
    return out
