"""Linearized actuator model of Sec. 4.1.1, eqs (4.1)-(4.20).

Valve gains (4.1), the operating point of the ram pressing on the spring, the
chamber compliance C of (4.2) and the transfer functions (4.10)-(4.18), (4.20),
all built from physical coefficients.

Every transfer-function builder takes its coefficients as keyword arguments
(``K_s``, ``K_p``, ``C``, ``A_i``, ``A_o``, ``m_a``, ``d``, ``k_e``, ...) or,
given ``params`` (and optionally ``op``), fills them from
:func:`coefficients`; explicit keywords override those.

Where the printed thesis and the derivation differ, we follow the derivation
(each case is checked in ``tests/test_linearized.py``):

* (4.10)/(4.11): with separate gains, the derivation from (4.4)-(4.7) pairs
  ``A_i`` with ``(K_p^o + Cs)`` and ``A_o`` with ``(K_p^i + Cs)``:
  numerator ``K_s^i A_i (K_p^o + Cs) + K_s^o A_o (K_p^i + Cs)`` and
  ``A_i^2 s (K_p^o + Cs) + A_o^2 s (K_p^i + Cs)`` in Delta.  The thesis prints
  the pairing the other way round; both agree when ``K_p^i = K_p^o``.
* psi(s) is printed as ``m_a s^2 + d``; it is ``m_a s^2 + d s`` (from (4.6)).
* (4.14)/(4.15): the k_s -> infinity limit of (4.12)/(4.13) has the moving
  mass ``m_a + m_e`` (ram and environment move together); the thesis writes
  ``m_a``.  With ``m_e = 0`` (the default here, and (4.16)) they agree.
* Table 4.1 prints the units of K_s and K_p swapped: K_s is in m^2/s and K_p in
  m^3/(Pa s) (see ``params/data/table_4_1.toml``).

Leakage (beyond the thesis; both 0 by default, which gives the thesis's formulas exactly):

* the servovalve null leakage K_p0 adds to both pressure gains, K_p^i + K_p0 and
  K_p^o + K_p0 (:func:`valve_gains`);
* the cross-piston leakage C_ip (coefficient ``C_ip``) couples the chambers,
  ``(a_i + C_ip) P_i - C_ip P_o = K_s^i X_sp - A_i s X`` and
  ``(a_o + C_ip) P_o - C_ip P_i = A_o s X - K_s^o X_sp`` with ``a = K_p + Cs``, so every
  ``a_i a_o`` becomes ``D = a_i a_o + C_ip (a_i + a_o)``, the flow term gains
  ``C_ip (A_i - A_o)(K_s^i - K_s^o)`` and the hydraulic term ``A_i^2 a_o + A_o^2 a_i`` gains
  ``C_ip (A_i - A_o)^2``.  With C_ip > 0 the common-gain forms (4.12), (4.16) no longer
  cancel a factor ``K_p + Cs`` and are one order higher.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.plant import layout as L

__all__ = [
    "OperatingPoint",
    "coefficients",
    "force_disturbance_plant",
    "force_plant",
    "force_tf_full",
    "force_tf_full_disturbance",
    "force_tf_rigid",
    "force_tf_rigid_disturbance",
    "force_tf_simplified",
    "force_tf_simplified_disturbance",
    "force_tf_spring",
    "force_tf_spring_disturbance",
    "operating_point",
    "valve_gains",
]


# ------------------------------------------------------------------ valve gains (4.1)
def valve_gains(params: ActuatorParameters, x_sp: float, p_i: float, p_o: float,
                p_s: float | None = None) -> dict[str, float]:
    """Flow and pressure gains of the linearized valve (4.1), plain turbulent law.

    ``q_i = K_s^i x_sp - K_p^i p_i``,  ``q_o = K_s^o x_sp + K_p^o p_o``.
    Extension (``x_sp >= 0``) and retraction use the thesis's formulas exactly;
    ``x_sp`` is the spool displacement that sets the opening (with a spool
    overlap pass the opening ``|x_sp| - x_ovl`` with the sign of ``x_sp``).

    Parameters
    ----------
    params : ActuatorParameters
        Valve geometry, fluid and pressures.
    x_sp : float, m
        Spool opening at which the gains are evaluated.
    p_i : float, Pa
        Blind-side chamber pressure.
    p_o : float, Pa
        Rod-side chamber pressure.
    p_s : float, optional, Pa
        Supply pressure; ``params.supply_pressure`` by default.

    Returns
    -------
    dict of str to float
        ``{"K_s_i", "K_s_o"}`` in m^2/s and ``{"K_p_i", "K_p_o"}`` in m^3/(Pa s); the
        pressure gains include the valve's null leakage K_p0.

    Raises
    ------
    hydroqft.errors.HydroqftError
        A pressure drop across one of the two open orifices is not positive.
    """
    ps = params.supply_pressure if p_s is None else float(p_s)
    pe = params.return_pressure
    cw = params.discharge_coefficient * params.area_gradient
    rho = params.density
    if x_sp >= 0.0:
        dp_i, dp_o, sign = ps - p_i, p_o - pe, 1.0
        side = "extension: need p_e < p_o and p_i < p_s"
    else:
        dp_i, dp_o, sign = p_i - pe, ps - p_o, -1.0
        side = "retraction: need p_e < p_i and p_o < p_s"
    if not (dp_i > 0.0 and dp_o > 0.0):
        raise HydroqftError(f"valve gains undefined at p_i = {p_i:.6g} Pa, p_o = {p_o:.6g} Pa "
                            f"({side})")
    gains = {
        "K_s_i": cw * math.sqrt(2.0 / rho * dp_i),
        "K_s_o": cw * math.sqrt(2.0 / rho * dp_o),
        "K_p_i": sign * cw * x_sp / math.sqrt(2.0 * rho * dp_i),
        "K_p_o": sign * cw * x_sp / math.sqrt(2.0 * rho * dp_o),
    }
    if params.valve_null_leakage != 0.0:
        gains["K_p_i"] += params.valve_null_leakage
        gains["K_p_o"] += params.valve_null_leakage
    return gains


# ------------------------------------------------------------------- operating point
@dataclass(frozen=True)
class OperatingPoint:
    """Static operating point of the ram pressing on the environment (lumped contact).

    Built by :func:`operating_point`.

    Attributes
    ----------
    force : float, N
        Contact force, compression > 0.
    x : float, m
        Piston position from mid-stroke.
    v : float, m/s
        Piston velocity (0 at a static point).
    p_i : float, Pa
        Blind-side chamber pressure.
    p_o : float, Pa
        Rod-side chamber pressure.
    x_sp : float, m
        Spool opening at which the gains are evaluated.
    C : float, m^3/Pa
        Chamber compliance of (4.2).
    C_i : float, m^3/Pa
        Blind-side compliance V_i(x)/beta.
    C_o : float, m^3/Pa
        Rod-side compliance V_o(x)/beta.
    gains : dict of str to float
        The valve gains (4.1) from :func:`valve_gains`: ``K_s_i``, ``K_s_o``
        (m^2/s), ``K_p_i``, ``K_p_o`` (m^3/(Pa s)).
    """

    force: float
    x: float
    v: float
    p_i: float
    p_o: float
    x_sp: float
    C: float
    C_i: float
    C_o: float
    gains: dict[str, float]

    @property
    def K_s(self) -> float:
        """Mean flow gain (K_s^i + K_s^o)/2, m^2/s (the thesis's single K_s)."""
        return 0.5 * (self.gains["K_s_i"] + self.gains["K_s_o"])

    @property
    def K_p(self) -> float:
        """Mean pressure gain (K_p^i + K_p^o)/2, m^3/(Pa s) (the thesis's single K_p)."""
        return 0.5 * (self.gains["K_p_i"] + self.gains["K_p_o"])

    def state(self, params: ActuatorParameters) -> np.ndarray:
        """State vector of the nonlinear model (:mod:`hydroqft.plant.layout`) at this point.

        Parameters
        ----------
        params : ActuatorParameters
            Gives the environment position and the supply pressure.

        Returns
        -------
        ndarray, shape (N_STATES,)
            SI state: x, v, p_i, p_o, x_sp of this point, the environment mass at
            x*, the supply line at p_s, the other entries 0.
        """
        y = np.zeros(L.N_STATES)
        y[L.X] = self.x
        y[L.V] = self.v
        y[L.PI] = self.p_i
        y[L.PO] = self.p_o
        y[L.XSP] = self.x_sp
        y[L.XE] = params.environment_position
        y[L.PS] = params.supply_pressure
        return y


def operating_point(params: ActuatorParameters, force: float, x_sp: float = 0.0,
                    p_i: float | None = None) -> OperatingPoint:
    """Static operating point at contact force ``force`` (N, compression > 0).

    Lumped contact with the environment at ``x* = params.environment_position``:
    ``x = x* + force / k_e``, ``v = 0``, and the pressures satisfy the force balance
    ``p_i A_i - p_o A_o + m_a g = force``.

    At rest with the critically lapped valve closed, the force balance fixes only
    one combination of the pressures.  Unless ``p_i`` is given, we take the null
    (load-sharing) condition of a symmetric spool at null,
    ``p_s - p_i = p_o - p_e`` (the two orifices of either flow path see equal
    drops, so K_s^i = K_s^o and K_p^i = K_p^o as the thesis assumes), i.e.
    ``p_i = (force - m_a g + (p_s + p_e) A_o) / (A_i + A_o)``.

    The gains (4.1) are evaluated at the spool opening ``x_sp`` given by the
    caller (K_p is proportional to it; ``x_sp = 0`` gives K_p = 0 and the
    extension-side K_s).  Note that with the valve open the point is not an
    equilibrium of the nonlinear model (the chambers fill); the thesis
    linearizes there all the same.

    Parameters
    ----------
    params : ActuatorParameters
        Physical parameters.
    force : float, N
        Contact force, compression > 0.
    x_sp : float, optional, m
        Spool opening for the gains (default 0).
    p_i : float, optional, Pa
        Blind-side pressure; the null condition above when omitted.

    Returns
    -------
    OperatingPoint
        Position, pressures, compliances and gains at that force.
    """
    if not math.isfinite(force):
        raise HydroqftError(f"operating point: force must be finite, got {force}")
    ai, ao = params.area_blind, params.area_rod
    ps, pe = params.supply_pressure, params.return_pressure
    net = force - params.mass * params.gravity
    if p_i is None:
        pi = (net + (ps + pe) * ao) / (ai + ao)
    else:
        pi = float(p_i)
    po = (pi * ai - net) / ao
    for name, val in (("p_i", pi), ("p_o", po)):
        if not pe < val < ps:
            raise HydroqftError(
                f"operating point for force {force:.6g} N: {name} = {val:.6g} Pa is outside "
                f"(p_e, p_s) = ({pe:.6g}, {ps:.6g}) Pa; the valve cannot hold this force")
    x = params.environment_position + force / params.environment_stiffness
    ci = params.volume_blind_at(x) / params.bulk_modulus
    co = params.volume_rod_at(x) / params.bulk_modulus
    gains = valve_gains(params, x_sp, pi, po)
    return OperatingPoint(force=float(force), x=x, v=0.0, p_i=pi, p_o=po, x_sp=float(x_sp),
                          C=0.5 * (ci + co), C_i=ci, C_o=co, gains=gains)


def coefficients(params: ActuatorParameters, op: OperatingPoint | None = None
                 ) -> dict[str, float]:
    """All coefficients of (4.10)-(4.18) from physical parameters and an operating point.

    ``K_s``/``K_p`` are the means of the side gains.

    Parameters
    ----------
    params : ActuatorParameters
        Physical parameters.
    op : OperatingPoint, optional
        Operating point; ``operating_point(params, 0.0)`` by default.

    Returns
    -------
    dict of str to float
        ``K_s``, ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o``
        (m^3/(Pa s)), ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e``
        (kg), ``d``, ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp``
        (m/V), ``tau`` (s), ``C_ip`` (m^3/(Pa s)).
    """
    if op is None:
        op = operating_point(params, 0.0)
    return {
        "K_s": op.K_s, "K_p": op.K_p, **op.gains, "C": op.C,
        "A_i": params.area_blind, "A_o": params.area_rod, "m_a": params.mass,
        "d": params.viscous_damping, "k_e": params.environment_stiffness,
        "d_e": params.environment_damping, "m_e": params.environment_mass,
        "k_s": params.sensor_stiffness, "d_s": params.sensor_damping,
        "k_sp": params.spool_gain, "tau": params.valve_time_constant,
        "C_ip": params.internal_leakage,
    }


# ---------------------------------------------------------------- coefficient handling
_DEFAULTS = {"m_e": 0.0, "d_e": 0.0, "d_s": 0.0}
_KNOWN = {"K_s", "K_p", "K_s_i", "K_s_o", "K_p_i", "K_p_o", "C", "A_i", "A_o", "m_a", "d",
          "k_e", "d_e", "m_e", "k_s", "d_s", "k_sp", "tau", "C_ip"}


def _resolve(needed: tuple[str, ...], params: ActuatorParameters | None,
             op: OperatingPoint | None, given: dict[str, Any], *,
             defaults: dict[str, float] | None = None) -> dict[str, float]:
    unknown = sorted(set(given) - _KNOWN)
    if unknown:
        raise HydroqftError(f"unknown coefficient(s): {', '.join(unknown)}; known: "
                            f"{', '.join(sorted(_KNOWN))}")
    values: dict[str, float] = {}
    if params is not None:
        values.update(coefficients(params, op))
    elif op is not None:
        raise HydroqftError("an operating point needs params as well")
    else:
        values.update(defaults or {})
    for key, val in given.items():
        if val is not None:
            values[key] = val
    # separate side gains default to the common ones (explicit K_s/K_p win over params)
    for common, sides in (("K_s", ("K_s_i", "K_s_o")), ("K_p", ("K_p_i", "K_p_o"))):
        for side in sides:
            if given.get(side) is None and (given.get(common) is not None or side not in values):
                if common in values:
                    values[side] = values[common]
    missing = [k for k in needed if k not in values]
    if missing:
        raise HydroqftError(f"missing coefficient(s): {', '.join(missing)}; pass them as "
                            "keywords or give params")
    out = {}
    for k in needed:
        v = float(values[k])
        if not math.isfinite(v):
            raise HydroqftError(f"coefficient {k} = {v} is not finite")
        out[k] = v
    c_ip = float(values.get("C_ip", 0.0))
    if not (math.isfinite(c_ip) and c_ip >= 0.0):
        raise HydroqftError(f"coefficient C_ip = {c_ip} must be finite and >= 0")
    out["C_ip"] = c_ip   # optional everywhere: 0 is the thesis's leak-free model
    return out


def _leaky(c: dict[str, float], a_i: np.ndarray, a_o: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(D, flow, hyd/s) of the chamber equations with cross-piston leakage C_ip > 0."""
    cl = c["C_ip"]
    d = _add(_mul(a_i, a_o), cl * _add(a_i, a_o))
    flow = _add(_add(c["K_s_i"] * c["A_i"] * a_o, c["K_s_o"] * c["A_o"] * a_i),
                _p(cl * (c["A_i"] - c["A_o"]) * (c["K_s_i"] - c["K_s_o"])))
    hyd = _add(_add(c["A_i"] ** 2 * a_o, c["A_o"] ** 2 * a_i),
               _p(cl * (c["A_i"] - c["A_o"]) ** 2))
    return d, flow, hyd


def _p(*coeffs: float) -> np.ndarray:
    return np.array(coeffs, dtype=float)


_mul = np.polymul
_add = np.polyadd


# -------------------------------------------------------------- (4.10)-(4.11)
_FULL = ("K_s_i", "K_s_o", "K_p_i", "K_p_o", "C", "A_i", "A_o", "m_a", "d", "k_e", "d_e",
         "m_e", "k_s", "d_s")


def _full_parts(c: dict[str, float]):
    phi = _p(c["m_e"], c["d_e"], c["k_e"])
    psi = _p(c["m_a"], c["d"], 0.0)
    zeta = _p(c["d_s"], c["k_s"])
    a_i = _p(c["C"], c["K_p_i"])
    a_o = _p(c["C"], c["K_p_o"])
    pi_ = _add(_add(_mul(psi, phi), _mul(zeta, phi)), _mul(psi, zeta))
    if c["C_ip"] != 0.0:
        d, _, hyd_s = _leaky(c, a_i, a_o)
        delta = _add(_mul(d, pi_), _mul(_mul(_p(1.0, 0.0), hyd_s), _add(phi, zeta)))
        return phi, a_i, a_o, delta
    hyd = _mul(_p(1.0, 0.0), _add(c["A_i"] ** 2 * a_o, c["A_o"] ** 2 * a_i))
    delta = _add(_mul(_mul(a_i, a_o), pi_), _mul(hyd, _add(phi, zeta)))
    return phi, a_i, a_o, delta


def force_tf_full(params: ActuatorParameters | None = None, op: OperatingPoint | None = None,
                  **coeffs: float) -> TransferFunction:
    """F_m/X_sp of (4.10) with sensor (k_s, d_s) and environment (m_e, d_e, k_e) dynamics
    and separate side gains (K_s_i, K_s_o, K_p_i, K_p_o; default: K_s, K_p).

    Parameters
    ----------
    params : ActuatorParameters, optional
        Physical parameters that fill the coefficients through
        :func:`coefficients`; without it every coefficient used must be given.
    op : OperatingPoint, optional
        Operating point of the gains and compliance (needs ``params``; default
        ``operating_point(params, 0.0)``).
    **coeffs : float, SI unit of each coefficient
        Explicit coefficients, overriding those from ``params``: ``K_s``,
        ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o`` (m^3/(Pa s)),
        ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e`` (kg), ``d``,
        ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp`` (m/V),
        ``tau`` (s), ``C_ip`` (m^3/(Pa s), optional, default 0).

    Returns
    -------
    TransferFunction, N/m
        Measured force per spool displacement.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown coefficient name, a missing coefficient, or ``op`` without
        ``params``.
    """
    c = _resolve(_FULL, params, op, coeffs, defaults=_DEFAULTS)
    phi, a_i, a_o, delta = _full_parts(c)
    if c["C_ip"] != 0.0:
        flow = _leaky(c, a_i, a_o)[1]
    else:
        flow = _add(c["K_s_i"] * c["A_i"] * a_o, c["K_s_o"] * c["A_o"] * a_i)
    return TransferFunction(c["k_s"] * _mul(phi, flow), delta)


def force_tf_full_disturbance(params: ActuatorParameters | None = None,
                              op: OperatingPoint | None = None, **coeffs: float
                              ) -> TransferFunction:
    """F_m/(-F_d) of (4.11).

    Parameters
    ----------
    params : ActuatorParameters, optional
        Physical parameters that fill the coefficients through
        :func:`coefficients`; without it every coefficient used must be given.
    op : OperatingPoint, optional
        Operating point of the gains and compliance (needs ``params``; default
        ``operating_point(params, 0.0)``).
    **coeffs : float, SI unit of each coefficient
        Explicit coefficients, overriding those from ``params``: ``K_s``,
        ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o`` (m^3/(Pa s)),
        ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e`` (kg), ``d``,
        ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp`` (m/V),
        ``tau`` (s), ``C_ip`` (m^3/(Pa s), optional, default 0).

    Returns
    -------
    TransferFunction, -
        Measured force per (negated) disturbance force, N/N.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown coefficient name, a missing coefficient, or ``op`` without
        ``params``.
    """
    c = _resolve(_FULL, params, op, coeffs, defaults=_DEFAULTS)
    phi, a_i, a_o, delta = _full_parts(c)
    d = _leaky(c, a_i, a_o)[0] if c["C_ip"] != 0.0 else _mul(a_i, a_o)
    return TransferFunction(c["k_s"] * _mul(phi, d), delta)


# -------------------------------------------------------------- (4.12)-(4.13)
_SIMPLE = ("K_s", "K_p", "C", "A_i", "A_o", "m_a", "d", "k_e", "d_e", "m_e", "k_s", "d_s")


def _simplified_den(c: dict[str, float]):
    phi = _p(c["m_e"], c["d_e"], c["k_e"])
    psi = _p(c["m_a"], c["d"], 0.0)
    zeta = _p(c["d_s"], c["k_s"])
    a = _p(c["C"], c["K_p"])
    pi_ = _add(_add(_mul(psi, phi), _mul(zeta, phi)), _mul(psi, zeta))
    if c["C_ip"] != 0.0:
        d, hyd_s = _common_leaky(c, a)
        return phi, d, _add(_mul(d, pi_), _mul(_mul(_p(1.0, 0.0), hyd_s), _add(phi, zeta)))
    hyd = _p(c["A_i"] ** 2 + c["A_o"] ** 2, 0.0)
    return phi, a, _add(_mul(a, pi_), _mul(hyd, _add(phi, zeta)))


def _common_leaky(c: dict[str, float], a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(D, hyd/s) with common gains and C_ip > 0; the flow term is K_s (A_i + A_o) a."""
    cl = c["C_ip"]
    d = _mul(a, _add(a, _p(2.0 * cl)))
    hyd = _add((c["A_i"] ** 2 + c["A_o"] ** 2) * a, _p(cl * (c["A_i"] - c["A_o"]) ** 2))
    return d, hyd


def force_tf_simplified(params: ActuatorParameters | None = None,
                        op: OperatingPoint | None = None, **coeffs: float) -> TransferFunction:
    """F_m/X_sp of (4.12): (4.10) with K_s^i = K_s^o = K_s and K_p^i = K_p^o = K_p.

    Parameters
    ----------
    params : ActuatorParameters, optional
        Physical parameters that fill the coefficients through
        :func:`coefficients`; without it every coefficient used must be given.
    op : OperatingPoint, optional
        Operating point of the gains and compliance (needs ``params``; default
        ``operating_point(params, 0.0)``).
    **coeffs : float, SI unit of each coefficient
        Explicit coefficients, overriding those from ``params``: ``K_s``,
        ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o`` (m^3/(Pa s)),
        ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e`` (kg), ``d``,
        ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp`` (m/V),
        ``tau`` (s), ``C_ip`` (m^3/(Pa s), optional, default 0).

    Returns
    -------
    TransferFunction, N/m
        Measured force per spool displacement.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown coefficient name, a missing coefficient, or ``op`` without
        ``params``.
    """
    c = _resolve(_SIMPLE, params, op, coeffs, defaults=_DEFAULTS)
    phi, _, den = _simplified_den(c)
    num = c["k_s"] * c["K_s"] * (c["A_i"] + c["A_o"]) * phi
    if c["C_ip"] != 0.0:
        num = _mul(num, _p(c["C"], c["K_p"]))
    return TransferFunction(num, den)


def force_tf_simplified_disturbance(params: ActuatorParameters | None = None,
                                    op: OperatingPoint | None = None, **coeffs: float
                                    ) -> TransferFunction:
    """F_m/(-F_d) of (4.13).

    Parameters
    ----------
    params : ActuatorParameters, optional
        Physical parameters that fill the coefficients through
        :func:`coefficients`; without it every coefficient used must be given.
    op : OperatingPoint, optional
        Operating point of the gains and compliance (needs ``params``; default
        ``operating_point(params, 0.0)``).
    **coeffs : float, SI unit of each coefficient
        Explicit coefficients, overriding those from ``params``: ``K_s``,
        ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o`` (m^3/(Pa s)),
        ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e`` (kg), ``d``,
        ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp`` (m/V),
        ``tau`` (s), ``C_ip`` (m^3/(Pa s), optional, default 0).

    Returns
    -------
    TransferFunction, -
        Measured force per (negated) disturbance force, N/N.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown coefficient name, a missing coefficient, or ``op`` without
        ``params``.
    """
    c = _resolve(_SIMPLE, params, op, coeffs, defaults=_DEFAULTS)
    phi, a, den = _simplified_den(c)   # a is D when C_ip > 0
    return TransferFunction(c["k_s"] * _mul(phi, a), den)


# -------------------------------------------------------------- (4.14)-(4.15)
_RIGID = ("K_s_i", "K_s_o", "K_p_i", "K_p_o", "C", "A_i", "A_o", "m_a", "d", "k_e", "d_e",
          "m_e")


def _rigid_parts(c: dict[str, float]):
    phi = _p(c["m_e"], c["d_e"], c["k_e"])
    mech = _p(c["m_a"] + c["m_e"], c["d"] + c["d_e"], c["k_e"])
    a_i = _p(c["C"], c["K_p_i"])
    a_o = _p(c["C"], c["K_p_o"])
    same = c["K_p_i"] == c["K_p_o"] and c["C_ip"] == 0.0
    return phi, mech, a_i, a_o, same


def force_tf_rigid(params: ActuatorParameters | None = None, op: OperatingPoint | None = None,
                   **coeffs: float) -> TransferFunction:
    """F_m/X_sp of (4.14): sensor and rod rigid (k_s -> infinity).

    With K_p^i = K_p^o = K_p:
    ``K_s (A_i+A_o) phi / ((K_p + Cs)((m_a+m_e) s^2 + (d+d_e) s + k_e) + (A_i^2+A_o^2) s)``
    where ``K_s (A_i+A_o)`` means ``K_s^i A_i + K_s^o A_o``; with separate pressure
    gains it is the exact k_s -> infinity limit of (4.10).  Built from ``params``, m_e and
    d_e are the environment's; the lumped contact model of the simulator (Ch. 4) is a
    massless spring-damper, so pass ``m_e=0`` to linearize that model.

    Parameters
    ----------
    params : ActuatorParameters, optional
        Physical parameters that fill the coefficients through
        :func:`coefficients`; without it every coefficient used must be given.
    op : OperatingPoint, optional
        Operating point of the gains and compliance (needs ``params``; default
        ``operating_point(params, 0.0)``).
    **coeffs : float, SI unit of each coefficient
        Explicit coefficients, overriding those from ``params``: ``K_s``,
        ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o`` (m^3/(Pa s)),
        ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e`` (kg), ``d``,
        ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp`` (m/V),
        ``tau`` (s), ``C_ip`` (m^3/(Pa s), optional, default 0).

    Returns
    -------
    TransferFunction, N/m
        Measured force per spool displacement.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown coefficient name, a missing coefficient, or ``op`` without
        ``params``.
    """
    c = _resolve(_RIGID, params, op, coeffs, defaults=_DEFAULTS)
    phi, mech, a_i, a_o, same = _rigid_parts(c)
    if same:
        num = (c["K_s_i"] * c["A_i"] + c["K_s_o"] * c["A_o"]) * phi
        den = _add(_mul(a_i, mech), _p(c["A_i"] ** 2 + c["A_o"] ** 2, 0.0))
        return TransferFunction(num, den)
    if c["C_ip"] != 0.0:
        d, flow, hyd_s = _leaky(c, a_i, a_o)
        return TransferFunction(_mul(phi, flow),
                                _add(_mul(d, mech), _mul(_p(1.0, 0.0), hyd_s)))
    flow = _add(c["K_s_i"] * c["A_i"] * a_o, c["K_s_o"] * c["A_o"] * a_i)
    hyd = _mul(_p(1.0, 0.0), _add(c["A_i"] ** 2 * a_o, c["A_o"] ** 2 * a_i))
    return TransferFunction(_mul(phi, flow), _add(_mul(_mul(a_i, a_o), mech), hyd))


def force_tf_rigid_disturbance(params: ActuatorParameters | None = None,
                               op: OperatingPoint | None = None, **coeffs: float
                               ) -> TransferFunction:
    """F_m/(-F_d) of (4.15) (same mass convention as :func:`force_tf_rigid`).

    Parameters
    ----------
    params : ActuatorParameters, optional
        Physical parameters that fill the coefficients through
        :func:`coefficients`; without it every coefficient used must be given.
    op : OperatingPoint, optional
        Operating point of the gains and compliance (needs ``params``; default
        ``operating_point(params, 0.0)``).
    **coeffs : float, SI unit of each coefficient
        Explicit coefficients, overriding those from ``params``: ``K_s``,
        ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o`` (m^3/(Pa s)),
        ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e`` (kg), ``d``,
        ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp`` (m/V),
        ``tau`` (s), ``C_ip`` (m^3/(Pa s), optional, default 0).

    Returns
    -------
    TransferFunction, -
        Measured force per (negated) disturbance force, N/N.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown coefficient name, a missing coefficient, or ``op`` without
        ``params``.
    """
    c = _resolve(_RIGID, params, op, coeffs, defaults=_DEFAULTS)
    phi, mech, a_i, a_o, same = _rigid_parts(c)
    if same:
        den = _add(_mul(a_i, mech), _p(c["A_i"] ** 2 + c["A_o"] ** 2, 0.0))
        return TransferFunction(_mul(phi, a_i), den)
    if c["C_ip"] != 0.0:
        d, _, hyd_s = _leaky(c, a_i, a_o)
        return TransferFunction(_mul(phi, d), _add(_mul(d, mech), _mul(_p(1.0, 0.0), hyd_s)))
    hyd = _mul(_p(1.0, 0.0), _add(c["A_i"] ** 2 * a_o, c["A_o"] ** 2 * a_i))
    return TransferFunction(_mul(phi, _mul(a_i, a_o)), _add(_mul(_mul(a_i, a_o), mech), hyd))


# -------------------------------------------------------------- (4.16)-(4.20)
_SPRING = ("K_s", "K_p", "C", "A_i", "A_o", "m_a", "d", "k_e")


def _spring_den(c: dict[str, float]) -> np.ndarray:
    if c["C_ip"] != 0.0:
        d, hyd_s = _common_leaky(c, _p(c["C"], c["K_p"]))
        return _add(_mul(d, _p(c["m_a"], c["d"], c["k_e"])), _mul(_p(1.0, 0.0), hyd_s))
    return _add(_mul(_p(c["C"], c["K_p"]), _p(c["m_a"], c["d"], c["k_e"])),
                _p(c["A_i"] ** 2 + c["A_o"] ** 2, 0.0))


def force_tf_spring(params: ActuatorParameters | None = None, op: OperatingPoint | None = None,
                    **coeffs: float) -> TransferFunction:
    """F_m/X_sp of (4.16): rigid sensor, pure-stiffness environment.

    Parameters
    ----------
    params : ActuatorParameters, optional
        Physical parameters that fill the coefficients through
        :func:`coefficients`; without it every coefficient used must be given.
    op : OperatingPoint, optional
        Operating point of the gains and compliance (needs ``params``; default
        ``operating_point(params, 0.0)``).
    **coeffs : float, SI unit of each coefficient
        Explicit coefficients, overriding those from ``params``: ``K_s``,
        ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o`` (m^3/(Pa s)),
        ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e`` (kg), ``d``,
        ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp`` (m/V),
        ``tau`` (s), ``C_ip`` (m^3/(Pa s), optional, default 0).

    Returns
    -------
    TransferFunction, N/m
        Measured force per spool displacement.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown coefficient name, a missing coefficient, or ``op`` without
        ``params``.
    """
    c = _resolve(_SPRING, params, op, coeffs)
    if c["C_ip"] != 0.0:
        num = c["K_s"] * c["k_e"] * (c["A_i"] + c["A_o"]) * _p(c["C"], c["K_p"])
        return TransferFunction(num, _spring_den(c))
    return TransferFunction([c["K_s"] * c["k_e"] * (c["A_i"] + c["A_o"])], _spring_den(c))


def force_tf_spring_disturbance(params: ActuatorParameters | None = None,
                                op: OperatingPoint | None = None, **coeffs: float
                                ) -> TransferFunction:
    """F_m/(-F_d) of (4.17).

    Parameters
    ----------
    params : ActuatorParameters, optional
        Physical parameters that fill the coefficients through
        :func:`coefficients`; without it every coefficient used must be given.
    op : OperatingPoint, optional
        Operating point of the gains and compliance (needs ``params``; default
        ``operating_point(params, 0.0)``).
    **coeffs : float, SI unit of each coefficient
        Explicit coefficients, overriding those from ``params``: ``K_s``,
        ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o`` (m^3/(Pa s)),
        ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e`` (kg), ``d``,
        ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp`` (m/V),
        ``tau`` (s), ``C_ip`` (m^3/(Pa s), optional, default 0).

    Returns
    -------
    TransferFunction, -
        Measured force per (negated) disturbance force, N/N.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown coefficient name, a missing coefficient, or ``op`` without
        ``params``.
    """
    c = _resolve(_SPRING, params, op, coeffs)
    a = _p(c["C"], c["K_p"])
    if c["C_ip"] != 0.0:
        a = _common_leaky(c, a)[0]
    return TransferFunction(c["k_e"] * a, _spring_den(c))


def force_plant(params: ActuatorParameters | None = None, op: OperatingPoint | None = None,
                **coeffs: float) -> TransferFunction:
    """P(s) = F_m/U of (4.18)-(4.19): ``k_sp / (tau s + 1)`` times (4.16), N/V.

    Parameters
    ----------
    params : ActuatorParameters, optional
        Physical parameters that fill the coefficients through
        :func:`coefficients`; without it every coefficient used must be given.
    op : OperatingPoint, optional
        Operating point of the gains and compliance (needs ``params``; default
        ``operating_point(params, 0.0)``).
    **coeffs : float, SI unit of each coefficient
        Explicit coefficients, overriding those from ``params``: ``K_s``,
        ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o`` (m^3/(Pa s)),
        ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e`` (kg), ``d``,
        ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp`` (m/V),
        ``tau`` (s), ``C_ip`` (m^3/(Pa s), optional, default 0).

    Returns
    -------
    TransferFunction, N/V
        Measured force per valve input voltage.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown coefficient name, a missing coefficient, or ``op`` without
        ``params``.
    """
    c = _resolve(_SPRING + ("k_sp", "tau"), params, op, coeffs)
    valve = TransferFunction([c["k_sp"]], [c["tau"], 1.0])
    rest = {k: c[k] for k in _SPRING + ("C_ip",)}
    return valve * force_tf_spring(**rest)


def force_disturbance_plant(params: ActuatorParameters | None = None,
                            op: OperatingPoint | None = None, **coeffs: float
                            ) -> TransferFunction:
    """P_2(s) of (4.20): minus (4.17), the response of F_m to the disturbance F_d.

    Parameters
    ----------
    params : ActuatorParameters, optional
        Physical parameters that fill the coefficients through
        :func:`coefficients`; without it every coefficient used must be given.
    op : OperatingPoint, optional
        Operating point of the gains and compliance (needs ``params``; default
        ``operating_point(params, 0.0)``).
    **coeffs : float, SI unit of each coefficient
        Explicit coefficients, overriding those from ``params``: ``K_s``,
        ``K_s_i``, ``K_s_o`` (m^2/s), ``K_p``, ``K_p_i``, ``K_p_o`` (m^3/(Pa s)),
        ``C`` (m^3/Pa), ``A_i``, ``A_o`` (m^2), ``m_a``, ``m_e`` (kg), ``d``,
        ``d_e``, ``d_s`` (N s/m), ``k_e``, ``k_s`` (N/m), ``k_sp`` (m/V),
        ``tau`` (s), ``C_ip`` (m^3/(Pa s), optional, default 0).

    Returns
    -------
    TransferFunction, -
        Measured force per disturbance force, N/N.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown coefficient name, a missing coefficient, or ``op`` without
        ``params``.
    """
    return -force_tf_spring_disturbance(params, op, **coeffs)
