"""Continuous and discrete SISO transfer functions in Niksefat's "normalized form".

The thesis (Niksefat 2002) writes controllers, pre-filters and tracking bounds as

    G(s) = k s^-i (s/z1 + 1)...(s^2/wz^2 + 2 zeta_z s/wz + 1)...
                / [(s/p1 + 1)...(s^2/wn^2 + 2 zeta s/wn + 1)...]

i.e. every non-origin factor has unit DC value and the scalar ``k`` is the
"gain" (the low-frequency asymptote coefficient).  :func:`normalized` builds a
:class:`TransferFunction` from that description and
:meth:`TransferFunction.to_normalized` recovers it.

Coefficient conventions
-----------------------
* :class:`TransferFunction`: ``num`` / ``den`` in *descending* powers of ``s``
  (numpy/scipy/python-control convention).
* :class:`DiscreteTransferFunction`: ``b`` / ``a`` in *ascending* powers of
  ``z^-1`` (``scipy.signal.lfilter`` convention), equal length, ``a[0] == 1``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.polynomial import polynomial as P

__all__ = [
    "DiscreteTransferFunction",
    "NormalizedForm",
    "TransferFunction",
    "normalized",
    "tustin",
]

# Relative tolerance of the consistency check B(1) u0 == A(1) y0 in steady_state().
_STEADY_RTOL = 1e-9
_EPS = float(np.finfo(float).eps)


# --------------------------------------------------------------------------- helpers
def _as_coeffs(x, name: str) -> np.ndarray:
    """Convert ``x`` to a 1-D finite real float array (no trimming)."""
    arr = np.asarray(x)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D coefficient sequence, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} is empty")
    if np.iscomplexobj(arr):
        if np.any(np.imag(arr) != 0):
            raise ValueError(f"{name} has complex coefficients; only real systems are supported")
        arr = np.real(arr)
    try:
        arr = arr.astype(float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must contain real numbers") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _strip_leading(a: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(a)
    if nz.size == 0:
        return np.zeros(1)
    return a[nz[0] :].copy()


def _trailing_zeros(a: np.ndarray) -> int:
    """Number of exact zero coefficients at the low-order end (roots at s = 0)."""
    nz = np.flatnonzero(a)
    if nz.size == 0:
        return 0
    return int(a.size - 1 - nz[-1])


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


def _is_real_scalar(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _cluster_roots(r: np.ndarray, rtol: float) -> np.ndarray:
    """Replace each cluster of numerically split repeated roots by the cluster mean.

    ``np.roots`` splits an m-fold root into m roots on a circle of relative radius
    ~ eps**(1/m); the mean of the cluster is accurate to ~eps.  Roots whose mutual
    distance is below ``rtol * |root|`` are grouped.
    """
    r = np.asarray(r, dtype=complex).copy()
    n = r.size
    done = np.zeros(n, dtype=bool)
    for i in range(n):
        if done[i]:
            continue
        scale = max(abs(r[i]), np.finfo(float).tiny)
        members = [j for j in range(n) if not done[j] and abs(r[j] - r[i]) <= rtol * scale]
        mean = np.mean(r[members])
        r[members] = mean
        done[members] = True
    return r


def _split_roots(
    r: np.ndarray, cluster_rtol: float
) -> tuple[list[float], list[tuple[float, float]]]:
    """Split non-origin roots into normalized real corners and (wn, zeta) pairs."""
    if r.size == 0:
        return [], []
    r = _cluster_roots(r, cluster_rtol)
    real_corners: list[float] = []
    upper: list[complex] = []
    for root in r:
        if abs(root.imag) <= 1e-9 * abs(root):
            real_corners.append(float(-root.real))  # (s - p) -> (s/z + 1) with z = -p
        elif root.imag > 0:
            upper.append(complex(root))
    pairs = []
    for root in upper:
        wn = abs(root)
        pairs.append((float(wn), float(-root.real / wn)))
    real_corners.sort(key=lambda z: (abs(z), z))
    pairs.sort()
    return real_corners, pairs


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _group(tokens: Sequence[str]) -> list[str]:
    """Collapse consecutive identical factor strings into ``factor^k``."""
    out: list[str] = []
    i = 0
    while i < len(tokens):
        j = i
        while j < len(tokens) and tokens[j] == tokens[i]:
            j += 1
        k = j - i
        out.append(tokens[i] + (f"^{k}" if k > 1 else ""))
        i = j
    return out


def _real_factor_str(z: float) -> str:
    if z > 0:
        return f"(s/{_fmt(z)} + 1)"
    return f"(-s/{_fmt(-z)} + 1)"


def _complex_factor_str(wn: float, zeta: float) -> str:
    w = _fmt(wn)
    if zeta == 0:
        return f"(s^2/{w}^2 + 1)"
    sign = "+" if zeta > 0 else "-"
    return f"(s^2/{w}^2 {sign} 2*{_fmt(abs(zeta))}/{w} s + 1)"


def _s_power_str(k: int) -> str:
    return "" if k == 0 else ("s" if k == 1 else f"s^{k}")


# --------------------------------------------------------------------------- normalized form
@dataclass(frozen=True)
class NormalizedForm:
    """Thesis-style factorisation of a rational transfer function.

    ``H(s) = gain * s^differentiators / s^integrators
             * prod(s/z + 1 for z in zeros) * prod(s^2/wn^2 + 2 zeta s/wn + 1 ...)
             / [prod(s/p + 1 for p in poles) * prod(... complex_poles)]``

    ``zeros``/``poles`` are corner frequencies (rad/s); a negative value is a
    right-half-plane root.  ``complex_zeros``/``complex_poles`` are
    ``(wn, zeta)`` pairs of genuinely complex roots (``|zeta| < 1``).  Only the
    *net* number of origin roots is kept (``integrators`` and
    ``differentiators`` are never both non-zero when produced by
    :meth:`TransferFunction.to_normalized`).
    """

    gain: float
    integrators: int = 0
    zeros: tuple[float, ...] = ()
    poles: tuple[float, ...] = ()
    complex_zeros: tuple[tuple[float, float], ...] = ()
    complex_poles: tuple[tuple[float, float], ...] = ()
    differentiators: int = 0

    def to_transfer_function(self) -> TransferFunction:
        return normalized(
            self.gain,
            integrators=self.integrators,
            zeros=self.zeros,
            poles=self.poles,
            complex_zeros=self.complex_zeros,
            complex_poles=self.complex_poles,
            differentiators=self.differentiators,
        )

    def as_dict(self) -> dict:
        """Keyword arguments for :func:`normalized`."""
        return {
            "gain": self.gain,
            "integrators": self.integrators,
            "zeros": self.zeros,
            "poles": self.poles,
            "complex_zeros": self.complex_zeros,
            "complex_poles": self.complex_poles,
            "differentiators": self.differentiators,
        }

    def __str__(self) -> str:
        if self.gain == 0:
            return "0"
        num = [_real_factor_str(z) for z in self.zeros]
        num += [_complex_factor_str(w, z) for w, z in self.complex_zeros]
        den = [_real_factor_str(p) for p in self.poles]
        den += [_complex_factor_str(w, z) for w, z in self.complex_poles]
        num_s = _fmt(self.gain)
        if self.differentiators:
            num_s += " " + _s_power_str(self.differentiators)
        if num:
            num_s += " " + "".join(_group(num))
        den_atoms = _group(den)
        if self.integrators:
            den_atoms.insert(0, _s_power_str(self.integrators))
        if not den_atoms:
            return num_s
        if len(den_atoms) == 1:
            return f"{num_s} / {den_atoms[0]}"
        if self.integrators:
            den_s = den_atoms[0] + " " + "".join(den_atoms[1:])
        else:
            den_s = "".join(den_atoms)
        return f"{num_s} / [{den_s}]"


def _factor_poly(
    integ: int,
    real: Iterable[float],
    cplx: Iterable[tuple[float, float]],
    what: str,
) -> np.ndarray:
    """Descending-power polynomial s^integ * prod(s/z+1) * prod(s^2/wn^2+2 zeta s/wn+1)."""
    poly = np.array([1.0])
    for z in real:
        z = float(z)
        if not math.isfinite(z) or z == 0:
            raise ValueError(f"{what} corner frequency must be finite and non-zero, got {z}")
        poly = np.polymul(poly, [1.0 / z, 1.0])
    for pair in cplx:
        try:
            wn, zeta = (float(v) for v in pair)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"complex {what} must be (wn, zeta) pairs, got {pair!r}") from exc
        if not (math.isfinite(wn) and wn > 0):
            raise ValueError(f"complex {what} natural frequency must be finite and > 0, got {wn}")
        if not math.isfinite(zeta):
            raise ValueError(f"complex {what} damping must be finite, got {zeta}")
        poly = np.polymul(poly, [1.0 / wn**2, 2.0 * zeta / wn, 1.0])
    if integ:
        poly = np.concatenate([poly, np.zeros(integ)])
    return poly


def _check_count(k, name: str) -> int:
    if isinstance(k, bool) or not isinstance(k, numbers.Integral) or k < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {k!r}")
    return int(k)


def normalized(
    gain: float,
    integrators: int = 0,
    zeros: Iterable[float] = (),
    poles: Iterable[float] = (),
    complex_zeros: Iterable[tuple[float, float]] = (),
    complex_poles: Iterable[tuple[float, float]] = (),
    differentiators: int = 0,
) -> TransferFunction:
    """Build a transfer function from the thesis normalized form.

    ``gain * s^differentiators * prod(s/z + 1) * prod(s^2/wn^2 + 2 zeta s/wn + 1)
    / [s^integrators * prod(s/p + 1) * prod(s^2/wn^2 + 2 zeta s/wn + 1)]``

    ``zeros``/``poles`` are corner frequencies in rad/s (negative = RHP root);
    ``complex_zeros``/``complex_poles`` are ``(wn, zeta)`` pairs.  Example, thesis
    eq. 4.54::

        normalized(0.04, integrators=1, zeros=(3.8, 38), complex_poles=[(185, 1.0)])
    """
    if not _is_real_scalar(gain) or not math.isfinite(float(gain)):
        raise ValueError(f"gain must be a finite real number, got {gain!r}")
    integrators = _check_count(integrators, "integrators")
    differentiators = _check_count(differentiators, "differentiators")
    num = float(gain) * _factor_poly(differentiators, zeros, complex_zeros, "zero")
    den = _factor_poly(integrators, poles, complex_poles, "pole")
    return TransferFunction(num, den)


# --------------------------------------------------------------------------- continuous TF
@dataclass(frozen=True, eq=False)
class TransferFunction:
    """Continuous-time SISO rational transfer function ``num(s)/den(s)``.

    ``num`` and ``den`` are real coefficient arrays in descending powers of
    ``s``.  Leading zeros are stripped; a zero numerator is stored as ``[0.]``.
    The arrays are read-only.  Coefficients are *not* rescaled (no monic
    normalisation), so ``TransferFunction([2], [4, 2])`` keeps ``den == [4, 2]``.
    Use :meth:`isclose` to compare two transfer functions.
    """

    num: np.ndarray
    den: np.ndarray

    def __post_init__(self) -> None:
        num = _strip_leading(_as_coeffs(self.num, "numerator"))
        den = _as_coeffs(self.den, "denominator")
        if not np.any(den):
            raise ValueError("denominator is identically zero")
        den = _strip_leading(den)
        object.__setattr__(self, "num", _readonly(num))
        object.__setattr__(self, "den", _readonly(den))

    # ----------------------------------------------------------------- properties
    @property
    def num_degree(self) -> int:
        return -1 if not np.any(self.num) else self.num.size - 1

    @property
    def den_degree(self) -> int:
        return self.den.size - 1

    @property
    def order(self) -> int:
        """Denominator degree (number of poles, including those at the origin)."""
        return self.den_degree

    @property
    def is_proper(self) -> bool:
        return self.num_degree <= self.den_degree

    @property
    def is_strictly_proper(self) -> bool:
        return self.num_degree < self.den_degree

    # ----------------------------------------------------------------- evaluation
    def evaluate(self, s):
        """Evaluate ``H(s)`` at complex ``s`` (scalar or array); result is complex."""
        s = np.asarray(s, dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.polyval(self.num, s) / np.polyval(self.den, s)

    __call__ = evaluate

    def freqresp(self, omega):
        """Complex frequency response ``H(j omega)`` for ``omega`` in rad/s."""
        return self.evaluate(1j * np.asarray(omega, dtype=float))

    def dcgain(self) -> float:
        """``lim_{s->0} H(s)``: ``inf`` (signed) with net integrators, 0 with net zeros at 0."""
        kn = _trailing_zeros(self.num) if np.any(self.num) else None
        if kn is None:
            return 0.0
        kd = _trailing_zeros(self.den)
        n0 = self.num[self.num.size - 1 - kn]
        d0 = self.den[self.den.size - 1 - kd]
        if kd > kn:
            return math.copysign(math.inf, n0 * d0)
        if kn > kd:
            return 0.0
        return float(n0 / d0)

    def poles(self) -> np.ndarray:
        return np.roots(self.den)

    def zeros(self) -> np.ndarray:
        if not np.any(self.num):
            return np.array([], dtype=complex)
        return np.roots(self.num)

    def isclose(self, other: TransferFunction, rtol: float = 1e-9, atol: float = 0.0) -> bool:
        """Compare as rational functions (cross-multiplied coefficients, scale-free)."""
        other = _as_tf(other)
        lhs = np.polymul(self.num, other.den)
        rhs = np.polymul(other.num, self.den)
        n = max(lhs.size, rhs.size)
        lhs = np.pad(lhs, (n - lhs.size, 0))
        rhs = np.pad(rhs, (n - rhs.size, 0))
        scale = max(np.max(np.abs(lhs)), np.max(np.abs(rhs)))
        return bool(np.all(np.abs(lhs - rhs) <= atol + rtol * scale))

    # ----------------------------------------------------------------- algebra
    def __mul__(self, other):
        if isinstance(other, TransferFunction):
            return TransferFunction(
                np.polymul(self.num, other.num), np.polymul(self.den, other.den)
            )
        if _is_real_scalar(other):
            return TransferFunction(self.num * float(other), self.den)
        return NotImplemented

    def __rmul__(self, other):
        if _is_real_scalar(other):
            return TransferFunction(self.num * float(other), self.den)
        return NotImplemented

    def __truediv__(self, other):
        if isinstance(other, TransferFunction):
            if not np.any(other.num):
                raise ZeroDivisionError("division by a zero transfer function")
            return TransferFunction(
                np.polymul(self.num, other.den), np.polymul(self.den, other.num)
            )
        if _is_real_scalar(other):
            if other == 0:
                raise ZeroDivisionError("division of a transfer function by zero")
            return TransferFunction(self.num / float(other), self.den)
        return NotImplemented

    def __rtruediv__(self, other):
        if _is_real_scalar(other):
            return _as_tf(other) / self
        return NotImplemented

    def __add__(self, other):
        if isinstance(other, TransferFunction) or _is_real_scalar(other):
            o = _as_tf(other)
            return TransferFunction(
                np.polyadd(np.polymul(self.num, o.den), np.polymul(o.num, self.den)),
                np.polymul(self.den, o.den),
            )
        return NotImplemented

    __radd__ = __add__

    def __neg__(self):
        return TransferFunction(-self.num, self.den)

    def __sub__(self, other):
        if isinstance(other, TransferFunction) or _is_real_scalar(other):
            return self + (-_as_tf(other))
        return NotImplemented

    def __rsub__(self, other):
        if _is_real_scalar(other):
            return _as_tf(other) + (-self)
        return NotImplemented

    def feedback(self, other=1, sign: int = -1) -> TransferFunction:
        """Closed loop ``self / (1 - sign*self*other)``; default negative feedback
        ``self / (1 + self*other)``.  Computed on polynomials (no cancellation)."""
        o = _as_tf(other)
        if sign not in (-1, 1):
            raise ValueError(f"sign must be -1 or +1, got {sign!r}")
        num = np.polymul(self.num, o.den)
        den = np.polysub(np.polymul(self.den, o.den), sign * np.polymul(self.num, o.num))
        if not np.any(den):
            raise ValueError("closed loop is ill-posed (1 + L(s) is identically zero)")
        return TransferFunction(num, den)

    # ----------------------------------------------------------------- time response
    def step(self, t) -> np.ndarray:
        """Unit-step response (step applied at ``t = 0``) sampled at times ``t``.

        ``t`` must be 1-D, finite and non-decreasing; samples with ``t < 0`` are 0.
        Uniformly spaced grids use ``scipy.signal.lsim`` (exact zero-order-hold
        propagation, which is exact for a step); other grids are propagated with
        the same matrix-exponential formula per interval.  Improper transfer
        functions raise ``ValueError``.
        """
        from scipy import linalg, signal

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
        y = np.zeros(t.size)
        pos = t >= 0
        tp = t[pos]
        if tp.size:
            if self.den_degree == 0 or not np.any(self.num):
                y[pos] = self.num[-1] / self.den[-1] if self.den_degree == 0 else 0.0
            else:
                A, B, C, D = signal.tf2ss(self.num, self.den)
                n = A.shape[0]

                def phi(h: float):
                    M = np.zeros((n + 1, n + 1))
                    M[:n, :n] = A * h
                    M[:n, n:] = B * h
                    E = linalg.expm(M)
                    return E[:n, :n], E[:n, n]

                x0 = phi(tp[0])[1] if tp[0] > 0 else np.zeros(n)
                d = np.diff(tp)
                if tp.size > 2 and d[0] > 0 and np.allclose(d, d[0], rtol=1e-9, atol=0):
                    _, yp, _ = signal.lsim(
                        (A, B, C, D), np.ones(tp.size), tp - tp[0], X0=x0, interp=False
                    )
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
    def to_control(self):
        """Return an equivalent continuous ``control.TransferFunction``."""
        import control

        return control.tf(self.num, self.den)

    @classmethod
    def from_control(cls, sys) -> TransferFunction:
        """Build from a continuous SISO ``control.TransferFunction`` (or ``StateSpace``)."""
        import control

        if isinstance(sys, control.StateSpace):
            sys = control.ss2tf(sys)
        if not isinstance(sys, control.TransferFunction):
            raise TypeError(f"expected a control.TransferFunction, got {type(sys).__name__}")
        if sys.ninputs != 1 or sys.noutputs != 1:
            raise ValueError(f"only SISO systems are supported, got {sys.noutputs}x{sys.ninputs}")
        if not control.isctime(sys, strict=True):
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
        """
        if not np.any(self.num):
            return NormalizedForm(gain=0.0)
        kn = _trailing_zeros(self.num)
        kd = _trailing_zeros(self.den)
        num = self.num[: self.num.size - kn]
        den = self.den[: self.den.size - kd]
        gain = float(num[-1] / den[-1])
        zr, zc = _split_roots(np.roots(num) if num.size > 1 else np.array([]), cluster_rtol)
        pr, pc = _split_roots(np.roots(den) if den.size > 1 else np.array([]), cluster_rtol)
        return NormalizedForm(
            gain=gain,
            integrators=max(kd - kn, 0),
            zeros=tuple(zr),
            poles=tuple(pr),
            complex_zeros=tuple(zc),
            complex_poles=tuple(pc),
            differentiators=max(kn - kd, 0),
        )

    def __str__(self) -> str:
        return str(self.to_normalized())


def _as_tf(x) -> TransferFunction:
    if isinstance(x, TransferFunction):
        return x
    if _is_real_scalar(x):
        return TransferFunction([float(x)], [1.0])
    raise TypeError(f"cannot interpret {type(x).__name__} as a TransferFunction")


# --------------------------------------------------------------------------- discrete TF
@dataclass(frozen=True, eq=False)
class DiscreteTransferFunction:
    """Discrete-time SISO filter ``H(z) = B(z^-1) / A(z^-1)``.

    ``b`` and ``a`` hold coefficients of ascending powers of ``z^-1``
    (``b[0] + b[1] z^-1 + ... + b[n] z^-n``), are stored with equal length
    ``n + 1`` (``b`` or ``a`` zero-padded at the end) and are normalised so that
    ``a[0] == 1``.  ``dt`` is the sampling period in seconds.

    State convention (direct form II transposed, identical to
    ``scipy.signal.lfilter``'s ``zi``/``zf``), state vector
    ``z = [z_1, ..., z_n]`` (python index ``z[i-1]``), for every sample ``k``::

        y[k] = b_0 e[k] + z_1
        z_i <- b_i e[k] - a_i y[k] + z_{i+1}     for i = 1 .. n-1
        z_n <- b_n e[k] - a_n y[k]

    where all right-hand sides use the state *before* the update (i.e. update
    in order i = 1, 2, ..., n).  In floating point the middle line is evaluated
    as ``(z_{i+1} + b_i*e[k]) - a_i*y[k]`` and the first as ``b_0*e[k] + z_1``,
    exactly like ``scipy.signal.lfilter``, so results agree bit for bit.

    Conditioning note: a single high-order direct-form section with poles
    clustered near ``z = 1`` (high sampling rate) is numerically sensitive --
    e.g. ``B(1)/A(1)`` of the thesis 4th-order Tl at 1 kHz is only good to ~1e-8.

    The vectors returned by :meth:`steady_state`, :meth:`bumpless_state` and
    :meth:`dc_state` are in exactly this convention and are the state *before*
    the first sample is processed.
    """

    b: np.ndarray
    a: np.ndarray
    dt: float = field(default=1.0)

    def __post_init__(self) -> None:
        b = _as_coeffs(self.b, "b")
        a = _as_coeffs(self.a, "a")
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
        object.__setattr__(self, "b", _readonly(b[:n]))
        object.__setattr__(self, "a", _readonly(a[:n]))
        object.__setattr__(self, "dt", dt)

    @property
    def order(self) -> int:
        """State dimension ``n = len(a) - 1``."""
        return self.a.size - 1

    @property
    def fs(self) -> float:
        return 1.0 / self.dt

    def evaluate(self, z):
        """Evaluate ``H(z)`` at complex ``z`` (scalar or array)."""
        w = 1.0 / np.asarray(z, dtype=complex)
        with np.errstate(divide="ignore", invalid="ignore"):
            return P.polyval(w, self.b) / P.polyval(w, self.a)

    __call__ = evaluate

    def freqresp(self, omega):
        """Complex frequency response at ``z = exp(j omega dt)``, ``omega`` in rad/s."""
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
        tol = 8.0 * (self.order + 1) * _EPS * float(np.sum(np.abs(self.a)))
        return abs(math.fsum(self.a)) <= tol

    def dcgain(self) -> float:
        """``H(1)``; ``inf`` (signed) if the filter has a pole at ``z = 1``."""
        bs, as_ = math.fsum(self.b), math.fsum(self.a)
        if self.has_unit_pole:
            if bs == 0:
                return math.nan
            return math.copysign(math.inf, bs)
        return bs / as_

    def poles(self) -> np.ndarray:
        return np.roots(self.a)

    def zeros(self) -> np.ndarray:
        if not np.any(self.b):
            return np.array([], dtype=complex)
        return np.roots(self.b)

    # ----------------------------------------------------------------- simulation
    def simulate(self, e, zi=None, return_state: bool = False):
        """Run the DF2T difference equation (see class docstring) over input ``e``.

        ``zi`` is the initial state (length ``order``; default zeros).  Returns the
        output array, or ``(y, zf)`` with the final state if ``return_state``.
        Matches ``scipy.signal.lfilter(b, a, e, zi=zi)``.
        """
        e = np.asarray(e, dtype=float)
        if e.ndim != 1:
            raise ValueError("e must be a 1-D array")
        n = self.order
        if zi is None:
            z = [0.0] * n
        else:
            zi = np.asarray(zi, dtype=float)
            if zi.shape != (n,):
                raise ValueError(f"zi must have shape ({n},), got {zi.shape}")
            z = [float(v) for v in zi]
        b = [float(v) for v in self.b]
        a = [float(v) for v in self.a]
        b0 = b[0]
        y = np.empty(e.size)
        for k in range(e.size):
            ek = float(e[k])
            if n == 0:
                yk = b0 * ek
            else:
                yk = b0 * ek + z[0]
                for i in range(1, n):
                    z[i - 1] = z[i] + b[i] * ek - a[i] * yk
                z[n - 1] = b[n] * ek - a[n] * yk
            y[k] = yk
        if return_state:
            return y, np.array(z, dtype=float)
        return y

    def _stationary(self, u0: float, y: float) -> list[float]:
        """Backward recursion z_n, ..., z_1 in exactly the float order of simulate()."""
        n = self.order
        b = [float(v) for v in self.b]
        a = [float(v) for v in self.a]
        z = [0.0] * n
        zi = b[n] * u0 - a[n] * y
        z[n - 1] = zi
        for i in range(n - 1, 0, -1):
            zi = zi + b[i] * u0 - a[i] * y
            z[i - 1] = zi
        return z

    def steady_state(
        self, u0: float, y0: float, search_ulps: int = 1024, rtol: float = _STEADY_RTOL
    ) -> np.ndarray:
        """Stationary DF2T state for constant input ``u0`` and constant output ``y0``.

        Mathematically ``z_i = sum_{j>=i} (b_j u0 - a_j y0)``; such a state exists
        only when ``B(1) u0 == A(1) y0`` (to ``rtol`` relative to
        ``sum|b| |u0| + sum|a| |y0|``), otherwise ``ValueError``.

        Floating point: the sums are accumulated from ``j = n`` down in exactly the
        operation order of :meth:`simulate` (``z_i = (z_{i+1} + b_i*u) - a_i*y``,
        ``z_n = b_n*u - a_n*y``, ``y = b_0*u + z_1``), and the output level is
        nudged by at most ``search_ulps`` ulps (default 1024, i.e. <= 2.3e-13
        relative) from ``y0`` to the nearest value for
        which the state is an *exact* fixed point of that floating-point recursion.
        A kernel that evaluates the documented recursion in this order (no FMA /
        fastmath) then holds the output bit-for-bit constant, which matters for
        filters with repeated poles at ``z = 1``.  If no exact fixed point is found
        the plain sums (exact to rounding) are returned.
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
        b0u = float(self.b[0]) * u0

        def candidates():
            yield y0
            up = down = y0
            for _ in range(int(search_ulps)):
                up = math.nextafter(up, math.inf)
                down = math.nextafter(down, -math.inf)
                yield up
                yield down

        for y in candidates():
            z = self._stationary(u0, y)
            if b0u + z[0] == y:
                return np.array(z)
        return np.array(self._stationary(u0, y0))

    def bumpless_state(self, y0: float) -> np.ndarray:
        """State for which, with zero input, the output stays at ``y0``.

        Requires a pole at ``z = 1`` (``A(1) == 0``); ``z_i = -y0 sum_{j>=i} a_j``
        (see :meth:`steady_state` for the floating-point treatment: the held
        output may differ from ``y0`` by a few ulps).  Used for bumpless transfer
        of integrating controllers.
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
        """
        if self.has_unit_pole:
            raise ValueError("dc_state is undefined for a filter with a pole at z = 1")
        x0 = float(x0)
        y0 = math.fsum(self.b) / math.fsum(self.a) * x0
        return self.steady_state(x0, y0)

    # ----------------------------------------------------------------- conversions
    def to_control(self):
        """Equivalent discrete ``control.TransferFunction`` (powers of z, same dt)."""
        import control

        return control.tf(self.b, self.a, self.dt)

    @classmethod
    def from_control(cls, sys) -> DiscreteTransferFunction:
        """Build from a discrete SISO ``control.TransferFunction`` with numeric dt."""
        import control

        if isinstance(sys, control.StateSpace):
            sys = control.ss2tf(sys)
        if not isinstance(sys, control.TransferFunction):
            raise TypeError(f"expected a control.TransferFunction, got {type(sys).__name__}")
        if sys.ninputs != 1 or sys.noutputs != 1:
            raise ValueError(f"only SISO systems are supported, got {sys.noutputs}x{sys.ninputs}")
        dt = sys.dt
        if isinstance(dt, bool) or dt is None or dt == 0:
            raise ValueError(f"system must be discrete-time with a numeric dt, got dt={dt!r}")
        num, den = control.tfdata(sys)
        num = _strip_leading(_as_coeffs(num[0][0], "numerator"))
        den = _strip_leading(_as_coeffs(den[0][0], "denominator"))
        if num.size > den.size:
            raise ValueError("non-causal discrete system (numerator degree > denominator)")
        num = np.pad(num, (den.size - num.size, 0))
        return cls(num, den, float(dt))


# --------------------------------------------------------------------------- Tustin
def tustin(
    tf: TransferFunction, fs: float, prewarp: float | None = None
) -> DiscreteTransferFunction:
    """Bilinear (Tustin) discretisation of a proper continuous transfer function.

    ``fs`` is the sampling *frequency* in Hz (``dt = 1/fs``).  The map is
    ``s = c (1 - z^-1)/(1 + z^-1)`` with ``c = 2/dt``, or, with ``prewarp``
    (rad/s, below Nyquist ``pi*fs``), ``c = prewarp / tan(prewarp*dt/2)`` so that
    the discrete response equals the continuous one exactly at ``prewarp``.
    Implemented with polynomial algebra in ``w = z^-1``::

        B(w) = sum_k num_k c^(k-n) (1-w)^k (1+w)^(n-k),   (same for A with den_k)

    with ``n`` the denominator degree, then normalised so ``a[0] == 1``.
    Exact continuous integrators (trailing zero coefficients of ``den``) are
    mapped to exact ``(1 - z^-1)`` factors: the other denominator factor is
    rounded to a grid of a few ulps so that the product is exact, hence
    ``sum(a) == 0.0`` exactly and :meth:`DiscreteTransferFunction.bumpless_state`
    holds its output.  Improper ``tf`` raises ``ValueError``.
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
    dt = 1.0 / fs
    if prewarp is None:
        c = 2.0 * fs
    else:
        wp = float(prewarp)
        if not (math.isfinite(wp) and 0 < wp < math.pi * fs):
            raise ValueError(f"prewarp must be in (0, pi*fs) = (0, {math.pi * fs:g}) rad/s")
        c = wp / math.tan(wp * dt / 2.0)
    n = tf.den_degree
    kint = _trailing_zeros(tf.den)  # exact integrators -> exact (1 - z^-1) factors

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

    b = mapped(tf.num, 0)
    a_rest = mapped(tf.den, kint)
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
    return DiscreteTransferFunction(b, a, dt)
