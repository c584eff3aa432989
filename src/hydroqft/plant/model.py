"""The assembled nonlinear actuator model of Ch. 2.

    m_a x'' = p_i A_i - p_o A_o + m_a g - f - f_ext + f_stop - d x' - f_dry(x')   (2.1), (2.5)

with the servovalve (and its null leakage), chambers (and the cross-piston leakage), supply
and contact of the sibling modules.
:func:`derivatives` is the single right-hand side used by every integrator
(the compiled fixed-step one and the scipy reference), so they integrate
exactly the same equations.
"""

from __future__ import annotations

from numba import njit

from hydroqft.plant.chambers import end_stop_force, pressure_derivatives
from hydroqft.plant.contact import contact_force
from hydroqft.plant.friction import dry_friction, sliding_friction
from hydroqft.plant.layout import (
    P_AI,
    P_AO,
    P_CL,
    P_D,
    P_FC,
    P_FRICTION,
    P_FS,
    P_G,
    P_KP0,
    P_MA,
    P_PS,
    P_SUPPLY,
    PI,
    PO,
    PS,
    SUPPLY_PROFILE,
    SUPPLY_PUMP,
    VE,
    XE,
    XSP,
    V,
    X,
)
from hydroqft.plant.servovalve import null_leakage_flows, port_flows, spool_derivatives
from hydroqft.plant.supply import interp_table, pump_line_derivative


@njit(cache=True, error_model="numpy", inline="always")
def supply_pressure(t: float, y, p, sup_t, sup_v) -> float:
    """Supply pressure at time t for the configured supply model, Pa.

    Parameters
    ----------
    t : float, s
        Time.
    y : ndarray, shape (N_STATES,)
        State vector; its ``PS`` entry is the line pressure of the pump model.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).
    sup_t : ndarray, s
        Times of the supply-pressure profile (profile model).
    sup_v : ndarray, Pa
        Values of the supply-pressure profile.

    Returns
    -------
    float, Pa
        p_s constant, from the profile, or the pump line state.
    """
    mode = p[P_SUPPLY]
    if mode == SUPPLY_PUMP:
        return y[PS]
    if mode == SUPPLY_PROFILE:
        return interp_table(t, sup_t, sup_v)
    return p[P_PS]


@njit(cache=True, error_model="numpy")
def derivatives(t: float, y, u: float, stuck: bool, p, sup_t, sup_v, ext_t, ext_v, dy,
                slide_dir: float = 0.0) -> float:
    """Write dy/dt into ``dy`` and return the applied force on the piston.

    Parameters
    ----------
    t : float, s
        Time.
    y : ndarray, shape (N_STATES,)
        State vector (:mod:`hydroqft.plant.layout`), SI units.
    u : float, V
        Valve input, already saturated to +-u_max.
    stuck : bool
        Piston held by stiction: x and v do not change.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).
    sup_t, sup_v : ndarray, s and Pa
        Supply-pressure table (time, value).
    ext_t, ext_v : ndarray, s and N
        External-force table (time, value).
    dy : ndarray, shape (N_STATES,)
        Output: the state derivative, written in place (units of the state per s).
    slide_dir : float, optional, -
        0 (default): dry friction from the velocity and the applied force; +1 or
        -1: the piston is sliding in that direction (the integrators' event
        handling), so friction takes its sliding value against it, continued
        smoothly through v = 0 (:func:`~hydroqft.plant.friction.sliding_friction`).

    Returns
    -------
    float, N
        Applied force on the piston excluding dry friction and viscous damping
        (what stiction must balance).
    """
    x = y[X]
    v = 0.0 if stuck else y[V]
    p_i = y[PI]
    p_o = y[PO]
    p_s = supply_pressure(t, y, p, sup_t, sup_v)

    spool_derivatives(y, u, p, dy)
    q_i, q_o, q_sup = port_flows(y[XSP], p_i, p_o, p_s, p)
    if p[P_KP0] != 0.0:
        l_i, l_o, l_sup = null_leakage_flows(p_i, p_o, p_s, p)
        q_i += l_i
        q_o += l_o
        q_sup += l_sup
    dpi, dpo = pressure_derivatives(x, v, p_i, p_o, q_i, q_o, p)
    dy[PI] = dpi
    dy[PO] = dpo

    f_contact, a_env = contact_force(y, p)
    dy[XE] = y[VE]
    dy[VE] = a_env
    f_ext = interp_table(t, ext_t, ext_v)
    mass = p[P_MA]
    f_applied = (p_i * p[P_AI] - p_o * p[P_AO] + mass * p[P_G] - f_contact - f_ext
                 + end_stop_force(x, v, p))
    if stuck:
        dy[X] = 0.0
        dy[V] = 0.0
    else:
        f_dry = 0.0
        if p[P_FRICTION] != 0.0:
            if slide_dir == 0.0:
                f_dry = dry_friction(v, f_applied, p[P_FC], p[P_FS], p[P_CL])
            else:
                f_dry = sliding_friction(slide_dir, v, p[P_FC], p[P_FS], p[P_CL])
        dy[X] = v
        dy[V] = (f_applied - p[P_D] * v - f_dry) / mass
    dy[PS] = pump_line_derivative(y[PS], q_sup, p) if p[P_SUPPLY] == SUPPLY_PUMP else 0.0
    return f_applied
