"""Acceptable plant outputs of the model-based method (Niksefat 2002, Secs. 4.2.2 and 5.1).

Each generator returns the acceptable output y_a(t) = L^-1[(k/s) T(s)] and its time
derivatives (the step responses of k T(s), k s T(s), k s^2 T(s), ...), which the inverse
model (:mod:`hydroqft.plant.inverse`) needs:

* force tracking (4.37)-(4.38):   T = 1 / ((1 + s/a)(1 + 9.6 s/50 + s^2/50))
* force disturbance (4.47)-(4.48): T = s / ((1 + s/1000)(1 + 2 xi s/100 + s^2/100^2))
* position tracking (5.1)-(5.2):  T as in (4.38)
* position disturbance (5.10)-(5.11): T = 1e-4 s / ((1 + s/1000)(1 + 2 xi s/50 + s^2/50^2))

Derivatives of order up to the relative degree of T are available (3 for the tracking
sets, 2 for the disturbance sets); all vanish at t = 0 except the highest one, which
jumps there.
"""

from __future__ import annotations

import numpy as np

from hydroqft.lti import TransferFunction

#: Parameter ranges printed in the thesis.
FORCE_GAIN_RANGE = (500.0, 1000.0)              # k of (4.37), N
FORCE_POLE_RANGE = (5.0, 25.0)                  # a of (4.38), rad/s
FORCE_DISTURBANCE_GAIN_RANGE = (0.0, 27.0)      # k of (4.47)
FORCE_DISTURBANCE_DAMPING_RANGE = (1.0, 1.3)    # xi of (4.48)
POSITION_GAIN_RANGE = (0.001, 0.05)             # k of (5.1), m
POSITION_POLE_RANGE = (5.0, 25.0)               # a of (5.2), rad/s
POSITION_DISTURBANCE_GAIN_RANGE = (-1.6, 1.6)   # k of (5.10)
POSITION_DISTURBANCE_DAMPING_RANGE = (1.3, 1.7)  # xi of (5.11)


def tracking_shape(a: float) -> TransferFunction:
    """T(s) of (4.38) / (5.2): unit DC gain, 1 s settling, < 5 % overshoot.

    Parameters
    ----------
    a : float, rad/s
        Real pole of (4.38), ``T = 1 / ((1 + s/a)(1 + 9.6 s/50 + s^2/50))``.

    Returns
    -------
    TransferFunction, -
        The shape T(s).
    """
    den = np.polymul([1.0 / a, 1.0], [1.0 / 50.0, 9.6 / 50.0, 1.0])
    return TransferFunction([1.0], den)


def disturbance_shape(xi: float, wn: float, gain: float = 1.0) -> TransferFunction:
    """T(s) = gain s / ((1 + s/1000)(1 + 2 xi s/wn + s^2/wn^2)) of (4.48) / (5.11).

    Parameters
    ----------
    xi : float, -
        Damping ratio.
    wn : float, rad/s
        Natural frequency (100 in (4.48), 50 in (5.11)).
    gain : float, optional, -
        Numerator gain (1 in (4.48), 1e-4 in (5.11)), multiplying ``s``.

    Returns
    -------
    TransferFunction, s (times the unit of ``gain``)
        The shape T(s).
    """
    den = np.polymul([1.0 / 1000.0, 1.0], [1.0 / wn**2, 2.0 * xi / wn, 1.0])
    return TransferFunction([gain, 0.0], den)


def step_derivatives(tf: TransferFunction, k: float, t, order: int = 2
                     ) -> tuple[np.ndarray, ...]:
    """(y, y', ..., y^(order)) of y = L^-1[(k/s) tf(s)] at times ``t`` (y = 0 for t < 0).

    Parameters
    ----------
    tf : TransferFunction, unit of y per unit of k
        Shape T(s).
    k : float, unit of the step
        Step amplitude.
    t : array_like, s
        Sample times.
    order : int, optional
        Highest derivative, at most the relative degree of ``tf`` (default 2).

    Returns
    -------
    tuple of ndarray, unit of y, unit of y/s, ...
        ``order + 1`` arrays shaped like ``t``.

    Raises
    ------
    ValueError
        ``order`` exceeds the relative degree of ``tf``.
    """
    rel = tf.den_degree - tf.num_degree
    if not 0 <= order <= rel:
        raise ValueError(f"order = {order}: derivatives up to {rel} (the relative degree) "
                         "exist as functions")
    t = np.asarray(t, dtype=float)
    out = []
    num = np.asarray(tf.num_coeffs, dtype=float)
    for _ in range(order + 1):
        out.append(k * TransferFunction(num, tf.den_coeffs).step(t))
        num = np.append(num, 0.0)   # multiply by s
    return tuple(out)


def _check(name: str, value: float, rng: tuple[float, float]) -> None:
    if not np.isfinite(value):
        raise ValueError(f"{name} = {value} must be finite")
    if name in ("a", "xi") and value <= 0:
        raise ValueError(f"{name} = {value} must be positive (thesis range {rng})")


def force_acceptable(k: float, a: float, t, order: int = 2) -> tuple[np.ndarray, ...]:
    """Acceptable contact force (4.37)-(4.38), N, and derivatives up to ``order`` (<= 3).

    Parameters
    ----------
    k : float, N
        Gain k of (4.37), positive (the thesis's range is
        :data:`FORCE_GAIN_RANGE`).
    a : float, rad/s
        Real pole a of (4.38).
    t : array_like, s
        Sample times (y = 0 for t < 0).
    order : int, optional
        Highest derivative returned, at most 3 (default 2).

    Returns
    -------
    tuple of ndarray, N, N/s, ...
        ``(y_a, y_a', ..., y_a^(order))`` at ``t``.

    Raises
    ------
    ValueError
        ``k`` or the shape parameter is not finite or not positive, or
        ``order`` exceeds 3.
    """
    _check("k", k, FORCE_GAIN_RANGE)
    _check("a", a, FORCE_POLE_RANGE)
    return step_derivatives(tracking_shape(a), k, t, order)


def force_disturbance_acceptable(k: float, xi: float, t, order: int = 2
                                 ) -> tuple[np.ndarray, ...]:
    """Acceptable force response to a disturbance (4.47)-(4.48), and derivatives (<= 2).

    Parameters
    ----------
    k : float, N s
        Gain k of (4.47), positive (the thesis's range is
        :data:`FORCE_DISTURBANCE_GAIN_RANGE`).
    xi : float, -
        Damping ratio of (4.48).
    t : array_like, s
        Sample times (y = 0 for t < 0).
    order : int, optional
        Highest derivative returned, at most 2 (default 2).

    Returns
    -------
    tuple of ndarray, N, N/s, ...
        ``(y_a, y_a', ..., y_a^(order))`` at ``t``.

    Raises
    ------
    ValueError
        ``k`` or the shape parameter is not finite or not positive, or
        ``order`` exceeds 2.
    """
    _check("k", k, FORCE_DISTURBANCE_GAIN_RANGE)
    _check("xi", xi, FORCE_DISTURBANCE_DAMPING_RANGE)
    return step_derivatives(disturbance_shape(xi, 100.0), k, t, order)


def position_acceptable(k: float, a: float, t, order: int = 2) -> tuple[np.ndarray, ...]:
    """Acceptable free-space position (5.1)-(5.2), m, and derivatives up to ``order`` (<= 3).

    Parameters
    ----------
    k : float, m
        Gain k of (5.1), positive (the thesis's range is
        :data:`POSITION_GAIN_RANGE`).
    a : float, rad/s
        Real pole a of (5.2).
    t : array_like, s
        Sample times (y = 0 for t < 0).
    order : int, optional
        Highest derivative returned, at most 3 (default 2).

    Returns
    -------
    tuple of ndarray, m, m/s, ...
        ``(y_a, y_a', ..., y_a^(order))`` at ``t``.

    Raises
    ------
    ValueError
        ``k`` or the shape parameter is not finite or not positive, or
        ``order`` exceeds 3.
    """
    _check("k", k, POSITION_GAIN_RANGE)
    _check("a", a, POSITION_POLE_RANGE)
    return step_derivatives(tracking_shape(a), k, t, order)


def position_disturbance_acceptable(k: float, xi: float, t, order: int = 2
                                    ) -> tuple[np.ndarray, ...]:
    """Acceptable position response to a disturbance (5.10)-(5.11), m, and derivatives.

    Parameters
    ----------
    k : float, m s (with the 1e-4 of (5.11) read as 1/s)
        Gain k of (5.10), positive (the thesis's range is
        :data:`POSITION_DISTURBANCE_GAIN_RANGE`).
    xi : float, -
        Damping ratio of (5.11).
    t : array_like, s
        Sample times (y = 0 for t < 0).
    order : int, optional
        Highest derivative returned, at most 2 (default 2).

    Returns
    -------
    tuple of ndarray, m, m/s, ...
        ``(y_a, y_a', ..., y_a^(order))`` at ``t``.

    Raises
    ------
    ValueError
        ``k`` or the shape parameter is not finite or not positive, or
        ``order`` exceeds 2.
    """
    _check("k", k, POSITION_DISTURBANCE_GAIN_RANGE)
    _check("xi", xi, POSITION_DISTURBANCE_DAMPING_RANGE)
    return step_derivatives(disturbance_shape(xi, 50.0, 1e-4), k, t, order)
