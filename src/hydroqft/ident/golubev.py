"""Golubev-Horowitz (1982) identification of a rational transfer function.

Niksefat (2002), section 4.2.1, fits ``R(s) = P_m(s) / Q_n(s)`` with

    P_m(s) = sum_{k=0}^m p_k s^k,      Q_n(s) = sum_{k=0}^n q_k s^k,   q_n = 1,

to a finite record ``(x(t), y(t))`` on ``[0, T]`` that starts at rest.  The ODE
``Q(d/dt) y = P(d/dt) x`` is integrated ``n`` times from 0 (zero initial
conditions), which gives an equation that involves only repeated integrals
``y^(-j)`` and ``x^(-j)`` of the data:

    y(t) = - sum_{k=0}^{n-1} q_k y^(k-n)(t) + sum_{k=0}^{m} p_k x^(k-n)(t).

The equation error is linear in the coefficients, so minimizing

    I = h * sum_i [ sum_k q_k y^(k-n)(t_i) - sum_k p_k x^(k-n)(t_i) ]^2

is a linear least-squares problem.  Only integration is applied to the data,
never differentiation, so the method is robust to measurement noise.

The repeated integrals are computed iteratively by the cumulative trapezoid
rule on the given (possibly uneven) time grid; the integration error is
``O(h^2)``.  The regression columns (powers of ``t`` in magnitude) are scaled
to unit norm before :func:`numpy.linalg.lstsq` and unscaled afterwards.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable, Sequence

import numpy as np
from numba import njit
from numpy.typing import ArrayLike
from scipy import linalg, signal
from scipy.integrate import cumulative_trapezoid

from hydroqft.errors import HydroqftError
from hydroqft.lti.hold import foh_matrices
from hydroqft.lti.transfer import TransferFunction

__all__ = ["JOINT_TOLERANCE_PERCENT", "MAX_CONDITION", "MIN_FIT_PERCENT",
           "MIN_SAMPLES_PER_PARAMETER", "MIN_WINDOW_SAMPLES_PER_COLUMN", "MARGINAL_GROWTH",
           "GolubevEstimator"]

#: A record must hold at least this many samples per estimated coefficient
#: (``num_order + den_order + 1`` coefficients).
MIN_SAMPLES_PER_PARAMETER = 10

#: Default fit threshold, percent: a fit below it is reported as not acceptable.
MIN_FIT_PERCENT = 80.0

#: Default limit on the condition number of the (column-scaled) regression: the
#: least-squares solution loses about log10(cond) significant digits, so above 1e8
#: fewer than half of float64's 16 digits are left and a measured record's noise
#: (far above 1e-8 relative) decides the coefficients; typical well-posed fits of
#: the thesis's orders are 1e1-1e4.
MAX_CONDITION = 1e8

#: Default tolerance, percentage points: a joint fit of several records more than this
#: below the median of the records fitted one at a time is flagged (the records do not
#: share one model, or one of them is corrupted).
JOINT_TOLERANCE_PERCENT = 10.0

#: A pole counts as stable when its real part sigma satisfies ``sigma T <= MARGINAL_GROWTH``
#: for the longest record duration T: its mode grows by at most 1 % over the record, which
#: the record cannot tell from an integrator (a fitted integrator of a position plant
#: lands a little left or right of 0, e.g. at +-7e-4 rad/s with 1 % noise).
MARGINAL_GROWTH = 0.01

#: The long-record fallback's smallest window: this many samples per column of the
#: windowed regression (``m + n + 1`` coefficients and ``n`` initial conditions).
MIN_WINDOW_SAMPLES_PER_COLUMN = 20

_FORMS = ("rational", "alpha")


def _check_order(value, name: str) -> int:
    if not isinstance(value, numbers.Integral) or isinstance(value, bool):
        raise HydroqftError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if value < 0:
        raise HydroqftError(f"{name} must be >= 0, got {value}; use a non-negative order")
    return value


def _as_signal(x, name: str, index: int | None) -> np.ndarray:
    where = name if index is None else f"record {index}: {name}"
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise HydroqftError(f"{where} must be a 1-D array of real numbers") from exc
    if arr.ndim != 1:
        raise HydroqftError(f"{where} must be 1-D, got shape {arr.shape}; pass a flat array")
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise HydroqftError(
            f"{where} contains {bad} NaN or inf value(s); remove or interpolate them before fitting"
        )
    return arr


def _validate_record(t, u, y, n_params: int, index: int | None):
    where = "" if index is None else f"record {index}: "
    t = _as_signal(t, "t", index)
    u = _as_signal(u, "u", index)
    y = _as_signal(y, "y", index)
    if not (t.size == u.size == y.size):
        raise HydroqftError(
            f"{where}mismatched lengths: len(t)={t.size}, len(u)={u.size}, len(y)={y.size}; "
            "t, u and y must have one sample each per time"
        )
    need = MIN_SAMPLES_PER_PARAMETER * n_params
    if t.size < need:
        raise HydroqftError(
            f"{where}too few samples: {t.size} < {need} "
            f"(= {MIN_SAMPLES_PER_PARAMETER} x {n_params} coefficients); "
            "use a longer or finer record or lower orders"
        )
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0])
        raise HydroqftError(
            f"{where}t is not strictly increasing (t[{k + 1}]={t[k + 1]!r} <= t[{k}]={t[k]!r}); "
            "sort the record and drop duplicate times"
        )
    if np.ptp(u) == 0.0:
        raise HydroqftError(
            f"{where}input u is flat (constant {u[0]!r}); the record carries no information, "
            "use an exciting input such as a ramp-step"
        )
    if not np.any(y):
        raise HydroqftError(f"{where}output y is identically zero; check the measurement channel")
    return t, u, y


def _regression(t: np.ndarray, u: np.ndarray, y: np.ndarray, m: int, n: int):
    """Regressor matrix and regressand of one record.

    Column order matches the parameter vector ``[q_{n-1}, ..., q_0, p_m, ..., p_0]``:
    the column of ``q_k`` is ``-y^(k-n)`` and the column of ``p_k`` is ``x^(k-n)``.
    """
    cols = np.empty((t.size, m + n + 1))
    iy = y
    ix = u
    if n - m == 0:
        cols[:, n] = u  # p_m with m == n multiplies x itself
    for j in range(1, n + 1):  # j-fold integrals
        iy = cumulative_trapezoid(iy, t, initial=0.0)
        ix = cumulative_trapezoid(ix, t, initial=0.0)
        cols[:, j - 1] = -iy  # q_{n-j}
        k = n - j  # p_k with k - n = -j
        if k <= m:
            cols[:, n + (m - k)] = ix
    return cols, y


def _windowed_regression(rec, m: int, n: int, pieces: int):
    """:func:`_regression` of one record split into `pieces` windows of equal sample count,
    the integrals restarted at each window's start and the window's unknown initial
    conditions eliminated.

    Integrating ``Q(d/dt) y = P(d/dt) x`` ``n`` times from a window's start ``t0`` leaves,
    beside the repeated integrals, a polynomial of degree ``n - 1`` in ``t - t0`` whose
    coefficients are the unknown values of ``y, y', ..., x, x', ...`` at ``t0``.  Each
    window's regressor and regressand are projected onto the orthogonal complement of those
    ``n`` polynomial columns (Frisch-Waugh-Lovell: the same coefficients as adding ``n``
    nuisance parameters per window), so no window needs to start at rest, and neither the
    integrals nor the noise they accumulate grow past one window's length.
    """
    t, u, y = rec
    edges = np.linspace(0, t.size, pieces + 1).astype(int)
    parts_a, parts_b = [], []
    for i0, i1 in zip(edges[:-1], edges[1:], strict=True):
        tw = t[i0:i1]
        a, b = _regression(tw, u[i0:i1], y[i0:i1], m, n)
        if n:
            basis = np.vander((tw - tw[0]) / (tw[-1] - tw[0]), n, increasing=True)
            q, _ = np.linalg.qr(basis)
            a = a - q @ (q.T @ a)
            b = b - q @ (q.T @ b)
        parts_a.append(a)
        parts_b.append(b)
    return np.vstack(parts_a), np.concatenate(parts_b)


def _window_counts(recs, m: int, n: int) -> list[float]:
    """Window lengths (s) the long-record fallback tries: the longest record halved again
    and again while every window keeps :data:`MIN_WINDOW_SAMPLES_PER_COLUMN` samples per
    regression and nuisance column."""
    longest = max(float(r[0][-1] - r[0][0]) for r in recs)
    rate = max(r[0].size / max(float(r[0][-1] - r[0][0]), 1e-300) for r in recs)
    min_samples = MIN_WINDOW_SAMPLES_PER_COLUMN * (m + 2 * n + 1)
    lengths, w = [], longest / 2.0
    while w * rate >= min_samples:
        lengths.append(w)
        w /= 2.0
    return lengths


class GolubevEstimator:
    """Golubev-Horowitz integral least-squares fit of ``P_m(s) / Q_n(s)``.

    Parameters
    ----------
    num_order, den_order : int
        Degrees ``m`` and ``n`` of numerator and denominator (``m <= n``).
    form : str
        ``"rational"`` (default) or ``"alpha"``: the thesis's parametric form
        ``alpha_1 / ((s + alpha_2)(s + alpha_3))`` (requires ``num_order=0``,
        ``den_order=2`` and real fitted poles), reported as :attr:`alphas_`.
    min_fit_percent : float, percent
        Fit threshold of :attr:`acceptable_` (default :data:`MIN_FIT_PERCENT`).
    max_condition : float
        Condition-number limit of :attr:`acceptable_` (default :data:`MAX_CONDITION`).
    joint_tolerance : float, percentage points
        How far a joint fit may fall below the median of the records fitted one at a
        time (default :data:`JOINT_TOLERANCE_PERCENT`).
    window : {"auto", None} or float, s
        ``None``: the thesis's fit only (each record integrated from its start, at rest).
        A length: records cut into windows of about that length, each window's initial
        conditions eliminated (the record need not start at rest). ``"auto"`` (default):
        the thesis's fit, and the windowed fit over ever shorter windows when that one is
        poor (see :attr:`window_s_`).

    Attributes
    ----------
    num_, den_ : numpy.ndarray
        Set by :meth:`fit` / :meth:`fit_many`, as all attributes below:
        coefficients in descending powers of ``s``; ``den_[0] == 1`` (monic).
    tf_ : TransferFunction
        :class:`hydroqft.lti.TransferFunction` ``(num_, den_)``, in output unit
        per input unit (e.g. N/V).
    residual_ : float
        RMS of the equation error divided by RMS of the regressand ``y``.
    fit_percent_ : float, %
        ``100 (1 - ||y - y_sim|| / ||y - mean(y)||)`` where ``y_sim`` is the
        response of :attr:`tf_` to ``u`` from :func:`scipy.signal.lsim` on the
        record's time grid (MATLAB ``compare``).  Computed on first access and
        cached, because ``lsim`` costs far more than the fit itself.  For
        :meth:`fit_many` it aggregates all records (each with its own mean);
        :attr:`fit_percents_` gives one value per record.
    n_samples_ : int
        Number of samples used (summed over records).
    alphas_ : tuple of float
        ``(alpha_1, alpha_2, alpha_3)`` with ``alpha_2 <= alpha_3`` (``alpha_2``,
        ``alpha_3`` in rad/s); only for ``form="alpha"``.
    poles_ : numpy.ndarray, rad/s
        Poles of :attr:`tf_`.
    stable_ : bool
        Whether no pole's mode grows over the record: every real part sigma has
        ``sigma T <= MARGINAL_GROWTH`` (T the longest record, :data:`MARGINAL_GROWTH`).
    condition_number_ : float
        Condition number of the column-scaled regression matrix (``inf`` when it is
        rank deficient).
    separate_fit_percents_ : list of float, %
        For :meth:`fit_many`: the fit of each record fitted on its own (its own model),
        to compare with :attr:`fit_percents_`; for :meth:`fit` the one fit.
    joint_consistent_ : bool
        False when a joint fit is more than ``joint_tolerance`` below the median of
        :attr:`separate_fit_percents_`.
    quality_issues_ : list of str
        One sentence per failed check (unstable, ill-conditioned, below the fit
        threshold, joint fit worse than the records alone); empty when acceptable.
    acceptable_ : bool
        ``not quality_issues_``.
    window_s_ : float or None, s
        ``None`` for the thesis's fit (each record integrated from its start, at rest).
        When that fit is poor (unstable, ill-conditioned or below the fit threshold), the
        records are cut into windows of ever shorter length, halved from half the longest
        record while each window keeps :data:`MIN_WINDOW_SAMPLES_PER_COLUMN` samples per
        column, each window's unknown initial conditions eliminated; the window length of
        the best fit is kept here (``None`` when no window fits better): a fit that passes
        those three checks before any that does not, then the higher fit percentage.
    """

    def __init__(self, num_order: int, den_order: int, *, form: str = "rational",
                 min_fit_percent: float = MIN_FIT_PERCENT, max_condition: float = MAX_CONDITION,
                 joint_tolerance: float = JOINT_TOLERANCE_PERCENT,
                 window: float | str | None = "auto") -> None:
        self.window = window
        self.num_order = num_order
        self.den_order = den_order
        self.form = form
        self.min_fit_percent = min_fit_percent
        self.max_condition = max_condition
        self.joint_tolerance = joint_tolerance

    def __repr__(self) -> str:
        return (
            f"GolubevEstimator(num_order={self.num_order!r}, den_order={self.den_order!r}, "
            f"form={self.form!r}, window={self.window!r})"
        )

    # ------------------------------------------------------------------ checks
    def _check_params(self) -> tuple[int, int]:
        m = _check_order(self.num_order, "num_order")
        n = _check_order(self.den_order, "den_order")
        if m > n:
            raise HydroqftError(
                f"num_order={m} > den_order={n} gives an improper model; use num_order <= den_order"
            )
        if self.form not in _FORMS:
            raise HydroqftError(f"form must be one of {_FORMS}, got {self.form!r}")
        if self.form == "alpha" and (m, n) != (0, 2):
            raise HydroqftError(
                f'form="alpha" needs num_order=0 and den_order=2, got {m} and {n}; '
                'use form="rational" for other orders'
            )
        return m, n

    def _check_window(self) -> float | str | None:
        w = self.window
        if w is None or w == "auto":
            return w
        if isinstance(w, numbers.Real) and not isinstance(w, bool) and np.isfinite(w) and w > 0:
            return float(w)
        raise HydroqftError(f"window must be 'auto', None (the thesis's fit from each "
                            f"record's start) or a length > 0 in s, got {w!r}")

    # --------------------------------------------------------------------- fit
    def fit(self, t, u, y) -> GolubevEstimator:
        """Fit to one record ``(t, u, y)`` that starts at rest.

        Parameters
        ----------
        t : array_like, s
            Strictly increasing sample times (evenly spaced or not).
        u : array_like, input unit (e.g. V)
            Input at the times ``t``, not constant.
        y : array_like, output unit (e.g. N or m)
            Output at the times ``t``, not identically zero.

        Returns
        -------
        GolubevEstimator
            ``self``, fitted (see the fitted attributes of the class).
        """
        m, n = self._check_params()
        rec = _validate_record(t, u, y, m + n + 1, None)
        return self._fit_records([rec], m, n)

    def fit_many(self, records: Iterable[Sequence]) -> GolubevEstimator:
        """Joint fit to several records ``[(t1, u1, y1), (t2, u2, y2), ...]``.

        The regressions of the records (each integrated from its own start, at
        rest) are stacked into one least-squares problem.

        Parameters
        ----------
        records : iterable of (t, u, y)
            Records as in :meth:`fit`: times in s, input (e.g. V) and output
            (e.g. N or m), each starting at rest.

        Returns
        -------
        GolubevEstimator
            ``self``, fitted.
        """
        m, n = self._check_params()
        try:
            records = list(records)
        except TypeError as exc:
            raise HydroqftError("records must be a sequence of (t, u, y) tuples") from exc
        if not records:
            raise HydroqftError("fit_many needs at least one (t, u, y) record")
        recs = []
        for i, r in enumerate(records):
            try:
                t, u, y = r
            except (TypeError, ValueError) as exc:
                raise HydroqftError(
                    f"record {i} must be a (t, u, y) triple; got {type(r).__name__}"
                ) from exc
            recs.append(_validate_record(t, u, y, m + n + 1, i))
        return self._fit_records(recs, m, n)

    def _fit_records(self, recs, m: int, n: int) -> GolubevEstimator:
        """The thesis's fit (integrals from each record's start, at rest); when that fit is
        poor (unstable, ill-conditioned or below the fit threshold), the windowed fit of
        :func:`_windowed_regression` over ever shorter windows, keeping the best one
        (one that passes the checks first, then the higher fit).

        On a long record the ``n``-fold integrals of the measurement noise and of the
        trapezoid rule's error grow like ``T^n``: on 1000 s of a second-order plant with
        0.2 % noise the plain fit is -90 % and the windowed one 99.8 %.  A record that the
        plain fit fits well is fitted exactly as before.
        """
        window = self._check_window()
        if isinstance(window, float):
            shortest = min(r[0].size * window / max(float(r[0][-1] - r[0][0]), window)
                           for r in recs)
            need = MIN_WINDOW_SAMPLES_PER_COLUMN * (m + 2 * n + 1)
            if shortest < need:
                raise HydroqftError(f"window {window:g} s holds {shortest:.0f} samples, fewer "
                                    f"than the {need} that {m + n + 1} coefficients and {n} "
                                    "initial conditions need; give a longer window")
        if window != "auto":
            self._solve(recs, m, n, window)
        else:
            self._solve(recs, m, n, None)
        if window == "auto" and not self._passes_checks():
            best = (False, self.fit_percent_, None)
            for length in _window_counts(recs, m, n):
                self._solve(recs, m, n, length)
                score = (self._passes_checks(), self.fit_percent_, length)
                if score[:2] > best[:2]:
                    best = score
            self._solve(recs, m, n, best[2])
        if self.form == "alpha":
            self.alphas_ = self._alphas()
        return self

    def _passes_checks(self) -> bool:
        """Stable, well conditioned and above the fit threshold (the joint check aside)."""
        return bool(self.stable_ and self.condition_number_ <= self.max_condition
                    and self.fit_percent_ >= self.min_fit_percent)

    def _solve(self, recs, m: int, n: int, window: float | None) -> GolubevEstimator:
        if window is not None:
            parts = [_windowed_regression(r, m, n, max(1, round(float(r[0][-1] - r[0][0])
                                                                 / window)))
                     for r in recs]
            a = np.vstack([p[0] for p in parts])
            b = np.concatenate([p[1] for p in parts])
        elif len(recs) == 1:
            a, b = _regression(*recs[0], m, n)
        else:
            parts = [_regression(*r, m, n) for r in recs]
            a = np.vstack([p[0] for p in parts])
            b = np.concatenate([p[1] for p in parts])
        with np.errstate(over="ignore", invalid="ignore"):
            scale = np.sqrt(np.einsum("ij,ij->j", a, a))
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(scale))):
            big = max(float(np.max(np.abs(r[k]))) for r in recs for k in (1, 2))
            raise HydroqftError(f"the repeated integrals of the record overflow (values up to "
                                f"{big:.3g}); check the data for a corrupted cell, or rescale "
                                "the input and output")
        scale[scale == 0.0] = 1.0
        theta, _, _, sv = np.linalg.lstsq(a / scale, b, rcond=None)
        theta = theta / scale
        err = b - a @ theta
        den = np.concatenate(([1.0], theta[:n]))
        num = theta[n:].copy()

        self.num_ = num
        self.den_ = den
        self.tf_ = TransferFunction(num, den)
        self.residual_ = float(np.sqrt(np.dot(err, err) / np.dot(b, b)))
        self.n_samples_ = int(sum(r[0].size for r in recs))
        self._records = recs
        self.condition_number_ = (float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0
                                  and sv.size == a.shape[1] else float("inf"))
        self.poles_ = np.roots(den)
        longest = max(float(r[0][-1] - r[0][0]) for r in recs)
        self.stable_ = bool(np.all(self.poles_.real * longest <= MARGINAL_GROWTH))
        self.__dict__.pop("_fit_percents", None)
        self.__dict__.pop("_separate", None)
        self.__dict__.pop("alphas_", None)
        self.window_s_ = window
        return self

    def _alphas(self) -> tuple[float, float, float]:
        poles = np.roots(self.den_)
        if np.any(np.abs(poles.imag) > 1e-12 * np.max(np.abs(poles))):
            raise HydroqftError(
                f"fitted poles {np.array2string(poles, precision=6)} are complex, so the model "
                'has no real form alpha_1/((s+alpha_2)(s+alpha_3)); use form="rational"'
            )
        a2, a3 = sorted(-poles.real)
        return (float(self.num_[0]), float(a2), float(a3))

    # ------------------------------------------------------------ fit quality
    def _require_fitted(self) -> None:
        if not hasattr(self, "tf_"):
            raise HydroqftError("this GolubevEstimator is not fitted yet; call fit() first")

    def _compute_fit_percents(self) -> tuple[float, float]:
        """Aggregate and per-record fit percentages (cached)."""
        cached = self.__dict__.get("_fit_percents")
        if cached is not None:
            return cached
        self._require_fitted()
        num_sq = den_sq = 0.0
        per = []
        for t, u, y in self._records:
            with np.errstate(all="ignore"):
                ysim = _simulate(self.num_, self.den_, u, t)
                e2 = float(np.sum((y - ysim) ** 2))
            d2 = float(np.sum((y - y.mean()) ** 2))
            per.append(_percent(e2, d2))
            num_sq += e2
            den_sq += d2
        result = (_percent(num_sq, den_sq), np.array(per))
        self._fit_percents = result
        return result

    # ---------------------------------------------------------------- predict
    def predict(self, t: ArrayLike, u: ArrayLike) -> np.ndarray:
        """Response of the fitted model :attr:`tf_` to the input ``u``, from rest.

        The input is taken as linear between samples (first-order hold, exact for a
        piecewise-linear input); the same simulation gives :attr:`fit_percent_`.

        Parameters
        ----------
        t : array_like, s
            Strictly increasing sample times (evenly spaced or not), at least 2.
        u : array_like, input unit (e.g. V)
            Input at the times ``t``, same length.

        Returns
        -------
        numpy.ndarray, output unit (e.g. N or m)
            The simulated output at the times ``t``.

        Raises
        ------
        HydroqftError
            When the estimator is not fitted, or ``t`` / ``u`` are not finite 1-D arrays
            of one length with ``t`` strictly increasing.
        """
        self._require_fitted()
        t = _as_signal(t, "t", None)
        u = _as_signal(u, "u", None)
        if t.size != u.size:
            raise HydroqftError(f"mismatched lengths: len(t)={t.size}, len(u)={u.size}; "
                                "give one input sample per time")
        if t.size < 2:
            raise HydroqftError(f"predict needs at least 2 samples, got {t.size}")
        dt = np.diff(t)
        if np.any(dt <= 0):
            k = int(np.flatnonzero(dt <= 0)[0])
            raise HydroqftError(f"t is not strictly increasing (t[{k + 1}]={t[k + 1]!r} <= "
                                f"t[{k}]={t[k]!r}); sort the times and drop duplicates")
        return _simulate(self.num_, self.den_, u, t)

    @property
    def fit_percent_(self) -> float:
        return self._compute_fit_percents()[0]

    @property
    def fit_percents_(self) -> np.ndarray:
        return self._compute_fit_percents()[1].copy()

    # ------------------------------------------------------------ fit checks
    @property
    def separate_fit_percents_(self) -> np.ndarray:
        self._require_fitted()
        cached = self.__dict__.get("_separate")
        if cached is None:
            if len(self._records) == 1:
                cached = self.fit_percents_
            else:
                m, n = self._check_params()
                cached = np.array([
                    GolubevEstimator(m, n, min_fit_percent=self.min_fit_percent,
                                     max_condition=self.max_condition,
                                     window=self.window)._fit_records([r], m, n).fit_percent_
                    for r in self._records])
            self._separate = cached
        return cached.copy()

    @property
    def joint_consistent_(self) -> bool:
        if len(self._records) < 2:
            return True
        median = float(np.median(self.separate_fit_percents_))
        return bool(self.fit_percent_ >= median - self.joint_tolerance)

    @property
    def quality_issues_(self) -> list[str]:
        self._require_fitted()
        issues = []
        if not self.stable_:
            worst = self.poles_[int(np.argmax(self.poles_.real))]
            issues.append(f"the model is unstable (pole at {complex(worst):.4g} rad/s)")
        if not self.condition_number_ <= self.max_condition:
            issues.append(f"the regression is ill-conditioned (condition number "
                          f"{self.condition_number_:.3g} > {self.max_condition:.3g}): the "
                          "orders are too high for the record, or the records are too alike")
        fit = self.fit_percent_
        if not fit >= self.min_fit_percent:
            issues.append(f"the fit {fit:.4g} % is below the threshold "
                          f"{self.min_fit_percent:g} %")
        if not self.joint_consistent_:
            median = float(np.median(self.separate_fit_percents_))
            issues.append(f"the joint fit {fit:.4g} % is more than {self.joint_tolerance:g} "
                          f"points below the median {median:.4g} % of the records fitted one "
                          "at a time: they do not share one model")
        return issues

    @property
    def acceptable_(self) -> bool:
        return not self.quality_issues_


def _simulate(num, den, u: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Response from rest of ``num/den`` to ``u`` on the grid ``t`` (input linear between samples).

    On an evenly spaced grid: :func:`scipy.signal.lsim`'s first-order-hold algorithm, its
    matrices computed as ``lsim`` computes them (one matrix exponential) and its
    recurrence ``x[i] = x[i-1] Ad + u[i-1] Bd0 + u[i] Bd1`` run compiled
    (:func:`_foh_recurrence`) instead of in a Python loop: the same operations, so the
    output agrees with ``lsim`` to rounding (``tests/test_golubev_fast.py``: within
    1e-13 of the output's range; a matrix-vector product's summation order is all that
    can differ).  On an uneven grid (``lsim`` refuses it) the same algorithm with one
    matrix exponential per step.
    """
    a, b, c, d = signal.tf2ss(*signal.normalize(num, den))
    ns = a.shape[0]
    if ns == 0:
        return (d[0, 0] * u).astype(float)
    dt = np.diff(t)
    if np.allclose(dt, t[1] - t[0]):
        h = t[1] - t[0]
        m = np.zeros((ns + 2, ns + 2))
        m[:ns, :ns] = a * h
        m[:ns, ns:ns + 1] = b * h
        m[ns, ns + 1] = 1.0
        emt = linalg.expm(m.T)
        bd1 = emt[ns + 1, :ns].copy()
        bd0 = emt[ns, :ns] - bd1
        x = _foh_recurrence(np.ascontiguousarray(emt[:ns, :ns]), bd0, bd1,
                            np.ascontiguousarray(u, dtype=float))
        return x @ c[0] + d[0, 0] * u
    ad, bd0, bd1 = foh_matrices(a, b, dt)
    bd0, bd1 = bd0[:, :, 0], bd1[:, :, 0]
    x = np.zeros((t.size, ns))
    for i in range(dt.size):
        x[i + 1] = ad[i] @ x[i] + bd0[i] * u[i] + bd1[i] * u[i + 1]
    return x @ c[0] + d[0, 0] * u


@njit(cache=True, error_model="numpy")
def _foh_recurrence(ad, bd0, bd1, u):
    """States from rest of ``x[i] = x[i-1] ad + u[i-1] bd0 + u[i] bd1`` (row-vector
    state, as in :func:`scipy.signal.lsim`)."""
    n = u.shape[0]
    ns = ad.shape[0]
    x = np.zeros((n, ns))
    for i in range(1, n):
        for j in range(ns):
            acc = 0.0
            for k in range(ns):
                acc += x[i - 1, k] * ad[k, j]
            x[i, j] = acc + u[i - 1] * bd0[j] + u[i] * bd1[j]
    return x


def _percent(e2: float, d2: float) -> float:
    if not np.isfinite(e2):
        return -np.inf
    if d2 == 0.0:
        return 100.0 if e2 == 0.0 else -np.inf
    return float(100.0 * (1.0 - np.sqrt(e2 / d2)))
