"""Niksefat's "normalized form" of a transfer function: factors of unit DC value.

The thesis (Niksefat 2002) writes controllers, pre-filters and tracking bounds as

    G(s) = k s^-i (s/z1 + 1)...(s^2/wz^2 + 2 zeta_z s/wz + 1)...
                / [(s/p1 + 1)...(s^2/wn^2 + 2 zeta s/wn + 1)...]

:func:`normalized` builds a :class:`~hydroqft.lti.TransferFunction` from that
description, :func:`normalized_form` (behind
:meth:`hydroqft.lti.TransferFunction.to_normalized`) recovers it, and
:class:`NormalizedForm` prints it.  Re-exported from :mod:`hydroqft.lti.transfer`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hydroqft.lti._coeffs import is_real_scalar, trailing_zeros

if TYPE_CHECKING:
    from hydroqft.lti.transfer import TransferFunction

__all__ = ["NormalizedForm", "normalized", "normalized_form"]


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

    Parameters
    ----------
    gain : float
        Low-frequency gain ``lim s^(integrators-differentiators) H(s)``, in the
        unit of ``H`` (e.g. m/V) times (rad/s)^(integrators - differentiators).
    integrators : int
        Net number of poles at ``s = 0``.
    zeros, poles : tuple of float, rad/s
        Real corner frequencies (negative: right half plane).
    complex_zeros, complex_poles : tuple of (float, float)
        ``(wn in rad/s, zeta dimensionless)`` of complex root pairs.
    differentiators : int
        Net number of zeros at ``s = 0``.
    """

    gain: float
    integrators: int = 0
    zeros: tuple[float, ...] = ()
    poles: tuple[float, ...] = ()
    complex_zeros: tuple[tuple[float, float], ...] = ()
    complex_poles: tuple[tuple[float, float], ...] = ()
    differentiators: int = 0

    def to_transfer_function(self) -> TransferFunction:
        """The transfer function of this form.

        Returns
        -------
        TransferFunction
            ``normalized(**self.as_dict())``.
        """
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
        """Keyword arguments for :func:`normalized`.

        Returns
        -------
        dict
            ``gain``, ``integrators``, ``zeros``, ``poles`` (rad/s),
            ``complex_zeros``, ``complex_poles`` and ``differentiators``.
        """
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
        poly = np.convolve(poly, [1.0 / z, 1.0])
    for pair in cplx:
        try:
            wn, zeta = (float(v) for v in pair)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"complex {what} must be (wn, zeta) pairs, got {pair!r}") from exc
        if not (math.isfinite(wn) and wn > 0):
            raise ValueError(f"complex {what} natural frequency must be finite and > 0, got {wn}")
        if not math.isfinite(zeta):
            raise ValueError(f"complex {what} damping must be finite, got {zeta}")
        poly = np.convolve(poly, [1.0 / wn**2, 2.0 * zeta / wn, 1.0])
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

    Parameters
    ----------
    gain : float
        Gain of the normalized form (finite), in the unit of the system (e.g. V/m)
        times (rad/s)^(integrators - differentiators).
    integrators : int
        Poles at ``s = 0``.
    zeros, poles : iterable of float, rad/s
        Real corner frequencies (finite, non-zero; negative = RHP root).
    complex_zeros, complex_poles : iterable of (float, float)
        ``(wn in rad/s, zeta dimensionless)`` pairs (``wn > 0``).
    differentiators : int
        Zeros at ``s = 0``.

    Returns
    -------
    TransferFunction
        The expanded ``num(s)/den(s)``.

    Raises
    ------
    ValueError
        On a non-finite gain, a negative count or an invalid corner.
    """
    if not is_real_scalar(gain) or not math.isfinite(float(gain)):
        raise ValueError(f"gain must be a finite real number, got {gain!r}")
    integrators = _check_count(integrators, "integrators")
    differentiators = _check_count(differentiators, "differentiators")
    num = float(gain) * _factor_poly(differentiators, zeros, complex_zeros, "zero")
    den = _factor_poly(integrators, poles, complex_poles, "pole")
    from hydroqft.lti.transfer import TransferFunction

    return TransferFunction(num, den)


def normalized_form(num: np.ndarray, den: np.ndarray, cluster_rtol: float = 1e-4
                    ) -> NormalizedForm:
    """Factor ``num(s)/den(s)`` into the thesis normalized form.

    See :meth:`hydroqft.lti.TransferFunction.to_normalized` (which calls this).

    Parameters
    ----------
    num, den : ndarray
        Coefficients in descending powers of ``s``.
    cluster_rtol : float
        Roots nearer each other than this times their modulus merge into one.

    Returns
    -------
    NormalizedForm
        Gain, origin counts, real corners and complex pairs (rad/s).
    """
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    if not np.any(num):
        return NormalizedForm(gain=0.0)
    kn = trailing_zeros(num)
    kd = trailing_zeros(den)
    num = num[: num.size - kn]
    den = den[: den.size - kd]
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
