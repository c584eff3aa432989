"""The sampled loop: ZOH plant with a computation delay, the w-plane, the implemented controller.

A controller run by a computer at ``fs`` Hz sees the plant through a zero-order hold
(the DAC holds ``u[k]`` over one period) and, optionally, a computation delay ``tau``
(``u[k]`` reaches the DAC ``tau`` seconds after the sample ``y[k]`` was taken):

* :func:`zoh` is the exact discrete equivalent ``P_d(z)`` of ``P(s) e^{-s tau}`` behind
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
from hydroqft.lti.discrete import DiscreteTransferFunction, c2d, tustin
from hydroqft.lti.hold import zoh_matrices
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


def _rate(fs: object, what: str) -> float:
    if isinstance(fs, bool) or not isinstance(fs, int | float | np.floating):
        raise HydroqftError(f"{what}: the sample rate must be a number of Hz, got "
                            f"{type(fs).__name__}")
    fs = float(fs)
    if not (math.isfinite(fs) and fs > 0):
        raise HydroqftError(f"{what}: the sample rate must be finite and > 0 Hz, got {fs!r}")
    return fs


def zoh(sys: object, dt: float, delay: float = 0.0) -> DiscreteTransferFunction:
    """Exact zero-order-hold equivalent of ``P(s) e^{-s delay}`` at period ``dt``.

    The delay is split into whole periods ``N dt`` (a factor ``z^-N``) and a fraction
    ``tau_f`` in ``[0, dt)``: over one period the held input is ``u[k-1]`` for
    ``tau_f`` seconds, then ``u[k]``, which gives ``x[k+1] = A_d x[k] + G_1 u[k-1] +
    G_0 u[k]`` with ``G_0 = int_0^{dt-tau_f} e^{A s} ds B`` and ``G_1 = e^{A (dt-tau_f)}
    int_0^{tau_f} e^{A s} ds B`` (both from :func:`hydroqft.lti.zoh_matrices`); the
    previous input becomes a state.  Without a delay this is :func:`c2d` with
    ``method="zoh"``, bit for bit.

    Parameters
    ----------
    sys : TransferFunction or python-control system
        Proper continuous SISO plant (e.g. N/V or m/V).
    dt : float, s
        Sampling period.
    delay : float, s
        Computation (input) delay, ``>= 0``.

    Returns
    -------
    DiscreteTransferFunction
        ``P_d`` in ascending powers of ``z^-1``, period ``dt``.

    Raises
    ------
    hydroqft.errors.HydroqftError
        A bad period or delay, or an improper system.

    Examples
    --------
    First-order lag ``a/(s + a)``: pole ``e^{-a dt}``, gain ``1 - e^{-a dt}``.

    >>> from hydroqft.lti import TransferFunction
    >>> d = zoh(TransferFunction([2.0], [1.0, 2.0]), 0.1)
    >>> bool(np.isclose(d.poles()[0], np.exp(-0.2)))
    True
    """
    delay = float(delay)
    if not (math.isfinite(delay) and delay >= 0):
        raise HydroqftError(f"zoh: the delay must be finite and >= 0 s, got {delay!r}")
    if delay == 0.0:
        return c2d(sys, dt, method="zoh")
    base = c2d(sys, dt, method="zoh")          # validates sys and dt
    dt = base.dt
    n_whole = int(math.floor(delay / dt + 1e-9))
    frac = delay - n_whole * dt
    if frac <= 1e-9 * dt:
        frac = 0.0
    if frac == 0.0:
        b, a = np.asarray(base.b), np.asarray(base.a)
    else:
        from scipy import signal

        tf = as_transfer_function(sys, "zoh: sys")
        num, den = tf.num_coeffs, tf.den_coeffs
        if tf.den_degree == 0:
            # a static gain sees u[k-1] at the sample instant
            b, a = np.array([0.0, num[-1] / den[-1]]), np.array([1.0, 0.0])
        else:
            A, B, C, D = signal.tf2ss(num, den)
            E0, G0 = zoh_matrices(A, B, dt - frac)
            E1, I1 = zoh_matrices(A, B, frac)
            n = A.shape[0]
            Ad = E0 @ E1
            Aa = np.zeros((n + 1, n + 1))
            Aa[:n, :n] = Ad
            Aa[:n, n:] = E0 @ I1
            Ba = np.zeros((n + 1, 1))
            Ba[:n] = G0
            Ba[n, 0] = 1.0
            Ca = np.concatenate([np.atleast_2d(C), np.atleast_2d(D)], axis=1)
            bb, a = signal.ss2tf(Aa, Ba, Ca, np.zeros((1, 1)))
            b = bb[0]
    if n_whole:
        b = np.concatenate([np.zeros(n_whole), b])
        a = np.concatenate([a, np.zeros(n_whole)])
    return DiscreteTransferFunction(b, a, dt)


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
    fs = _rate(fs, what)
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
    try:
        return tustin(tf, fs, prewarp)
    except ValueError as exc:
        raise HydroqftError(f"{what}: {exc}") from None
