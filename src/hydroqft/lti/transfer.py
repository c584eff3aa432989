"""Continuous and discrete SISO transfer functions in Niksefat's "normalized form".

The thesis (Niksefat 2002) writes controllers, pre-filters and tracking bounds as

    G(s) = k s^-i (s/z1 + 1)...(s^2/wz^2 + 2 zeta_z s/wz + 1)...
                / [(s/p1 + 1)...(s^2/wn^2 + 2 zeta s/wn + 1)...]

i.e. every non-origin factor has unit DC value and the scalar ``k`` is the
"gain" (the low-frequency asymptote coefficient).  :func:`normalized` builds a
:class:`TransferFunction` from that description and
:meth:`TransferFunction.to_normalized` recovers it.

:class:`TransferFunction` is a ``control.TransferFunction`` (python-control),
so python-control's functions accept it as it is (``docs/lti.md``).

Coefficient conventions
-----------------------
* :class:`TransferFunction`: ``num_coeffs`` / ``den_coeffs`` (1-D) in *descending*
  powers of ``s`` (numpy/scipy convention); ``num`` / ``den`` are python-control's
  nested lists.
* :class:`~hydroqft.lti.discrete.DiscreteTransferFunction` (in ``discrete.py``):
  ``b`` / ``a`` in *ascending* powers of ``z^-1`` (``scipy.signal.lfilter``
  convention), equal length, ``a[0] == 1``.
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np
from numpy.typing import ArrayLike

from hydroqft.lti._coeffs import (
    as_coeffs,
    is_real_scalar,
    readonly,
    siso_control_tf,
    strip_leading,
    trailing_zeros,
)
from hydroqft.lti.hold import uniform_step_response, zoh_matrices
from hydroqft.lti.normalized import NormalizedForm, normalized, normalized_form

__all__ = [
    "NormalizedForm",
    "TransferFunction",
    "as_transfer_function",
    "is_control_system",
    "normalized",
]

# --------------------------------------------------------------------------- continuous TF
def _is_continuous(sys: control.InputOutputSystem) -> bool:
    """Continuous (``dt == 0``) or unspecified (``dt is None``) timebase."""
    return sys.dt is None or (sys.dt is not True and sys.dt == 0)


class TransferFunction(control.TransferFunction):
    """Continuous-time SISO rational transfer function ``num(s)/den(s)``.

    A :class:`control.TransferFunction` (python-control 0.10) whose coefficients
    are validated and read-only, so every python-control function accepts it as it
    is: ``control.bode(G)``, ``control.feedback(G * P)``,
    ``control.step_response(G)``, ``control.margin(G)``, ``control.tf(...) * G``.
    See ``docs/lti.md``.

    Parameters
    ----------
    num : array_like
        Numerator coefficients in descending powers of ``s``.
    den : array_like
        Denominator coefficients in descending powers of ``s`` (not all zero).

    Notes
    -----
    * Leading zeros are stripped; a zero numerator is stored as ``[0.]``.
      Coefficients are *not* rescaled (no monic normalisation), so
      ``TransferFunction([2], [4, 2])`` keeps ``den_coeffs == [4, 2]``.  Use
      :meth:`isclose` to compare two transfer functions.
    * :attr:`num_coeffs` / :attr:`den_coeffs` are the 1-D coefficient arrays;
      ``num`` / ``den`` keep python-control's meaning (nested lists,
      ``G.num[0][0]``), as do ``num_array`` / ``den_array``.
    * ``str(G)`` is the thesis normalized form (:meth:`to_normalized`).
    * Algebra with another hydroqft or continuous SISO python-control transfer
      function, or a real number, returns a hydroqft ``TransferFunction`` computed
      on the coefficient arrays (``numpy.convolve``/``polyadd``).  It is the same
      polynomial algebra as python-control's operators, kept here because
      python-control's results differ in the last bit: a zero numerator gets the
      denominator ``[1]`` (so ``G - G``, ``0 * G`` and every sum with a zero
      function change coefficients), its product accumulates into a zero
      polynomial (``-0.0`` becomes ``+0.0``), it divides by a scalar by scaling
      the denominator, and its feedback convolves ``den_2 * den_1`` in the other
      order -- and they return plain python-control objects.  Operations with
      other python-control systems (state space, discrete time, MIMO) are
      python-control's, with its result types (a continuous SISO transfer
      function result comes back as a hydroqft one).
    * :meth:`freqresp`, :meth:`poles`, :meth:`zeros` and :meth:`dcgain` are
      hydroqft's (``freqresp`` returns the complex array ``H(j omega)``, not
      python-control's deprecated ``FrequencyResponseData``); ``G(s)`` with
      ``squeeze`` left at ``None`` is :meth:`evaluate`.
    """

    def __init__(self, num: ArrayLike, den: ArrayLike) -> None:
        num = strip_leading(as_coeffs(num, "numerator"))
        den = as_coeffs(den, "denominator")
        if not np.any(den):
            raise ValueError("denominator is identically zero")
        den = strip_leading(den)
        super().__init__(num, den, 0)
        self.num_array[0, 0] = readonly(num)
        self.den_array[0, 0] = readonly(den)

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.num_array[0, 0] = readonly(self.num_array[0, 0])
        self.den_array[0, 0] = readonly(self.den_array[0, 0])

    @classmethod
    def _wrap(cls, sys):
        """A python-control result as a hydroqft TransferFunction when it is a continuous
        SISO transfer function; anything else (state space, MIMO, discrete) unchanged."""
        if (isinstance(sys, control.TransferFunction) and not isinstance(sys, cls)
                and sys.issiso() and _is_continuous(sys)):
            return cls(sys.num_array[0, 0], sys.den_array[0, 0])
        return sys

    # ----------------------------------------------------------------- properties
    @property
    def num_coeffs(self) -> np.ndarray:
        """Numerator coefficients, descending powers of ``s`` (read-only 1-D array)."""
        return self.num_array[0, 0]

    @property
    def den_coeffs(self) -> np.ndarray:
        """Denominator coefficients, descending powers of ``s`` (read-only 1-D array)."""
        return self.den_array[0, 0]

    @property
    def num_degree(self) -> int:
        """Numerator degree; -1 for the zero transfer function."""
        return -1 if not np.any(self.num_coeffs) else self.num_coeffs.size - 1

    @property
    def den_degree(self) -> int:
        """Denominator degree."""
        return self.den_coeffs.size - 1

    @property
    def order(self) -> int:
        """Denominator degree (number of poles, including those at the origin)."""
        return self.den_degree

    @property
    def is_proper(self) -> bool:
        """True when the numerator degree does not exceed the denominator degree."""
        return self.num_degree <= self.den_degree

    @property
    def is_strictly_proper(self) -> bool:
        """True when the numerator degree is below the denominator degree."""
        return self.num_degree < self.den_degree

    # ----------------------------------------------------------------- evaluation
    def evaluate(self, s: ArrayLike) -> np.ndarray:
        """``H(s)`` at complex ``s``.

        Parameters
        ----------
        s : complex or array_like, rad/s
            Points of the complex plane (any shape).

        Returns
        -------
        numpy.ndarray
            Complex values, same shape as ``s``; ``inf``/``nan`` at poles (no warning).
        """
        s = np.asarray(s, dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.polyval(self.num_coeffs, s) / np.polyval(self.den_coeffs, s)

    def __call__(self, x: ArrayLike, squeeze: bool | None = None, warn_infinite: bool = True):
        """``H(x)``: :meth:`evaluate` unless python-control's ``squeeze`` is given."""
        if squeeze is None:
            return self.evaluate(x)
        return super().__call__(x, squeeze=squeeze, warn_infinite=warn_infinite)

    def freqresp(self, omega: ArrayLike) -> np.ndarray:
        """Complex frequency response ``H(j omega)``.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies.

        Returns
        -------
        numpy.ndarray
            Complex response, same shape as ``omega``.
        """
        return self.evaluate(1j * np.asarray(omega, dtype=float))

    def dcgain(self, warn_infinite: bool = False) -> float:
        """``lim_{s->0} H(s)``: ``inf`` (signed) with net integrators, 0 with net zeros at 0.

        ``warn_infinite`` is accepted for python-control compatibility and ignored.

        Parameters
        ----------
        warn_infinite : bool
            Ignored.

        Returns
        -------
        float
            The DC gain, in the unit of the system (e.g. m/V).
        """
        num, den = self.num_coeffs, self.den_coeffs
        kn = trailing_zeros(num) if np.any(num) else None
        if kn is None:
            return 0.0
        kd = trailing_zeros(den)
        n0 = num[num.size - 1 - kn]
        d0 = den[den.size - 1 - kd]
        if kd > kn:
            return math.copysign(math.inf, n0 * d0)
        if kn > kd:
            return 0.0
        return float(n0 / d0)

    def poles(self) -> np.ndarray:
        """Roots of the denominator (``numpy.roots``).

        Returns
        -------
        numpy.ndarray, complex, rad/s
            The poles (a copy).
        """
        cache = self.__dict__.get("_poles")
        if cache is None:                      # immutable coefficients: compute once
            cache = np.roots(self.den_coeffs)
            cache.flags.writeable = False
            self._poles = cache
        return cache.copy()

    def zeros(self) -> np.ndarray:
        """Roots of the numerator (``numpy.roots``).

        Returns
        -------
        numpy.ndarray, complex, rad/s
            The zeros (a copy); empty for the zero function.
        """
        if not np.any(self.num_coeffs):
            return np.array([], dtype=complex)
        cache = self.__dict__.get("_zeros")
        if cache is None:
            cache = np.roots(self.num_coeffs)
            cache.flags.writeable = False
            self._zeros = cache
        return cache.copy()

    def isclose(self, other: TransferFunction, rtol: float = 1e-9, atol: float = 0.0) -> bool:
        """Compare as rational functions (cross-multiplied coefficients, scale-free).

        Parameters
        ----------
        other : TransferFunction
            The system to compare with (a python-control system is accepted).
        rtol : float
            Tolerance relative to the largest cross-multiplied coefficient.
        atol : float
            Absolute tolerance on the cross-multiplied coefficients.

        Returns
        -------
        bool
            True when ``num_a den_b`` and ``num_b den_a`` agree within tolerance.
        """
        other = _as_tf(other)
        lhs = np.convolve(self.num_coeffs, other.den_coeffs)
        rhs = np.convolve(other.num_coeffs, self.den_coeffs)
        n = max(lhs.size, rhs.size)
        lhs = np.pad(lhs, (n - lhs.size, 0))
        rhs = np.pad(rhs, (n - rhs.size, 0))
        scale = max(np.max(np.abs(lhs)), np.max(np.abs(rhs)))
        return bool(np.all(np.abs(lhs - rhs) <= atol + rtol * scale))

    # ----------------------------------------------------------------- algebra
    def _operand(self, other) -> TransferFunction | None:
        """``other`` as a hydroqft TransferFunction when SISO polynomial algebra applies."""
        if isinstance(other, TransferFunction):
            return other
        if is_real_scalar(other):
            return TransferFunction([float(other)], [1.0])
        if (isinstance(other, control.TransferFunction) and other.issiso()
                and _is_continuous(other)):
            return TransferFunction(other.num_array[0, 0], other.den_array[0, 0])
        return None

    def __mul__(self, other):
        if is_real_scalar(other):
            return TransferFunction(self.num_coeffs * float(other), self.den_coeffs)
        o = self._operand(other)
        if o is None:
            return self._wrap(super().__mul__(other))
        return TransferFunction(np.convolve(self.num_coeffs, o.num_coeffs),
                                np.convolve(self.den_coeffs, o.den_coeffs))

    def __rmul__(self, other):
        if is_real_scalar(other):
            return TransferFunction(self.num_coeffs * float(other), self.den_coeffs)
        o = self._operand(other)
        if o is None:
            return self._wrap(super().__rmul__(other))
        return o * self

    def __truediv__(self, other):
        if is_real_scalar(other):
            if other == 0:
                raise ZeroDivisionError("division of a transfer function by zero")
            return TransferFunction(self.num_coeffs / float(other), self.den_coeffs)
        o = self._operand(other)
        if o is None:
            return self._wrap(super().__truediv__(other))
        if not np.any(o.num_coeffs):
            raise ZeroDivisionError("division by a zero transfer function")
        return TransferFunction(np.convolve(self.num_coeffs, o.den_coeffs),
                                np.convolve(self.den_coeffs, o.num_coeffs))

    def __rtruediv__(self, other):
        o = self._operand(other)
        if o is None:
            return self._wrap(super().__rtruediv__(other))
        return o / self

    def __add__(self, other):
        o = self._operand(other)
        if o is None:
            return self._wrap(super().__add__(other))
        return TransferFunction(
            np.polyadd(np.convolve(self.num_coeffs, o.den_coeffs),
                       np.convolve(o.num_coeffs, self.den_coeffs)),
            np.convolve(self.den_coeffs, o.den_coeffs),
        )

    __radd__ = __add__

    def __neg__(self):
        return TransferFunction(-self.num_coeffs, self.den_coeffs)

    def __sub__(self, other):
        o = self._operand(other)
        if o is None:
            return self._wrap(super().__sub__(other))
        return self + (-o)

    def __rsub__(self, other):
        o = self._operand(other)
        if o is None:
            return self._wrap(super().__rsub__(other))
        return o + (-self)

    def feedback(self, other=1, sign: int = -1):
        """Closed loop ``self / (1 - sign*self*other)``.

        Parameters
        ----------
        other : TransferFunction, python-control system or float, optional
            Feedback path (default 1, unity feedback).
        sign : {-1, +1}, optional
            -1 (default) for negative feedback ``self / (1 + self*other)``.

        Returns
        -------
        TransferFunction
            Computed on the polynomials (no cancellation); a python-control
            state-space ``other`` gives python-control's result.
        """
        o = self._operand(other)
        if o is None:
            return self._wrap(super().feedback(other, sign))
        if sign not in (-1, 1):
            raise ValueError(f"sign must be -1 or +1, got {sign!r}")
        num = np.convolve(self.num_coeffs, o.den_coeffs)
        den = np.polysub(np.convolve(self.den_coeffs, o.den_coeffs),
                         sign * np.convolve(self.num_coeffs, o.num_coeffs))
        if not np.any(den):
            raise ValueError("closed loop is ill-posed (1 + L(s) is identically zero)")
        return TransferFunction(num, den)

    def minreal(self, tol: float | None = None) -> TransferFunction:
        """python-control's pole-zero cancellation (``control.minreal``), as a hydroqft
        transfer function.

        Parameters
        ----------
        tol : float, optional
            Cancellation tolerance (python-control's default when ``None``).

        Returns
        -------
        TransferFunction
        """
        return self._wrap(super().minreal(tol))

    # ----------------------------------------------------------------- time response
    def step(self, t: ArrayLike) -> np.ndarray:
        """Unit-step response (step applied at ``t = 0``).

        Uniformly spaced grids use :func:`~hydroqft.lti.hold.uniform_step_response`
        (``scipy.signal.lsim``'s exact zero-order-hold propagation, exact for a step, bit
        for bit, its time loop compiled; on a grid starting at 0 the result equals
        ``scipy.signal.step`` bit for bit); other grids are propagated with
        :func:`hydroqft.lti.zoh_matrices` per interval.

        Parameters
        ----------
        t : array_like, s
            1-D, finite, non-decreasing sample times; samples with ``t < 0`` are 0.

        Returns
        -------
        numpy.ndarray
            Step response at ``t`` (a scalar for a scalar ``t``).

        Raises
        ------
        ValueError
            For a bad ``t`` or an improper transfer function.
        """
        from scipy import signal

        t = np.asarray(t, dtype=float)
        scalar = t.ndim == 0
        t = np.atleast_1d(t)
        if t.ndim != 1 or t.size == 0:
            raise ValueError("t must be a non-empty 1-D array")
        if not np.all(np.isfinite(t)):
            raise ValueError("t contains NaN or inf")
        if np.any(np.diff(t) < 0):
            raise ValueError("t must be non-decreasing")
        if not self.is_proper:
            raise ValueError("step response of an improper transfer function is not defined")
        num, den = self.num_coeffs, self.den_coeffs
        y = np.zeros(t.size)
        pos = t >= 0
        tp = t[pos]
        if tp.size:
            if self.den_degree == 0 or not np.any(num):
                y[pos] = num[-1] / den[-1] if self.den_degree == 0 else 0.0
            else:
                A, B, C, D = signal.tf2ss(num, den)
                n = A.shape[0]

                def phi(h: float) -> tuple[np.ndarray, np.ndarray]:
                    Ad, Bd = zoh_matrices(A, B, h)
                    return Ad, Bd[:, 0]

                x0 = phi(tp[0])[1] if tp[0] > 0 else np.zeros(n)
                d = np.diff(tp)
                if tp.size > 2 and d[0] > 0 and np.allclose(d, d[0], rtol=1e-9, atol=0):
                    yp = uniform_step_response(A, B, C, D, tp - tp[0], x0)
                    y[pos] = np.atleast_1d(yp)
                else:
                    xs = np.empty((tp.size, n))
                    xs[0] = x0
                    cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
                    for k in range(1, tp.size):
                        h = float(d[k - 1])
                        if h not in cache:
                            cache[h] = phi(h)
                        Ad, Bd = cache[h]
                        xs[k] = Ad @ xs[k - 1] + Bd
                    y[pos] = xs @ C[0] + D[0, 0]
        return y[0] if scalar else y

    # ----------------------------------------------------------------- conversions
    def to_json(self) -> dict[str, Any]:
        """The JSON form used in every hydroqft output file.

        Returns
        -------
        dict
            ``num`` and ``den`` (float lists, descending powers of s) and
            ``normalized`` (the thesis normalized form, ``str(self)``).
        """
        return {"num": [float(v) for v in self.num_coeffs],
                "den": [float(v) for v in self.den_coeffs], "normalized": str(self)}

    def to_control(self) -> control.TransferFunction:
        """A plain ``control.TransferFunction`` copy (same coefficients).

        Not needed to call python-control, which accepts a hydroqft
        ``TransferFunction`` directly; useful to hand the system to code that
        must not depend on hydroqft (e.g. pickles read elsewhere).

        Returns
        -------
        control.TransferFunction
            A continuous-time copy.
        """
        return control.tf(self.num_coeffs, self.den_coeffs)

    @classmethod
    def from_control(cls, sys) -> TransferFunction:
        """Build from a continuous SISO ``control.TransferFunction`` (or ``StateSpace``).

        Parameters
        ----------
        sys : control.TransferFunction or control.StateSpace
            A continuous-time SISO system.

        Returns
        -------
        TransferFunction
            The same coefficients, validated.

        Raises
        ------
        ValueError
            When ``sys`` is discrete-time.
        """
        sys = siso_control_tf(sys)
        if sys.dt is not None and not control.isctime(sys, strict=True):
            raise ValueError("system is discrete-time; use DiscreteTransferFunction.from_control")
        num, den = control.tfdata(sys)
        return cls(np.asarray(num[0][0], dtype=float), np.asarray(den[0][0], dtype=float))

    def to_normalized(self, cluster_rtol: float = 1e-4) -> NormalizedForm:
        """Factor into the thesis normalized form (see :class:`NormalizedForm`).

        * ``gain`` is the ratio of the lowest-order non-zero coefficients, i.e.
          ``lim_{s->0} s^(integrators-differentiators) H(s)`` -- exact, no roots.
        * Origin roots are counted from exact trailing zero coefficients and only
          the net count is returned.
        * Repeated roots split by ``np.roots`` are re-merged: roots closer than
          ``cluster_rtol * |root|`` are replaced by their mean.
        * **Choice for zeta >= 1:** a quadratic factor with ``zeta >= 1`` has real
          roots and is returned as *real* corners.  In particular the thesis
          factor ``s^2/185^2 + 2 s/185 + 1`` (zeta = 1) comes back as
          ``poles == (185.0, 185.0)``, which ``normalized`` maps to the identical
          polynomial.  ``complex_*`` only holds pairs with ``|zeta| < 1``.
        * Corners are sorted by ``|z|``; complex pairs by ``wn``.

        Parameters
        ----------
        cluster_rtol : float
            Relative distance below which roots are merged into one repeated root.

        Returns
        -------
        NormalizedForm
            The factorisation (corners in rad/s).
        """
        return normalized_form(self.num_coeffs, self.den_coeffs, cluster_rtol)

    def __str__(self) -> str:
        return str(self.to_normalized())

    def __repr__(self) -> str:
        return f"TransferFunction(num={self.num_coeffs!r}, den={self.den_coeffs!r})"


def _as_tf(x) -> TransferFunction:
    if isinstance(x, TransferFunction):
        return x
    if is_real_scalar(x):
        return TransferFunction([float(x)], [1.0])
    raise TypeError(f"cannot interpret {type(x).__name__} as a TransferFunction")


def is_control_system(x: object) -> bool:
    """True when ``x`` is a python-control system (a hydroqft :class:`TransferFunction` too).

    Parameters
    ----------
    x : object
        Anything.

    Returns
    -------
    bool
        ``isinstance(x, control.InputOutputSystem)``.
    """
    return isinstance(x, control.InputOutputSystem)


def as_transfer_function(x: object, what: str = "system") -> TransferFunction:
    """``x`` as a hydroqft :class:`TransferFunction`.

    Parameters
    ----------
    x : TransferFunction, control.TransferFunction, control.StateSpace or float
        A hydroqft transfer function (returned as it is), a continuous SISO
        python-control ``TransferFunction`` or ``StateSpace`` (converted with
        :meth:`TransferFunction.from_control`) or a real number (a static gain).
    what : str, optional
        Name of the argument, used in the error message.

    Returns
    -------
    TransferFunction

    Raises
    ------
    hydroqft.errors.HydroqftError
        For anything else (naming ``what``).
    """
    from hydroqft.errors import HydroqftError

    if isinstance(x, TransferFunction):
        return x
    if is_control_system(x):
        try:
            return TransferFunction.from_control(x)
        except (TypeError, ValueError) as exc:
            raise HydroqftError(f"{what}: {exc}") from None
    if is_real_scalar(x):
        return TransferFunction([float(x)], [1.0])
    raise HydroqftError(f"{what} must be a hydroqft or python-control TransferFunction (or a "
                        f"number), got {type(x).__name__}")
