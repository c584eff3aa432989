"""QFT closed-loop specifications (Niksefat 2002, eqs. 3.2-3.5) and their protocol.

Each spec applies on ``w_lo <= omega <= w_hi``.  A weight is a positive
number, an array aligned with the design frequencies, or a
:class:`TransferFunction` (its magnitude ``|W(j omega)|`` is used).

Every specification is one class deriving from :class:`Spec`, which states in one
place what the spec means; bounds (:func:`~hydroqft.qft.bounds.compute_bounds`),
verification (:func:`~hydroqft.qft.analysis.verify`), loop shaping
(:class:`~hydroqft.qft.loopshaping.DirectChecks`) and
:func:`~hydroqft.qft.design.design` only call these methods:

* :meth:`Spec.closed_loop`: the closed-loop function ``f`` of the loop responses
  (:class:`LoopResponse`: ``P``, ``G``, ``F``, ``H`` and the spec's own
  disturbance path), plant by plant;
* :meth:`Spec.weight` (and :meth:`Spec.lower_weight` for a band): the bound on
  ``|f|`` at ``omega``;
* :meth:`Spec.bound`: the allowed ``|L0|`` intervals on the Nichols grid
  (:class:`BoundGrid`), computed by the compiled kernels of :mod:`hydroqft.qft._kernels`;
* :meth:`Spec.margin_db`: the verification margin (dB, negative = violated) of
  ``|f|`` against the weights;
* :meth:`Spec.shaping_check`: the exact per-frequency margin the loop shaper
  enforces at a few frequencies.

A spec of the form ``|f(L)| <= W`` that reduces to a quadratic inequality in
``g = |L0|`` derives from :class:`QuadraticSpec` and only gives
:meth:`QuadraticSpec.quadratic_coefficients`, :meth:`Spec.closed_loop` and its weight.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft import _kernels as K

__all__ = ["DEFAULT_REQUIRED_MARGIN_DB", "TRACKING_INFORMATIVE_DB", "BoundGrid",
           "ControlEffort", "InputDisturbance", "LoopResponse", "QuadraticSpec",
           "RobustStability", "SensorNoise", "Sensitivity", "Spec", "Tracking",
           "spec_names", "tracking_spec", "weight_magnitude"]

#: dB: margin a spec requires by default (TOML ``margin_db``); design() tightens the
#: bounds by it and verification reports whether it is met
DEFAULT_REQUIRED_MARGIN_DB = 0.5
#: dB: tracking is informative where the allowed spread ``|Tu|/|Tl|`` is at least this
#: (near DC the band has zero width and every loop with an integrator meets it exactly)
TRACKING_INFORMATIVE_DB = 1.0

#: (lo, hi, count) allowed-interval arrays of one bound, see :mod:`hydroqft.qft._kernels`
Intervals = tuple[np.ndarray, np.ndarray, np.ndarray]
#: a per-frequency margin (dB) of a loop response, see :meth:`Spec.shaping_check`
ShapingCheck = Callable[["LoopResponse"], np.ndarray]


def _check_weight(w, name: str):
    from hydroqft.lti.transfer import as_transfer_function, is_control_system

    if is_control_system(w):
        w = as_transfer_function(w, name)
    if isinstance(w, TransferFunction):
        if not np.any(w.num_coeffs):
            raise HydroqftError(f"{name} transfer function is identically zero; give a "
                                "positive weight")
        return w
    if isinstance(w, bool):
        raise HydroqftError(f"{name} must be a number, an array or a TransferFunction")
    try:
        arr = np.asarray(w, dtype=float)
    except (TypeError, ValueError):
        raise HydroqftError(f"{name} must be a number, an array or a TransferFunction") from None
    if arr.ndim > 1 or arr.size == 0:
        raise HydroqftError(f"{name} must be a scalar or a 1-D array over frequency")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise HydroqftError(f"{name} must be finite and > 0 everywhere")
    if arr.ndim == 0:
        return float(arr)
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


def weight_magnitude(w, omega, name: str = "weight") -> np.ndarray:
    """``|W(j omega)|`` as a float array of ``omega``'s length.

    Parameters
    ----------
    w : float, array_like or TransferFunction
        The weight: a positive number, one positive value per frequency of
        ``omega``, or a transfer function (its magnitude is used).
    omega : array_like, rad/s
        Frequencies.
    name : str
        Name of the weight in error messages.

    Returns
    -------
    numpy.ndarray
        ``|W(j omega)|`` (in the weight's own unit, linear, not dB), one value
        per frequency.

    Raises
    ------
    HydroqftError
        When an array weight has another length than ``omega``, or the
        magnitude is zero, negative or non-finite somewhere.
    """
    omega = np.asarray(omega, dtype=float)
    if isinstance(w, TransferFunction):
        mag = np.abs(w.freqresp(omega))
    elif np.ndim(w) == 0:
        mag = np.full(omega.shape, float(w))
    else:
        mag = np.asarray(w, dtype=float)
        if mag.shape != omega.shape:
            raise HydroqftError(f"{name} array has {mag.size} values but there are "
                                f"{omega.size} design frequencies; give one per frequency")
    if not np.all(np.isfinite(mag)) or np.any(mag <= 0):
        raise HydroqftError(f"{name} is zero, negative or non-finite at a design frequency")
    return mag


def _check_range(w_lo, w_hi):
    w_lo, w_hi = float(w_lo), float(w_hi)
    if math.isnan(w_lo) or math.isnan(w_hi) or w_lo < 0 or w_lo > w_hi:
        raise HydroqftError(f"frequency range [{w_lo}, {w_hi}] is invalid; need "
                            "0 <= w_lo <= w_hi")
    return w_lo, w_hi


def _weight_at(w, omega: np.ndarray, select, name: str) -> np.ndarray:
    """``|w|`` at ``omega[select]``; an array weight is aligned with ``omega`` itself."""
    if select is None:
        return weight_magnitude(w, omega, name)
    if isinstance(w, TransferFunction) or np.ndim(w) == 0:
        return weight_magnitude(w, omega[select], name)
    return weight_magnitude(w, omega, name)[select]


def _is_aligned(w) -> bool:
    return not isinstance(w, TransferFunction) and np.ndim(w) > 0


# ------------------------------------------------------------------ data the protocol reads
@dataclass(frozen=True, eq=False)
class LoopResponse:
    """Frequency responses of the feedback loop, plant by plant.

    The loop is ``r -> F -> (+) -> G -> P -> y`` with ``H`` in the feedback path
    (``u = G (F r - H y)``): ``L_k = P_k G H`` and ``S_k = 1/(1 + L_k)``.

    Parameters
    ----------
    omega : numpy.ndarray, rad/s
        ``(n,)`` frequencies.
    plants : numpy.ndarray, complex
        ``(n, n_plants)`` ``P_k(j omega)``.
    controller : numpy.ndarray, complex
        ``(n,)`` ``G(j omega)``.
    prefilter : numpy.ndarray or None, complex
        ``(n,)`` ``F(j omega)``; ``None``: ``F = 1``.
    sensor : numpy.ndarray or None, complex
        ``(n,)`` ``H(j omega)``; ``None``: unity feedback (as in the thesis).
    """

    omega: np.ndarray
    plants: np.ndarray
    controller: np.ndarray
    prefilter: np.ndarray | None = None
    sensor: np.ndarray | None = None

    @cached_property
    def forward(self) -> np.ndarray:
        """``P_k G`` ``(n, n_plants)``."""
        return self.plants * self.controller[:, None]

    @cached_property
    def loop(self) -> np.ndarray:
        """``L_k = P_k G H`` ``(n, n_plants)``."""
        return self.forward if self.sensor is None else self.forward * self.sensor[:, None]

    @cached_property
    def sensitivity(self) -> np.ndarray:
        """``S_k = 1/(1 + L_k)`` ``(n, n_plants)`` (``inf`` where ``1 + L_k = 0``)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return 1.0 / (1.0 + self.loop)

    @cached_property
    def loop_db(self) -> np.ndarray:
        """``20 log10 |L_k|`` ``(n, n_plants)``, dB."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return 20.0 * np.log10(np.abs(self.loop))

    @cached_property
    def sensitivity_db(self) -> np.ndarray:
        """``20 log10 |S_k| = -20 log10 |1 + L_k|`` ``(n, n_plants)``, dB."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return -20.0 * np.log10(np.abs(1.0 + self.loop))


@dataclass(frozen=True, eq=False)
class BoundGrid:
    """What a bound kernel needs: templates on the Nichols grid of ``L0 = P0 G``.

    Parameters
    ----------
    omega : numpy.ndarray, rad/s
        ``(F,)`` bound frequencies.
    phases : numpy.ndarray, rad
        ``(P,)`` phases of ``L0``.
    plants : numpy.ndarray, complex
        ``(F, K)`` ``P_k(j omega)``.
    nominal : numpy.ndarray, complex
        ``(F,)`` ``P0(j omega)``.
    """

    omega: np.ndarray
    phases: np.ndarray
    plants: np.ndarray
    nominal: np.ndarray

    @cached_property
    def ratio(self) -> np.ndarray:
        """``|P_k/P0|`` ``(F, K)`` (contiguous)."""
        return np.ascontiguousarray(np.abs(self.plants / self.nominal[:, None]))

    @cached_property
    def ratio_phase(self) -> np.ndarray:
        """``arg(P_k/P0)`` ``(F, K)``, rad (contiguous)."""
        return np.ascontiguousarray(np.angle(self.plants / self.nominal[:, None]))

    @cached_property
    def nominal_magnitude(self) -> np.ndarray:
        """``|P0|`` ``(F,)``."""
        return np.abs(self.nominal)


# --------------------------------------------------------------------------- the protocol
@dataclass(frozen=True)
class Spec(ABC):
    """A closed-loop specification on ``w_lo <= omega <= w_hi`` (rad/s).

    Subclasses state what the spec means (see the module docstring); ``kind`` names
    it in bounds, verification results and JSON, ``is_tracking`` marks the spec
    whose band the prefilter places (at most one per design).

    Parameters
    ----------
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    required_margin_db : float, dB
        Margin the spec requires (>= 0; keyword only; TOML ``margin_db``, default
        :data:`DEFAULT_REQUIRED_MARGIN_DB`): :func:`~hydroqft.qft.design.design` bounds
        :meth:`tightened` and verification reports it met or not (see
        :meth:`margin_curve_db`).
    """

    w_lo: float = field(default=0.0, kw_only=True)
    w_hi: float = field(default=math.inf, kw_only=True)
    required_margin_db: float = field(default=DEFAULT_REQUIRED_MARGIN_DB, kw_only=True)

    kind: ClassVar[str] = "spec"
    is_tracking: ClassVar[bool] = False

    def __post_init__(self):
        lo, hi = _check_range(self.w_lo, self.w_hi)
        object.__setattr__(self, "w_lo", lo)
        object.__setattr__(self, "w_hi", hi)
        r = self.required_margin_db
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not (
                math.isfinite(r) and 0.0 <= r <= 20.0):
            raise HydroqftError(f"{self.kind}: margin_db must be a number in [0, 20] dB, "
                                f"got {r!r}")
        object.__setattr__(self, "required_margin_db", float(r))

    def active(self, omega) -> np.ndarray:
        """Mask of the frequencies inside ``[w_lo, w_hi]``.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies.

        Returns
        -------
        numpy.ndarray of bool
            True where ``w_lo <= omega <= w_hi``, same shape as ``omega``.
        """
        omega = np.asarray(omega, dtype=float)
        return (omega >= self.w_lo) & (omega <= self.w_hi)

    # ---- what the spec means
    @abstractmethod
    def closed_loop(self, loop: LoopResponse) -> np.ndarray:
        """The closed-loop function ``f_k`` whose magnitude the spec limits.

        Parameters
        ----------
        loop : LoopResponse
            Frequency responses of the loop at ``loop.omega`` (rad/s), plant by plant.

        Returns
        -------
        numpy.ndarray, complex
            ``f_k(j omega)`` ``(n, n_plants)``, in the unit of the spec's weight.
        """

    def closed_loop_db(self, loop: LoopResponse) -> np.ndarray:
        """``20 log10 |f_k|``: what the loop shaper evaluates.

        Parameters
        ----------
        loop : LoopResponse
            Frequency responses of the loop at ``loop.omega`` (rad/s), plant by plant.

        Returns
        -------
        numpy.ndarray, dB
            ``(n, n_plants)`` magnitudes of :meth:`closed_loop`.
        """
        with np.errstate(divide="ignore", invalid="ignore"):
            return 20.0 * np.log10(np.abs(self.closed_loop(loop)))

    @abstractmethod
    def weight(self, omega, select=None) -> np.ndarray:
        """Upper bound ``|W(j omega)|`` on ``|f|``.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies; an array weight is aligned with them (one value each).
        select : array_like of bool or None
            Return the values at ``omega[select]`` only.

        Returns
        -------
        numpy.ndarray
            ``|W(j omega)|`` (linear, not dB), one value per selected frequency.
        """

    def lower_weight(self, omega, select=None) -> np.ndarray | None:
        """Lower bound on ``|f|``.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies; an array weight is aligned with them (one value each).
        select : array_like of bool or None
            Return the values at ``omega[select]`` only.

        Returns
        -------
        numpy.ndarray or None
            The lower bound (linear, not dB) per selected frequency; ``None`` for a
            one-sided spec.
        """
        return None

    @property
    def frequency_aligned(self) -> bool:
        """True when a weight is an array over frequency (it then needs its own grid)."""
        return False

    @abstractmethod
    def bound(self, grid: BoundGrid, active: np.ndarray) -> Intervals:
        """Allowed ``|L0|`` intervals at every frequency and phase of ``grid``.

        Parameters
        ----------
        grid : BoundGrid
            Templates on the Nichols grid: ``F`` frequencies (rad/s), ``P`` phases (rad).
        active : numpy.ndarray of bool
            ``(F,)`` frequencies where the spec applies; everything is allowed elsewhere.

        Returns
        -------
        lo, hi : numpy.ndarray, dB
            ``(F, P, n)`` lower and upper ends of the allowed ``|L0|`` intervals.
        count : numpy.ndarray of int
            ``(F, P)`` number of valid intervals at each grid point.
        """

    def margin_db(self, magnitude: np.ndarray, upper: np.ndarray,
                  lower: np.ndarray | None = None) -> tuple[np.ndarray, str | None]:
        """Verification margin (dB, negative = violated) of ``|f|`` ``(n, n_plants)``.

        Parameters
        ----------
        magnitude : numpy.ndarray
            ``|f_k|`` ``(n, n_plants)``.
        upper, lower : numpy.ndarray
            ``(n,)`` bounds from :meth:`weight` / :meth:`lower_weight` (``lower`` may be
            ``None``).

        Returns
        -------
        margin : numpy.ndarray, dB
            ``20 log10(upper/|f|)``, for a band the smaller of that and
            ``20 log10(|f|/lower)``; a non-finite closed loop counts as ``-inf``.
        side : str or None
            ``"upper"`` or ``"lower"``: the binding side of a band.
        """
        with np.errstate(divide="ignore", invalid="ignore"):
            margin = 20.0 * np.log10(upper[:, None] / magnitude)
            if lower is not None:
                m_lo = 20.0 * np.log10(magnitude / lower[:, None])
        # a non-finite closed loop (|1+L| = 0) is a violation, never a pass
        margin = np.where(np.isnan(margin), -np.inf, margin)
        if lower is None:
            return margin, None
        m_lo = np.where(np.isnan(m_lo), -np.inf, m_lo)
        side = "upper" if float(np.min(margin)) <= float(np.min(m_lo)) else "lower"
        return np.minimum(margin, m_lo), side

    def shaping_check(self, omega: np.ndarray, plants: np.ndarray,
                      prefilter: np.ndarray | None = None) -> ShapingCheck:
        """Exact per-frequency margin for the loop shaper at fixed ``omega``.

        Parameters
        ----------
        omega : numpy.ndarray, rad/s
            ``(n,)`` frequencies of the checks.
        plants : numpy.ndarray, complex
            ``(n, n_plants)`` ``P_k(j omega)``.
        prefilter : numpy.ndarray or None, complex
            ``(n,)`` ``F(j omega)`` when the prefilter is fixed, else ``None``.

        Returns
        -------
        callable
            ``check(loop)`` -> ``(n,)`` worst margin over the plants (dB) for a
            :class:`LoopResponse` at ``omega``.
        """
        wdb = 20.0 * np.log10(self.weight(omega))
        low = self.lower_weight(omega)
        ldb = None if low is None else 20.0 * np.log10(low)

        def check(loop: LoopResponse) -> np.ndarray:
            f = self.closed_loop_db(loop)
            v = wdb - f.max(axis=1)
            return v if ldb is None else np.minimum(v, f.min(axis=1) - ldb)

        return check

    # ---- the required margin
    def informative(self, omega, select=None) -> np.ndarray:
        """Where the margin of :meth:`margin_curve_db` says something about the loop.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies; an array weight is aligned with them (one value each).
        select : array_like of bool or None
            Return the values at ``omega[select]`` only.

        Returns
        -------
        numpy.ndarray of bool
            True everywhere for a ``|f| <= W`` spec.
        """
        w = np.asarray(omega, dtype=float)
        return np.ones(int(w.size if select is None else np.count_nonzero(select)), bool)

    def margin_curve_db(self, magnitude: np.ndarray, upper: np.ndarray,
                        lower: np.ndarray | None = None) -> np.ndarray:
        """The margin held against :attr:`required_margin_db`, per frequency (dB).

        Parameters
        ----------
        magnitude : numpy.ndarray
            ``|f_k|`` ``(n, n_plants)``.
        upper, lower : numpy.ndarray
            ``(n,)`` bounds from :meth:`weight` / :meth:`lower_weight`.

        Returns
        -------
        numpy.ndarray, dB
            ``(n,)`` the worst plant's :meth:`margin_db`.
        """
        return np.min(self.margin_db(magnitude, upper, lower)[0], axis=1)

    def tightened(self) -> Spec:
        """The spec whose bounds hold with :attr:`required_margin_db` to spare.

        Returns
        -------
        Spec
            The spec itself here: a spec defined outside hydroqft overrides this to
            honour its required margin in the bounds (verification reports it anyway).
        """
        return self

    # ---- variants used by design()
    def with_tracking_slack(self, slack_db: float) -> Spec:
        """This spec with its tracking bounds asking for less spread.

        Parameters
        ----------
        slack_db : float, dB
            Spread the bounds ask for below the allowed one (see :class:`Tracking`).

        Returns
        -------
        Spec
            A copy with ``slack_db``; the spec itself for specs without a band.
        """
        return self

    def disturbance_plants(self):
        """The spec's own disturbance path ``P2``.

        Returns
        -------
        TransferFunction, PlantFamily or None
            One ``P2`` for all plants, a
            :class:`~hydroqft.qft.templates.PlantFamily` with one per plant, or
            ``None`` when the spec has no disturbance path of its own.
        """
        return None

    def with_disturbance_plants(self, p2) -> Spec:
        """This spec with another disturbance family where it has one of its own.

        Parameters
        ----------
        p2 : TransferFunction, PlantFamily or None
            The new disturbance path, e.g. the ``P2`` of each plant of a new family
            (see :func:`~hydroqft.qft.design.with_family`).

        Returns
        -------
        Spec
            A copy using ``p2``; the spec itself when it has no disturbance path
            of its own.
        """
        return self


class QuadraticSpec(Spec):
    """``|f| <= W`` specs whose bound is ``alpha g^2 + beta cos(phi + theta_k) g + gamma >= 0``.

    ``g = |L0|``, ``phi`` the phase of ``L0`` and ``theta_k`` that of ``P_k/P0``; the
    inequality is solved in closed form per plant (:func:`~hydroqft.qft._kernels.
    quadratic_bounds`).  Subclasses give :meth:`quadratic_coefficients`,
    :meth:`Spec.closed_loop` and :meth:`Spec.weight`.

    Parameters
    ----------
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    @abstractmethod
    def quadratic_coefficients(self, grid: BoundGrid
                               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Coefficients of the quadratic inequality in ``g = |L0|`` (see the class).

        Parameters
        ----------
        grid : BoundGrid
            Templates on the Nichols grid: ``F`` frequencies (rad/s), ``K`` plants.

        Returns
        -------
        alpha, beta, gamma : numpy.ndarray
            ``(F, K)`` coefficients of ``alpha g^2 + beta cos(phi + theta_k) g + gamma >= 0``
            (``g`` linear, not dB).
        """

    def bound(self, grid: BoundGrid, active: np.ndarray) -> Intervals:
        """Allowed ``|L0|`` intervals from :meth:`quadratic_coefficients`, in closed form.

        Parameters
        ----------
        grid : BoundGrid
            Templates on the Nichols grid: ``F`` frequencies (rad/s), ``P`` phases (rad).
        active : numpy.ndarray of bool
            ``(F,)`` frequencies where the spec applies; everything is allowed elsewhere.

        Returns
        -------
        lo, hi : numpy.ndarray, dB
            ``(F, P, n)`` lower and upper ends of the allowed ``|L0|`` intervals.
        count : numpy.ndarray of int
            ``(F, P)`` number of valid intervals at each grid point.
        """
        a, b, c = (np.ascontiguousarray(v, dtype=float)
                   for v in self.quadratic_coefficients(grid))
        return K.run_with_cap(K.quadratic_bounds, a, b, c, grid.ratio_phase,
                              np.ascontiguousarray(grid.phases), active, rows=(0, 1, 2, 3, 5))


@dataclass(frozen=True)
class _SingleWeight(QuadraticSpec):
    """A :class:`QuadraticSpec` with one weight field, named by ``weight_field``."""

    weight_field: ClassVar[str] = "W"

    def __post_init__(self):
        super().__post_init__()
        name = f"{type(self).__name__}.{self.weight_field}"
        object.__setattr__(self, self.weight_field,
                           _check_weight(getattr(self, self.weight_field), name))

    def weight(self, omega, select=None) -> np.ndarray:
        return _weight_at(getattr(self, self.weight_field), np.asarray(omega, dtype=float),
                          select, self.kind)

    @property
    def frequency_aligned(self) -> bool:
        return _is_aligned(getattr(self, self.weight_field))

    def tightened(self) -> Spec:
        """The spec with its weight lowered by :attr:`required_margin_db`.

        Returns
        -------
        Spec
            ``|f| <= W 10^(-margin/20)`` (same range, required margin 0).
        """
        if self.required_margin_db == 0.0:
            return self
        k = 10.0 ** (-self.required_margin_db / 20.0)
        w = getattr(self, self.weight_field)
        w = (TransferFunction(w.num_coeffs * k, w.den_coeffs) if isinstance(w, TransferFunction)
             else w * k)
        return dataclasses.replace(self, **{self.weight_field: w}, required_margin_db=0.0)


class _Complementary(_SingleWeight):
    """``|L/(1+L)| <= W``: the complementary sensitivity under one weight."""

    def closed_loop(self, loop: LoopResponse) -> np.ndarray:
        return loop.loop * loop.sensitivity

    def closed_loop_db(self, loop: LoopResponse) -> np.ndarray:
        return loop.loop_db + loop.sensitivity_db

    def quadratic_coefficients(self, grid: BoundGrid):
        w = self.weight(grid.omega)[:, None]
        r = grid.ratio
        w2 = w * w
        return (w2 - 1.0) * r * r, 2.0 * w2 * r, np.broadcast_to(w2, r.shape)


# --------------------------------------------------------------------------- the specs
@dataclass(frozen=True)
class RobustStability(_Complementary):
    """``|L/(1+L)| <= M`` for every plant (eq. 3.2); gain margin ``>= 1 + 1/M``.

    Parameters
    ----------
    M : float, array_like or TransferFunction
        Bound on ``|T|`` (linear, not dB; > 0): a number, one value per design
        frequency, or a transfer function whose magnitude is used.
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    M: object = 1.2
    kind = "stability"
    weight_field = "M"


@dataclass(frozen=True)
class SensorNoise(_Complementary):
    """``|L/(1+L)| <= W`` (complementary sensitivity with a frequency weight).

    Parameters
    ----------
    W : float, array_like or TransferFunction
        Bound on ``|T|`` (linear, not dB; > 0): a number, one value per design
        frequency, or a transfer function whose magnitude is used.
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    W: object = 1.0
    kind = "sensor_noise"


@dataclass(frozen=True)
class Sensitivity(_SingleWeight):
    """``|1/(1+L)| <= M`` (eq. 3.5, disturbance at the plant output).

    Parameters
    ----------
    M : float, array_like or TransferFunction
        Bound on ``|S|`` (linear, not dB; > 0): a number, one value per design
        frequency, or a transfer function whose magnitude is used.
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    M: object = 2.0
    kind = "sensitivity"
    weight_field = "M"

    def closed_loop(self, loop: LoopResponse) -> np.ndarray:
        return loop.sensitivity

    def closed_loop_db(self, loop: LoopResponse) -> np.ndarray:
        return loop.sensitivity_db

    def quadratic_coefficients(self, grid: BoundGrid):
        w = self.weight(grid.omega)[:, None]
        r = grid.ratio
        return r * r, 2.0 * r, np.broadcast_to(1.0 - 1.0 / (w * w), r.shape)


@dataclass(frozen=True)
class InputDisturbance(_SingleWeight):
    """``|P2/(1+L)| <= W`` (eq. 3.4).

    Parameters
    ----------
    W : float, array_like or TransferFunction
        Bound on ``|P2 S|`` in the unit of ``P2`` (e.g. N/N or m/N for a force
        disturbance; > 0): a number, one value per design frequency, or a
        transfer function whose magnitude is used.
    disturbance_plant : TransferFunction, PlantFamily or None
        ``None`` (``P2 = P`` plant by plant), one :class:`TransferFunction` for
        all plants, or a :class:`~hydroqft.qft.templates.PlantFamily` with one
        ``P2`` per plant.
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    W: object = 1.0
    disturbance_plant: object = None
    kind = "input_disturbance"

    def disturbance_response(self, omega: np.ndarray, plants: np.ndarray) -> np.ndarray:
        """The disturbance path ``P2_k(j omega)`` next to the plants.

        Parameters
        ----------
        omega : numpy.ndarray, rad/s
            ``(n,)`` frequencies.
        plants : numpy.ndarray, complex
            ``(n, n_plants)`` ``P_k(j omega)`` (returned as is when ``P2 = P``).

        Returns
        -------
        numpy.ndarray, complex
            ``(n, n_plants)`` ``P2_k(j omega)``.

        Raises
        ------
        HydroqftError
            When a disturbance family has another number of plants than ``plants``.
        """
        from hydroqft.qft.templates import PlantFamily

        d = self.disturbance_plant
        if d is None:
            return plants
        if isinstance(d, TransferFunction):
            return d.freqresp(omega)[:, None] * np.ones(plants.shape[1])
        if isinstance(d, PlantFamily):
            if len(d) != plants.shape[1]:
                raise HydroqftError(f"disturbance_plant has {len(d)} plants, the family has "
                                    f"{plants.shape[1]}; give one P2 per plant")
            return d.templates(omega)
        raise HydroqftError("disturbance_plant must be None, a TransferFunction or a "
                            "PlantFamily")

    def disturbance_plants(self):
        return self.disturbance_plant

    def with_disturbance_plants(self, p2) -> InputDisturbance:
        if self.disturbance_plant is None:
            return self
        return dataclasses.replace(self, disturbance_plant=p2)

    def closed_loop(self, loop: LoopResponse) -> np.ndarray:
        return self.disturbance_response(loop.omega, loop.plants) * loop.sensitivity

    def shaping_check(self, omega, plants, prefilter=None) -> ShapingCheck:
        wdb = 20.0 * np.log10(self.weight(omega))
        p2db = 20.0 * np.log10(np.abs(self.disturbance_response(omega, plants)))

        def check(loop: LoopResponse) -> np.ndarray:
            return wdb - (p2db + loop.sensitivity_db).max(axis=1)

        return check

    def quadratic_coefficients(self, grid: BoundGrid):
        w = self.weight(grid.omega)[:, None]
        p2 = np.abs(self.disturbance_response(grid.omega, grid.plants))
        if not np.all(np.isfinite(p2)):
            raise HydroqftError("disturbance plant P2 is infinite/NaN at a design frequency")
        r = grid.ratio
        return r * r, 2.0 * r, 1.0 - (p2 / w) ** 2


@dataclass(frozen=True)
class ControlEffort(_SingleWeight):
    """``|G/(1+L)| <= W`` with ``G = L0/P0``.

    Parameters
    ----------
    W : float, array_like or TransferFunction
        Bound on ``|G S|`` in the unit of the controller (e.g. V/m; > 0): a
        number, one value per design frequency, or a transfer function whose
        magnitude is used.
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    W: object = 1.0
    kind = "control_effort"

    def closed_loop(self, loop: LoopResponse) -> np.ndarray:
        return loop.controller[:, None] * loop.sensitivity

    def closed_loop_db(self, loop: LoopResponse) -> np.ndarray:
        return loop.sensitivity_db + 20.0 * np.log10(np.abs(loop.controller))[:, None]

    def quadratic_coefficients(self, grid: BoundGrid):
        w = self.weight(grid.omega)[:, None]
        w2 = w * w
        r = grid.ratio
        return (w2 * r * r - 1.0 / (grid.nominal_magnitude[:, None] ** 2), 2.0 * w2 * r,
                np.broadcast_to(w2, r.shape))


@dataclass(frozen=True)
class Tracking(Spec):
    """``Tl <= |F T| <= Tu`` (eq. 3.3).

    The bound on ``L0`` limits the spread ``max_k |T_k| / min_k |T_k| <=
    |Tu|/|Tl|``; the prefilter ``F`` then places the band.  ``slack_db`` (bounds
    only) asks the loop for a spread smaller by ``min(slack_db, delta_dB / 2)``, which
    leaves a low-order prefilter room; verification always uses ``Tu``/``Tl`` as given.

    Parameters
    ----------
    Tu, Tl : float, array_like or TransferFunction
        Upper and lower bounds on ``|F T|`` (linear, not dB; > 0, ``Tl <= Tu``):
        numbers, one value per design frequency, or transfer functions (the
        tracking models) whose magnitudes are used.
    slack_db : float, dB
        Spread the bounds ask for below ``|Tu|/|Tl|`` (>= 0; keyword only).
    w_lo, w_hi : float, rad/s
        Frequency range in which the spec applies (keyword only).
    """

    Tu: object = 1.0
    Tl: object = 1.0
    slack_db: float = field(default=0.0, kw_only=True)
    kind = "tracking"
    is_tracking = True

    def __post_init__(self):
        super().__post_init__()
        if not (np.isfinite(self.slack_db) and self.slack_db >= 0):
            raise HydroqftError("Tracking.slack_db must be a finite number >= 0 (dB)")
        object.__setattr__(self, "Tu", _check_weight(self.Tu, "Tracking.Tu"))
        object.__setattr__(self, "Tl", _check_weight(self.Tl, "Tracking.Tl"))
        a, b = self.Tu, self.Tl
        if isinstance(a, TransferFunction) or isinstance(b, TransferFunction):
            # check on a dense log grid inside the spec's range
            lo = max(self.w_lo, 1e-4)
            hi = min(self.w_hi, 1e5)
            grid = np.geomspace(lo, max(hi, lo), 2000)
            tu = np.abs(a.freqresp(grid)) if isinstance(a, TransferFunction) else None
            tl = np.abs(b.freqresp(grid)) if isinstance(b, TransferFunction) else None
            if tu is None and np.ndim(a) == 0:
                tu = np.full(grid.shape, float(a))
            if tl is None and np.ndim(b) == 0:
                tl = np.full(grid.shape, float(b))
            if tu is not None and tl is not None and np.any(tl > tu * (1.0 + 1e-9)):
                w = grid[np.argmax(tl > tu * (1.0 + 1e-9))]
                raise HydroqftError(f"Tracking: |Tl| > |Tu| at {w:g} rad/s; the lower bound "
                                    "must not exceed the upper bound")
        elif np.shape(a) != np.shape(b) and np.ndim(a) and np.ndim(b):
            raise HydroqftError("Tracking: Tu and Tl arrays differ in length; give one value "
                                "per design frequency")
        elif np.any(np.asarray(b) > np.asarray(a)):
            raise HydroqftError("Tracking: Tl > Tu; the lower bound must not exceed "
                                "the upper bound")

    def closed_loop(self, loop: LoopResponse) -> np.ndarray:
        F = np.ones(loop.omega.shape) if loop.prefilter is None else loop.prefilter
        return F[:, None] * loop.forward * loop.sensitivity

    def weight(self, omega, select=None) -> np.ndarray:
        return _weight_at(self.Tu, np.asarray(omega, dtype=float), select, "Tracking.Tu")

    def lower_weight(self, omega, select=None) -> np.ndarray:
        return _weight_at(self.Tl, np.asarray(omega, dtype=float), select, "Tracking.Tl")

    @property
    def frequency_aligned(self) -> bool:
        return _is_aligned(self.Tu) or _is_aligned(self.Tl)

    def with_tracking_slack(self, slack_db: float) -> Tracking:
        return dataclasses.replace(self, slack_db=slack_db)

    def tightened(self) -> Tracking:
        """The spec whose bounds ask for :attr:`required_margin_db` less spread.

        Returns
        -------
        Tracking
            ``slack_db = max(slack_db, margin)`` (at most half the allowed spread).
        """
        return dataclasses.replace(self, slack_db=max(self.slack_db, self.required_margin_db),
                                   required_margin_db=0.0)

    def informative(self, omega, select=None) -> np.ndarray:
        """Where the allowed spread ``|Tu|/|Tl|`` is at least :data:`TRACKING_INFORMATIVE_DB`.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies; an array weight is aligned with them (one value each).
        select : array_like of bool or None
            Return the values at ``omega[select]`` only.

        Returns
        -------
        numpy.ndarray of bool
            One flag per selected frequency.
        """
        w = np.asarray(omega, dtype=float)
        ddb = 20.0 * np.log10(self.weight(w, select) / self.lower_weight(w, select))
        return ddb >= TRACKING_INFORMATIVE_DB

    def margin_curve_db(self, magnitude: np.ndarray, upper: np.ndarray,
                        lower: np.ndarray | None = None) -> np.ndarray:
        """Allowed spread less the closed loops' spread, per frequency (dB).

        Parameters
        ----------
        magnitude : numpy.ndarray
            ``|F T_k|`` ``(n, n_plants)``.
        upper, lower : numpy.ndarray
            ``(n,)`` ``|Tu|`` and ``|Tl|``.

        Returns
        -------
        numpy.ndarray, dB
            ``20 log10(|Tu|/|Tl|) - 20 log10(max_k |T_k| / min_k |T_k|)`` (the prefilter
            cancels); a non-finite closed loop counts as ``-inf``.
        """
        with np.errstate(divide="ignore", invalid="ignore"):
            db = 20.0 * np.log10(magnitude)
            m = 20.0 * np.log10(upper / lower) - (db.max(axis=1) - db.min(axis=1))
        return np.where(np.isfinite(m) | (m > 0), m, -np.inf)

    def bound(self, grid: BoundGrid, active: np.ndarray) -> Intervals:
        """Spread bound, exact: closed-form roots on the pieces of the template envelopes.

        See :mod:`hydroqft.qft.bounds`.

        Parameters
        ----------
        grid : BoundGrid
            Templates on the Nichols grid: ``F`` frequencies (rad/s), ``P`` phases (rad).
        active : numpy.ndarray of bool
            ``(F,)`` frequencies where the spec applies; everything is allowed elsewhere.

        Returns
        -------
        lo, hi : numpy.ndarray, dB
            ``(F, P, n)`` lower and upper ends of the allowed ``|L0|`` intervals.
        count : numpy.ndarray of int
            ``(F, P)`` number of valid intervals at each grid point.
        """
        delta = self.delta(grid.omega)
        # delta^2 - 1 without cancellation (delta -> 1 at low frequencies)
        dm1 = np.ascontiguousarray((delta - 1.0) * (delta + 1.0), dtype=float)
        return K.run_with_cap(K.tracking_bounds, grid.ratio, grid.ratio_phase,
                              np.ascontiguousarray(grid.phases), dm1, active,
                              rows=(0, 1, 3, 4))

    def shaping_check(self, omega, plants, prefilter=None) -> ShapingCheck:
        """Exact per-frequency tracking margin for the loop shaper at fixed ``omega``.

        Without ``prefilter``: the spread margin ``delta_dB - min(slack, delta_dB/2) -
        spread_dB``; with it, the margin of every ``|F T_k|`` inside ``[Tl, Tu]``.

        Parameters
        ----------
        omega : numpy.ndarray, rad/s
            ``(n,)`` frequencies of the checks.
        plants : numpy.ndarray, complex
            ``(n, n_plants)`` ``P_k(j omega)``.
        prefilter : numpy.ndarray or None, complex
            ``(n,)`` ``F(j omega)`` when the prefilter is fixed, else ``None``.

        Returns
        -------
        callable
            ``check(loop)`` -> ``(n,)`` worst margin over the plants (dB) for a
            :class:`LoopResponse` at ``omega``.
        """
        if prefilter is None:
            ddb = 20.0 * np.log10(self.delta(omega))

            def spread(loop: LoopResponse) -> np.ndarray:
                t = loop.loop_db + loop.sensitivity_db
                return ddb - (t.max(axis=1) - t.min(axis=1))

            return spread
        fdb = 20.0 * np.log10(np.abs(prefilter))
        tu = 20.0 * np.log10(self.weight(omega)) - fdb
        tl = 20.0 * np.log10(self.lower_weight(omega)) - fdb

        def band(loop: LoopResponse) -> np.ndarray:
            t = loop.loop_db + loop.sensitivity_db
            return np.minimum(tu - t.max(axis=1), t.min(axis=1) - tl)

        return band


    def delta(self, omega) -> np.ndarray:
        """Allowed spread ``|Tu|/|Tl|`` at ``omega``, less the slack.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies.

        Returns
        -------
        numpy.ndarray
            Spread ratio (linear, >= 1) per frequency, reduced by
            ``min(slack_db, delta_dB / 2)``.

        Raises
        ------
        HydroqftError
            When ``|Tl| > |Tu|`` at some frequency.
        """
        tu = weight_magnitude(self.Tu, omega, "Tracking.Tu")
        tl = weight_magnitude(self.Tl, omega, "Tracking.Tl")
        bad = tl > tu * (1.0 + 1e-12)
        if np.any(bad):
            w = np.asarray(omega, dtype=float)[bad][0]
            raise HydroqftError(f"Tracking: |Tl| > |Tu| at {w:g} rad/s; the lower bound must "
                                "not exceed the upper bound")
        d = np.maximum(tu / tl, 1.0)
        if self.slack_db > 0:
            ddb = 20.0 * np.log10(d)
            d = 10.0 ** ((ddb - np.minimum(self.slack_db, 0.5 * ddb)) / 20.0)
        return d


def spec_names(specs: Iterable[Spec]) -> list[str]:
    """Unique names of ``specs``: their ``kind``, then ``kind_2``, ``kind_3`` ... on repeats.

    Parameters
    ----------
    specs : iterable of Spec
        Specifications, in design order.

    Returns
    -------
    list of str
        One name per spec, in the same order.
    """
    names: list[str] = []
    for spec in specs:
        name = spec.kind
        i = 2
        while name in names:
            name = f"{spec.kind}_{i}"
            i += 1
        names.append(name)
    return names


def tracking_spec(specs: Iterable[Spec]) -> Spec | None:
    """The first spec marked ``is_tracking`` (the band the prefilter places).

    Parameters
    ----------
    specs : iterable of Spec
        Specifications, in design order.

    Returns
    -------
    Spec or None
        The tracking spec, or ``None`` when there is none.
    """
    return next((s for s in specs if s.is_tracking), None)
