"""Where the verification looks: a frequency grid whose ends come from the loop itself.

A spec can only be violated where its closed-loop function or its weight still changes,
so the verification grid of :class:`~hydroqft.qft.verify.Verifier` reaches past every
frequency where that can happen (docs/qft.md, "Where the verification looks").  Let
``c`` be the largest and ``c_0`` the smallest non-zero magnitude of a pole or zero of
the members ``P_k``, the controller ``G``, the prefilter ``F``, the spec weights and the
disturbance paths.

* **Above** ``CORNER_FACTOR c`` every one of these rational functions is its asymptote
  ``a (j omega)^n`` to within 0.01 dB per pole or zero, falling as ``omega^-2`` (a
  first-order factor ``1 + j omega/p`` differs from ``j omega/p`` by
  ``10 log10(1 + (p/omega)^2)``, 0.005 dB at ``omega = 30 p``; a second-order one by at
  most 0.0097 dB at ``omega = 30 omega_n``, whatever its damping), so each ``|L_k|`` is
  a power law there.  A loop whose ``|L_k|`` still falls (strictly proper) can cross
  0 dB beyond every corner (``L = c/(j omega)^2`` makes ``|S|`` infinite at
  ``omega = sqrt(c)``), so the grid goes on until every ``|L_k| <= LOOP_LEVEL``; from
  there ``T = L/(1+L)``, ``S``, ``G S``, ``P2 S`` and ``F T`` are ``L``, ``1``, ``G``,
  ``P2``, ``F L`` to within ``20 log10(1/(1 - LOOP_LEVEL)) < 0.009`` dB.  A loop that is
  flat there (bi-proper ``G P``) has every closed loop constant instead.
* **Below** ``c_0 / CORNER_FACTOR`` the same holds with the power laws of the integrators
  and differentiators (``L ~ a (j omega)^-n``).

So outside ``[c_0 / CORNER_FACTOR, max(CORNER_FACTOR c, omega_L)]`` (``omega_L`` where
every ``|L_k|`` has fallen to :data:`LOOP_LEVEL`; both ends rounded out to whole decades)
every margin ``20 log10(W/|f|)`` is a straight line in ``log omega`` plus a term of at
most those hundredths of a dB that dies out: it cannot dip below its value at the grid's
end by more than that, unless it falls.  The verifier extends an end while a spec's worst
margin sits there, is not yet negative and still falls (by :data:`END_FALL_DB` over the
last decade); a negative margin that falls there fails the spec whatever lies further
out.  The grid also covers each spec's own finite ``[w_lo, w_hi]`` (within
``[SPEC_FLOOR, SPEC_CEIL]``); the automatic extension stays within ``[W_FLOOR,
W_CEIL]``.  Its points continue the default grid's log spacing
(:func:`~hydroqft.qft.checks.default_verification_grid`: 400 points over 1e-3..1e3
rad/s, 66.5 per decade), and inside that range they are its numbers to the bit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.templates import PlantFamily

__all__ = ["CORNER_FACTOR", "END_FALL_DB", "LOOP_LEVEL", "W_CEIL", "W_FLOOR", "Lattice",
           "corner_magnitudes", "decades_out", "loop_top", "probe_frequencies", "spec_range",
           "spec_transfer_functions"]

#: the grid reaches this factor beyond the largest corner (and below the smallest)
CORNER_FACTOR = 30.0
#: ``|L_k|`` below which every closed loop is its open-loop asymptote (-60 dB)
LOOP_LEVEL = 1e-3
#: decades of ``|L|`` per decade flatter than this count as a constant (bi-proper) loop
FLAT_SLOPE = -0.5
#: dB: a worst margin at a grid end that falls more than this over the last decade there
#: makes the verifier extend that end
END_FALL_DB = 0.1
#: rad/s: the grid reaches below / above these only for a spec's own range
W_FLOOR, W_CEIL = 1e-6, 1e8
#: rad/s: the grid never reaches below / above these
SPEC_FLOOR, SPEC_CEIL = 1e-9, 1e12
#: magnitudes below this (rad/s) are integrators or differentiators, not corners
ZERO_CORNER = 1e-12


@dataclass(frozen=True)
class Lattice:
    """Log-spaced frequencies ``lo 10^(k step)``, ``step = log10(hi/lo)/(n - 1)``.

    Indices ``0..n-1`` are ``numpy.geomspace(lo, hi, n)`` itself (bit for bit); a
    negative index lies below ``lo``, one above ``n - 1`` above ``hi``, at the same
    spacing.

    Parameters
    ----------
    lo, hi : float, rad/s
        The base grid's ends.
    n : int
        The base grid's points.
    """

    lo: float
    hi: float
    n: int

    @property
    def step(self) -> float:
        """Decades between two points."""
        return math.log10(self.hi / self.lo) / (self.n - 1)

    def index(self, w: float, up: bool) -> int:
        """The index of the point nearest ``w`` (rad/s) on its side: the smallest at or
        above ``w`` (``up``), else the largest at or below it."""
        x = math.log10(w / self.lo) / self.step
        return math.ceil(x - 1e-9) if up else math.floor(x + 1e-9)

    def below(self, w: float) -> int:
        """The largest index whose frequency is at or below ``w`` (rad/s), at most 0."""
        return min(0, self.index(w, up=False))

    def above(self, w: float) -> int:
        """The smallest index whose frequency is at or above ``w`` (rad/s), at least
        ``n - 1``."""
        return max(self.n - 1, self.index(w, up=True))

    def at(self, k: int) -> float:
        """The frequency of index ``k`` (rad/s), as :meth:`points` gives it."""
        k_lo = min(k, 0)
        return float(self.points(k_lo, max(k, self.n - 1))[k - k_lo])

    def points(self, k_lo: int, k_hi: int) -> np.ndarray:
        """The frequencies of indices ``k_lo..k_hi`` (``k_lo <= 0``, ``k_hi >= n - 1``).

        Parameters
        ----------
        k_lo, k_hi : int
            First and last index.

        Returns
        -------
        numpy.ndarray, rad/s
            Increasing frequencies.
        """
        low = self.lo * 10.0 ** (self.step * np.arange(k_lo, 0))
        high = self.hi * 10.0 ** (self.step * np.arange(1, k_hi - (self.n - 1) + 1))
        return np.concatenate([low, np.geomspace(self.lo, self.hi, self.n), high])


def corner_magnitudes(tfs: Iterable[TransferFunction]) -> np.ndarray:
    """The non-zero magnitudes of the poles and zeros of ``tfs`` (rad/s).

    Parameters
    ----------
    tfs : iterable of TransferFunction
        The rational functions (each distinct object once).

    Returns
    -------
    numpy.ndarray, rad/s
        Finite magnitudes above :data:`ZERO_CORNER` (empty without any).
    """
    seen: set[int] = set()
    out = []
    for tf in tfs:
        if id(tf) in seen:
            continue
        seen.add(id(tf))
        m = np.abs(np.concatenate([np.atleast_1d(tf.poles()), np.atleast_1d(tf.zeros())]))
        out.append(m[np.isfinite(m) & (m > ZERO_CORNER)])
    return np.concatenate(out) if out else np.zeros(0)


def spec_transfer_functions(spec) -> list[TransferFunction]:
    """The rational functions a spec holds: its weights (``Tu``, ``Tl``, ``W``) and its
    disturbance paths (a family's transfer functions).

    Parameters
    ----------
    spec : Spec
        The specification.

    Returns
    -------
    list of TransferFunction
    """
    out: list[TransferFunction] = []
    for f in dataclasses.fields(spec):
        v = getattr(spec, f.name)
        if isinstance(v, TransferFunction):
            out.append(v)
        elif isinstance(v, PlantFamily) and v.transfer_functions is not None:
            out.extend(v.transfer_functions)
    return out


def spec_range(specs, corners: np.ndarray, lo: float, hi: float) -> tuple[float, float]:
    """``[lo, hi]`` widened to ``CORNER_FACTOR`` beyond ``corners`` (within ``[W_FLOOR,
    W_CEIL]``) and to every spec's own finite range (within ``[SPEC_FLOOR, SPEC_CEIL]``).

    Parameters
    ----------
    specs : sequence of Spec
        The specifications (their ``w_lo``/``w_hi``, rad/s).
    corners : numpy.ndarray, rad/s
        Corner magnitudes (:func:`corner_magnitudes`).
    lo, hi : float, rad/s
        The range before.

    Returns
    -------
    tuple of float, rad/s
    """
    if corners.size:
        lo = max(min(lo, float(corners.min()) / CORNER_FACTOR), W_FLOOR)
        hi = min(max(hi, float(corners.max()) * CORNER_FACTOR), W_CEIL)
    for s in specs:
        if 0.0 < s.w_lo < lo:
            lo = max(s.w_lo, SPEC_FLOOR)
        if math.isfinite(s.w_hi) and s.w_hi > hi:
            hi = min(s.w_hi, SPEC_CEIL)
    return lo, hi


def decades_out(lo: float, hi: float) -> tuple[float, float]:
    """``[lo, hi]`` widened to whole decades (``10^floor``, ``10^ceil``; rad/s), so that a
    small change of a corner leaves the grid as it is."""
    return 10.0 ** math.floor(math.log10(lo) + 1e-12), 10.0 ** math.ceil(math.log10(hi) - 1e-12)


def probe_frequencies(hi: float) -> np.ndarray:
    """The decade points (rad/s) :func:`loop_top` reads from ``hi`` on: ``10^j`` from a
    decade below ``hi`` up to :data:`W_CEIL`."""
    j0 = math.ceil(math.log10(hi) - 1e-12) - 1
    return 10.0 ** np.arange(j0, math.ceil(math.log10(W_CEIL)) + 1, dtype=float)


def loop_top(plant_max: dict[float, float], G: TransferFunction, hi: float) -> float:
    """The frequency (rad/s), at or above ``hi``, from which every ``|L_k| <= LOOP_LEVEL``
    (or the loop is flat, or :data:`W_CEIL`).

    ``hi`` lies beyond every corner, where each ``|L_k|`` is a power law, monotone: the
    first decade point at which ``max_k |L_k| = |G| max_k |P_k|`` is below the level
    is where the level holds from on.

    Parameters
    ----------
    plant_max : dict
        ``max_k |P_k(j w)|`` at the decade points ``w`` (rad/s) of
        :func:`probe_frequencies` of a frequency at or below ``hi``.
    G : TransferFunction
        The controller.
    hi : float, rad/s
        Start (beyond every corner).

    Returns
    -------
    float, rad/s
    """
    w = np.array(sorted(x for x in plant_max if x >= hi / 10.0 * (1.0 - 1e-12)))
    if w.size == 0:
        return hi
    level = np.array([plant_max[x] for x in w]) * np.abs(G.freqresp(w))
    for i in range(1, w.size):
        if not np.isfinite(level[i]) or level[i] <= LOOP_LEVEL:
            return max(hi, float(w[i]))
        if level[i - 1] > 0.0 and math.log10(level[i] / level[i - 1]) > FLAT_SLOPE:
            return max(hi, float(w[i]))
    return W_CEIL
