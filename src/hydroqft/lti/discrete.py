"""Discrete SISO transfer functions (the discretization is :mod:`hydroqft.lti.discretization`).

Coefficient convention: ``b`` / ``a`` in *ascending* powers of ``z^-1``
(``scipy.signal.lfilter`` convention), equal length, ``a[0] == 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import polynomial as P

from hydroqft._deprecated import renamed_attribute
from hydroqft.lti._coeffs import (
    EPS,
    STEADY_RTOL,
    as_coeffs,
    readonly,
    siso_control_tf,
    strip_leading,
)

__all__ = ["DiscreteTransferFunction"]


# --------------------------------------------------------------------------- discrete TF
@dataclass(frozen=True, eq=False)
class DiscreteTransferFunction:
    """Discrete-time SISO filter ``H(z) = B(z^-1) / A(z^-1)``.

    ``b`` and ``a`` hold coefficients of ascending powers of ``z^-1``
    (``b[0] + b[1] z^-1 + ... + b[n] z^-n``), are stored with equal length
    ``n + 1`` (``b`` or ``a`` zero-padded at the end) and are normalised so that
    ``a[0] == 1``.  ``dt`` is the sampling period in seconds.

    State convention (direct form II transposed, the state of
    ``scipy.signal.lfilter``'s ``zi``/``zf``), state vector
    ``z = [z_1, ..., z_n]`` (python index ``z[i-1]``), for every sample ``k``::

        y[k] = b_0 e[k] + z_1
        z_i <- b_i e[k] - a_i y[k] + z_{i+1}     for i = 1 .. n-1
        z_n <- b_n e[k] - a_n y[k]

    where all right-hand sides use the state *before* the update (i.e. update
    in order i = 1, 2, ..., n).  This is the one realization of
    :mod:`hydroqft.lti.realization`, run by its compiled kernel: in floating point
    the middle line is ``(b_i*e[k] - a_i*y[k]) + z_{i+1}``, as in the rig and the C
    export, so :meth:`simulate` agrees with them bit for bit (and with
    ``scipy.signal.lfilter``, which sums ``(z_{i+1} + b_i*e[k]) - a_i*y[k]``, to
    rounding).

    Conditioning note: a single high-order direct-form section with poles
    clustered near ``z = 1`` (high sampling rate) is numerically sensitive --
    e.g. ``B(1)/A(1)`` of the thesis 4th-order Tl at 1 kHz is only good to ~1e-8.

    The vectors returned by :meth:`steady_state`, :meth:`bumpless_state` and
    :meth:`dc_state` are in exactly this convention and are the state *before*
    the first sample is processed.

    Parameters
    ----------
    b : array_like, unit of output per unit of input
        Numerator coefficients in ascending powers of ``z^-1``.
    a : array_like, -
        Denominator coefficients in ascending powers of ``z^-1``; normalised to
        ``a[0] == 1`` (``a[0]`` must not be zero).
    dt : float, optional, s
        Sampling period (default 1).
    """

    b: np.ndarray
    a: np.ndarray
    dt: float = field(default=1.0)

    def __post_init__(self) -> None:
        b = as_coeffs(self.b, "b")
        a = as_coeffs(self.a, "a")
        if not np.any(a):
            raise ValueError("denominator a is identically zero")
        if a[0] == 0:
            raise ValueError("a[0] must be non-zero (non-causal or unnormalised filter)")
        try:
            dt = float(self.dt)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"dt must be a positive number, got {self.dt!r}") from exc
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be finite and > 0, got {self.dt!r}")
        n = max(a.size, b.size)
        b = np.pad(b, (0, n - b.size)) / a[0]
        a = np.pad(a, (0, n - a.size)) / a[0]
        # drop trailing positions where both are zero (keep at least one coefficient)
        while n > 1 and a[n - 1] == 0 and b[n - 1] == 0:
            n -= 1
        object.__setattr__(self, "b", readonly(b[:n]))
        object.__setattr__(self, "a", readonly(a[:n]))
        object.__setattr__(self, "dt", dt)

    @property
    def order(self) -> int:
        """State dimension ``n = len(a) - 1``."""
        return self.a.size - 1

    @property
    def sample_rate(self) -> float:
        """Sample rate 1/dt, Hz."""
        return 1.0 / self.dt

    fs = renamed_attribute("sample_rate", "fs")

    def evaluate(self, z):
        """Evaluate ``H(z)`` at complex ``z`` (scalar or array).

        Parameters
        ----------
        z : complex or array_like of complex, -
            Points of the z-plane.

        Returns
        -------
        complex or ndarray of complex, unit of output per unit of input
            ``B(z^-1) / A(z^-1)``, shaped like ``z``.
        """
        w = 1.0 / np.asarray(z, dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            return P.polyval(w, self.b) / P.polyval(w, self.a)

    __call__ = evaluate

    def freqresp(self, omega):
        """Complex frequency response at ``z = exp(j omega dt)``, ``omega`` in rad/s.

        Parameters
        ----------
        omega : float or array_like, rad/s
            Frequencies (up to the Nyquist frequency pi/dt for a meaningful answer).

        Returns
        -------
        complex or ndarray of complex, unit of output per unit of input
            ``H(exp(j omega dt))``, shaped like ``omega``.
        """
        w = np.exp(-1j * np.asarray(omega, dtype=float) * self.dt)
        with np.errstate(divide="ignore", invalid="ignore"):
            return P.polyval(w, self.b) / P.polyval(w, self.a)

    @property
    def has_unit_pole(self) -> bool:
        """True when ``A(1) == 0`` to rounding (a pole at ``z = 1``: discrete integrator).

        The test is ``|sum(a)| <= 8 (n+1) eps sum|a|`` -- i.e. ``A(1)`` is
        indistinguishable from the rounding noise of the coefficients.  (A
        strict, larger tolerance would misclassify legitimate filters: for a
        Tustin filter ``A(1) ~ prod(p_i dt)``, which is ~1e-8 for the thesis Tl
        at 1 kHz.)  :func:`tustin` stores exact integrators with ``sum(a) == 0``.
        """
        tol = 8.0 * (self.order + 1) * EPS * float(np.sum(np.abs(self.a)))
        return abs(math.fsum(self.a)) <= tol

    def dcgain(self) -> float:
        """``H(1)``; ``inf`` (signed) if the filter has a pole at ``z = 1``.

        Returns
        -------
        float, unit of output per unit of input
            The DC gain ``B(1)/A(1)``.
        """
        bs, as_ = math.fsum(self.b), math.fsum(self.a)
        if self.has_unit_pole:
            if bs == 0:
                return math.nan
            return math.copysign(math.inf, bs)
        return bs / as_

    def gain_resolution(self) -> float:
        """Relative accuracy to which the stored coefficients fix the gain near ``z = 1``.

        Each coefficient is stored to a relative ``eps``, and Horner's rule adds about
        ``(n+1) eps sum|a|`` more, so ``A(1) = sum(a)`` is known only to
        ``(n+2) eps sum|a|``; with poles clustered near ``z = 1`` (a slow filter at a
        high rate) ``|A(1)|`` is small and the gain there is fixed to no better than
        ``rho = (n+2) eps (sum|a|/|A(1)| + sum|b|/|B(1)|)``.  E.g. a 2-pole prefilter
        with poles at 6.5 rad/s sampled at 2 kHz: ``A(1) = 1.5e-5``, ``rho = 2.4e-10``.

        Returns
        -------
        float, -
            ``rho``; ``inf`` with a pole or zero at ``z = 1``.
        """
        bs, as_ = math.fsum(self.b), math.fsum(self.a)
        if bs == 0.0 or as_ == 0.0:
            return math.inf
        return ((self.order + 2) * EPS
                * (float(np.sum(np.abs(self.a))) / abs(as_)
                   + float(np.sum(np.abs(self.b))) / abs(bs)))

    def poles(self) -> np.ndarray:
        """Poles: the roots of ``A`` in the z-plane.

        Returns
        -------
        ndarray of complex, -
            The ``order`` poles.
        """
        return np.roots(self.a)

    def zeros(self) -> np.ndarray:
        """Zeros: the roots of ``B`` in the z-plane.

        Returns
        -------
        ndarray of complex, -
            The finite zeros.
        """
        if not np.any(self.b):
            return np.array([], dtype=complex)
        return np.roots(self.b)

    # ----------------------------------------------------------------- simulation
    def simulate(self, e, zi=None, return_state: bool = False):
        """Run the DF2T difference equation (see class docstring) over input ``e``.

        The rig's kernel (:func:`hydroqft.lti.realization.filter_step`); equal to
        ``scipy.signal.lfilter(b, a, e, zi=zi)`` to rounding.

        Parameters
        ----------
        e : array_like, unit of the input
            Input samples.
        zi : array_like, optional, unit of the output
            Initial state, length ``order``; zeros by default.
        return_state : bool, optional
            Also return the final state.

        Returns
        -------
        y : ndarray, unit of the output
            Output samples, same length as ``e``.
        zf : ndarray, unit of the output
            Final state (only if ``return_state``).
        """
        from hydroqft.lti.realization import df2t_simulate

        e = np.asarray(e, dtype=float)
        if e.ndim != 1:
            raise ValueError("e must be a 1-D array")
        n = self.order
        if zi is not None:
            zi = np.asarray(zi, dtype=float)
            if zi.shape != (n,):
                raise ValueError(f"zi must have shape ({n},), got {zi.shape}")
        y, zf = df2t_simulate(self.b, self.a, e, zi)
        if return_state:
            return y, zf
        return y

    def steady_state(
        self, u0: float, y0: float, search_ulps: int = 1024, rtol: float = STEADY_RTOL
    ) -> np.ndarray:
        """Stationary DF2T state for constant input ``u0`` and constant output ``y0``.

        Mathematically ``z_i = sum_{j>=i} (b_j u0 - a_j y0)``; such a state exists
        only when ``B(1) u0 == A(1) y0`` (to ``rtol`` relative to
        ``sum|b| |u0| + sum|a| |y0|``), otherwise ``ValueError``.

        Floating point: the sums are accumulated from ``j = n`` down in exactly the
        operation order of :meth:`simulate` (``z_i = (b_i*u - a_i*y) + z_{i+1}``,
        ``z_n = b_n*u - a_n*y``, ``y = b_0*u + z_1``;
        :func:`hydroqft.lti.realization.df2t_exact_steady_state`), and the output level is
        nudged by at most ``search_ulps`` ulps (default 1024, i.e. <= 2.3e-13
        relative) from ``y0`` to the nearest value for
        which the state is an *exact* fixed point of that floating-point recursion.
        A kernel that evaluates the documented recursion in this order (no FMA /
        fastmath) then holds the output bit-for-bit constant, which matters for
        filters with repeated poles at ``z = 1``.  If no exact fixed point is found
        the plain sums (exact to rounding) are returned.

        Parameters
        ----------
        u0 : float, unit of the input
            Constant input.
        y0 : float, unit of the output
            Constant output.
        search_ulps : int, optional
            How far (in ulps of ``y0``) to search for an exact fixed point.
        rtol : float, optional, -
            Relative tolerance of the existence condition ``B(1) u0 == A(1) y0``.

        Returns
        -------
        ndarray, unit of the output
            The state ``z`` (length ``order``) before the first sample.

        Raises
        ------
        ValueError
            No stationary state with that input and output.
        """
        u0, y0 = float(u0), float(y0)
        if not (math.isfinite(u0) and math.isfinite(y0)):
            raise ValueError("u0 and y0 must be finite")
        resid = math.fsum(self.b) * u0 - math.fsum(self.a) * y0
        scale = float(np.sum(np.abs(self.b))) * abs(u0) + float(np.sum(np.abs(self.a))) * abs(y0)
        if abs(resid) > rtol * scale:
            raise ValueError(f"no stationary state: B(1)*u0 - A(1)*y0 = {resid:g} != 0")
        if self.order == 0:
            return np.zeros(0)
        from hydroqft.lti.realization import df2t_exact_steady_state, df2t_steady_state

        z = df2t_exact_steady_state(self.b, self.a, u0, y0, search_ulps)
        return df2t_steady_state(self.b, self.a, u0, y0) if z is None else z

    def bumpless_state(self, y0: float) -> np.ndarray:
        """State for which, with zero input, the output stays at ``y0``.

        Requires a pole at ``z = 1`` (``A(1) == 0``); ``z_i = -y0 sum_{j>=i} a_j``
        (see :meth:`steady_state` for the floating-point treatment: the held
        output may differ from ``y0`` by a few ulps).  Used for bumpless transfer
        of integrating controllers.

        Parameters
        ----------
        y0 : float, unit of the output
            Output to hold.

        Returns
        -------
        ndarray, unit of the output
            The state ``z`` (length ``order``) before the first sample.

        Raises
        ------
        ValueError
            The filter has no pole at ``z = 1``.
        """
        if not self.has_unit_pole and float(y0) != 0.0:
            raise ValueError(
                "bumpless_state needs a pole at z = 1 (integrating filter); "
                f"A(1) = {math.fsum(self.a):g}"
            )
        return self.steady_state(0.0, y0)

    def dc_state(self, x0: float) -> np.ndarray:
        """State for constant input ``x0`` with the output at its DC value ``H(1) x0``.

        Requires no pole at ``z = 1``; otherwise ``ValueError``.

        Parameters
        ----------
        x0 : float, unit of the input
            Constant input.

        Returns
        -------
        ndarray, unit of the output
            The state ``z`` (length ``order``) before the first sample.

        Raises
        ------
        ValueError
            The filter has a pole at ``z = 1``.
        """
        if self.has_unit_pole:
            raise ValueError("dc_state is undefined for a filter with a pole at z = 1")
        x0 = float(x0)
        y0 = math.fsum(self.b) / math.fsum(self.a) * x0
        return self.steady_state(x0, y0)

    # ----------------------------------------------------------------- conversions
    def to_control(self):
        """Equivalent discrete ``control.TransferFunction`` (powers of z, same dt).

        Returns
        -------
        control.TransferFunction
            Discrete, coefficients in descending powers of z, ``dt`` in s.
        """
        import control

        return control.tf(self.b, self.a, self.dt)

    @classmethod
    def from_control(cls, sys) -> DiscreteTransferFunction:
        """Build from a discrete SISO ``control.TransferFunction`` with numeric dt.

        Parameters
        ----------
        sys : control.TransferFunction
            Discrete SISO system with a numeric ``dt`` (s).

        Returns
        -------
        DiscreteTransferFunction
            Same filter, coefficients in powers of ``z^-1``.
        """
        import control

        sys = siso_control_tf(sys)
        dt = sys.dt
        if isinstance(dt, bool) or dt is None or dt == 0:
            raise ValueError(f"system must be discrete-time with a numeric dt, got dt={dt!r}")
        num, den = control.tfdata(sys)
        num = strip_leading(as_coeffs(num[0][0], "numerator"))
        den = strip_leading(as_coeffs(den[0][0], "denominator"))
        if num.size > den.size:
            raise ValueError("non-causal discrete system (numerator degree > denominator)")
        num = np.pad(num, (den.size - num.size, 0))
        return cls(num, den, float(dt))


def __getattr__(name: str):
    # tustin and c2d lived here; they are in hydroqft.lti.discretization now
    if name in ("tustin", "c2d"):
        from hydroqft.lti import discretization

        return getattr(discretization, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
