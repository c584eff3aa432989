"""Force sensor and environment (2.2)-(2.3), unilateral contact.

Lumped (Ch. 4): the sensor and rod are rigid and the environment is a
massless spring-damper at x*:  f = max(0, k_e (x - x*) + d_e v)  for x > x*.

Full (Volpe and Khosla): the sensor (k_s, d_s) sits between the piston and the
environment mass m_e, which is held by k_e, d_e at rest position x*::

    f = max(0, k_s (x - x_e) + d_s (v - v_e))   for x > x_e  (sensor touching)
    m_e x_e'' = f - d_e v_e - k_e (x_e - x*)

Contact and release repeat freely; the force never pulls (max(0, .)).
"""

from __future__ import annotations

from numba import njit

from hydroqft.plant.layout import (
    CONTACT_FULL,
    CONTACT_LUMPED,
    P_CONTACT,
    P_DE,
    P_DS,
    P_KE,
    P_KS,
    P_ME,
    P_XSTAR,
    VE,
    XE,
    V,
    X,
)


@njit(cache=True, error_model="numpy", inline="always")
def contact_force(y, p):
    """Contact force on the piston and environment-mass acceleration.

    Parameters
    ----------
    y : ndarray, shape (N_STATES,)
        State vector (:mod:`hydroqft.plant.layout`).
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`); its
        contact option selects none, lumped or full.

    Returns
    -------
    f : float, N
        Contact force on the piston, positive in compression, never negative.
    a_e : float, m/s^2
        Acceleration of the environment mass (full model; 0 otherwise).
    """
    mode = p[P_CONTACT]
    if mode == CONTACT_LUMPED:
        pen = y[X] - p[P_XSTAR]
        if pen > 0.0:
            f = p[P_KE] * pen + p[P_DE] * y[V]
            return (f if f > 0.0 else 0.0), 0.0
        return 0.0, 0.0
    if mode == CONTACT_FULL:
        pen = y[X] - y[XE]
        f = 0.0
        if pen > 0.0:
            f = p[P_KS] * pen + p[P_DS] * (y[V] - y[VE])
            if f < 0.0:
                f = 0.0
        a_e = (f - p[P_DE] * y[VE] - p[P_KE] * (y[XE] - p[P_XSTAR])) / p[P_ME]
        return f, a_e
    return 0.0, 0.0
