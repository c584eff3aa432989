"""The calibration's settings, validated: what :class:`~hydroqft.ident.calibration.Calibrator`
stores is checked here when it fits, and every refusal is one line naming the setting,
the value and the fix."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.ident.calibration.logs import CalibrationRecord, check_record, read_log
from hydroqft.ident.calibration.runs import record_params, settling_time
from hydroqft.ident.calibration.space import NOT_FITTED, ParameterScale, parameter_bounds
from hydroqft.params.actuator import ActuatorParameters, field_by_key

__all__ = ["CalibrationSettings", "check_stated", "prepare_records", "validate_settings"]


@dataclass(frozen=True)
class CalibrationSettings:
    """The hyperparameters of a calibration, validated and resolved.

    Attributes
    ----------
    params : ActuatorParameters
        The rig and the start values (the thesis's rig when none was given).
    symbols : tuple of str
        Fitted parameters, thesis symbols, in column order.
    scales : tuple of ParameterScale
        Their bounds and scaling, in the same order.
    starts, seed, max_nfev : int
        Starting points, seed, residual evaluations per start.
    workers : int or None
        Threads across records (None: the CPU count, at most the record count).
    check : bool
        Whether the records are checked against the rig.
    bootstrap : int
        Bootstrap replicates (0: none).
    profile : int or tuple of str
        Profiles: a count, or the symbols.
    loop_sensors : bool
        Closed-loop records run with the rig's sensors in the loop.
    global_points : int
        Sobol' points of the global stage (0: none).
    """

    params: ActuatorParameters
    symbols: tuple[str, ...]
    scales: tuple[ParameterScale, ...]
    starts: int
    seed: int
    max_nfev: int
    workers: int | None
    check: bool
    bootstrap: int
    profile: int | tuple[str, ...]
    loop_sensors: bool
    global_points: int = 0

    @property
    def z0(self) -> np.ndarray:
        """The start values in the scaled coordinates."""
        return np.array([s.to_z(float(getattr(self.params, field_by_key(s.symbol).name)))
                         for s in self.scales])


def _integer(name: str, value: Any, low: int, fix: str) -> None:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < low:
        raise HydroqftError(f"{name} = {value!r}: {fix}")


def _flag(name: str, value: Any) -> None:
    if not isinstance(value, (bool, np.bool_)):
        raise HydroqftError(f"{name} = {value!r}: give True or False")


def _names(what: str, value: Any, example: str) -> list[str]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) \
            or not all(isinstance(k, str) for k in value):
        raise HydroqftError(f"{what} = {value!r}: give a list of parameter symbols or field "
                            f"names, e.g. {example}")
    return [field_by_key(k).metadata["symbol"] for k in value]


def _symbols(fit: Any) -> tuple[str, ...]:
    if isinstance(fit, Sequence) and not isinstance(fit, (str, bytes)) and not fit:
        raise HydroqftError("calibrate needs at least one parameter to fit (fit=[...])")
    symbols: list[str] = []
    for sym in _names("the parameters to fit", fit, "['tau', 'k_e']"):
        if sym in NOT_FITTED:
            raise HydroqftError(f"parameter {sym} is not a physical unknown of the rig (a "
                                "constant, the sample rate or a sensor specification): state "
                                "it in the rig file or the log header, and fit others")
        if sym in symbols:
            raise HydroqftError(f"parameter {sym} is listed twice in fit")
        symbols.append(sym)
    return tuple(symbols)


def _given_bounds(bounds: Any, symbols: Sequence[str]) -> dict[str, Any]:
    if bounds is None:
        return {}
    if not isinstance(bounds, Mapping):
        raise HydroqftError(f"bounds = {bounds!r}: give a mapping of parameter to (low, high), "
                            "e.g. bounds={'tau': (0.01, 0.05)}")
    given = {}
    for key, value in bounds.items():
        sym = field_by_key(key).metadata["symbol"]
        if sym not in symbols:
            raise HydroqftError(f"bounds: {sym} is not among the fitted parameters "
                                f"({', '.join(symbols)}); fit it or drop its bounds")
        if value is None:
            continue
        pair = (tuple(value) if isinstance(value, (Sequence, np.ndarray))
                and not isinstance(value, (str, bytes)) else ())
        if len(pair) != 2 or not all(isinstance(v, Real) and not isinstance(v, bool)
                                     for v in pair):
            raise HydroqftError(f"bounds of {sym} = {value!r}: give (low, high) in SI")
        given[sym] = pair
    return given


def _scales(symbols: Sequence[str], params: ActuatorParameters,
            bounds: Mapping[str, Any]) -> tuple[ParameterScale, ...]:
    scales = []
    for sym in symbols:
        lo, hi = bounds.get(sym) or parameter_bounds(sym, params)
        value = float(getattr(params, field_by_key(sym).name))
        if not lo <= value <= hi:
            raise HydroqftError(f"parameter {sym}: start value {value:.6g} is outside its "
                                f"bounds [{lo:.6g}, {hi:.6g}]; change the start or the bounds")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise HydroqftError(f"parameter {sym}: bounds [{lo:.6g}, {hi:.6g}] must be finite "
                                "with low < high")
        scales.append(ParameterScale(sym, float(lo), float(hi)))
    return tuple(scales)


def _profile(profile: Any, symbols: Sequence[str]) -> int | tuple[str, ...]:
    if isinstance(profile, Integral) and not isinstance(profile, bool):
        _integer("profile", profile, 0, "give the number of parameters to profile (0: none) "
                 "or a list of symbols")
        return profile
    chosen: list[str] = []
    for sym in _names("profile", profile, "profile=['tau']"):
        if sym not in symbols:
            raise HydroqftError(f"profile: {sym} is not among the fitted parameters "
                                f"({', '.join(symbols)})")
        if sym in chosen:
            raise HydroqftError(f"profile: {sym} is listed twice; name each parameter once")
        chosen.append(sym)
    return tuple(chosen)


def validate_settings(*, fit_parameters: Any, params: Any, bounds: Any, starts: Any,
                      seed: Any, max_nfev: Any, workers: Any, check: Any, bootstrap: Any,
                      profile: Any, loop_sensors: Any, global_points: Any = 0
                      ) -> CalibrationSettings:
    """Check the calibration's hyperparameters and resolve them.

    Parameters
    ----------
    fit_parameters, params, bounds, starts, seed, max_nfev, workers, check, bootstrap, \
profile, loop_sensors, global_points
        As :class:`~hydroqft.ident.calibration.Calibrator` takes them.

    Returns
    -------
    CalibrationSettings

    Raises
    ------
    hydroqft.errors.HydroqftError
        One line naming the setting, the value and the fix: no parameter, an unknown or
        repeated one, bounds of a parameter not fitted or not a (low, high) pair, a
        start value outside its bounds, a count that is not an integer in range, a flag
        that is not a bool, a profiled parameter that is not fitted.
    """
    if params is None:
        params = ActuatorParameters.default()
    elif not isinstance(params, ActuatorParameters):
        raise HydroqftError(f"params = {type(params).__name__}: give an ActuatorParameters "
                            "(e.g. ActuatorParameters.from_toml(path)) or None for the "
                            "thesis's rig")
    symbols = _symbols(fit_parameters)
    scales = _scales(symbols, params, _given_bounds(bounds, symbols))
    _integer("starts", starts, 1, "give 1 or more starting points")
    _integer("seed", seed, 0, "give a non-negative integer")
    _integer("max_nfev", max_nfev, 1, "give 1 or more residual evaluations per start "
             "(a Jacobian costs 2 per parameter)")
    if workers is not None:
        _integer("workers", workers, 1, "give 1 or more threads, or None for the CPU count")
    _flag("check", check)
    _flag("loop_sensors", loop_sensors)
    _integer("global_points", global_points, 0, "give 0 (no global stage) or 1 or more "
             "Sobol' points (default 64)")
    _integer("bootstrap", bootstrap, 0, "give 0 (none) or 2 or more replicates (20 or "
             "more for a usable interval)")
    if bootstrap == 1:
        raise HydroqftError("bootstrap = 1: give 0 (none) or 2 or more replicates (20 or "
                            "more for a usable interval)")
    return CalibrationSettings(
        params=params, symbols=symbols, scales=scales, starts=int(starts), seed=seed,
        max_nfev=int(max_nfev), workers=workers, check=bool(check), bootstrap=int(bootstrap),
        profile=_profile(profile, symbols), loop_sensors=bool(loop_sensors),
        global_points=int(global_points))


def prepare_records(records: Any, params: ActuatorParameters, *, check: bool
                    ) -> list[CalibrationRecord]:
    """The records of a fit: log files read, names unique, checked against the rig.

    Parameters
    ----------
    records : sequence of CalibrationRecord or path
        The records, or log files (:func:`hydroqft.ident.calibration.logs.read_log`).
    params : ActuatorParameters
        The rig (the check's sensor ranges and settling time).
    check : bool
        Check clipping, saturation and length against the model's settling time.

    Returns
    -------
    list of CalibrationRecord

    Raises
    ------
    hydroqft.errors.HydroqftError
        No record, a single path instead of a list, repeated names, or a bad record
        (:class:`~hydroqft.ident.calibration.logs.LogError`, naming record and column).
    """
    if isinstance(records, (str, bytes, Path, CalibrationRecord)):
        raise HydroqftError(f"records = {records!r:.60}: give a list of records or log "
                            "files, e.g. fit([path])")
    recs = [r if isinstance(r, CalibrationRecord) else read_log(r) for r in records]
    if not recs:
        raise HydroqftError("calibrate needs at least one record")
    names = [r.name for r in recs]
    if len(set(names)) != len(names):
        raise HydroqftError(f"record names repeat ({', '.join(names)}); name each record once")
    from hydroqft.budget import LimitError, limit

    most = limit("calibrate record samples").high
    for r in recs:
        if r.t.size > most:
            raise LimitError(f"record {r.name}: {r.t.size:,} samples, over the limit of "
                             f"{most:,.0f} per record (every residual evaluation simulates "
                             "each sample); cut the log into shorter records")
    for r in recs:
        rate = r.rig.get("f_samp")
        if rate is not None and rate != params.sample_rate:
            raise HydroqftError(f"record {r.name}: f_samp = {rate:g} Hz differs from the rig's "
                                f"{params.sample_rate:g} Hz; calibrate records of one sample "
                                "rate together, with the rig's f_samp set to it (--config)")
    if check:
        for r in recs:
            # a step the model at the start values does not settle (inf) says nothing
            # about the record's length: only a finite settling time refuses a record
            st = settling_time(r, params)
            check_record(r, record_params(r, params), st if math.isfinite(st) else None)
    return recs


def check_stated(recs: Sequence[CalibrationRecord], symbols: Sequence[str]) -> None:
    """Refuse fitting a parameter that a record states as a fact of its environment.

    Parameters
    ----------
    recs : sequence of CalibrationRecord
        The records.
    symbols : sequence of str
        The fitted parameters.

    Raises
    ------
    hydroqft.errors.HydroqftError
        One line naming the record and the parameter.
    """
    for r in recs:
        both = [s for s in symbols if s in r.rig]
        if both:
            raise HydroqftError(f"record {r.name} states {both[0]} in its header, so it is "
                                f"known there, not fitted; drop {both[0]} from the fitted "
                                "parameters or from that header")
