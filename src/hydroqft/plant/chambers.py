"""Cylinder chambers (2.14)-(2.15) and end stops.

    p_i' = beta / V_i(x) (q_i - A_i x' - C_ip (p_i - p_o)),   V_i(x) = V_i0 + A_i x
    p_o' = beta / V_o(x) (A_o x' - q_o + C_ip (p_i - p_o)),   V_o(x) = V_o0 - A_o x

C_ip is the internal (cross-piston) leakage coefficient, laminar; 0 (the default) is the
thesis's model, and the leakage term is then not evaluated at all.

Cavitation: a chamber at or below p_cav cannot be pulled lower (its pressure
derivative is cut to zero and the integrator projects it back to p_cav);
physically, vapour and released air fill the volume deficit. There is no upper
clamp: a chamber squeezed above supply pressure pushes flow back through the
open port (the orifice law is odd in dp), and with the valve closed it rises
with the load as the fluid compresses, as a real closed chamber does.
Volumes are floored at 1 % of their mid-stroke value so a piston pressed into
a (compliant) end stop cannot produce a zero volume.

End stops are spring-dampers (k_stop, d_stop) beyond x_min and x_max that only
push, never pull.
"""

from __future__ import annotations

from numba import njit

from hydroqft.plant.layout import (
    P_AI,
    P_AO,
    P_BETA,
    P_CIP,
    P_DSTOP,
    P_KSTOP,
    P_PCAV,
    P_VI0,
    P_VO0,
    P_XMAX,
    P_XMIN,
)


@njit(cache=True, error_model="numpy", inline="always")
def pressure_derivatives(x: float, v: float, p_i: float, p_o: float, q_i: float, q_o: float, p):
    """Chamber pressure derivatives (2.14)-(2.15) with leakage and cavitation floor.

    p_i' = beta/V_i (q_i - A_i v - q_l), p_o' = beta/V_o (A_o v - q_o + q_l), with the
    cross-piston leakage q_l = C_ip (p_i - p_o) (absent when C_ip = 0); a volume never
    goes below 1 % of its value at mid-stroke, and a pressure at or below p_cav
    does not fall further.

    Parameters
    ----------
    x : float, m
        Piston position from mid-stroke.
    v : float, m/s
        Piston velocity.
    p_i : float, Pa
        Blind-side chamber pressure.
    p_o : float, Pa
        Rod-side chamber pressure.
    q_i : float, m^3/s
        Flow into the blind chamber.
    q_o : float, m^3/s
        Flow out of the rod chamber.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).

    Returns
    -------
    dp_i : float, Pa/s
        Derivative of ``p_i``.
    dp_o : float, Pa/s
        Derivative of ``p_o``.
    """
    vi = p[P_VI0] + p[P_AI] * x
    vo = p[P_VO0] - p[P_AO] * x
    vi_floor = 0.01 * p[P_VI0]
    vo_floor = 0.01 * p[P_VO0]
    if vi < vi_floor:
        vi = vi_floor
    if vo < vo_floor:
        vo = vo_floor
    beta = p[P_BETA]
    if p[P_CIP] != 0.0:
        q_leak = p[P_CIP] * (p_i - p_o)
        dpi = beta / vi * (q_i - p[P_AI] * v - q_leak)
        dpo = beta / vo * (p[P_AO] * v - q_o + q_leak)
    else:
        dpi = beta / vi * (q_i - p[P_AI] * v)
        dpo = beta / vo * (p[P_AO] * v - q_o)
    pcav = p[P_PCAV]
    if p_i <= pcav and dpi < 0.0:
        dpi = 0.0
    if p_o <= pcav and dpo < 0.0:
        dpo = 0.0
    return dpi, dpo


@njit(cache=True, error_model="numpy", inline="always")
def end_stop_force(x: float, v: float, p) -> float:
    """Force of the end stops on the piston (+ pushes toward extension), N.

    A cushioned stop is a one-sided spring-damper (k_stop, d_stop) beyond
    x_min or x_max that only pushes.

    Parameters
    ----------
    x : float, m
        Piston position from mid-stroke.
    v : float, m/s
        Piston velocity.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).

    Returns
    -------
    float, N
        Zero between the stops.
    """
    if x < p[P_XMIN]:
        f = p[P_KSTOP] * (p[P_XMIN] - x) - p[P_DSTOP] * v
        return f if f > 0.0 else 0.0
    if x > p[P_XMAX]:
        f = -p[P_KSTOP] * (x - p[P_XMAX]) - p[P_DSTOP] * v
        return f if f < 0.0 else 0.0
    return 0.0
