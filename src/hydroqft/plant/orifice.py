"""Orifice flow (2.12), regularized near zero pressure drop.

The turbulent law q = c_d A sqrt(2 |dp| / rho) sign(dp) has an infinite
derivative at dp = 0, which makes the chamber equations infinitely stiff when
a chamber approaches supply pressure (the actuator stalled against a spring).
We use the smooth blend

    q = c_d A sqrt(2 / rho) dp / (dp^2 + dp_tr^2)^(1/4)

which is turbulent (within 0.25 %) for |dp| > 10 dp_tr and laminar, linear in
dp with the finite slope c_d A sqrt(2 / rho) / sqrt(dp_tr), for |dp| << dp_tr.
It is odd in dp, so a chamber pushed above supply pressure drives flow back.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def orifice_flow(cd_area_sqrt2rho: float, dp: float, dp_tr: float) -> float:
    """Volume flow through an orifice under the pressure drop ``dp`` (2.12), regularized.

    q = K dp / (dp^2 + dp_tr^2)^(1/4) with K = c_d A sqrt(2/rho): turbulent
    (q = K sign(dp) sqrt(|dp|)) for |dp| >> dp_tr, laminar (linear in dp) near
    zero, so the law has a finite slope at dp = 0.

    Parameters
    ----------
    cd_area_sqrt2rho : float, m^3/(s Pa^0.5)
        K = c_d * A * sqrt(2 / rho), the orifice's flow coefficient.
    dp : float, Pa
        Pressure drop across the orifice (upstream minus downstream).
    dp_tr : float, Pa
        Laminar/turbulent transition pressure drop (``> 0``).

    Returns
    -------
    float, m^3/s
        The flow, with the sign of ``dp``.
    """
    return cd_area_sqrt2rho * dp / math.sqrt(math.sqrt(dp * dp + dp_tr * dp_tr))


@njit(cache=True, error_model="numpy", inline="always")
def orifice_conductance_bound(cd_area_sqrt2rho: float, dp_tr: float) -> float:
    """Largest |dq/d(dp)| of the regularized law (reached at dp = 0), m^3/(s Pa).

    Parameters
    ----------
    cd_area_sqrt2rho : float, m^3/(s Pa^0.5)
        K = c_d * A * sqrt(2 / rho), the orifice's flow coefficient.
    dp_tr : float, Pa
        Laminar/turbulent transition pressure drop (``> 0``).

    Returns
    -------
    float, m^3/(s Pa)
        K / sqrt(dp_tr), the laminar conductance, an upper bound of the slope
        used to bound the fastest pressure mode.
    """
    return cd_area_sqrt2rho / math.sqrt(dp_tr)
