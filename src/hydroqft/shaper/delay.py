"""Rational models of the loop shaper's delay element ``e^{-sT}``.

The Nichols chart, the Bode view and the margins readout use the exact delay
(:meth:`EditableController.freqresp <hydroqft.shaper.controller.EditableController.freqresp>`).
What needs a transfer function gets a rational model, stated on the page:

* the continuous verification (margins, closed-loop stability), the step responses
  and the prefilter band: the Pade approximant of the lowest order (at most
  :data:`MAX_PADE_ORDER`) whose phase is within :data:`PADE_TOL_DEG` of ``-w T`` up to
  the highest verified frequency (:func:`pade_model`);
* the sampled verification: exact (the ZOH members with the delay, as ``[loop] delay``);
* the nonlinear rig, which has no continuous delay: ``N = round(T f_samp)`` first-order
  Pade sections of one sample period each, whose Tustin map is exactly ``z^-N``
  (:func:`sample_delay`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hydroqft.lti.transfer import TransferFunction

__all__ = ["MAX_PADE_ORDER", "PADE_TOL_DEG", "DelayModel", "pade", "pade_model",
           "sample_delay"]

#: highest Pade order used (higher orders have ill-conditioned polynomials)
MAX_PADE_ORDER = 6
#: phase error the Pade order is chosen for, deg
PADE_TOL_DEG = 1.0


def pade(T: float, order: int) -> TransferFunction:
    """The ``[order/order]`` Pade approximant of ``e^{-sT}``.

    Parameters
    ----------
    T : float, s
        Delay (``> 0``).
    order : int
        Order (``>= 1``).

    Returns
    -------
    TransferFunction
        All-pass: unit magnitude, phase ``-w T`` for ``w T`` well below ``order``.
    """
    n = int(order)
    c = [math.factorial(2 * n - k) * math.factorial(n)
         / (math.factorial(2 * n) * math.factorial(k) * math.factorial(n - k)) * T ** k
         for k in range(n + 1)]
    den = np.array(c[::-1])                        # descending powers of s
    num = den * np.array([(-1.0) ** k for k in range(n, -1, -1)])
    return TransferFunction(num / den[-1], den / den[-1])


def _phase_error_deg(T: float, order: int, omega: np.ndarray) -> np.ndarray:
    resp = pade(T, order).freqresp(omega)
    err = np.angle(resp * np.exp(1j * omega * T), deg=True)
    return np.abs(err)


@dataclass(frozen=True)
class DelayModel:
    """A delay and the Pade model the continuous verification uses for it.

    Attributes
    ----------
    delay : float, s
        The delay ``T``.
    order : int
        Pade order (0: no delay).
    max_error_deg : float, deg
        Largest phase error of the model against ``-w T`` up to ``omega_top``.
    omega_top : float, rad/s
        Highest frequency checked.
    accurate_to : float, rad/s
        Highest frequency up to which the error stays within :data:`PADE_TOL_DEG`.
    """

    delay: float
    order: int
    max_error_deg: float
    omega_top: float
    accurate_to: float

    def tf(self) -> TransferFunction:
        """The model (``1`` without a delay).

        Returns
        -------
        TransferFunction
        """
        if self.order == 0:
            return TransferFunction([1.0], [1.0])
        return pade(self.delay, self.order)

    def to_json(self) -> dict:
        """JSON of the page (``delay_s``, ``pade_order``, ``max_error_deg``,
        ``omega_top``, ``accurate_to``).

        Returns
        -------
        dict
        """
        return {"delay_s": self.delay, "pade_order": self.order,
                "max_error_deg": self.max_error_deg, "omega_top": self.omega_top,
                "accurate_to": self.accurate_to}


def pade_model(T: float, omega_top: float) -> DelayModel:
    """The lowest-order Pade model of ``e^{-sT}`` within :data:`PADE_TOL_DEG` up to
    ``omega_top`` (at most :data:`MAX_PADE_ORDER`; its error is then stated).

    Parameters
    ----------
    T : float, s
        Delay (``>= 0``).
    omega_top : float, rad/s
        Highest frequency the model must match.

    Returns
    -------
    DelayModel
    """
    if T <= 0:
        return DelayModel(0.0, 0, 0.0, float(omega_top), math.inf)
    w = np.geomspace(1e-3, omega_top, 400)
    for n in range(1, MAX_PADE_ORDER + 1):
        err = _phase_error_deg(T, n, w)
        if n == MAX_PADE_ORDER or err.max() <= PADE_TOL_DEG:
            bad = np.nonzero(err > PADE_TOL_DEG)[0]
            top = float(w[bad[0] - 1]) if bad.size and bad[0] > 0 else \
                (0.0 if bad.size else float(omega_top))
            return DelayModel(float(T), n, float(err.max()), float(omega_top), top)
    raise AssertionError("unreachable")


def sample_delay(T: float, fs: float) -> tuple[int, TransferFunction]:
    """The delay a loop sampled at ``fs`` can run: ``N = round(T fs)`` whole periods, as
    ``N`` first-order Pade sections of one period ``(1 - s/(2 fs))/(1 + s/(2 fs))``
    (their Tustin map at ``fs`` is exactly ``z^-1`` each).

    Parameters
    ----------
    T : float, s
        Delay.
    fs : float, Hz
        Sample rate.

    Returns
    -------
    N : int
        Whole sample periods.
    sections : TransferFunction
        Their product (``1`` for ``N = 0``).
    """
    n = int(math.floor(T * fs + 0.5))
    num, den = np.array([1.0]), np.array([1.0])
    for _ in range(n):
        num = np.polymul(num, [-0.5 / fs, 1.0])
        den = np.polymul(den, [0.5 / fs, 1.0])
    return n, TransferFunction(num, den)
