"""Fixed-step integration of the plant between controller samples.

Classical fourth-order Runge-Kutta on :func:`hydroqft.plant.model.derivatives`.

Step size
---------
The number of RK4 steps in each controller period is computed at the start
of the period from the fastest linear modes at the current state
(:func:`local_substeps`), so it is deterministic (a function of the state)
and never a guess:

* accuracy, for modes always present: omega h <= ``accuracy`` (default
  :data:`ACCURACY_LIMIT`), with omega the largest of the hydraulic natural
  frequency at the current stroke position (with the environment spring in
  contact), the valve poles and, in the full contact model, the sensor mode;
* stability, for modes that appear only in some states: |lambda| h <=
  :data:`STABILITY_LIMIT` (RK4's real-axis limit is 2.78), with lambda the
  laminar-orifice pressure mode for the spool opening the period can reach
  (bounded as if the pressure drop were zero, plus the leakage conductances
  K_p0 + 2 C_ip) and the end-stop mode when
  the piston is at, or can reach, a stop within the period.

``tests/test_integrator.py`` validates this choice against scipy's Radau at
tight tolerance in free space, in contact, at stall and through stick-slip.

Hybrid events, handled between steps
------------------------------------
* stick-slip: the friction mode (stuck, or sliding one way) is held over each
  step; a sliding piston whose velocity reaches zero in a step is stopped
  (v = 0 exactly) at the located instant, and stays stuck when the applied
  force is within the breakaway level f_c + f_s; a stuck piston starts sliding
  at the located instant its applied force exceeds it.  Both instants are
  found by regula falsi on the step's own RK4 solution.
* cavitation: pressures are projected back to p_cav after each step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hydroqft.plant.layout import (
    CONTACT_FULL,
    CONTACT_LUMPED,
    N_STATES,
    P_AI,
    P_AO,
    P_BETA,
    P_CD,
    P_CIP,
    P_CONTACT,
    P_DPTR,
    P_DS,
    P_DSTOP,
    P_FC,
    P_FRICTION,
    P_FS,
    P_KE,
    P_KP0,
    P_KS,
    P_KSP,
    P_KSTOP,
    P_MA,
    P_ME,
    P_PCAV,
    P_SQRT2RHO,
    P_TAU,
    P_VALVE_ORDER,
    P_VI0,
    P_VO0,
    P_W,
    P_WV,
    P_XMAX,
    P_XMIN,
    PI,
    PO,
    PS,
    XSP,
    V,
    X,
)
from hydroqft.plant.model import derivatives

#: accuracy target omega*h for the modes that are always present (validated against
#: Radau in tests/test_integrator.py: at 1.0 the force error is below 0.01 N, far under
#: the 11 N ADC resolution)
ACCURACY_LIMIT = 1.0
#: stability target |lambda|*h for modes present only in some states
STABILITY_LIMIT = 2.0


@njit(cache=True, error_model="numpy", inline="always")
def local_substeps(y, u, p, period, accuracy, stability):
    """RK4 steps needed for the next controller period from state y with input u.

    The step h is the smaller of ``accuracy / omega`` (omega: the fastest
    always-present mode, hydraulic stiffness, valve, sensor) and
    ``stability / lambda`` (lambda: the laminar-orifice pressure mode and the
    end-stop mode, where they can appear within the period).

    Parameters
    ----------
    y : ndarray, shape (N_STATES,)
        Current state, SI.
    u : float, V
        Valve input held over the period.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).
    period : float, s
        Controller period.
    accuracy : float, -
        Target omega*h (:data:`ACCURACY_LIMIT`).
    stability : float, -
        Target lambda*h (:data:`STABILITY_LIMIT`).

    Returns
    -------
    int
        Number of equal RK4 steps for the period, at least 1.
    """
    x = y[X]
    vi = p[P_VI0] + p[P_AI] * x
    vo = p[P_VO0] - p[P_AO] * x
    vi = max(vi, 0.01 * p[P_VI0])
    vo = max(vo, 0.01 * p[P_VO0])
    mass = p[P_MA]
    beta = p[P_BETA]
    k_h = beta * (p[P_AI] * p[P_AI] / vi + p[P_AO] * p[P_AO] / vo)
    if p[P_CONTACT] == CONTACT_LUMPED:
        k_h += p[P_KE]
    omega = math.sqrt(k_h / mass)
    omega = max(omega, 1.0 / p[P_TAU])
    if p[P_VALVE_ORDER] == 3.0:
        omega = max(omega, p[P_WV])
    if p[P_CONTACT] == CONTACT_FULL:
        omega = max(omega, math.sqrt((p[P_KS] + p[P_KE]) / p[P_ME]), p[P_DS] / p[P_ME])
    # laminar orifice mode: spool opening reachable within the period (first-order bound)
    x_reach = 1.25 * max(abs(y[XSP]), p[P_KSP] * abs(u))  # 25 % for third-order overshoot
    g = p[P_CD] * p[P_W] * x_reach * p[P_SQRT2RHO] / math.sqrt(p[P_DPTR])
    if p[P_KP0] != 0.0 or p[P_CIP] != 0.0:
        g += p[P_KP0] + 2.0 * p[P_CIP]   # laminar leakage conductances
    lam = beta / min(vi, vo) * g
    # end stops reachable within the period
    reach = abs(y[V]) * period
    if x - reach < p[P_XMIN] or x + reach > p[P_XMAX]:
        lam = max(lam, math.sqrt((p[P_KSTOP] + k_h) / mass), p[P_DSTOP] / mass)
    h = min(accuracy / omega, stability / lam) if lam > 0.0 else accuracy / omega
    return max(1, int(math.ceil(period / h - 1e-9)))


@njit(cache=True, error_model="numpy", inline="always")
def _at_rest(y):
    """True, as a run-time bool: numba compiles a function once per *literal* bool
    argument, and :func:`derivatives` called with ``True``, ``False`` and a bool variable
    was compiled three times (the rig's cold compile took about twice as long); every
    call here passes a bool variable (this, its negation or ``stuck``), so it is
    compiled once."""
    return y.shape[0] > 0


@njit(cache=True, error_model="numpy", inline="always")
def applied_force(t, y, u, p, sup_t, sup_v, ext_t, ext_v, scratch):
    """Applied force on the piston at rest (v = 0), N.

    Parameters
    ----------
    t : float, s
        Time.
    y : ndarray, shape (N_STATES,)
        State, SI.
    u : float, V
        Valve input.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters.
    sup_t, sup_v, ext_t, ext_v : ndarray, s, Pa, s and N
        Supply-pressure and external-force tables.
    scratch : ndarray, shape (N_STATES,)
        Work array (overwritten with the derivative).

    Returns
    -------
    float, N
        Pressure, gravity, contact, external and end-stop forces: what stiction
        must balance.
    """
    return derivatives(t, y, u, _at_rest(y), p, sup_t, sup_v, ext_t, ext_v, scratch, 0.0)


@njit(cache=True, error_model="numpy")
def _rk4(t, y, h, u, stuck, p, sup_t, sup_v, ext_t, ext_v, k1, k2, k3, k4, ytmp, sdir):
    """One RK4 step in place on y; k1 must hold the derivative at (t, y) in the same
    friction mode (``stuck``, or sliding in direction ``sdir``; 0 without friction)."""
    n = y.shape[0]
    for i in range(n):
        ytmp[i] = y[i] + 0.5 * h * k1[i]
    derivatives(t + 0.5 * h, ytmp, u, stuck, p, sup_t, sup_v, ext_t, ext_v, k2, sdir)
    for i in range(n):
        ytmp[i] = y[i] + 0.5 * h * k2[i]
    derivatives(t + 0.5 * h, ytmp, u, stuck, p, sup_t, sup_v, ext_t, ext_v, k3, sdir)
    for i in range(n):
        ytmp[i] = y[i] + h * k3[i]
    derivatives(t + h, ytmp, u, stuck, p, sup_t, sup_v, ext_t, ext_v, k4, sdir)
    for i in range(n):
        y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    pcav = p[P_PCAV]
    if y[PI] < pcav:
        y[PI] = pcav
    if y[PO] < pcav:
        y[PO] = pcav
    if y[PS] < pcav:
        y[PS] = pcav


#: regula-falsi (Illinois) iterations that locate a stick-slip event inside a step
EVENT_ITERATIONS = 6


@njit(cache=True, error_model="numpy")
def _slide_start(t, y, u, p, sup_t, sup_v, ext_t, ext_v, k1, scratch):
    """The sliding direction at (t, y) and k1 in that mode (the piston is not stuck):
    the velocity's sign, or at v = 0 the applied force's (a breakaway)."""
    at_rest = _at_rest(y)
    if y[V] > 0.0:
        sdir = 1.0
    elif y[V] < 0.0:
        sdir = -1.0
    else:
        f0 = derivatives(t, y, u, at_rest, p, sup_t, sup_v, ext_t, ext_v, scratch, 0.0)
        sdir = 1.0 if f0 >= 0.0 else -1.0
    derivatives(t, y, u, not at_rest, p, sup_t, sup_v, ext_t, ext_v, k1, sdir)
    return sdir


@njit(cache=True, error_model="numpy")
def _locate_event(t, y, h, u, stuck, sdir, p, sup_t, sup_v, ext_t, ext_v, k1, k2, k3, k4,
                  ytmp, ysave, g_start, g_end, tol, breakaway):
    """Fraction theta of the step from ``ysave`` (k1 at its start, in the step's mode) at
    which a stick-slip event happens; y is left there.

    The event function of the sub-step of length theta h is ``sdir * v`` for a piston
    sliding in direction ``sdir`` (a stop: v = 0 is set exactly) and ``breakaway -
    |applied force|`` for a stuck one (a breakaway); both fall from ``g_start`` > 0 to
    ``g_end`` <= 0 over the step and are smooth in theta (the mode is held), so regula
    falsi with the Illinois modification converges on the zero, to ``|g| <= tol`` or
    :data:`EVENT_ITERATIONS` iterations.
    """
    n = y.shape[0]
    lo, g_lo = 0.0, g_start
    hi, g_hi = 1.0, g_end
    theta = lo + (hi - lo) * g_lo / (g_lo - g_hi)
    side = 0
    for _ in range(EVENT_ITERATIONS):
        for i in range(n):
            y[i] = ysave[i]
        _rk4(t, y, theta * h, u, stuck, p, sup_t, sup_v, ext_t, ext_v, k1, k2, k3, k4,
             ytmp, sdir)
        if stuck:
            g_mid = breakaway - abs(derivatives(t + theta * h, y, u, stuck, p, sup_t, sup_v,
                                                ext_t, ext_v, k4, 0.0))
        else:
            g_mid = sdir * y[V]
        if abs(g_mid) <= tol:
            break
        if g_mid > 0.0:
            lo, g_lo = theta, g_mid
            if side == 1:
                g_hi *= 0.5
            side = 1
        else:
            hi, g_hi = theta, g_mid
            if side == -1:
                g_lo *= 0.5
            side = -1
        theta = lo + (hi - lo) * g_lo / (g_lo - g_hi)
    else:
        for i in range(n):
            y[i] = ysave[i]
        _rk4(t, y, theta * h, u, stuck, p, sup_t, sup_v, ext_t, ext_v, k1, k2, k3, k4,
             ytmp, sdir)
    if not stuck:
        y[V] = 0.0
    return theta


@njit(cache=True, error_model="numpy")
def advance(t, y, h, n_steps, u, stuck, p, sup_t, sup_v, ext_t, ext_v, k1, k2, k3, k4, ytmp,
            ysave):
    """Integrate ``n_steps`` RK4 steps of size h from t with constant input u.

    The input is held (zero-order hold); stick-slip and cavitation are handled.  The
    friction mode (stuck, or sliding in one direction with the Tustin law continued
    smoothly through v = 0) is held over each step, so RK4 integrates a smooth vector
    field; a stop (v reaching 0) and a breakaway (|applied force| reaching f_c + f_s)
    are located inside the step by regula falsi on the step's own RK4 solution
    (:data:`EVENT_ITERATIONS` iterations at most) and the step is split there, so the
    events do not cost the method its order.

    Parameters
    ----------
    t : float, s
        Start time.
    y : ndarray, shape (N_STATES,)
        State, SI; advanced in place.
    h : float, s
        Step size.
    n_steps : int
        Number of steps.
    u : float, V
        Valve input, already saturated.
    stuck : bool
        Whether the piston is held by stiction at the start.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters.
    sup_t, sup_v, ext_t, ext_v : ndarray, s, Pa, s and N
        Supply-pressure and external-force tables.
    k1, k2, k3, k4, ytmp, ysave : ndarray, shape (N_STATES,)
        Work arrays (:func:`scratch_arrays`).

    Returns
    -------
    bool
        Whether the piston is stuck at the end.
    """
    friction = p[P_FRICTION] != 0.0
    breakaway = p[P_FC] + p[P_FS]
    n = y.shape[0]
    at_rest = _at_rest(y)             # True and False as bool variables (see _at_rest)
    sliding = not at_rest
    f_prev = 0.0
    for j in range(n_steps):
        tj = t + j * h
        sdir = 0.0
        if stuck:
            f_app = derivatives(tj, y, u, at_rest, p, sup_t, sup_v, ext_t, ext_v, k1, 0.0)
            stuck = abs(f_app) <= breakaway
            if not stuck:
                if j > 0 and abs(f_prev) <= breakaway:
                    # breakaway inside the previous (stuck) step: redo it split there
                    t_prev = tj - h
                    for i in range(n):
                        y[i] = ysave[i]
                    derivatives(t_prev, y, u, at_rest, p, sup_t, sup_v, ext_t, ext_v, k1,
                                0.0)
                    theta = _locate_event(t_prev, y, h, u, at_rest, 0.0, p, sup_t, sup_v,
                                          ext_t, ext_v, k1, k2, k3, k4, ytmp, ysave,
                                          breakaway - abs(f_prev), breakaway - abs(f_app),
                                          1e-12 * breakaway, breakaway)
                    t_b = t_prev + theta * h
                    sd = _slide_start(t_b, y, u, p, sup_t, sup_v, ext_t, ext_v, k1, k2)
                    _rk4(t_b, y, (1.0 - theta) * h, u, sliding, p, sup_t, sup_v, ext_t,
                         ext_v, k1, k2, k3, k4, ytmp, sd)
                sdir = _slide_start(tj, y, u, p, sup_t, sup_v, ext_t, ext_v, k1, k2)
        elif friction:
            sdir = _slide_start(tj, y, u, p, sup_t, sup_v, ext_t, ext_v, k1, k2)
            f_app = 0.0
        else:
            f_app = derivatives(tj, y, u, sliding, p, sup_t, sup_v, ext_t, ext_v, k1, 0.0)
        for i in range(n):
            ysave[i] = y[i]
        f_prev = f_app
        v_old = y[V]
        _rk4(tj, y, h, u, stuck, p, sup_t, sup_v, ext_t, ext_v, k1, k2, k3, k4, ytmp, sdir)
        if friction and not stuck and sdir * v_old > 0.0 and sdir * y[V] <= 0.0:
            # the piston stopped inside the step: integrate to the stop, then decide
            theta = _locate_event(tj, y, h, u, sliding, sdir, p, sup_t, sup_v, ext_t, ext_v,
                                  k1, k2, k3, k4, ytmp, ysave, sdir * v_old, sdir * y[V],
                                  1e-12 * (sdir * v_old), breakaway)
            t_stop = tj + theta * h
            f_stop = applied_force(t_stop, y, u, p, sup_t, sup_v, ext_t, ext_v, k2)
            stuck = abs(f_stop) <= breakaway
            if stuck:
                derivatives(t_stop, y, u, at_rest, p, sup_t, sup_v, ext_t, ext_v, k1, 0.0)
                sd = 0.0
            else:
                sd = _slide_start(t_stop, y, u, p, sup_t, sup_v, ext_t, ext_v, k1, k2)
            _rk4(t_stop, y, (1.0 - theta) * h, u, stuck, p, sup_t, sup_v, ext_t, ext_v,
                 k1, k2, k3, k4, ytmp, sd)
            f_prev = breakaway + 1.0    # no breakaway location across a split step
    return stuck


def scratch_arrays() -> tuple[np.ndarray, ...]:
    """Work arrays for :func:`advance` (k1..k4, ytmp, ysave).

    Returns
    -------
    tuple of ndarray
        Six zero arrays of shape (N_STATES,).
    """
    return tuple(np.zeros(N_STATES) for _ in range(6))
