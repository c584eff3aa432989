"""Tustin friction (2.5) with a true stick state.

While sliding, the dry part is [f_c + f_s exp(-C_l |v|)] sign(v); the viscous
part d v is applied separately in the body equation.  At v = 0 the friction
force balances the applied force up to the breakaway level f_c + f_s (the
thesis's sign(0) = alpha in (-1, 1)); the integrator then holds the piston in
a stick state (v = 0 exactly, x frozen) until the applied force exceeds the
breakaway level, so the piston cannot creep under stiction.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def dry_friction(v: float, f_applied: float, fc: float, fs: float, cl: float) -> float:
    """Dry friction force opposing motion (positive opposes extension), N.

    Tustin model (2.5) while sliding, f_c + f_s exp(-C_l |v|) against the motion;
    at v = 0 it balances the applied force up to the breakaway force f_c + f_s.

    Parameters
    ----------
    v : float, m/s
        Piston velocity.
    f_applied : float, N
        Force on the piston other than friction and damping (used at v = 0).
    fc : float, N
        Coulomb friction f_c.
    fs : float, N
        Stiction f_s.
    cl : float, s/m
        Lubrication coefficient C_l.

    Returns
    -------
    float, N
        The friction force, subtracted from the applied force in (2.1).
    """
    if v > 0.0:
        return fc + fs * math.exp(-cl * v)
    if v < 0.0:
        return -(fc + fs * math.exp(cl * v))
    limit = fc + fs
    if f_applied > limit:
        return limit
    if f_applied < -limit:
        return -limit
    return f_applied


@njit(cache=True, error_model="numpy", inline="always")
def sliding_friction(direction: float, v: float, fc: float, fs: float, cl: float) -> float:
    """Tustin friction of a piston sliding in a known direction, N.

    ``direction * (f_c + f_s exp(-C_l max(direction v, 0)))``: equal to
    :func:`dry_friction` wherever ``direction * v >= 0`` and continued at the breakaway
    level past v = 0, so that an integrator that holds the friction mode over a step (and
    locates the stop as an event) sees a continuous, bounded vector field where a trial
    step overshoots the stop (an analytic continuation would grow without bound there).

    Parameters
    ----------
    direction : float, -
        +1 (extending) or -1 (retracting).
    v : float, m/s
        Piston velocity.
    fc : float, N
        Coulomb friction f_c.
    fs : float, N
        Stiction f_s.
    cl : float, s/m
        Lubrication coefficient C_l.

    Returns
    -------
    float, N
        The friction force, subtracted from the applied force in (2.1).
    """
    return direction * (fc + fs * math.exp(-cl * max(direction * v, 0.0)))
