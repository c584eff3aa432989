"""Discretization of continuous SISO systems: one entry point, :func:`discretize`.

Modelled on python-control's ``sample_system(sys, Ts, method=...)``, with the sample
rate in Hz::

    discretize(sys, sample_rate, method="tustin" | "zoh" | "foh" | "matched",
               prewarp=None, delay=0.0)

returns a :class:`~hydroqft.lti.DiscreteTransferFunction` (``b``/``a`` in ascending
powers of ``z^-1``, ``dt = 1/sample_rate``):

* ``"tustin"``: the bilinear map ``s = c (1 - z^-1)/(1 + z^-1)``, ``c = 2 sample_rate``
  or prewarped at ``prewarp`` (rad/s); exact integrators land exactly on ``z = 1``.  The
  coefficients the rig, the certificates and the C export run
  (:func:`hydroqft.lti.implementation` adds the Nyquist check).
* ``"zoh"``: zero-order hold, exact for an input held over each period, optionally
  behind a computation delay (``delay`` in s: whole periods become ``z^-N``, the
  fraction a state); from :func:`hydroqft.lti.zoh_matrices`.
* ``"foh"``: first-order (triangle) hold, exact for an input linear between samples;
  from :func:`hydroqft.lti.foh_matrices`.
* ``"matched"``: matched pole-zero map ``z = e^{s T}`` of every finite pole and zero,
  zeros at infinity to ``z = -1``, gain matched at DC (see :func:`discretize`).

:func:`tustin`, :func:`c2d` and :func:`zoh` are the older entry points; they call the
same code and return the same coefficients as before.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import polynomial as P

from hydroqft.errors import HydroqftError
from hydroqft.lti._coeffs import trailing_zeros
from hydroqft.lti.discrete import DiscreteTransferFunction
from hydroqft.lti.hold import foh_matrices, zoh_matrices
from hydroqft.lti.transfer import TransferFunction, as_transfer_function

__all__ = ["METHODS", "c2d", "check_sample_rate", "discretize", "tustin", "tustin_matrices",
           "zoh"]

#: Methods of :func:`discretize`.
METHODS = ("tustin", "zoh", "foh", "matched")


# --------------------------------------------------------------------------- entry point
def discretize(sys: object, sample_rate: float, method: str = "tustin",
               prewarp: float | None = None, delay: float = 0.0, *,
               what: str = "discretize") -> DiscreteTransferFunction:
    """Discretize a proper continuous SISO system at ``sample_rate``.

    Parameters
    ----------
    sys : TransferFunction, control.TransferFunction, control.StateSpace or float
        Continuous SISO system (anything :func:`hydroqft.lti.as_transfer_function`
        accepts); proper.
    sample_rate : float, Hz
        Sample rate, finite and > 0 (period ``dt = 1/sample_rate``).
    method : {"tustin", "zoh", "foh", "matched"}, optional
        ``"tustin"`` (default): bilinear map, the coefficients the rig and the C export
        run.  ``"zoh"``: zero-order hold (bit-identical to
        ``scipy.signal.cont2discrete(..., method="zoh")`` without a delay).
        ``"foh"``: first-order (triangle) hold, ``x[k+1] = A_d x[k] + B_0 u[k] +
        B_1 u[k+1]`` realized with the state ``x - B_1 u``.  ``"matched"``: every finite
        pole and zero ``s_i`` maps to ``e^{s_i dt}``, the relative degree's zeros at
        infinity to ``z = -1``, poles and zeros at ``s = 0`` to factors
        ``(z - 1)/dt``, and the gain makes the discrete DC value of the rest equal
        the continuous one (the thesis's normalized-form gain is kept).
    prewarp : float, optional, rad/s
        Tustin only: frequency below Nyquist ``pi sample_rate`` where the discrete
        response equals the continuous one.
    delay : float, optional, s
        Zero-order hold only: computation (input) delay ``>= 0``.
    what : str, optional
        Name of the system in error messages.

    Returns
    -------
    DiscreteTransferFunction
        ``b``/``a`` in ascending powers of ``z^-1``, ``dt = 1/sample_rate``.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An unknown method, a bad sample rate, ``prewarp`` or ``delay`` (or one given with
        a method it does not apply to), or an improper or non-SISO system.

    Examples
    --------
    >>> from hydroqft.lti import TransferFunction, discretize
    >>> d = discretize(TransferFunction([10.0], [1.0, 10.0]), 100.0, method="zoh")
    >>> bool(abs(d.a[1] + np.exp(-0.1)) < 1e-15)
    True
    """
    fs = check_sample_rate(sample_rate, what)
    return _discretize(sys, 1.0 / fs, fs, method, prewarp, delay, what)


def check_sample_rate(fs: object, what: str) -> float:
    """``fs`` as a float sample rate (Hz), else a HydroqftError naming ``what``.

    Parameters
    ----------
    fs : object
        The sample rate to check, Hz.
    what : str
        Name for the message.

    Returns
    -------
    float, Hz
        The sample rate, finite and > 0.
    """
    if isinstance(fs, bool) or not isinstance(fs, int | float | np.floating):
        raise HydroqftError(f"{what}: the sample rate must be a number of Hz, got "
                            f"{type(fs).__name__}")
    fs = float(fs)
    if not (math.isfinite(fs) and fs > 0):
        raise HydroqftError(f"{what}: the sample rate must be finite and > 0 Hz, got {fs!r}")
    return fs


def _period(dt: object, what: str) -> float:
    if isinstance(dt, bool) or not isinstance(dt, int | float | np.floating):
        raise HydroqftError(f"{what}: dt must be a number of seconds, got {type(dt).__name__}")
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise HydroqftError(f"{what}: dt must be finite and > 0 s, got {dt!r}")
    return dt


def _discretize(sys: object, dt: float, fs: float, method: str, prewarp: float | None,
                delay: float, what: str) -> DiscreteTransferFunction:
    """The methods at period ``dt`` (Tustin uses ``fs``; the callers pass both as their
    old entry points computed them, so the coefficients stay bit-identical)."""
    if method not in METHODS:
        raise HydroqftError(f"{what}: unknown method {method!r}; use one of "
                            f"{', '.join(METHODS)}")
    delay = float(delay)
    if not (math.isfinite(delay) and delay >= 0):
        raise HydroqftError(f"{what}: the delay must be finite and >= 0 s, got {delay!r}")
    if prewarp is not None and method != "tustin":
        raise HydroqftError(f"{what}: prewarp applies to method='tustin' only")
    if delay and method != "zoh":
        raise HydroqftError(f"{what}: a delay applies to method='zoh' only")
    tf = as_transfer_function(sys, f"{what}: sys")
    if not tf.is_proper:
        raise HydroqftError(f"{what}: the system is improper (more zeros than poles); "
                            "add poles above the Nyquist frequency")
    if method == "tustin":
        try:
            b, a = _bilinear(tf, fs, prewarp)
        except ValueError as exc:
            raise HydroqftError(f"{what}: {exc}") from None
        return DiscreteTransferFunction(b, a, dt)
    num, den = tf.num_coeffs, tf.den_coeffs
    if tf.den_degree == 0:
        if delay:
            return _delayed_zoh(tf, dt, delay)
        return DiscreteTransferFunction([num[-1] / den[-1]], [1.0], dt)
    if method == "zoh":
        return _delayed_zoh(tf, dt, delay) if delay else _zoh(tf, dt)
    if method == "foh":
        return _foh(tf, dt)
    return _matched(tf, dt)


# --------------------------------------------------------------------------- methods
def _bilinear(tf: TransferFunction, fs: float,
              prewarp: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Tustin coefficients (b, a) in ``w = z^-1``, ``a[0] = 1``; ValueError on a bad
    prewarp or a singular map.

    ``B(w) = sum_k num_k c^(k-n) (1-w)^k (1+w)^(n-k)`` (same for A with den_k), ``n``
    the denominator degree.  Exact continuous integrators (trailing zero coefficients of
    ``den``) become exact ``(1 - w)`` factors: the other denominator factor is rounded
    to a grid of a few ulps so that the product is exact, hence ``sum(a) == 0.0``.
    """
    dt = 1.0 / fs
    if prewarp is None:
        c = 2.0 * fs
    else:
        wp = float(prewarp)
        if not (math.isfinite(wp) and 0 < wp < math.pi * fs):
            raise ValueError(f"prewarp must be in (0, pi*fs) = (0, {math.pi * fs:g}) rad/s")
        c = wp / math.tan(wp * dt / 2.0)
    n = tf.den_degree
    kint = trailing_zeros(tf.den_coeffs)  # exact integrators -> exact (1 - z^-1) factors

    def mapped(desc: np.ndarray, drop: int) -> np.ndarray:
        # sum_k coef_k c^(k-n) (1-w)^(k-drop) (1+w)^(n-k); terms with k < drop are zero
        asc = desc[::-1]
        out = np.zeros(n - drop + 1)
        for k, coef in enumerate(asc):
            if coef == 0:
                continue
            term = P.polymul(P.polypow([1.0, -1.0], k - drop), P.polypow([1.0, 1.0], n - k))
            out[: term.size] += coef * c ** (k - n) * term
        return out

    b = mapped(tf.num_coeffs, 0)
    a_rest = mapped(tf.den_coeffs, kint)
    a0 = a_rest[0]
    if a0 == 0:
        raise ValueError(f"tustin map is singular: denominator has a root at s = {c:g}")
    b = b / a0
    a_rest = a_rest / a0
    if kint:
        # Put the integrator poles *exactly* at z = 1: quantise the remaining factor to
        # a power-of-two grid fine enough (a few ulps) that multiplying by (1 - w)^kint
        # is exact in floating point.  Then sum(a) == 0 (and the derivative conditions)
        # hold exactly for the stored coefficients, so bumpless_state() does not drift.
        bound = float(np.max(np.abs(a_rest))) * 2.0**kint * a_rest.size
        q = 2.0 ** (math.ceil(math.log2(bound)) - 52)
        a = np.round(a_rest / q) * q
        a[0] = 1.0
        for _ in range(kint):
            a = np.concatenate([a, [0.0]]) - np.concatenate([[0.0], a])
    else:
        a = a_rest
    return b, a


def _zoh(tf: TransferFunction, dt: float) -> DiscreteTransferFunction:
    from scipy import signal

    A, B, C, D = signal.tf2ss(tf.num_coeffs, tf.den_coeffs)
    Ad, Bd = zoh_matrices(A, B, dt)
    b, a = signal.ss2tf(Ad, Bd, C, D)
    return DiscreteTransferFunction(b[0], a, dt)


def _delayed_zoh(tf: TransferFunction, dt: float, delay: float) -> DiscreteTransferFunction:
    """ZOH of ``P(s) e^{-s delay}``: ``delay = N dt + tau_f`` with ``tau_f`` in ``[0, dt)``;
    over one period the held input is ``u[k-1]`` for ``tau_f`` s, then ``u[k]``, so
    ``x[k+1] = A_d x[k] + G_1 u[k-1] + G_0 u[k]`` with the previous input as a state."""
    n_whole = int(math.floor(delay / dt + 1e-9))
    frac = delay - n_whole * dt
    if frac <= 1e-9 * dt:
        frac = 0.0
    num, den = tf.num_coeffs, tf.den_coeffs
    if frac == 0.0:
        base = (DiscreteTransferFunction([num[-1] / den[-1]], [1.0], dt)
                if tf.den_degree == 0 else _zoh(tf, dt))
        b, a = np.asarray(base.b), np.asarray(base.a)
    elif tf.den_degree == 0:
        # a static gain sees u[k-1] at the sample instant
        b, a = np.array([0.0, num[-1] / den[-1]]), np.array([1.0, 0.0])
    else:
        from scipy import signal

        A, B, C, D = signal.tf2ss(num, den)
        E0, G0 = zoh_matrices(A, B, dt - frac)
        E1, I1 = zoh_matrices(A, B, frac)
        n = A.shape[0]
        Aa = np.zeros((n + 1, n + 1))
        Aa[:n, :n] = E0 @ E1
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


def _foh(tf: TransferFunction, dt: float) -> DiscreteTransferFunction:
    from scipy import signal

    A, B, C, D = signal.tf2ss(tf.num_coeffs, tf.den_coeffs)
    Ad, B0, B1 = foh_matrices(A, B, dt)
    # state w = x - B1 u: w[k+1] = Ad w[k] + (Ad B1 + B0) u[k],  y = C w + (C B1 + D) u
    b, a = signal.ss2tf(Ad, Ad @ B1 + B0, C, C @ B1 + D)
    return DiscreteTransferFunction(b[0], a, dt)


def _matched(tf: TransferFunction, dt: float) -> DiscreteTransferFunction:
    num, den = tf.num_coeffs, tf.den_coeffs
    kz, kp = trailing_zeros(num), trailing_zeros(den)
    num_rest, den_rest = num[: num.size - kz], den[: den.size - kp]
    zd = np.exp(np.roots(num_rest) * dt) if num_rest.size > 1 else np.zeros(0)
    pd = np.exp(np.roots(den_rest) * dt) if den_rest.size > 1 else np.zeros(0)
    relative = tf.den_degree - tf.num_degree
    nz = np.real(np.poly(np.concatenate([zd, -np.ones(relative)])))   # descending in z
    dz = np.real(np.poly(pd))
    gain = float(num_rest[-1] / den_rest[-1]) * np.sum(dz) / np.sum(nz)
    b = gain * dt ** (kp - kz) * np.polymul(np.poly(np.ones(kz)), nz)    # (z - 1)^kz
    a = np.polymul(np.poly(np.ones(kp)), dz)
    # equal degree n in z: descending powers of z are ascending powers of z^-1
    return DiscreteTransferFunction(b, a, dt)


# --------------------------------------------------------------------------- state space
def tustin_matrices(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: float,
                    dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Tustin (bilinear) map of a state-space realization: the same transfer function
    as ``discretize(..., method="tustin")``, computed without polynomial roots.

    ``M = (I - A dt/2)^-1``, ``A_d = M (I + A dt/2)``, ``B_d = M B dt``, ``C_d = C M``,
    ``D_d = D + C M B dt/2``.

    Parameters
    ----------
    A : ndarray, 1/s
        (n, n) state matrix (n may be 0).
    B : ndarray
        (n, 1) input matrix.
    C : ndarray
        (1, n) output matrix.
    D : float
        Feedthrough.
    dt : float, s
        Sampling period.

    Returns
    -------
    tuple
        ``(A_d, B_d, C_d, D_d)``; the inputs unchanged when n = 0.
    """
    n = A.shape[0]
    if not n:
        return A, B, C, D
    M = np.linalg.inv(np.eye(n) - 0.5 * dt * A)
    return (M @ (np.eye(n) + 0.5 * dt * A), M @ B * dt, C @ M,
            D + (C @ M @ B).item() * 0.5 * dt)


# --------------------------------------------------------------------------- old entries
def tustin(
    tf: TransferFunction, fs: float, prewarp: float | None = None
) -> DiscreteTransferFunction:
    """Bilinear (Tustin) discretisation: ``discretize(tf, fs, "tustin", prewarp)``.

    Parameters
    ----------
    tf : TransferFunction
        The proper continuous system (unit of output per unit of input).
    fs : float, Hz
        Sample rate.
    prewarp : float, optional, rad/s
        Frequency at which the discrete and continuous responses agree
        exactly; below the Nyquist frequency ``pi*fs``.

    Returns
    -------
    DiscreteTransferFunction, unit of output per unit of input
        The discrete filter, ``dt = 1/fs``.

    Raises
    ------
    ValueError
        ``tf`` is improper, ``fs`` is not a positive number, or ``prewarp`` is
        not in (0, pi*fs).
    """
    if not isinstance(tf, TransferFunction):
        raise TypeError(f"tustin expects a TransferFunction, got {type(tf).__name__}")
    try:
        fs = float(fs)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"fs must be a positive number, got {fs!r}") from exc
    if not (math.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be finite and > 0, got {fs}")
    if not tf.is_proper:
        raise ValueError("tustin requires a proper transfer function")
    return discretize(tf, fs, "tustin", prewarp, what="tustin")


def c2d(
    sys: object, dt: float, method: str = "tustin", prewarp: float | None = None
) -> DiscreteTransferFunction:
    """Discretize at sampling period ``dt``: :func:`discretize` at ``1/dt`` Hz, period ``dt``.

    Parameters
    ----------
    sys : TransferFunction, control.TransferFunction, control.StateSpace or float
        Continuous SISO system; proper.
    dt : float, s
        Sampling period, finite and > 0 (the hold methods use it as given).
    method : {"tustin", "zoh", "foh", "matched"}, optional
        As :func:`discretize`.
    prewarp : float, rad/s, optional
        Tustin only.

    Returns
    -------
    DiscreteTransferFunction
        ``b``/``a`` in ascending powers of ``z^-1``, period ``dt``.

    Raises
    ------
    hydroqft.errors.HydroqftError
        As :func:`discretize`, with a bad ``dt``.
    """
    dt = _period(dt, "c2d")
    return _discretize(sys, dt, 1.0 / dt, method, prewarp, 0.0, "c2d")


def zoh(sys: object, dt: float, delay: float = 0.0) -> DiscreteTransferFunction:
    """Exact zero-order-hold equivalent of ``P(s) e^{-s delay}`` at period ``dt``:
    ``discretize(sys, 1/dt, "zoh", delay=delay)`` with the period ``dt`` as given.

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
    dt = _period(dt, "c2d")
    return _discretize(sys, dt, 1.0 / dt, "zoh", None, delay, "zoh")
