"""The protocol every QFT specification follows (see :mod:`hydroqft.qft.specs`).

:class:`Spec` states in one place what a spec means (closed-loop function, weights,
bound kernel, verification margin, shaping check); :class:`QuadraticSpec` is a spec
that reduces to a quadratic inequality in ``g = |L0|``; :class:`LoopResponse` and
:class:`BoundGrid` are the data its methods read.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.qft import _kernels as K
from hydroqft.qft.specs.weights import check_range

__all__ = ["DEFAULT_REQUIRED_MARGIN_DB", "TRACKING_INFORMATIVE_DB", "BoundGrid",
           "Intervals", "LoopResponse", "QuadraticSpec", "ShapingCheck", "Spec",
           "spec_names", "tracking_spec"]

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
        lo, hi = check_range(self.w_lo, self.w_hi)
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
