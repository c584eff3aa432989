"""The tracking specification ``Tl <= |F T| <= Tu`` (eq. 3.3): the band the prefilter
places, a spread bound on ``L0``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft import _kernels as K
from hydroqft.qft.specs.protocol import (
    TRACKING_INFORMATIVE_DB,
    BoundGrid,
    Intervals,
    LoopResponse,
    ShapingCheck,
    Spec,
)
from hydroqft.qft.specs.weights import check_weight, is_aligned, weight_at, weight_magnitude

__all__ = ["Tracking"]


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
        object.__setattr__(self, "Tu", check_weight(self.Tu, "Tracking.Tu"))
        object.__setattr__(self, "Tl", check_weight(self.Tl, "Tracking.Tl"))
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
        return weight_at(self.Tu, np.asarray(omega, dtype=float), select, "Tracking.Tu")

    def lower_weight(self, omega, select=None) -> np.ndarray:
        return weight_at(self.Tl, np.asarray(omega, dtype=float), select, "Tracking.Tl")

    @property
    def frequency_aligned(self) -> bool:
        return is_aligned(self.Tu) or is_aligned(self.Tl)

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
