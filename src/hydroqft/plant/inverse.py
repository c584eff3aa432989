"""Model inversion: valve input for a desired output (Niksefat 2002, (4.39)-(4.45), (5.3)-(5.8)).

Given x(t) (position) or f(t) (pure-stiffness contact, x = x* + f/k_e), the force balance of
our model (friction off, rigid lumped contact, :mod:`hydroqft.plant.model`)

    p_i A_i - p_o A_o = m_a x'' + d x' + f - m_a g = psi(t)                   (4.40), (5.3)

gives p_o = (p_i A_i - psi)/A_o (4.41). With the chamber laws (2.14),
q_i = V_i p_i'/beta + A_i x' and q_o = A_o x' - V_o p_o'/beta, and the port laws of OUR
regularized orifice, q_i = K Q_i, q_o = K Q_o with Q(dp) = dp/(dp^2 + dp_tr^2)^(1/4) and
(Q_i, Q_o) = (Q(p_s - p_i), Q(p_o - p_e)) for extension, (Q(p_i - p_e), Q(p_s - p_o)) for
retraction (K = c_d w (|x_sp| - x_ovl) sqrt(2/rho), signed as x_sp), eliminating p_o' gives

    K = R / C,   R = A_o x' + V_o psi'/(beta A_o) + V_o A_i^2 x'/(A_o V_i),
                 C = Q_o + V_o A_i Q_i/(A_o V_i)
    p_i' = beta/V_i (K Q_i - A_i x')                                          (4.43)

which is (4.43) with sqrt replaced by Q. R does not depend on the branch and C > 0, so the
branch is the sign of R (the required flow). p_i is integrated with solve_ivp (rtol 1e-10)
from the forward model's initial state (p_o = (p_s + p_e)/2, p_i from the force balance).
The spool position (4.44) adds the overlap: x_sp = sign(K) (|K|/(c_d w sqrt(2/rho)) + x_ovl),
and u = (tau x_sp' + x_sp)/k_sp (4.45). Each sign change of K (and the start, where K = 0)
makes x_sp jump by x_ovl across the overlap; the ideal input then contains an impulse of
area tau dx_sp/k_sp, returned separately (``impulse_times``, ``impulse_areas``) and spread
over one sample by :func:`voltage_profile`.

Assumptions: first-order valve (2.11), constant supply, no friction, no end stops, pure
stiffness environment (the environment damping d_e is not included), chamber pressures within
(p_e, p_s) (no cavitation).

Disturbance sets (4.49)-(4.52), (5.12)-(5.14): with the valve closed (u = 0 lies inside the
dead-band) the chambers are closed volumes, p_i' = -beta A_i x'/V_i and p_o' = beta A_o x'/V_o,
which integrate exactly to p_i = p_i0 - beta ln(V_i/V_i(x0)), p_o = p_o0 - beta ln(V_o/V_o(x0)).
The disturbance force (our ``external_force``, + opposing extension) is then

    f_bar = -[beta A_i ln(V_i/V_i(x0)) - beta A_o ln(V_o/V_o(x0)) + m x'' + d x' + k_e (x - x0)]

i.e. -[int beta A_i^2/V_i x' dt + int beta A_o^2/V_o x' dt + ...]. The thesis prints a minus
between the two integrals in (4.52)/(5.14); both chambers stiffen the piston, so the signs
above (consistent with (4.51)/(5.13)) are used. The logarithms are the exact integrals of
the model's constant-bulk-modulus chamber law (2.14), :mod:`hydroqft.plant.chambers`.

Initial state. The disturbance outputs (4.47)-(4.48), (5.10)-(5.11) have relative degree 2,
so x'' jumps at t = 0+ and so does f_bar: f_bar(0+) = -m x''(0+) (-38.6 kN for k = 27 at
the nominal force set). The actuator is at rest *before* the disturbance acts, i.e. in the
static equilibrium with f_ext = 0: p_o0 = (p_s + p_e)/2, p_i0 = (p_o0 A_o - m g + f_c0)/A_i.
The simulator's default initial state balances f_ext(0) = f_bar(0+) statically instead,
which shifts p_i0 by m x''(0+)/A_i; a forward check started there misses the desired
output (7.3 N on a 17 N force peak at the nominal set, the blind chamber cavitates). Pass
the ``initial_pressures`` returned with ``details=True`` to :class:`~hydroqft.sim.
closed_loop.RigSetup`; the forward model then reproduces the output to ~1e-4 of its peak.

Validity. Our chambers are small (V_i0 = 154 mL, V_o0 = 103 mL, hydraulic stiffness
beta (A_i^2/V_i + A_o^2/V_o) = 1.2e7 N/m at the nominal set, about 100x the thesis's, whose
(5.15) implies ~1e5 N/m), so the closed-chamber pressure swing beta A_i dx/V_i is large:
disturbance outputs above roughly 20 N (force, nominal set) or 2 mm need chamber pressures
below the cavitation limit p_cav or far above supply. (4.52)/(5.14) ignore that, as the
thesis does; ``details=True`` reports the pressures and a ``valid`` flag (both chambers above
p_cav) so the forward check can be restricted to the outputs the model can reproduce.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from hydroqft.params.actuator import ActuatorParameters
from hydroqft.signals import Profile


def _q(dp, dp_tr):
    """Regularized orifice characteristic Q(dp) (per unit c_d A sqrt(2/rho))."""
    return dp / np.sqrt(np.sqrt(dp * dp + dp_tr * dp_tr))


# RK4 step bound: on the tests' cases (Table 4.2 / 5.1 corners, 0.1 ms and 1 ms grids) the
# fixed-step solution matches LSODA (rtol 1e-10) to < 2e-7 relative in p_i.
_RK4_MAX_STEP = 1e-4


@njit(cache=True)
def _dpi_scalar(p_i, xx, v, ps_, dps_, c):
    ai, ao, beta, ps, pe, dp_tr, vi0, vo0 = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    vi = vi0 + ai * xx
    vo = vo0 - ao * xx
    p_o = (p_i * ai - ps_) / ao
    r = ao * v + vo * dps_ / (beta * ao) + vo * ai * ai * v / (ao * vi)
    tr2 = dp_tr * dp_tr
    if r >= 0.0:
        a = ps - p_i
        b = p_o - pe
    else:
        a = p_i - pe
        b = ps - p_o
    qi = a / math.sqrt(math.sqrt(a * a + tr2))
    qo = b / math.sqrt(math.sqrt(b * b + tr2))
    k = r / (qo + vo * ai * qi / (ao * vi))
    return beta / vi * (k * qi - ai * v)


@njit(cache=True)
def _rk4(t, p0, sig, c):
    """Classical RK4 on the grid ``t`` with m equal substeps per interval.

    ``sig`` has shape (4, 2 m (N-1) + 1): x, x', psi, psi' sampled at every substep node
    and half-substep point (spline values), so no interpolation happens here.
    """
    n = t.size
    m = (sig.shape[1] - 1) // (2 * (n - 1))
    out = np.empty(n)
    p = p0
    out[0] = p
    j = 0
    for i in range(n - 1):
        h = (t[i + 1] - t[i]) / m
        for _ in range(m):
            k1 = _dpi_scalar(p, sig[0, j], sig[1, j], sig[2, j], sig[3, j], c)
            k2 = _dpi_scalar(p + 0.5 * h * k1, sig[0, j + 1], sig[1, j + 1], sig[2, j + 1],
                             sig[3, j + 1], c)
            k3 = _dpi_scalar(p + 0.5 * h * k2, sig[0, j + 1], sig[1, j + 1], sig[2, j + 1],
                             sig[3, j + 1], c)
            k4 = _dpi_scalar(p + h * k3, sig[0, j + 2], sig[1, j + 2], sig[2, j + 2],
                             sig[3, j + 2], c)
            p = p + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            j += 2
        out[i + 1] = p
    return out


def _deriv(t, y, given):
    return np.gradient(y, t, edge_order=2) if given is None else np.asarray(given, float)


def _invert(pr: ActuatorParameters, t, x, dx, ddx, dddx, f, df, rtol: float,
            method: str = "rk4", substeps: int | None = None) -> dict:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 4 or np.any(np.diff(t) <= 0):
        raise ValueError("t must be an increasing 1-D grid with at least 4 points")
    ai, ao, m, d, beta = (pr.area_blind, pr.area_rod, pr.mass, pr.viscous_damping,
                          pr.bulk_modulus)
    ps, pe, dp_tr = pr.supply_pressure, pr.return_pressure, pr.transition_pressure
    psi = m * ddx + d * dx + f - m * pr.gravity
    dpsi = m * dddx + d * ddx + df
    s_x, s_dx, s_psi, s_dpsi = (CubicSpline(t, v) for v in (x, dx, psi, dpsi))
    vi0, vo0 = pr.volume_blind, pr.volume_rod

    def branch(p_i, xx, v, ps_, dps_):
        vi = vi0 + ai * xx
        vo = vo0 - ao * xx
        p_o = (p_i * ai - ps_) / ao
        r = ao * v + vo * dps_ / (beta * ao) + vo * ai * ai * v / (ao * vi)
        ext = r >= 0.0
        qi = np.where(ext, _q(ps - p_i, dp_tr), _q(p_i - pe, dp_tr))
        qo = np.where(ext, _q(p_o - pe, dp_tr), _q(ps - p_o, dp_tr))
        k = r / (qo + vo * ai * qi / (ao * vi))
        dpi = beta / vi * (k * qi - ai * v)
        return k, qi, dpi, p_o

    def rhs(tt, y):
        return [float(branch(y[0], s_x(tt), s_dx(tt), s_psi(tt), s_dpsi(tt))[2])]

    p_o0 = 0.5 * (ps + pe)
    p_i0 = (p_o0 * ao + psi[0]) / ai
    if method == "lsoda":
        sol = solve_ivp(rhs, (t[0], t[-1]), [p_i0], t_eval=t, method="LSODA", rtol=rtol,
                        atol=1e-9 * ps, max_step=float(np.min(np.diff(t))) * 4)
        if not sol.success:
            raise RuntimeError(f"pressure ODE (4.43) failed: {sol.message}")
        p_i = sol.y[0]
    elif method == "rk4":
        if substeps is None:         # RK4 step <= _RK4_MAX_STEP (verified vs LSODA)
            substeps = max(1, math.ceil(float(np.max(np.diff(t))) / _RK4_MAX_STEP - 1e-9))
        nodes = 2 * int(substeps)
        frac = np.arange(nodes) / nodes
        tt = np.concatenate(((t[:-1, None] + np.diff(t)[:, None] * frac).ravel(), t[-1:]))
        sig = np.vstack([s(tt) for s in (s_x, s_dx, s_psi, s_dpsi)])
        c = np.array([ai, ao, beta, ps, pe, dp_tr, vi0, vo0], dtype=float)
        p_i = _rk4(t, float(p_i0), sig, c)
        if not np.all(np.isfinite(p_i)):
            raise RuntimeError("pressure ODE (4.43) failed: RK4 diverged")
    else:
        raise ValueError(f"unknown method {method!r}; use 'rk4' or 'lsoda'")
    k, qi, _, p_o = branch(p_i, x, dx, psi, dpsi)
    gain = pr.discharge_coefficient * pr.area_gradient * math.sqrt(2.0 / pr.density)
    x_ovl = pr.spool_gain * pr.deadband
    opening = k / gain                        # signed port opening beyond the overlap, m
    sgn = np.sign(opening)
    x_sp = opening + x_ovl * sgn
    # regular part of x_sp' (the jumps of x_ovl*sign are returned as impulses)
    dx_sp = np.gradient(opening, t, edge_order=2)
    u = (pr.valve_time_constant * dx_sp + x_sp) / pr.spool_gain
    # sign changes of the opening (and its start from zero): jump of x_sp
    sgn_hold = sgn.copy()
    for i in range(1, sgn_hold.size):
        if sgn_hold[i] == 0.0:
            sgn_hold[i] = sgn_hold[i - 1]
    # the forward model starts with the spool at rest at x_sp = 0 (previous sign 0)
    prev = np.concatenate(([0.0], sgn_hold))
    jumps = np.flatnonzero(np.diff(prev) != 0)
    imp_t = t[jumps]
    imp_a = pr.valve_time_constant * x_ovl * (prev[jumps + 1] - prev[jumps]) / pr.spool_gain
    return {"t": t, "u": u, "x_sp": x_sp, "p_i": p_i, "p_o": p_o, "x": np.asarray(x, float),
            "q_i": k * qi, "psi": psi, "impulse_times": imp_t, "impulse_areas": imp_a,
            "initial_pressures": (float(p_i0), float(p_o0))}


def inverse_force(params: ActuatorParameters, t, f_des, df_des, ddf_des, dddf_des=None,
                  rtol: float = 1e-10, method: str = "rk4", substeps: int | None = None) -> dict:
    """Valve input for a desired contact force f_des(t) >= 0 (4.39)-(4.45), pure stiffness.

    ``dddf_des`` (f''') may be given; otherwise it is differentiated numerically from
    ``ddf_des``. Returns a dict of arrays on ``t``: u (V, regular part), x_sp, p_i, p_o, x,
    q_i, psi, plus impulse_times / impulse_areas (V s) and initial_pressures (p_i0, p_o0).

    Parameters
    ----------
    params : ActuatorParameters
        The actuator (SI units); its environment stiffness ``k_e`` (N/m) and position
        ``x*`` (m) give ``x = x* + f/k_e``.
    t : array_like, s
        Increasing time grid, at least 4 points.
    f_des, df_des, ddf_des : array_like, N, N/s, N/s^2
        Desired contact force and its first two derivatives on ``t``.
    dddf_des : array_like or None, N/s^3
        Its third derivative (default: differentiated numerically from ``ddf_des``).
    rtol : float
        Relative tolerance of the LSODA integration of the pressure ODE (4.43)
        (``method="lsoda"`` only).
    method : str
        ``"rk4"`` (default: fixed-step RK4 with steps of at most 0.1 ms) or
        ``"lsoda"`` (:func:`scipy.integrate.solve_ivp`).
    substeps : int or None
        RK4 substeps per interval of ``t`` (default: enough for 0.1 ms steps).

    Returns
    -------
    dict
        Arrays on ``t``: ``t`` (s), ``u`` (V, regular part of the valve input),
        ``x_sp`` (m, spool position), ``p_i``, ``p_o`` (Pa, chamber pressures), ``x``
        (m, piston position), ``q_i`` (m^3/s, blind-chamber flow), ``psi`` (N, net
        piston force (4.40)); ``impulse_times`` (s) and ``impulse_areas`` (V s) of the
        impulses at the sign changes of the port opening; ``initial_pressures``
        ``(p_i0, p_o0)`` (Pa).

    Raises
    ------
    ValueError
        ``t`` is not an increasing 1-D grid of at least 4 points, or ``method`` is
        unknown.
    RuntimeError
        The pressure ODE could not be integrated.
    """
    pr = params
    ke = pr.environment_stiffness
    f = np.asarray(f_des, float)
    df = np.asarray(df_des, float)
    ddf = np.asarray(ddf_des, float)
    dddf = _deriv(t, ddf, dddf_des)
    x = pr.environment_position + f / ke
    return _invert(pr, t, x, df / ke, ddf / ke, dddf / ke, f, df, rtol, method, substeps)


def inverse_position(params: ActuatorParameters, t, x_des, dx_des, ddx_des, dddx_des=None,
                     rtol: float = 1e-10, method: str = "rk4", substeps: int | None = None) -> dict:
    """Valve input for a desired free-space position x_des(t) (5.3)-(5.8); see
    :func:`inverse_force` for the returned dict.

    Parameters
    ----------
    params : ActuatorParameters
        The actuator (SI units).
    t : array_like, s
        Increasing time grid, at least 4 points.
    x_des, dx_des, ddx_des : array_like, m, m/s, m/s^2
        Desired piston position and its first two derivatives on ``t``.
    dddx_des : array_like or None, m/s^3
        Its third derivative (default: differentiated numerically from ``ddx_des``).
    rtol : float
        Relative tolerance of the LSODA integration of the pressure ODE (4.43)
        (``method="lsoda"`` only).
    method : str
        ``"rk4"`` (default: fixed-step RK4 with steps of at most 0.1 ms) or
        ``"lsoda"`` (:func:`scipy.integrate.solve_ivp`).
    substeps : int or None
        RK4 substeps per interval of ``t`` (default: enough for 0.1 ms steps).

    Returns
    -------
    dict
        Arrays on ``t``: ``t`` (s), ``u`` (V, regular part of the valve input),
        ``x_sp`` (m, spool position), ``p_i``, ``p_o`` (Pa, chamber pressures), ``x``
        (m, piston position), ``q_i`` (m^3/s, blind-chamber flow), ``psi`` (N, net
        piston force (4.40)); ``impulse_times`` (s) and ``impulse_areas`` (V s) of the
        impulses at the sign changes of the port opening; ``initial_pressures``
        ``(p_i0, p_o0)`` (Pa).

    Raises
    ------
    ValueError
        ``t`` is not an increasing 1-D grid of at least 4 points, or ``method`` is
        unknown.
    RuntimeError
        The pressure ODE could not be integrated.
    """
    ddx = np.asarray(ddx_des, float)
    dddx = _deriv(t, ddx, dddx_des)
    zero = np.zeros_like(ddx)
    return _invert(params, t, np.asarray(x_des, float), np.asarray(dx_des, float), ddx, dddx,
                   zero, zero, rtol, method, substeps)


def _closed_chamber(pr: ActuatorParameters, x, dx, ddx, stiffness: float,
                    contact_force0: float, details: bool):
    x = np.asarray(x, float)
    x0 = x[0]
    vi = (pr.volume_blind + pr.area_blind * x) / (pr.volume_blind + pr.area_blind * x0)
    vo = (pr.volume_rod - pr.area_rod * x) / (pr.volume_rod - pr.area_rod * x0)
    beta = pr.bulk_modulus
    f_bar = -(beta * pr.area_blind * np.log(vi) - beta * pr.area_rod * np.log(vo)
              + pr.mass * np.asarray(ddx, float) + pr.viscous_damping * np.asarray(dx, float)
              + stiffness * (x - x0))
    if not details:
        return f_bar
    p_o0 = 0.5 * (pr.supply_pressure + pr.return_pressure)
    p_i0 = (p_o0 * pr.area_rod - pr.mass * pr.gravity + contact_force0) / pr.area_blind
    p_i = p_i0 - beta * np.log(vi)
    p_o = p_o0 - beta * np.log(vo)
    valid = bool(np.all(p_i > pr.cavitation_pressure) and np.all(p_o > pr.cavitation_pressure))
    return {"f_bar": f_bar, "x": x, "p_i": p_i, "p_o": p_o,
            "initial_pressures": (float(p_i0), float(p_o0)), "initial_position": float(x0),
            "valid": valid}


def inverse_force_disturbance(params: ActuatorParameters, f_des, df_des, ddf_des, *,
                              details: bool = False):
    """Disturbance force f_bar(t) (4.49)-(4.52) producing the contact force f_des with the
    valve closed (u = 0, inside the dead-band); + opposes extension (``external_force``).

    With ``details=True`` a dict is returned instead: f_bar, x, the closed-chamber pressures
    p_i, p_o, the pre-disturbance equilibrium ``initial_pressures`` (p_i0, p_o0) and
    ``initial_position`` the forward model must start from, and ``valid`` (no cavitation).

    Parameters
    ----------
    params : ActuatorParameters
        The actuator (SI units).
    f_des, df_des, ddf_des : array_like, N, N/s, N/s^2
        Desired contact force (the first sample is the pre-disturbance force) and its
        first two derivatives, on the same samples.
    details : bool
        Return the dict described above instead of ``f_bar`` alone.

    Returns
    -------
    numpy.ndarray or dict
        ``f_bar`` (N, + opposing extension) on the samples of the desired output; with
        ``details=True``: ``f_bar`` (N), ``x`` (m), ``p_i``, ``p_o`` (Pa, closed-chamber
        pressures), ``initial_pressures`` ``(p_i0, p_o0)`` (Pa), ``initial_position``
        (m) and ``valid`` (bool, both chambers above the cavitation pressure).
    """
    ke = params.environment_stiffness
    f = np.asarray(f_des, float)
    x = params.environment_position + f / ke
    return _closed_chamber(params, x, np.asarray(df_des, float) / ke,
                           np.asarray(ddf_des, float) / ke, ke, float(f[0]), details)


def inverse_position_disturbance(params: ActuatorParameters, x_des, dx_des, ddx_des, *,
                                 details: bool = False):
    """Disturbance force f_bar(t) (5.12)-(5.14) producing x_des in free space, valve closed;
    see :func:`inverse_force_disturbance` for ``details``.

    Parameters
    ----------
    params : ActuatorParameters
        The actuator (SI units).
    x_des, dx_des, ddx_des : array_like, m, m/s, m/s^2
        Desired piston position (the first sample is the rest position) and its first
        two derivatives, on the same samples.
    details : bool
        Return the dict described above instead of ``f_bar`` alone.

    Returns
    -------
    numpy.ndarray or dict
        ``f_bar`` (N, + opposing extension) on the samples of the desired output; with
        ``details=True``: ``f_bar`` (N), ``x`` (m), ``p_i``, ``p_o`` (Pa, closed-chamber
        pressures), ``initial_pressures`` ``(p_i0, p_o0)`` (Pa), ``initial_position``
        (m) and ``valid`` (bool, both chambers above the cavitation pressure).
    """
    return _closed_chamber(params, x_des, dx_des, ddx_des, 0.0, 0.0, details)


def voltage_profile(inv: dict, dt: float, pulse_amplitude: float = 1.0) -> Profile:
    """Open-loop voltage for a zero-order-hold sampler of period ``dt``.

    Sample k (held over [t_k, t_k + dt]) gets the regular input at the interval midpoint;
    each impulse is spread, centred on its time, over as many samples as keep its extra
    voltage at most ``pulse_amplitude`` (V), so the valve input stays below saturation.

    Parameters
    ----------
    inv : dict
        The result of :func:`inverse_force` or :func:`inverse_position` (its ``t``,
        ``u``, ``impulse_times`` and ``impulse_areas`` are read).
    dt : float, s
        Sampling period of the zero-order hold.
    pulse_amplitude : float, V
        Largest extra voltage of a spread impulse (default 1 V).

    Returns
    -------
    Profile
        The valve voltage samples (V) at ``t[0] + k dt``; a zero-order-hold sampler of
        period ``dt`` reads exactly these values.
    """
    t = inv["t"]
    n = int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    tk = t[0] + dt * np.arange(n)
    uk = np.interp(np.minimum(tk + 0.5 * dt, t[-1]), t, inv["u"])
    for ti, ai in zip(inv["impulse_times"], inv["impulse_areas"], strict=True):
        width = max(1, math.ceil(abs(ai) / (pulse_amplitude * dt) - 1e-9))
        start = int(round((ti - t[0]) / dt - 0.5 * width))
        start = min(max(start, 0), n - width)
        uk[start:start + width] += ai / (width * dt)
    return Profile(tk, uk)
