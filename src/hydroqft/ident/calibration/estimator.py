"""The calibration as an estimator (the scikit-learn contract) and :func:`calibrate`.

``Calibrator(...)`` only stores the hyperparameters; :meth:`Calibrator.fit` validates
them (:mod:`~hydroqft.ident.calibration.settings`), prepares the records, runs the
multi-start fit (:mod:`~hydroqft.ident.calibration.optimize`), the uncertainty
(:mod:`~hydroqft.ident.calibration.uncertainty`, :mod:`~hydroqft.ident.calibration.profile`,
:mod:`~hydroqft.ident.calibration.bootstrap`) and returns ``self`` with the fitted
attributes ending in ``_``.  :func:`calibrate` is ``Calibrator(...).fit(records).result_``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.ident.calibration.bootstrap import bootstrap_intervals
from hydroqft.ident.calibration.logs import CalibrationRecord
from hydroqft.ident.calibration.optimize import GLOBAL_POINTS, levenberg_marquardt, search
from hydroqft.ident.calibration.problem import CalibrationProblem
from hydroqft.ident.calibration.profile import Profiles, profiled_symbols, run_profiles
from hydroqft.ident.calibration.result import CalibrationResult, RecordFit
from hydroqft.ident.calibration.runs import SUBSTEP_TOLERANCE, substeps_at
from hydroqft.ident.calibration.settings import (
    CalibrationSettings,
    check_stated,
    prepare_records,
    validate_settings,
)
from hydroqft.ident.calibration.space import ParameterScale
from hydroqft.ident.calibration.uncertainty import (
    JacobianRegion,
    ParameterIntervals,
    correlation_matrix,
    jacobian_region,
    parameter_intervals,
    record_leverage,
)
from hydroqft.params.actuator import ActuatorParameters

__all__ = ["Calibrator", "NotFittedError", "calibrate"]

#: the hyperparameters, in the order of :class:`Calibrator`'s signature
HYPERPARAMETERS = ("fit_parameters", "params", "bounds", "starts", "seed", "max_nfev",
                   "workers", "check", "bootstrap", "profile", "loop_sensors", "global_points")


class NotFittedError(HydroqftError, AttributeError):
    """A fitted attribute (``result_``, ...) was read before :meth:`Calibrator.fit`."""


class Calibrator:
    """Fit parameters of the nonlinear model to logged experiments (an estimator).

    ``__init__`` only stores the hyperparameters (nothing is checked or computed);
    :meth:`fit` validates them, fits the records and returns ``self`` with the fitted
    attributes.  The profiles and the bootstrap are hyperparameters, not methods of the
    fitted estimator: a profile that finds a lower cost restarts the fit and can overrule
    the Jacobian's verdict, so the fitted numbers depend on them, and a fitted estimator
    stays a function of its hyperparameters and its data only.  Fitting twice with the
    same hyperparameters and records gives the same numbers.

    Parameters
    ----------
    fit_parameters : sequence of str
        Parameters to fit, by thesis symbol or field name (``calibrate``'s ``fit``).
    params : ActuatorParameters, optional
        The rig and the start values (default: the thesis's rig).
    bounds : mapping of str to tuple of float, optional, SI unit of each parameter
        Bounds overriding :func:`~hydroqft.ident.calibration.parameter_bounds`, for
        fitted parameters only.
    starts : int, optional
        Accurate local fits (default 1): from the ``starts`` best optima of the global
        stage, or without it (``global_points=0``) from the start values and
        ``starts - 1`` Sobol' points.
    seed : int, optional
        Seed of the Sobol' points, the roughness points and the bootstrap (>= 0).
    max_nfev : int, optional
        Residual evaluations per start (default 300; one Jacobian costs 2 per parameter).
    workers : int, optional
        Threads across records (default: the CPU count, at most the record count).
    check : bool, optional
        Check the records against the rig (clipping, saturation, settling time).
    bootstrap : int, optional
        Replicates of the moving-block residual bootstrap over segments (default 0:
        none; else 2 or more; no simulation, so hundreds are cheap).
    profile : int or sequence of str, optional
        Profile likelihoods: of the ``profile`` worst-determined parameters (an int,
        default 0: none; with K > 0 also every estimate at a bound and the parameters
        correlated with it beyond 0.8), or of the named ones.
    loop_sensors : bool, optional
        Closed-loop records run with the rig's sensors (quantization, noise of a fixed
        seed) in the feedback path, as the real loop did, and the model's true outputs
        are compared with the logs (default True); False: ideal sensors.  The noise the
        controller fed back dithers valve and friction, which shifts the response: in
        the benchmark's 20 seeds, k_e from noisy force steps is covered by 17 of 20
        intervals with the sensors in the loop, 13 of 19 with ideal sensors.
    global_points : int, optional
        Sobol' points of the global stage (default
        :data:`~hydroqft.ident.calibration.optimize.GLOBAL_POINTS`; 0: none): with the
        start values they are costed on a coarse model (16 times fewer RK4 steps, every
        record's runs batched in one compiled call), the
        :data:`~hydroqft.ident.calibration.optimize.GLOBAL_REFINE` lowest refined on it,
        and the accurate fit starts from the best; a local fit from the start values
        alone stops in the basin of the rough stick-slip output error that holds them.

    Attributes
    ----------
    result_ : CalibrationResult
        Everything the fit found (estimates, intervals, verdicts, fits, profiles).
    params_ : ActuatorParameters
        The calibrated rig.
    estimates_ : dict of str to float, SI unit of each parameter
        The estimates.
    intervals_ : dict of str to tuple of float or None, SI unit of each parameter
        95 % intervals (None: not identifiable).
    identifiable_ : dict of str to bool
        The verdict per parameter.

    Examples
    --------
    >>> cal = Calibrator(["tau", "k_e"], starts=3).fit(["f500.csv", "open.csv"])
    ... # doctest: +SKIP
    >>> cal.intervals_["tau"]                                   # doctest: +SKIP
    """

    def __init__(self, fit_parameters: Sequence[str] = (), *,
                 params: ActuatorParameters | None = None,
                 bounds: Mapping[str, tuple[float, float]] | None = None, starts: int = 1,
                 seed: int = 0, max_nfev: int = 300, workers: int | None = None,
                 check: bool = True, bootstrap: int = 0, profile: int | Sequence[str] = 0,
                 loop_sensors: bool = True, global_points: int = GLOBAL_POINTS) -> None:
        self.fit_parameters = fit_parameters
        self.params = params
        self.bounds = bounds
        self.starts = starts
        self.seed = seed
        self.max_nfev = max_nfev
        self.workers = workers
        self.check = check
        self.bootstrap = bootstrap
        self.profile = profile
        self.loop_sensors = loop_sensors
        self.global_points = global_points

    def __getattr__(self, name: str) -> Any:
        # only reached for attributes that are not set: a fitted one before fit()
        if name.endswith("_") and not name.startswith("_"):
            raise NotFittedError(f"Calibrator.{name} is not set: call fit(records) first")
        raise AttributeError(f"'Calibrator' object has no attribute '{name}'")

    def __repr__(self) -> str:
        default = Calibrator()
        given = [f"{k}={getattr(self, k)!r}" for k in HYPERPARAMETERS
                 if getattr(self, k) is not getattr(default, k)]
        return f"Calibrator({', '.join(given)})"

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The hyperparameters as given (scikit-learn's ``get_params``).

        Parameters
        ----------
        deep : bool, optional
            Accepted for scikit-learn's ``clone``; a Calibrator holds no estimators.

        Returns
        -------
        dict of str to object
            One entry per argument of :class:`Calibrator`.
        """
        return {k: getattr(self, k) for k in HYPERPARAMETERS}

    def set_params(self, **hyperparameters: Any) -> Calibrator:
        """Change hyperparameters (checked at the next :meth:`fit`).

        Parameters
        ----------
        **hyperparameters
            Arguments of :class:`Calibrator`.

        Returns
        -------
        Calibrator
            ``self``.

        Raises
        ------
        hydroqft.errors.HydroqftError
            A name that is not a hyperparameter.
        """
        for key, value in hyperparameters.items():
            if key not in HYPERPARAMETERS:
                import difflib

                close = difflib.get_close_matches(key, HYPERPARAMETERS, n=1)
                hint = f"did you mean {close[0]}?" if close else \
                    f"the hyperparameters are {', '.join(HYPERPARAMETERS)}"
                raise HydroqftError(f"Calibrator has no hyperparameter '{key}'; {hint}")
            setattr(self, key, value)
        return self

    def fit(self, records: Sequence[CalibrationRecord | str | Path]) -> Calibrator:
        """Validate the hyperparameters, fit the records, set the fitted attributes.

        Parameters
        ----------
        records : sequence of CalibrationRecord or path
            The records, or log files (:func:`hydroqft.ident.calibration.logs.read_log`).

        Returns
        -------
        Calibrator
            ``self``, with ``result_``, ``params_``, ``estimates_``, ``intervals_`` and
            ``identifiable_`` set.

        Raises
        ------
        hydroqft.errors.HydroqftError
            A bad hyperparameter (one line naming it and the fix), no record, repeated
            record names, or a bad record (:class:`LogError`, naming record and column).
        """
        t_start = time.perf_counter()
        settings = validate_settings(**self.get_params())
        recs = prepare_records(records, settings.params, check=settings.check)
        check_stated(recs, settings.symbols)
        result = _fit(recs, settings, t_start)
        self.result_ = result
        self.params_ = result.params
        self.estimates_ = dict(result.estimates)
        self.intervals_ = dict(result.intervals)
        self.identifiable_ = dict(result.identifiable)
        return self


def calibrate(records: Sequence[CalibrationRecord | str | Path], *,
              params: ActuatorParameters | None = None, fit: Sequence[str],
              bounds: Mapping[str, tuple[float, float]] | None = None, starts: int = 1,
              seed: int = 0, max_nfev: int = 300, workers: int | None = None,
              check: bool = True, bootstrap: int = 0,
              profile: int | Sequence[str] = 0, loop_sensors: bool = True,
              global_points: int = GLOBAL_POINTS) -> CalibrationResult:
    """Fit parameters of the nonlinear model to logged experiments (see
    :mod:`hydroqft.ident.calibration`): ``Calibrator(fit, ...).fit(records).result_``.

    Parameters
    ----------
    records : sequence of CalibrationRecord or path
        The records, or log files (:func:`hydroqft.ident.calibration.logs.read_log`).
    fit : sequence of str
        Parameters to fit, by thesis symbol or field name (``fit_parameters``).
    params : ActuatorParameters, optional
        Rig and start values.
    bounds : mapping of str to tuple of float, optional, SI unit of each parameter
        Bounds of fitted parameters.
    starts, seed, max_nfev : int, optional
        Starting points, seed, residual evaluations per start.
    workers : int, optional
        Threads across records.
    check : bool, optional
        Check the records against the rig.
    bootstrap : int, optional
        Bootstrap replicates (0: none).
    profile : int or sequence of str, optional
        Profile likelihoods: a count, or the symbols.
    loop_sensors : bool, optional
        Closed-loop records run with the rig's sensors in the feedback path.
    global_points : int, optional
        Sobol' points of the global stage (0: none).

    Every setting but ``records`` and ``fit`` is :class:`Calibrator`'s, with its
    defaults; see there for what each does.

    Returns
    -------
    CalibrationResult
        Estimates, intervals, identifiability, per-record fits.

    Raises
    ------
    hydroqft.errors.HydroqftError
        No parameter or record, an unknown or repeated parameter, a start value
        outside its bounds, a bad setting, or a bad record (:class:`LogError`, naming
        the record and column).
    """
    return Calibrator(fit, params=params, bounds=bounds, starts=starts, seed=seed,
                      max_nfev=max_nfev, workers=workers, check=check, bootstrap=bootstrap,
                      profile=profile, loop_sensors=loop_sensors,
                      global_points=global_points).fit(records).result_


# ----------------------------------------------------------------------- the steps
def _fit(recs: list[CalibrationRecord], s: CalibrationSettings, t_start: float
         ) -> CalibrationResult:
    """Multi-start fit, uncertainty (with at most one restart), intervals, result."""
    n_workers = s.workers or min(len(recs), os.cpu_count() or 1)
    everything = CalibrationProblem(recs, s.params, s.scales, n_workers, s.loop_sensors)
    best_z, _, n_starts, stage = search(everything, s.z0, starts=s.starts, seed=s.seed,
                                        max_nfev=s.max_nfev, global_points=s.global_points)
    problem, best_z, n_starts, stage, left_note = _leave_out_misfits(
        everything, best_z, n_starts, stage, s)
    best_z, step_note = _converged_at_estimate(problem, best_z, s)
    region, sims, profiles, notes = _uncertainty(problem, best_z, s)
    if step_note:
        notes.insert(0, step_note)
    if left_note:
        notes.insert(0, left_note)
    if stage is not None:
        notes.insert(0, f"global stage: {stage.points} points costed on the coarse model "
                     f"({', '.join(map(str, stage.substeps))} RK4 steps per sample), "
                     f"{len(stage.starts)} refined on it (lowest coarse cost "
                     f"{stage.costs[0]:.6g}); {n_starts} accurate local fit(s) from the best")
    scales = list(s.scales)
    intervals = parameter_intervals(scales, region, profiles.profiles)
    notes += _region_notes(region, scales) + _accuracy_notes(problem)
    boot: dict[str, tuple[float, float]] | None = None
    boot_ratio: dict[str, float] = {}
    if s.bootstrap:
        boot, boot_ratio = bootstrap_intervals(problem, region, sims, s.bootstrap, s.seed,
                                               intervals.identifiable)
    notes += _wide_notes(intervals, scales)
    return CalibrationResult(
        params=problem.with_z(region.z), start=s.params, symbols=s.symbols,
        estimates=intervals.estimates, intervals=intervals.intervals,
        std_errors=intervals.std_errors, identifiable=intervals.identifiable,
        correlation=correlation_matrix(region, list(s.symbols), intervals),
        singular_values=region.singular_values, condition_number=region.condition_number,
        rank=region.rank, bounds={sc.symbol: (sc.low, sc.high) for sc in scales},
        records=_all_record_fits(everything, problem, region.z, sims,
                                 symbols=[sc.symbol for sc in scales],
                                 leverage=record_leverage(_by_record(problem, region.jac))),
        cost=region.cost, n_residuals=region.r0.size,
        evaluations=everything.evaluations + (problem.evaluations
                                              if problem is not everything else 0),
        starts=n_starts,
        wall_time=time.perf_counter() - t_start, variance_inflation=region.kappa,
        roughness=region.roughness, bootstrap_intervals=boot, bootstrap_draws=s.bootstrap,
        notes=tuple(notes),
        scaled_std_errors={sc.symbol: float(region.sd[j]) for j, sc in enumerate(scales)},
        verdicts={sc.symbol: intervals.reasons.get(sc.symbol, "identifiable")
                  for sc in scales},
        interval_sources=intervals.sources, profiles=profiles.profiles,
        threshold=region.threshold, roughness_by_record=region.roughness_by_record,
        bootstrap_variance_ratio=boot_ratio)


#: chi-square per sample above which a record is not fitted to its noise level (issue 24:
#: "at the noise level" is within 2x of 1)
MISFIT_CHI2 = 2.0
#: fall in the other records' chi-square per sample that keeps a refit without a record
MISFIT_GAIN = 0.5


def _by_record(problem: CalibrationProblem, r: np.ndarray) -> list[np.ndarray]:
    """The residual vector ``r`` of ``problem`` cut into its records' parts."""
    out, start = [], 0
    for rec in problem.records:
        size = len(rec.t) * len(rec.outputs)
        out.append(r[start:start + size])
        start += size
    return out


def _chi2_by_record(problem: CalibrationProblem, z: np.ndarray) -> list[float]:
    """Chi-square per sample of every record of ``problem`` at ``z``."""
    return [float(seg @ seg) / max(seg.size, 1)
            for seg in _by_record(problem, problem.residuals(z))]


def _leave_out_misfits(problem: CalibrationProblem, best_z: np.ndarray, n_starts: int,
                       stage: Any, s: CalibrationSettings) -> tuple[Any, ...]:
    """Refit without the worst-fitted record while it pulls the fit off the others.

    The output error of a record in stick-slip is a narrow hole in the parameters (a
    slip a step earlier shifts every later one), flat around it; no search finds the
    hole, and the lowest cost the search does find can be a wrong basin for the other
    records too.  So while the worst record is above :data:`MISFIT_CHI2`, it is left out
    and the fit redone (its own global stage), up to half the records; a refit is kept
    when it lowers the chi-square per sample of the records it uses by more than
    :data:`MISFIT_GAIN` (they said something the left-out record overruled).  The
    records left out stay in the result (``used`` False) with their chi-square at the
    estimate.

    Returns
    -------
    tuple
        ``(problem, z, starts, stage, note or None)`` of the fit to use.
    """
    cur = (problem, best_z, n_starts, stage)
    if len(problem.records) < 2:
        return (*cur, None)
    chi2 = _chi2_by_record(problem, best_z)
    sizes = [len(r.t) * len(r.outputs) for r in problem.records]
    left: list[int] = []
    kept_chi2 = math.nan
    while len(left) < len(problem.records) // 2:
        rest = [i for i in range(len(chi2)) if i not in left]
        worst = max(rest, key=chi2.__getitem__)
        if chi2[worst] <= MISFIT_CHI2:
            break
        rest.remove(worst)
        before = sum(chi2[i] * sizes[i] for i in rest) / sum(sizes[i] for i in rest)
        sub = CalibrationProblem([problem.records[i] for i in rest], problem.params,
                                 problem.scales, problem.workers, problem.loop_sensors)
        z, _, n, st = search(sub, s.z0, starts=s.starts, seed=s.seed, max_nfev=s.max_nfev,
                             global_points=s.global_points)
        problem.evaluations += sub.evaluations
        sub.evaluations = 0
        r = sub.residuals(z)
        after = float(r @ r) / r.size
        if after > before - MISFIT_GAIN:
            break
        left.append(worst)
        cur, kept_chi2 = (sub, z, n, st), after
        chi2 = _chi2_by_record(problem, z)
    if not left:
        return (*cur, None)
    names = ", ".join(problem.records[i].name for i in left)
    return (*cur, f"record(s) {names} left out of the fit: with them the fit missed the "
            f"other records' noise level, without them their chi-square per sample fell "
            f"to {kept_chi2:.3g}; a record in stick-slip has an output error too rough to "
            "fit (a narrow hole in the parameters); its chi-square at the estimate is in "
            "the records table (used = false)")


def _all_record_fits(everything: CalibrationProblem, problem: CalibrationProblem,
                     z: np.ndarray, sims: Sequence[Mapping[str, np.ndarray]], *,
                     symbols: Sequence[str], leverage: Sequence[np.ndarray]
                     ) -> tuple[RecordFit, ...]:
    """:func:`_record_fits` of every record with the used ones' ``leverage`` (per record
    of ``problem``, one ratio per symbol), the ones the fit left out (``used`` False)
    simulated at the estimate."""
    used = tuple(replace(f, leverage={s: float(v) for s, v in zip(symbols, lev, strict=True)})
                 for f, lev in zip(_record_fits(problem, sims), leverage, strict=True))
    if problem is everything:
        return used
    fits = {f.name: f for f in used}
    out_sims = everything.outputs(z)
    all_fits = _record_fits(everything, out_sims)
    return tuple(fits.get(f.name, replace(f, used=False)) for f in all_fits)


#: rounds of the step-count check at the estimate (each a refit where a count rose)
CONVERGE_ROUNDS = 2


def _converged_at_estimate(problem: CalibrationProblem, best_z: np.ndarray,
                           s: CalibrationSettings) -> tuple[np.ndarray, str | None]:
    """Step counts converged at the estimate too, not only at the start values.

    The problem's counts were chosen by step doubling at the start values; an estimate
    far from them (another friction, a softer oil) can need more steps per sample for
    the same accuracy (a +-1.6 V square wave with a steep Stribeck curve: 36 steps chosen
    at the thesis's values, chi-square per sample 2.98 at the truth against 0.99
    converged).  So the doubling is rerun at the estimate; a record whose count rises
    takes it, and the fit is refined from the estimate on the more accurate model, up to
    :data:`CONVERGE_ROUNDS` times.  Counts never fall, so the cost only gets more
    accurate.

    Returns
    -------
    tuple
        ``(z, note or None)``: the estimate (refined where a count rose) and a note
        naming the records whose counts rose.
    """
    z = np.asarray(best_z, dtype=float)
    start = list(problem.substeps)          # the counts chosen at the start values
    for _ in range(CONVERGE_ROUNDS):
        params = problem.with_z(z)
        rose = False
        for i, rec in enumerate(problem.records):
            more = substeps_at(rec, params, problem.substeps[i], problem.sigma[i],
                               loop_sensors=problem.loop_sensors)
            if more is not None:
                problem.substeps[i], problem.accuracy[i] = more
                rose = True
        if not rose:
            break
        z, _ = levenberg_marquardt(problem, z, s.max_nfev)
    raised = [f"{rec.name} {a} -> {b}" for rec, a, b in
              zip(problem.records, start, problem.substeps, strict=True) if b != a]
    if not raised:
        return z, None
    return z, ("step counts rose at the estimate (step doubling to "
               f"{SUBSTEP_TOLERANCE} sigma there as at the start values): "
               + ", ".join(raised) + " RK4 steps per sample; the fit was refined on them")


def _uncertainty(problem: CalibrationProblem, best_z: np.ndarray, s: CalibrationSettings
                 ) -> tuple[JacobianRegion, list[dict[str, np.ndarray]], Profiles, list[str]]:
    """The Jacobian region, fitted outputs and profiles at the estimate; restarted once
    from the lowest point a profile found below the fit by more than the threshold."""
    restart_note = None
    for attempt in range(2):
        z = np.asarray(best_z, dtype=float)
        region = jacobian_region(problem, z, s.seed)
        sims = problem.outputs(z)
        profiles = run_profiles(problem, region,
                                profiled_symbols(s.profile, region, s.symbols))
        if attempt == 1 or not profiles.lows:
            break
        # restart once from the lowest point a profile found, and redo the uncertainty
        old_cost = region.cost
        best_z, best_cost = levenberg_marquardt(
            problem, min(profiles.lows, key=lambda t: t[0])[1], s.max_nfev)
        restart_note = (f"a profile found a lower cost; the fit was restarted from there "
                        f"(cost {old_cost:.6g} -> {best_cost:.6g}) and its uncertainty "
                        "recomputed")
    notes = list(profiles.notes)
    if restart_note is not None:
        notes.insert(0, restart_note)
    return region, sims, profiles, notes


def _region_notes(region: JacobianRegion, scales: list[ParameterScale]) -> list[str]:
    """Notes on rank, estimates at a bound and roughness."""
    notes = []
    z, p = region.z, region.z.size
    if region.rank < p:
        notes.append(f"the scaled Jacobian has rank {region.rank} of {p}: the records do not "
                     "separate the parameters marked not identifiable")
    if any(z[j] <= 1e-6 or z[j] >= 1 - 1e-6 for j in range(p)):
        at = [s.symbol for j, s in enumerate(scales) if z[j] <= 1e-6 or z[j] >= 1 - 1e-6]
        notes.append(f"estimate(s) at a bound: {', '.join(at)}; the interval is one-sided "
                     "information at best")
    noise = region.noise_threshold
    if region.roughness > noise:
        by = region.roughness_by_record
        worst = sorted(by, key=by.get, reverse=True)[:2]
        notes.append(f"the output error is rough (jumps of {region.roughness:.3g} within the "
                     f"95 % region against a noise threshold of {noise:.3g}; "
                     "roughest record(s): " + ", ".join(f"{k} {by[k]:.3g}" for k in worst)
                     + "): stick-slip episodes flip with the parameters; the intervals carry "
                     "the roughness, and a local fit may stop in a wrong basin (use --starts, "
                     "and records faster than the stick-slip band, about 0.06 m/s)")
    return notes


def _wide_notes(intervals: ParameterIntervals, scales: list[ParameterScale]) -> list[str]:
    """A note on intervals reaching beyond the plausible range."""
    iv = intervals.intervals
    wide = [s.symbol for s in scales if iv[s.symbol] is not None
            and (iv[s.symbol][0] < s.low or iv[s.symbol][1] > s.high)]
    if not wide:
        return []
    return [f"the 95 % interval of {', '.join(wide)} reaches beyond the plausible range: the "
            "records barely determine it, or the model misses something the data has"]


def _accuracy_notes(problem: CalibrationProblem) -> list[str]:
    """A note on records whose step doubling stopped at the cap before the tolerance."""
    bad = [f"{r.name} {n} steps/sample, {e:.2g} sigma" for r, n, e in
           zip(problem.records, problem.substeps, problem.accuracy, strict=True)
           if e > SUBSTEP_TOLERANCE]
    if not bad:
        return []
    return [f"record simulations not converged to {SUBSTEP_TOLERANCE} sigma at the step cap ("
            + "; ".join(bad) + "): the model's integration error adds to the residuals"]


def _record_fits(problem: CalibrationProblem,
                 sims: Sequence[Mapping[str, np.ndarray]]) -> tuple[RecordFit, ...]:
    """Measured vs fitted outputs, fit percentage, chi-square per sample and step count
    of every record."""
    fits = []
    segs = _by_record(problem, problem.residuals_from(sims))
    for i, (rec, sim, seg) in enumerate(zip(problem.records, sims, segs, strict=True)):
        pct = {}
        for c in rec.outputs:
            y = rec.signals[c]
            den = float(np.linalg.norm(y - y.mean()))
            pct[c] = 100.0 * (1.0 - float(np.linalg.norm(y - sim[c])) / den) if den > 0 \
                else math.nan
        fits.append(RecordFit(rec.name, rec.t, dict(rec.signals), sim, pct,
                              chi2_per_sample=float(seg @ seg) / max(seg.size, 1),
                              substeps=problem.substeps[i], step_error=problem.accuracy[i]))
    return tuple(fits)
