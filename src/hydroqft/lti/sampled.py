"""The sampled loop: ZOH plant with a computation delay, the w-plane, the implemented controller.

A controller run by a computer at ``fs`` Hz sees the plant through a zero-order hold
(the DAC holds ``u[k]`` over one period) and, optionally, a computation delay ``tau``
(``u[k]`` reaches the DAC ``tau`` seconds after the sample ``y[k]`` was taken):

* :func:`zoh` (in :mod:`hydroqft.lti.discretization`, re-exported here) is the exact
  discrete equivalent ``P_d(z)`` of ``P(s) e^{-s tau}`` behind
  a zero-order hold (samples of the output at the sample instants, no approximation);
* :func:`w_plane` maps a discrete transfer function to the w-plane of the bilinear map
  ``z = (1 + w T/2) / (1 - w T/2)``: a rational ``P_w(w)`` with
  ``P_w(j nu) = P_d(e^{j omega T})`` at ``nu = (2/T) tan(omega T/2)``, the left half
  w-plane being the inside of the unit circle;
* :func:`implementation` is the one place the discrete controller that runs is made:
  the simulator, the C export, the certificates and the sampled-data verification all
  call it, so they use the same coefficients.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import polynomial as P

from hydroqft.errors import HydroqftError
from hydroqft.lti.discrete import DiscreteTransferFunction
from hydroqft.lti.discretization import check_sample_rate, discretize, zoh
from hydroqft.lti.transfer import TransferFunction, as_transfer_function

__all__ = ["implementation", "nyquist_frequency", "w_plane", "zoh"]


def nyquist_frequency(fs: float) -> float:
    """The Nyquist frequency ``pi fs`` of a loop sampled at ``fs``.

    Parameters
    ----------
    fs : float, Hz
        Sample rate.

    Returns
    -------
    float, rad/s
        ``pi fs`` (628.3 rad/s at 200 Hz).
    """
    return math.pi * float(fs)


def w_plane(d: DiscreteTransferFunction) -> TransferFunction:
    """The w-plane transfer function of a discrete one (inverse of :func:`tustin`).

    With ``z^-1 = (1 - w T/2) / (1 + w T/2)``, ``B(z^-1) / A(z^-1)`` becomes
    ``sum_k b_k (1 - wT/2)^k (1 + wT/2)^(n-k) / sum_k a_k (...)``, rational in ``w``;
    ``tustin(w_plane(d), 1/T)`` is ``d`` again, and ``w_plane(d)(j nu)`` equals
    ``d(e^{j omega T})`` at ``nu = (2/T) tan(omega T/2)``.  The map takes the inside of
    the unit circle to the left half plane, so a closed loop is stable in z iff it is in w.

    Parameters
    ----------
    d : DiscreteTransferFunction
        The discrete system (period ``T = d.dt``, s).

    Returns
    -------
    TransferFunction
        ``H_w(w)``, same unit as ``d``.
    """
    h = 0.5 * d.dt
    n = d.order

    def mapped(c: np.ndarray) -> np.ndarray:
        out = np.zeros(n + 1)
        for k, coef in enumerate(c):
            if coef == 0:
                continue
            term = P.polymul(P.polypow([1.0, -h], k), P.polypow([1.0, h], n - k))
            out[: term.size] += coef * term
        return out[::-1]                      # descending powers of w

    num, den = mapped(np.asarray(d.b, float)), mapped(np.asarray(d.a, float))
    scale = den[np.flatnonzero(den)[0]]
    num, den = num / scale, den / scale
    nz = np.flatnonzero(num)
    num = num[nz[0]:] if nz.size else np.zeros(1)
    return TransferFunction(num, den[np.flatnonzero(den)[0]:])


def _complex_text(p: complex) -> str:
    if abs(p.imag) <= 1e-12 * max(abs(p), 1.0):
        return f"{p.real:.6g}"
    return f"{p.real:.6g}{p.imag:+.6g}j"


def implementation(G: object, fs: float, *, prewarp: float | None = None,
                   what: str = "controller") -> DiscreteTransferFunction:
    """The discrete filter that runs at ``fs``: Tustin of ``G``, refused beyond Nyquist.

    The one function that turns a continuous controller or prefilter into the
    coefficients that are run: the rig (:mod:`hydroqft.sim.closed_loop`), the C export
    (:mod:`hydroqft.controllers.c_export`), the certificates and the sampled-data
    verification (:func:`hydroqft.qft.sampled.verify_sampled`) all call it.  A pole at
    or above the Nyquist frequency ``pi fs`` cannot be represented by a sampled filter
    (Tustin folds it onto the negative real axis, a mode at the Nyquist frequency in
    the control signal): it is refused with one line naming the pole and the fix.

    Parameters
    ----------
    G : TransferFunction or python-control system
        Proper continuous filter (V/N, V/m, or dimensionless for a prefilter).
    fs : float, Hz
        Sample rate.
    prewarp : float, optional, rad/s
        Tustin prewarping frequency below ``pi fs`` (default none: the plain bilinear
        map, which a design made in the w-plane needs to be exact).
    what : str
        Name of the filter in messages.

    Returns
    -------
    DiscreteTransferFunction
        ``b``/``a`` in ascending powers of ``z^-1``, ``dt = 1/fs``.

    Raises
    ------
    hydroqft.errors.HydroqftError
        ``G`` is improper, the sample rate is bad, or a pole has ``|p| >= pi fs``.
    """
    fs = check_sample_rate(fs, what)
    tf = as_transfer_function(G, what)
    if not tf.is_proper:
        raise HydroqftError(f"{what} is improper (more zeros than poles); it cannot be "
                            "implemented: add poles below the Nyquist frequency")
    wn = nyquist_frequency(fs)
    poles = tf.poles()
    bad = [complex(p) for p in poles if abs(p) >= wn * (1.0 - 1e-12)]
    if bad:
        p = max(bad, key=abs)
        raise HydroqftError(
            f"{what} pole at {_complex_text(p)} rad/s (|p| = {abs(p):.6g}) is at or above "
            f"the Nyquist frequency {wn:.6g} rad/s of the {fs:g} Hz loop and cannot be "
            f"sampled; redesign it with its corners below {0.5 * wn:.6g} rad/s "
            "([controller] corner_fraction x upper_frequency) or raise the sample rate")
    return discretize(tf, fs, "tustin", prewarp, what=what)
