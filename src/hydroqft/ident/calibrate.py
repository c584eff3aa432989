"""Calibrate the nonlinear model (the virtual rig) from measured logs.

:func:`calibrate` runs the compiled rig for every record (open-loop voltage input, or a
closed-loop position or force step with a controller of :mod:`hydroqft.control.library`)
and minimizes the weighted output error

    J(theta) = sum_records w_r sum_channels sum_k ((y_sim,k(theta) - y_meas,k) / sigma_rc)^2

over the chosen parameters theta (thesis symbols) by bounded nonlinear least squares
(a projected Levenberg-Marquardt on the scaled box with finite-difference Jacobians over
5 % of each range: scipy's ``least_squares`` with its trust region stalls on the small
jumps of a stick-slip rig's output error).

* **Scaling and bounds.** Each parameter moves in z in [0, 1] across its plausible
  range (:func:`parameter_bounds`): logarithmically for a positive lower bound,
  linearly otherwise.
* **Noise scale.** sigma_rc of each record and channel is estimated from the data
  (robust MAD of second differences, floored by the sensor's quantization step
  lsb/sqrt(12) and 1e-4 of the channel's spread), so channels in different units weigh
  by their information, not their magnitude.
* **Model runs.** The model's sensors are ideal (no noise, no quantization: they are
  the measurement errors the fit explains); the RK4 step count per sample is fixed for
  the whole fit (1.5 x the automatic choice at the start, plus 1), so the output error
  is a smooth function of theta.  Records run in parallel threads (the compiled loop
  releases the GIL).  Stick/slip decisions make the output error jump on fine scales,
  so derivatives are finite differences over :data:`DIFF_STEP` of the range.
* **Multi-start.** From the start values and ``starts - 1`` scrambled Sobol' points of
  the scaled box (seeded); the lowest cost wins.
* **Uncertainty.** From the central-difference Jacobian J of the scaled residuals at
  the optimum: the 95 % region is Delta J <= t^2 kappa s^2 + rho, i.e. covariance
  (kappa s^2 + rho / t^2) (J^T J)^+, with s^2 = J_min / (N - p), kappa the AR(1)
  inflation for serially correlated residuals (model error is low-frequency, so the N
  residuals carry fewer independent errors) and rho the roughness of J (its largest
  departure from the Gauss-Newton model ``||r + J dz||^2`` within the derivative step:
  stick/slip decisions make J jump, and an optimum is not resolved below its jumps);
  95 % intervals with
  Student's t, mapped back through the scaling (asymmetric for log-scaled parameters).
  A parameter is *not identifiable* when it lies along a singular direction of J
  (singular value below 1e-6 of the largest) or its standard error in z exceeds
  :data:`UNDETERMINED_SD` (the interval would span most of the plausible range); it is
  reported without an interval.

Optionally (``bootstrap=B``), percentile intervals from B refits on records drawn with
replacement, which see what the Jacobian cannot: records that disagree about a parameter
(model error).  Not yet: bootstrap over segments, profile likelihoods.
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HydroqftError
from ..params.actuator import ActuatorParameters, field_by_key
from .calibrate_result import CalibrationResult, RecordFit
from .calibration_logs import CHANNELS, CalibrationRecord, LogError, check_record, read_log

__all__ = ["UNDETERMINED_SD", "CalibrationResult", "RecordFit", "calibrate",
           "parameter_bounds", "record_setup", "simulate_record"]

#: standard error in scaled units (z in [0, 1] across the plausible range) above which a
#: parameter counts as not determined by the data
UNDETERMINED_SD = 0.25
#: singular values below this fraction of the largest span the unidentifiable directions
RANK_TOL = 1e-6
#: finite-difference step in z for the Jacobians: the output error of a rig with
#: stick-slip jumps where a stop/breakaway decision flips (steps below ~1e-3 of the range
#: see those jumps, not the slope), so the slope is taken over 5 % of the range
#: (central differences)
DIFF_STEP = 0.05



@functools.cache
def _table_4_2() -> Any:
    from ..params.uncertainty import load_box

    return load_box("table_4_2")


# ----------------------------------------------------------------------- parameter space
def parameter_bounds(symbol: str, params: ActuatorParameters) -> tuple[float, float]:
    """Plausible range (low, high) of a parameter, SI, used as the fit's bounds.

    From the field's metadata ``plausible`` when it has one; else the range of the
    thesis's Table 4.2 box when the parameter is in it; else a factor 3 either side of
    the value in ``params`` (within the field's physical limits).

    Parameters
    ----------
    symbol : str
        Thesis symbol or field name.
    params : ActuatorParameters
        The start values.

    Returns
    -------
    tuple of float, SI unit of the parameter
        ``(low, high)`` with ``low < high``.

    Raises
    ------
    hydroqft.errors.HydroqftError
        Unknown parameter, or no finite range can be formed (a zero start value
        without metadata).
    """
    f = field_by_key(symbol)
    meta = f.metadata
    sym = meta["symbol"]
    value = float(getattr(params, f.name))
    rng = meta.get("plausible")
    if rng is None and "plausible_lower" in meta:
        rng = (meta["plausible_lower"], meta["plausible_upper"])
    if rng is None:
        box = _table_4_2()
        if sym in box.symbols:
            rng = (box[sym].low, box[sym].high)
    if rng is None:
        if value == 0.0:
            raise HydroqftError(f"parameter {sym}: no plausible range is known and its start "
                                "value is 0; give a non-zero start value")
        lo, hi = sorted((value / 3.0, value * 3.0))
        if meta["lower"] is not None:
            lo = max(lo, meta["lower"])
        if meta["upper"] is not None:
            hi = min(hi, meta["upper"])
        rng = (lo, hi)
    lo, hi = float(rng[0]), float(rng[1])
    if not lo < hi:
        raise HydroqftError(f"parameter {sym}: empty plausible range [{lo:.6g}, {hi:.6g}]")
    return lo, hi


@dataclass(frozen=True)
class _Scale:
    """Map between SI values and z in [0, 1]; log for a positive lower bound."""

    symbol: str
    low: float
    high: float

    @property
    def log(self) -> bool:
        return self.low > 0.0

    def to_z(self, value: float) -> float:
        if self.log:
            return (math.log(value) - math.log(self.low)) / math.log(self.high / self.low)
        return (value - self.low) / (self.high - self.low)

    def to_value(self, z: float) -> float:
        if self.log:
            return math.exp(math.log(self.low) + z * math.log(self.high / self.low))
        return self.low + z * (self.high - self.low)


# ----------------------------------------------------------------------- model runs
def _controllers(record: CalibrationRecord) -> Any:
    from ..control.library import PAIRS, get
    from ..sim.closed_loop import Controllers

    name = record.controller or ""
    if name in PAIRS:
        g, f = PAIRS[name]
    else:
        g, f = name, None
    try:
        gtf = get(g)
        ftf = get(record.prefilter) if record.prefilter else (get(f) if f else None)
    except HydroqftError as exc:
        raise LogError(f"record {record.name}: controller: {exc}; or a pair: "
                       f"{', '.join(PAIRS)}") from None
    if record.experiment == "force_step":
        return Controllers(force=gtf, force_prefilter=ftf)
    return Controllers(position=gtf, position_prefilter=ftf)


def _ideal_sensors(params: ActuatorParameters) -> ActuatorParameters:
    return replace(params, position_noise=0.0, force_noise=0.0, pressure_noise=0.0,
                   encoder_resolution=0.0, force_bits=0.0, pressure_bits=0.0)


def record_setup(record: CalibrationRecord, params: ActuatorParameters, *,
                 duration: float | None = None, substeps: int | None = None,
                 seed: int = 0) -> Any:
    """The :class:`hydroqft.sim.closed_loop.RigSetup` that reproduces a record.

    Parameters
    ----------
    record : CalibrationRecord
        The experiment.
    params : ActuatorParameters
        The rig, sensors included as given (:func:`simulate_record` makes them ideal).
    duration : float, optional, s
        Run length (default: the record's).
    substeps : int, optional
        Fixed RK4 steps per sample (default: automatic).
    seed : int, optional
        Sensor-noise seed.

    Returns
    -------
    RigSetup
        The run.
    """
    from ..signals import Profile
    from ..sim.closed_loop import RigSetup
    from ..sim.profiles import Segment

    dur = record.duration if duration is None else duration
    common = dict(contact_model=record.contact_model, initial_position=record.initial_position,
                  valve_order=record.valve_order, substeps=substeps, seed=seed,
                  name=record.name)
    if record.experiment == "open_loop":
        t = np.append(record.t, max(dur, record.duration) + 1.0)
        u = np.append(record.signals["u"], record.signals["u"][-1])
        return RigSetup(params, dur, control="open_loop", voltage=Profile(t, u), **common)
    seg = (Segment(0.0, force=record.set_point) if record.experiment == "force_step"
           else Segment(0.0, position=record.set_point))
    control = "force" if record.experiment == "force_step" else "position"
    return RigSetup(params, dur, control=control, schedule=(seg,),
                    controllers=_controllers(record), **common)


def simulate_record(record: CalibrationRecord, params: ActuatorParameters, *,
                    substeps: int | None = None) -> dict[str, np.ndarray]:
    """Model outputs of a record's experiment at the record's sample times, SI.

    Parameters
    ----------
    record : CalibrationRecord
        The experiment.
    params : ActuatorParameters
        The rig; its sensors are made ideal (no noise, no quantization).
    substeps : int, optional
        Fixed RK4 steps per sample.

    Returns
    -------
    dict of str to ndarray
        One array per output channel of the record (:data:`CHANNELS` units).
    """
    from ..sim.closed_loop import simulate

    res = simulate(record_setup(record, _ideal_sensors(params), substeps=substeps))
    return {c: np.interp(record.t, res.t, res[CHANNELS[c][1]]) for c in record.outputs}


def _noise_scale(record: CalibrationRecord, channel: str, params: ActuatorParameters) -> float:
    y = record.signals[channel]
    d2 = np.diff(y, 2)
    mad = 1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / math.sqrt(6.0)
    p_lsb = params.pressure_range / 2 ** params.pressure_bits if params.pressure_bits else 0.0
    lsb = {"x": params.encoder_resolution,
           "f": params.force_range / 2 ** params.force_bits if params.force_bits else 0.0,
           "p_i": p_lsb, "p_o": p_lsb}.get(channel, 0.0)
    floor = 1e-4 * max(float(np.std(y)), 1e-300)
    return max(mad, lsb / math.sqrt(12.0), floor)


def _settling_time(record: CalibrationRecord, params: ActuatorParameters) -> float:
    if record.experiment == "open_loop":
        return 4.0 * params.valve_time_constant
    from ..sim.closed_loop import simulate
    from ..sim.metrics import step_metrics

    res = simulate(record_setup(record, _ideal_sensors(params),
                                duration=max(2.0 * record.duration, 4.0)))
    chan = "f_meas" if record.experiment == "force_step" else "x_meas"
    st = step_metrics(res.t, res[chan], float(record.set_point))["settling_time"]
    return float(st) if math.isfinite(st) else math.inf


# ----------------------------------------------------------------------- the fit
class _Problem:
    """Residuals of all records as a function of the scaled parameters."""

    def __init__(self, records: Sequence[CalibrationRecord], params: ActuatorParameters,
                 scales: Sequence[_Scale], workers: int) -> None:
        self.records = list(records)
        self.params = params
        self.scales = list(scales)
        self.workers = workers
        self.evaluations = 0
        self.sigma = [{c: _noise_scale(r, c, params) for c in r.outputs} for r in records]
        self.substeps = [self._substeps(r) for r in records]

    def _substeps(self, record: CalibrationRecord) -> int:
        from ..sim.closed_loop import simulate

        res = simulate(record_setup(record, _ideal_sensors(self.params)))
        return int(math.ceil(1.5 * float(np.max(res["substeps"])))) + 1

    def subset(self, indices: Sequence[int]) -> _Problem:
        """The same problem over records ``indices`` (repeats allowed: a bootstrap draw)."""
        other = object.__new__(_Problem)
        other.records = [self.records[i] for i in indices]
        other.params, other.scales, other.workers = self.params, self.scales, self.workers
        other.evaluations = 0
        other.sigma = [self.sigma[i] for i in indices]
        other.substeps = [self.substeps[i] for i in indices]
        return other

    def with_z(self, z: np.ndarray) -> ActuatorParameters:
        return self.params.with_overrides(**{s.symbol: s.to_value(float(zi))
                                             for s, zi in zip(self.scales, z, strict=True)})

    def outputs(self, z: np.ndarray) -> list[dict[str, np.ndarray]]:
        params = self.with_z(z)

        def one(i: int) -> dict[str, np.ndarray]:
            return simulate_record(self.records[i], params, substeps=self.substeps[i])

        self.evaluations += len(self.records)
        if self.workers > 1 and len(self.records) > 1:
            with ThreadPoolExecutor(self.workers) as pool:
                return list(pool.map(one, range(len(self.records))))
        return [one(i) for i in range(len(self.records))]

    def residuals(self, z: np.ndarray) -> np.ndarray:
        try:
            sims = self.outputs(z)
        except HydroqftError:
            return np.full(self.size, 1e3)       # a diverged run: a large, finite penalty
        parts = []
        for rec, sim, sig in zip(self.records, sims, self.sigma, strict=True):
            w = math.sqrt(rec.weight)
            for c in rec.outputs:
                parts.append(w * (sim[c] - rec.signals[c]) / sig[c])
        return np.concatenate(parts)

    @property
    def size(self) -> int:
        return sum(len(r.t) * len(r.outputs) for r in self.records)


def _jacobian(problem: _Problem, z: np.ndarray, r0: np.ndarray, step: float) -> np.ndarray:
    """Central differences in z (one-sided at a bound)."""
    jac = np.zeros((r0.size, z.size))
    for j in range(z.size):
        zp, zm = z.copy(), z.copy()
        hp = min(step, 1.0 - z[j])
        hm = min(step, z[j])
        zp[j] += hp
        zm[j] -= hm
        if hp > 0 and hm > 0:
            jac[:, j] = (problem.residuals(zp) - problem.residuals(zm)) / (hp + hm)
        elif hp > 0:
            jac[:, j] = (problem.residuals(zp) - r0) / hp
        else:
            jac[:, j] = (r0 - problem.residuals(zm)) / hm
    return jac


def _roughness(problem: _Problem, z: np.ndarray, r0: np.ndarray, jac: np.ndarray,
               seed: int) -> float:
    """Largest departure of the output error from its Gauss-Newton model, >= 0.

    At ``2 p + 2`` seeded random points within +-DIFF_STEP/2 of ``z`` (in the box), the
    cost is compared with ``||r0 + J dz||^2``; what the smooth model does not explain are
    the jumps of stick/slip decisions, below which the optimum is not resolved.
    """
    rng = np.random.default_rng(seed)
    hi = 0.0
    for _ in range(2 * z.size + 2):
        zp = np.clip(z + DIFF_STEP * (rng.random(z.size) - 0.5), 0.0, 1.0)
        r = problem.residuals(zp)
        model = r0 + jac @ (zp - z)
        hi = max(hi, abs(float(r @ r) - float(model @ model)))
    return hi


def _correlation_inflation(problem: _Problem, r: np.ndarray) -> float:
    """Variance inflation for serially correlated residuals, >= 1.

    Per record and channel, the lag-1 autocorrelation rho of the residuals gives the
    AR(1) factor (1 + rho) / (1 - rho) (capped at the segment length); the factors are
    averaged with the segments' squared residuals as weights.
    """
    num = den = 0.0
    start = 0
    for rec in problem.records:
        for _ in rec.outputs:
            seg = r[start:start + len(rec.t)]
            start += len(rec.t)
            ss = float(seg @ seg)
            if seg.size < 3 or ss == 0.0:
                continue
            c = seg - seg.mean()
            rho = float(c[1:] @ c[:-1]) / max(float(c @ c), 1e-300)
            rho = min(max(rho, 0.0), 1.0 - 1.0 / seg.size)
            num += ss * min((1.0 + rho) / (1.0 - rho), float(seg.size))
            den += ss
    return max(num / den, 1.0) if den > 0 else 1.0


def _levenberg_marquardt(problem: _Problem, z: np.ndarray, max_nfev: int
                         ) -> tuple[np.ndarray, float]:
    """Bounded Levenberg-Marquardt on the scaled box [0, 1]^p.

    Central-difference Jacobians over :data:`DIFF_STEP` (one-sided at a bound);
    a step is kept only if it lowers the cost, the damping adapts (x 1/3 on success,
    x 4 on failure); steps are projected onto the box.  Stops when an accepted step
    lowers the cost by less than 1e-6 relative, the step is below 1e-5, or the residual
    evaluations reach ``max_nfev``.
    """
    r = problem.residuals(z)
    cost = float(r @ r)
    nfev = 1
    lam = 1e-3
    p = z.size
    while nfev < max_nfev:
        jac = _jacobian(problem, z, r, DIFF_STEP)
        nfev += 2 * p
        g = jac.T @ r
        hess = jac.T @ jac
        diag = np.maximum(np.diag(hess), 1e-12 * max(float(np.max(np.diag(hess))), 1e-300))
        accepted = False
        while nfev < max_nfev and lam < 1e8:
            try:
                dz = np.linalg.solve(hess + lam * np.diag(diag), -g)
            except np.linalg.LinAlgError:
                lam *= 4.0
                continue
            z_new = np.clip(z + dz, 0.0, 1.0)
            r_new = problem.residuals(z_new)
            nfev += 1
            c_new = float(r_new @ r_new)
            if c_new < cost:
                step = float(np.max(np.abs(z_new - z)))
                gain = (cost - c_new) / cost
                z, r, cost = z_new, r_new, c_new
                lam = max(lam / 3.0, 1e-9)
                accepted = True
                break
            lam *= 4.0
        if not accepted or gain < 1e-6 or step < 1e-5:
            break
    return z, cost


def calibrate(records: Sequence[CalibrationRecord | str | Path], *,
              params: ActuatorParameters | None = None, fit: Sequence[str],
              bounds: Mapping[str, tuple[float, float]] | None = None, starts: int = 1,
              seed: int = 0, max_nfev: int = 300, workers: int | None = None,
              check: bool = True, bootstrap: int = 0) -> CalibrationResult:
    """Fit parameters of the nonlinear model to logged experiments (see the module doc).

    Parameters
    ----------
    records : sequence of CalibrationRecord or path
        The records, or log files (:func:`hydroqft.ident.calibration_logs.read_log`).
    params : ActuatorParameters, optional
        The rig and the start values (default: the thesis's rig).
    fit : sequence of str
        Parameters to fit, by thesis symbol or field name.
    bounds : mapping of str to tuple of float, optional, SI unit of each parameter
        Bounds overriding :func:`parameter_bounds`.
    starts : int, optional
        Starting points: the start values plus ``starts - 1`` Sobol' points (default 1).
    seed : int, optional
        Seed of the Sobol' points.
    max_nfev : int, optional
        Residual evaluations per start (default 300; one Jacobian costs 2 per parameter).
    workers : int, optional
        Threads across records (default: the CPU count, at most the record count).
    check : bool, optional
        Check the records against the rig (clipping, saturation, settling time).
    bootstrap : int, optional
        Bootstrap draws over records (default 0: none): each draw refits, from the
        estimate, on as many records drawn with replacement; the 2.5 % and 97.5 %
        percentiles of the refits are the bootstrap intervals (needs 2 or more records).

    Returns
    -------
    CalibrationResult
        Estimates, intervals, identifiability, per-record fits.

    Raises
    ------
    hydroqft.errors.HydroqftError
        No parameter or record, an unknown or repeated parameter, a start value
        outside its bounds, or a bad record (:class:`LogError`, naming the record
        and column).
    """
    from scipy.stats import qmc
    from scipy.stats import t as student_t

    t_start = time.perf_counter()
    params = ActuatorParameters.default() if params is None else params
    recs = [r if isinstance(r, CalibrationRecord) else read_log(r) for r in records]
    if not recs:
        raise HydroqftError("calibrate needs at least one record")
    if not fit:
        raise HydroqftError("calibrate needs at least one parameter to fit (fit=[...])")
    symbols = []
    for key in fit:
        sym = field_by_key(key).metadata["symbol"]
        if sym in symbols:
            raise HydroqftError(f"parameter {sym} is listed twice in fit")
        symbols.append(sym)
    names = [r.name for r in recs]
    if len(set(names)) != len(names):
        raise HydroqftError(f"record names repeat ({', '.join(names)}); name each record once")
    if check:
        for r in recs:
            check_record(r, params, _settling_time(r, params))
    scales = []
    for sym in symbols:
        lo, hi = (bounds or {}).get(sym) or parameter_bounds(sym, params)
        value = float(getattr(params, field_by_key(sym).name))
        if not lo <= value <= hi:
            raise HydroqftError(f"parameter {sym}: start value {value:.6g} is outside its "
                                f"bounds [{lo:.6g}, {hi:.6g}]; change the start or the bounds")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise HydroqftError(f"parameter {sym}: bounds [{lo:.6g}, {hi:.6g}] must be finite "
                                "with low < high")
        scales.append(_Scale(sym, float(lo), float(hi)))
    n_workers = workers or min(len(recs), os.cpu_count() or 1)
    problem = _Problem(recs, params, scales, n_workers)
    z0 = np.array([s.to_z(float(getattr(params, field_by_key(s.symbol).name)))
                   for s in scales])
    candidates = [z0]
    if starts > 1:
        sobol = qmc.Sobol(len(scales), scramble=True, seed=seed)
        candidates += list(sobol.random(starts - 1))
    best_z, best_cost = None, math.inf
    for zc in candidates:
        zs, cs = _levenberg_marquardt(problem, np.asarray(zc, dtype=float), max_nfev)
        if cs < best_cost:
            best_z, best_cost = zs, cs
    z = np.asarray(best_z, dtype=float)
    r0 = problem.residuals(z)
    jac = _jacobian(problem, z, r0, DIFF_STEP)
    cost = float(r0 @ r0)
    n, p = r0.size, z.size
    dof = max(n - p, 1)
    s2 = cost / dof
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    smax = float(sv[0]) if sv.size else 0.0
    rank = int(np.sum(sv > RANK_TOL * smax)) if smax > 0 else 0
    cond = float(smax / sv[-1]) if sv[-1] > 0 else math.inf
    inv = np.zeros_like(sv)
    inv[:rank] = 1.0 / sv[:rank] ** 2
    kappa = _correlation_inflation(problem, r0)
    roughness = _roughness(problem, z, r0, jac, seed)
    unit_cov = (vt.T * inv) @ vt
    tq = float(student_t.ppf(0.975, dof))
    # 95 % region: Delta J <= t^2 kappa s^2 (noise) + roughness (jumps of the output error)
    spread = kappa * s2 + roughness / tq**2
    cov_z = spread * unit_cov
    null = vt[rank:] if rank < p else np.zeros((0, p))
    estimates, intervals, sds, ident = {}, {}, {}, {}
    for j, sc in enumerate(scales):
        sym = sc.symbol
        value = sc.to_value(float(z[j]))
        estimates[sym] = value
        sd_z = math.sqrt(max(cov_z[j, j], 0.0))
        in_null = bool(null.size) and float(np.max(np.abs(null[:, j]))) > 0.1
        ok = (not in_null) and sd_z <= UNDETERMINED_SD
        ident[sym] = ok
        if not ok:
            intervals[sym] = None
            sds[sym] = None
            continue
        f = field_by_key(sym)
        phys_lo = f.metadata["lower"]
        if sc.log:
            dlog = math.log(sc.high / sc.low)
            lo, hi = value * math.exp(-tq * sd_z * dlog), value * math.exp(tq * sd_z * dlog)
            sds[sym] = value * sd_z * dlog
        else:
            width = sc.high - sc.low
            lo, hi = value - tq * sd_z * width, value + tq * sd_z * width
            sds[sym] = sd_z * width
            if phys_lo is not None and lo < phys_lo:
                lo = float(phys_lo)
        intervals[sym] = (float(lo), float(hi))
    d = np.sqrt(np.clip(np.diag(cov_z), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_z / np.outer(d, d)
    for j, sym in enumerate(symbols):
        if not ident[sym]:
            corr[j, :] = corr[:, j] = math.nan
    calibrated = problem.with_z(z)
    sims = problem.outputs(z)
    fits = []
    for rec, sim in zip(recs, sims, strict=True):
        pct = {}
        for c in rec.outputs:
            y = rec.signals[c]
            den = float(np.linalg.norm(y - y.mean()))
            pct[c] = 100.0 * (1.0 - float(np.linalg.norm(y - sim[c])) / den) if den > 0 \
                else math.nan
        fits.append(RecordFit(rec.name, rec.t, dict(rec.signals), sim, pct))
    notes = []
    if rank < p:
        notes.append(f"the scaled Jacobian has rank {rank} of {p}: the records do not "
                     "separate the parameters marked not identifiable")
    if any(z[j] <= 1e-6 or z[j] >= 1 - 1e-6 for j in range(p)):
        at = [s.symbol for j, s in enumerate(scales) if z[j] <= 1e-6 or z[j] >= 1 - 1e-6]
        notes.append(f"estimate(s) at a bound: {', '.join(at)}; the interval is one-sided "
                     "information at best")
    boot: dict[str, tuple[float, float]] | None = None
    if bootstrap > 0:
        if len(recs) < 2:
            raise HydroqftError("bootstrap over records needs at least 2 records")
        rng = np.random.default_rng(seed)
        draws = []
        for _ in range(bootstrap):
            sub = problem.subset(rng.integers(0, len(recs), len(recs)))
            zb, _ = _levenberg_marquardt(sub, z.copy(), max(max_nfev // 2, 4 * p + 2))
            draws.append([sc.to_value(float(v)) for sc, v in zip(scales, zb, strict=True)])
            problem.evaluations += sub.evaluations
        arr = np.array(draws)
        boot = {sc.symbol: (float(np.percentile(arr[:, j], 2.5)),
                            float(np.percentile(arr[:, j], 97.5)))
                for j, sc in enumerate(scales)}
    wide = [s.symbol for s in scales if intervals[s.symbol] is not None
            and (intervals[s.symbol][0] < s.low or intervals[s.symbol][1] > s.high)]
    if wide:
        notes.append(f"the 95 % interval of {', '.join(wide)} reaches beyond the plausible "
                     "range: the records barely determine it, or the model misses something "
                     "the data has")
    return CalibrationResult(
        params=calibrated, start=params, symbols=tuple(symbols), estimates=estimates,
        intervals=intervals, std_errors=sds, identifiable=ident, correlation=corr,
        singular_values=sv, condition_number=cond, rank=rank,
        bounds={s.symbol: (s.low, s.high) for s in scales}, records=tuple(fits), cost=cost,
        n_residuals=n, evaluations=problem.evaluations, starts=len(candidates),
        wall_time=time.perf_counter() - t_start, variance_inflation=kappa, roughness=roughness,
        bootstrap_intervals=boot, bootstrap_draws=bootstrap, notes=tuple(notes))
