"""Supply pressure: constant, a time profile, or pump + relief valve + line.

Pump model (the mechanism behind Fig. 2.8): a fixed-displacement pump delivers
Q_p into a line of volume V_s; a direct-acting relief valve set to p_s passes::

    q_rv = Q_p * max(0, p - (p_s - dp_rv)) / dp_rv

so that at rest the line sits at p_s, and a flow demand q_d of the servovalve
lowers it:  p' = beta / V_s (Q_p - q_rv - q_d).  When q_d exceeds Q_p the line
pressure collapses until the valve's own flow falls to what the pump delivers.
"""

from __future__ import annotations

from numba import njit

from hydroqft.plant.layout import P_BETA, P_DPRV, P_PCAV, P_PS, P_QP, P_VS


@njit(cache=True, error_model="numpy", inline="always")
def interp_table(t: float, tt, vv) -> float:
    """Piecewise-linear interpolation, constant outside the table.

    A repeated time makes a step (the later value wins from that time on).

    Parameters
    ----------
    t : float, s
        Time.
    tt : ndarray, s
        Table times, non-decreasing.
    vv : ndarray, unit of the tabulated signal
        Table values, same length as ``tt``.

    Returns
    -------
    float, unit of ``vv``
        The interpolated value; 0 for an empty table.
    """
    n = tt.shape[0]
    if n == 0:
        return 0.0
    if t <= tt[0]:
        return vv[0]
    if t >= tt[n - 1]:
        return vv[n - 1]
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if tt[mid] <= t:
            lo = mid
        else:
            hi = mid
    span = tt[hi] - tt[lo]
    if span <= 0.0:
        return vv[hi]
    return vv[lo] + (vv[hi] - vv[lo]) * (t - tt[lo]) / span


@njit(cache=True, error_model="numpy", inline="always")
def pump_line_derivative(p_line: float, q_demand: float, p) -> float:
    """Line-pressure derivative of the pump + relief model, Pa/s.

    p' = beta / V_s (Q_p - q_rv - q_demand), with the relief flow q_rv rising
    linearly from 0 at p_s - dp_rv to Q_p at p_s; no further fall below p_cav.

    Parameters
    ----------
    p_line : float, Pa
        Line pressure between pump and valve.
    q_demand : float, m^3/s
        Flow the servovalve draws from the line.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).

    Returns
    -------
    float, Pa/s
        Derivative of ``p_line``.
    """
    dp_rv = p[P_DPRV]
    opening = (p_line - (p[P_PS] - dp_rv)) / dp_rv
    q_rv = p[P_QP] * opening if opening > 0.0 else 0.0
    dp = p[P_BETA] / p[P_VS] * (p[P_QP] - q_rv - q_demand)
    if p_line <= p[P_PCAV] and dp < 0.0:
        dp = 0.0
    return dp
