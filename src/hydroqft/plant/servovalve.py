"""Two-stage servovalve: spool dynamics (2.9)/(2.11) and port flows (2.12)-(2.13).

Spool dynamics::

    first order (2.11):  tau x_sp' + x_sp = k_sp u
    third order (2.9):   x_sp'''/w^2 + 2 xi x_sp''/w + x_sp' + K_v x_sp = K_v k_sp u,
                         with K_v chosen so the real pole is -1/tau (see layout).

Port flows of the critically lapped four-way spool, extension x_sp >= 0::

    q_i = Q(A, p_s - p_i)   (supply -> blind chamber)
    q_o = Q(A, p_o - p_e)   (rod chamber -> tank)

retraction x_sp < 0::

    q_i = -Q(A, p_i - p_e)  (blind chamber -> tank)
    q_o = -Q(A, p_s - p_o)  (supply -> rod chamber)

with A = w * max(|x_sp| - x_ovl, 0): the dead-band is a spool overlap x_ovl =
k_sp * deadband, so no port opens while |x_sp| < x_ovl.

Null leakage (:func:`null_leakage_flows`): each control port also leaks through its two
lands, laminar, to supply and tank, with the flow-pressure coefficient K_p0 per port::

    q_i += K_p0 ((p_s + p_e)/2 - p_i),   q_o += K_p0 (p_o - (p_s + p_e)/2)

so K_p0 adds to the pressure gains K_p^i, K_p^o of (4.1).  It is independent of the
spool position (the leakage of a real valve is largest at null, where it matters; with the
port open the orifice flow dominates).  K_p0 = 0, the default, is the thesis's valve.
"""

from __future__ import annotations

from numba import njit

from hydroqft.plant.layout import (
    P_CD,
    P_DPTR,
    P_KP0,
    P_KSP,
    P_KV,
    P_PE,
    P_SQRT2RHO,
    P_TAU,
    P_VALVE_ORDER,
    P_W,
    P_WV,
    P_XIV,
    P_XOVL,
    XSP,
    XSP_D,
    XSP_DD,
)
from hydroqft.plant.orifice import orifice_flow


@njit(cache=True, error_model="numpy", inline="always")
def open_area(x_sp: float, w: float, x_ovl: float) -> float:
    """Port opening area (2.13) with spool overlap, m^2.

    Parameters
    ----------
    x_sp : float, m
        Spool position (either sign).
    w : float, m
        Orifice area gradient.
    x_ovl : float, m
        Spool overlap (the dead-band, k_sp * deadband).

    Returns
    -------
    float, m^2
        w * max(|x_sp| - x_ovl, 0).
    """
    a = abs(x_sp) - x_ovl
    return w * a if a > 0.0 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def port_flows(x_sp: float, p_i: float, p_o: float, p_s: float, p):
    """Flows through the four-way spool (2.12)-(2.13) for spool position ``x_sp``.

    Parameters
    ----------
    x_sp : float, m
        Spool position; ``>= 0`` connects supply to the blind chamber.
    p_i : float, Pa
        Blind-side (input) chamber pressure.
    p_o : float, Pa
        Rod-side (output) chamber pressure.
    p_s : float, Pa
        Supply pressure at the valve.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).

    Returns
    -------
    q_i : float, m^3/s
        Flow into the blind chamber.
    q_o : float, m^3/s
        Flow out of the rod chamber.
    q_supply : float, m^3/s
        Flow drawn from the supply line.
    """
    area = open_area(x_sp, p[P_W], p[P_XOVL])
    if area == 0.0:
        return 0.0, 0.0, 0.0
    k = p[P_CD] * area * p[P_SQRT2RHO]
    dp_tr = p[P_DPTR]
    pe = p[P_PE]
    if x_sp >= 0.0:
        q_i = orifice_flow(k, p_s - p_i, dp_tr)
        q_o = orifice_flow(k, p_o - pe, dp_tr)
        return q_i, q_o, q_i
    q_i = -orifice_flow(k, p_i - pe, dp_tr)
    q_o = -orifice_flow(k, p_s - p_o, dp_tr)
    return q_i, q_o, -q_o


@njit(cache=True, error_model="numpy", inline="always")
def null_leakage_flows(p_i: float, p_o: float, p_s: float, p):
    """Laminar land leakage of the servovalve, to add to :func:`port_flows`.

    Parameters
    ----------
    p_i : float, Pa
        Blind-side (input) chamber pressure.
    p_o : float, Pa
        Rod-side (output) chamber pressure.
    p_s : float, Pa
        Supply pressure at the valve.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).

    Returns
    -------
    q_i : float, m^3/s
        Leakage flow into the blind chamber, K_p0 ((p_s + p_e)/2 - p_i).
    q_o : float, m^3/s
        Leakage flow out of the rod chamber, K_p0 (p_o - (p_s + p_e)/2).
    q_supply : float, m^3/s
        Leakage drawn from the supply, K_p0/2 ((p_s - p_i) + (p_s - p_o)).
    """
    g = p[P_KP0]
    mid = 0.5 * (p_s + p[P_PE])
    return g * (mid - p_i), g * (p_o - mid), 0.5 * g * ((p_s - p_i) + (p_s - p_o))


@njit(cache=True, error_model="numpy", inline="always")
def spool_derivatives(y, u: float, p, dy) -> None:
    """Write the spool-state derivatives for the applied (saturated) input ``u`` in volts.

    First order (2.11) or third order (2.9), as ``p`` says.

    Parameters
    ----------
    y : ndarray, shape (N_STATES,)
        State vector (:mod:`hydroqft.plant.layout`); the spool entries are read.
    u : float, V
        Valve input, already saturated to +-u_max.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).
    dy : ndarray, shape (N_STATES,)
        Output: the entries ``XSP`` (m/s), ``XSP_D`` (m/s^2) and ``XSP_DD``
        (m/s^3) are written in place.
    """
    target = p[P_KSP] * u
    if p[P_VALVE_ORDER] == 3.0:
        wv = p[P_WV]
        kv = p[P_KV]
        dy[XSP] = y[XSP_D]
        dy[XSP_D] = y[XSP_DD]
        dy[XSP_DD] = wv * wv * (kv * (target - y[XSP]) - y[XSP_D]) - 2.0 * p[P_XIV] * wv * y[XSP_DD]
    else:
        dy[XSP] = (target - y[XSP]) / p[P_TAU]
        dy[XSP_D] = 0.0
        dy[XSP_DD] = 0.0
