"""Calibrate the nonlinear model (the virtual rig) from measured logs.

:func:`calibrate` runs the compiled rig for every record (open-loop voltage input, or a
closed-loop position or force step with a controller of :mod:`hydroqft.controllers.library`)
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
* **Model runs.** Closed-loop records run with the rig's sensors in the feedback path
  (quantization, and noise of a fixed seed: the dither the real loop had) and the
  model's true outputs are compared with the logs (``loop_sensors=False``: ideal
  sensors throughout); the RK4 step count per sample is fixed for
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
  stick/slip decisions make J jump, and an optimum is not resolved below its jumps),
  measured at random points of the 95 % region itself (the noise-only region, then the
  region it widens to; each coordinate within the derivative step);
  95 % intervals with
  Student's t, mapped back through the scaling (asymmetric for log-scaled parameters).
  A parameter is *not identifiable* when it lies along a singular direction of J
  (singular value below 1e-6 of the largest) or its standard error in z exceeds
  :data:`UNDETERMINED_SD` (the interval would span most of the plausible range); it is
  reported without an interval.

Optionally:

* ``bootstrap=B``: a moving-block residual bootstrap over segments.  Each replicate
  adds, to the fitted outputs, the fit's residuals resampled in blocks (per record and
  channel; block length from the residuals' lag-1 autocorrelation, so serially correlated
  model error is resampled as such) and refits by one Gauss-Newton step from the
  estimate on the smoothed model (the same central-difference Jacobian).  A full local
  refit cannot be used: the output error of a stick-slip rig jumps on every scale (a
  step of 1e-4 of the range in the position-step record changes J by thousands), so
  refits started at the estimate never accept a step and the intervals collapse to a
  point.  The bootstrap interval is estimate +- t x sqrt(var of the steps + the
  roughness term of the Jacobian region), in the scaled coordinates: the block
  resampling replaces the AR(1) factor, the jumps are accounted for as in the Jacobian
  region.
* ``profile=K`` (or a list of symbols): profile likelihoods of the K worst-determined
  parameters (largest scaled standard error, undetermined ones first), and of every
  estimate at a bound with the parameters it correlates with (|rho| > 0.8).  The parameter
  is stepped outward from its estimate on a grid and the others are re-optimized at every
  point; the profile interval is where the cost increase Delta J crosses the same 95 %
  threshold as the Jacobian region (t^2 kappa s^2 + rho).  A side that does not cross
  before the bound is *open*; a profile open on both sides is *flat*: the data do not
  determine the parameter, and it is reported without an interval whatever the
  Jacobian said.  A profile that closes overrides an undetermined Jacobian verdict (its
  interval is then the profile's).  A profile that finds a cost below the fit's by more
  than the 95 % threshold restarts the fit from that point once (the Jacobian, the
  roughness and the profiles are then computed again; a note says so); a smaller drop
  is the jitter of a rough output error, statistically the same fit.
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

from hydroqft.errors import HydroqftError
from hydroqft.ident.calibrate_result import CalibrationResult, ParameterProfile, RecordFit
from hydroqft.ident.calibration_logs import (
    CHANNELS,
    CalibrationRecord,
    LogError,
    check_record,
    read_log,
)
from hydroqft.params.actuator import ActuatorParameters, field_by_key

__all__ = ["UNDETERMINED_SD", "CalibrationResult", "ParameterProfile", "RecordFit",
           "calibrate", "parameter_bounds", "record_setup", "simulate_record"]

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
#: grid points per side of a profile at most
PROFILE_POINTS = 8


@functools.cache
def _table_4_2() -> Any:
    from hydroqft.params.uncertainty import load_box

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
    from hydroqft.controllers.library import PAIRS, get
    from hydroqft.sim.closed_loop import Controllers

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
    from hydroqft.signals import Profile
    from hydroqft.sim.closed_loop import RigSetup
    from hydroqft.sim.profiles import Segment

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


#: true (noise-free) channel of the simulation result per log column
_TRUE = {"u": "u", "x": "x", "f": "f", "p_i": "p_i", "p_o": "p_o"}


def simulate_record(record: CalibrationRecord, params: ActuatorParameters, *,
                    substeps: int | None = None, loop_sensors: bool = False
                    ) -> dict[str, np.ndarray]:
    """Model outputs of a record's experiment at the record's sample times, SI.

    Parameters
    ----------
    record : CalibrationRecord
        The experiment.
    params : ActuatorParameters
        The rig.
    substeps : int, optional
        Fixed RK4 steps per sample.
    loop_sensors : bool, optional
        False (default): ideal sensors (no noise, no quantization) and their outputs.
        True: a closed-loop record runs with the rig's sensors in the feedback path
        (quantization, and noise of a fixed seed: the dither the real loop had), and the
        true outputs are returned; an open-loop record is unaffected.

    Returns
    -------
    dict of str to ndarray
        One array per output channel of the record (:data:`CHANNELS` units).
    """
    from hydroqft.sim.closed_loop import simulate

    if loop_sensors and record.experiment != "open_loop":
        res = simulate(record_setup(record, params, substeps=substeps, seed=0))
        return {c: np.interp(record.t, res.t, res[_TRUE[c]]) for c in record.outputs}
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
    from hydroqft.sim.closed_loop import simulate
    from hydroqft.sim.metrics import step_metrics

    res = simulate(record_setup(record, _ideal_sensors(params),
                                duration=max(2.0 * record.duration, 4.0)))
    chan = "f_meas" if record.experiment == "force_step" else "x_meas"
    st = step_metrics(res.t, res[chan], float(record.set_point))["settling_time"]
    return float(st) if math.isfinite(st) else math.inf


# ----------------------------------------------------------------------- the fit
class _Problem:
    """Residuals of all records as a function of the scaled parameters."""

    def __init__(self, records: Sequence[CalibrationRecord], params: ActuatorParameters,
                 scales: Sequence[_Scale], workers: int, loop_sensors: bool = False) -> None:
        self.loop_sensors = loop_sensors
        self.records = list(records)
        self.params = params
        self.scales = list(scales)
        self.workers = workers
        self.evaluations = 0
        self.sigma = [{c: _noise_scale(r, c, params) for c in r.outputs} for r in records]
        self.substeps = [self._substeps(r) for r in records]

    def _substeps(self, record: CalibrationRecord) -> int:
        from hydroqft.sim.closed_loop import simulate

        res = simulate(record_setup(record, _ideal_sensors(self.params)))
        return int(math.ceil(1.5 * float(np.max(res["substeps"])))) + 1

    def with_signals(self, signals: Sequence[Mapping[str, np.ndarray]]) -> _Problem:
        """The same problem (noise scales, step counts) with other measured outputs."""
        other = object.__new__(_Problem)
        other.records = [replace(r, signals={**r.signals, **sig})
                         for r, sig in zip(self.records, signals, strict=True)]
        other.params, other.scales, other.workers = self.params, self.scales, self.workers
        other.evaluations = 0
        other.sigma, other.substeps = self.sigma, self.substeps
        other.loop_sensors = self.loop_sensors
        return other

    def with_z(self, z: np.ndarray) -> ActuatorParameters:
        return self.params.with_overrides(**{s.symbol: s.to_value(float(zi))
                                             for s, zi in zip(self.scales, z, strict=True)})

    def outputs(self, z: np.ndarray) -> list[dict[str, np.ndarray]]:
        params = self.with_z(z)

        def one(i: int) -> dict[str, np.ndarray]:
            return simulate_record(self.records[i], params, substeps=self.substeps[i],
                                   loop_sensors=self.loop_sensors)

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
        return self.residuals_from(sims)

    def residuals_from(self, sims: Sequence[Mapping[str, np.ndarray]]) -> np.ndarray:
        """Residuals of given model outputs (no simulation)."""
        parts = []
        for rec, sim, sig in zip(self.records, sims, self.sigma, strict=True):
            w = math.sqrt(rec.weight)
            for c in rec.outputs:
                parts.append(w * (sim[c] - rec.signals[c]) / sig[c])
        return np.concatenate(parts)

    @property
    def size(self) -> int:
        return sum(len(r.t) * len(r.outputs) for r in self.records)


def _jacobian(problem: Any, z: np.ndarray, r0: np.ndarray, step: float) -> np.ndarray:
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
               seed: int, cov: np.ndarray, radius: float) -> tuple[float, dict[str, float]]:
    """Largest departure of the output error from its Gauss-Newton model, >= 0, and the
    largest departure of each record's share.

    At ``2 p + 2`` seeded random points of the region ``dz^T cov^+ dz <= radius^2``
    (uniform in the ellipsoid; each coordinate clipped to +-DIFF_STEP/2, where the
    Jacobian's slope holds, and to the box), the cost is compared with
    ``||r0 + J dz||^2``; what the smooth model does not explain are the jumps of
    stick/slip decisions at the scale of the confidence region, below which the optimum
    is not resolved.
    """
    rng = np.random.default_rng(seed)
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    root = v * np.sqrt(np.clip(w, 0.0, None))
    bounds, start = [], 0
    for rec in problem.records:
        stop = start + len(rec.t) * len(rec.outputs)
        bounds.append((rec.name, start, stop))
        start = stop
    hi = 0.0
    per = {name: 0.0 for name, _, _ in bounds}
    p = z.size
    for _ in range(2 * p + 2):
        g = rng.standard_normal(p)
        u = g / max(float(np.linalg.norm(g)), 1e-300) * rng.random() ** (1.0 / p)
        dz = np.clip(radius * (root @ u), -0.5 * DIFF_STEP, 0.5 * DIFF_STEP)
        zp = np.clip(z + dz, 0.0, 1.0)
        r = problem.residuals(zp)
        model = r0 + jac @ (zp - z)
        hi = max(hi, abs(float(r @ r) - float(model @ model)))
        for name, a, b in bounds:
            per[name] = max(per[name], abs(float(r[a:b] @ r[a:b])
                                           - float(model[a:b] @ model[a:b])))
    return hi, per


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


def _levenberg_marquardt(problem: Any, z: np.ndarray, max_nfev: int, *,
                         r0: np.ndarray | None = None, jac0: np.ndarray | None = None
                         ) -> tuple[np.ndarray, float]:
    """Bounded Levenberg-Marquardt on the scaled box [0, 1]^p.

    Central-difference Jacobians over :data:`DIFF_STEP` (one-sided at a bound);
    a step is kept only if it lowers the cost, the damping adapts (x 1/3 on success,
    x 4 on failure); steps are projected onto the box.  Stops when an accepted step
    lowers the cost by less than 1e-6 relative, the step is below 1e-5, or the residual
    evaluations reach ``max_nfev``.  ``r0`` and ``jac0`` (the residuals and Jacobian at
    ``z``, when known) save the first evaluations.
    """
    r = problem.residuals(z) if r0 is None else r0
    cost = float(r @ r)
    nfev = 1 if r0 is None else 0
    lam = 1e-3
    p = z.size
    while nfev < max_nfev:
        if jac0 is not None:
            jac, jac0 = jac0, None
        else:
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


class _Fixed:
    """The problem with parameter ``j`` held at ``zj`` (a profile point)."""

    def __init__(self, problem: _Problem, j: int, zj: float) -> None:
        self.problem, self.j, self.zj = problem, j, zj

    def full(self, zs: np.ndarray) -> np.ndarray:
        return np.insert(zs, self.j, self.zj)

    def residuals(self, zs: np.ndarray) -> np.ndarray:
        return self.problem.residuals(self.full(zs))


def _block_length(seg: np.ndarray) -> int:
    """Moving-block length for one residual segment: at least n^(1/3) and twice the
    AR(1) integrated correlation time (1 + rho) / (1 - rho), at most n / 3."""
    n = seg.size
    c = seg - seg.mean()
    rho = float(c[1:] @ c[:-1]) / max(float(c @ c), 1e-300) if n > 2 else 0.0
    rho = min(max(rho, 0.0), 0.99)
    return int(min(max(math.ceil(n ** (1.0 / 3.0)), math.ceil(2.0 * (1.0 + rho) / (1.0 - rho))),
                   max(n // 3, 1)))


def _block_resample(e: np.ndarray, length: int, rng: np.random.Generator) -> np.ndarray:
    """A moving-block bootstrap copy of ``e`` (blocks of ``length`` from random starts)."""
    n = e.size
    starts = rng.integers(0, n - length + 1, size=math.ceil(n / length))
    return np.concatenate([e[k:k + length] for k in starts])[:n]


def _bootstrap(problem: _Problem, sims: Sequence[Mapping[str, np.ndarray]],
               jac: np.ndarray, draws: int, seed: int) -> np.ndarray:
    """One-step refits on block-resampled residuals: the steps in z, (B, p).

    Each replicate's data are the fitted outputs plus the residuals resampled in blocks;
    its refit is the Gauss-Newton step from the estimate on the smoothed model (the
    central-difference Jacobian over :data:`DIFF_STEP`), which needs no simulation.
    """
    rng = np.random.default_rng(seed)
    pinv = np.linalg.pinv(jac, rcond=RANK_TOL)
    segments = []
    for rec, sim, sig in zip(problem.records, sims, problem.sigma, strict=True):
        w = math.sqrt(rec.weight)
        for c in rec.outputs:
            e = w * (rec.signals[c] - sim[c]) / sig[c]
            segments.append((e, _block_length(e)))
    out = np.empty((draws, jac.shape[1]))
    for b in range(draws):
        r_star = -np.concatenate([_block_resample(e, ln, rng) for e, ln in segments])
        out[b] = -pinv @ r_star
    return out


def _profile(problem: _Problem, z: np.ndarray, cost: float, j: int, step: float,
             threshold: float, max_nfev: int) -> tuple[ParameterProfile, np.ndarray | None]:
    """Profile of parameter ``j``: stepped outward from ``z[j]``, the others re-optimized;
    and the full z of its lowest point when that is below ``cost`` (else None)."""
    sc = problem.scales[j]
    offsets = step * np.array([1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0])[:PROFILE_POINTS]
    zs: list[float] = [float(z[j])]
    dj: list[float] = [0.0]
    crossing: dict[int, float | None] = {}
    lowest: tuple[float, np.ndarray | None] = (cost, None)
    for side in (-1, 1):
        others = np.delete(z, j)
        prev_z, prev_d = float(z[j]), 0.0
        crossing[side] = None
        for off in offsets:
            zj = min(max(float(z[j]) + side * float(off), 0.0), 1.0)
            if zj == prev_z:
                break
            fixed = _Fixed(problem, j, zj)
            if others.size:
                others, c = _levenberg_marquardt(fixed, others, max_nfev)
            else:
                r = fixed.residuals(others)
                c = float(r @ r)
            d = c - cost
            if c < lowest[0]:
                lowest = (c, _Fixed(problem, j, zj).full(others))
            zs.append(zj)
            dj.append(max(d, 0.0))
            if d > threshold:
                frac = (threshold - prev_d) / (d - prev_d)
                crossing[side] = prev_z + frac * (zj - prev_z)
                break
            prev_z, prev_d = zj, max(d, 0.0)
    order = np.argsort(zs)
    lo, hi = crossing[-1], crossing[1]
    verdict = ("determined" if lo is not None and hi is not None
               else "flat" if lo is None and hi is None else "one-sided")
    return ParameterProfile(
        symbol=sc.symbol, values=np.array([sc.to_value(zs[k]) for k in order]),
        cost_increase=np.array([dj[k] for k in order]), threshold=threshold,
        interval=(sc.to_value(lo), sc.to_value(hi)) if verdict == "determined" else None,
        lower=sc.to_value(lo) if lo is not None else None,
        upper=sc.to_value(hi) if hi is not None else None, verdict=verdict,
        lower_cost=((lowest[0] - cost, sc.to_value(float(lowest[1][j])))
                    if lowest[1] is not None else None)), lowest[1]


def calibrate(records: Sequence[CalibrationRecord | str | Path], *,
              params: ActuatorParameters | None = None, fit: Sequence[str],
              bounds: Mapping[str, tuple[float, float]] | None = None, starts: int = 1,
              seed: int = 0, max_nfev: int = 300, workers: int | None = None,
              check: bool = True, bootstrap: int = 0,
              profile: int | Sequence[str] = 0, loop_sensors: bool = True
              ) -> CalibrationResult:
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
        Replicates of the moving-block residual bootstrap over segments (default 0:
        none; 2 or more; no simulation, so hundreds are cheap): one-step refits on the
        fitted outputs plus the residuals resampled in blocks (see the module doc).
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
    problem = _Problem(recs, params, scales, n_workers, loop_sensors)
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
    restart_note = None
    for attempt in range(2):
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
        unit_cov = (vt.T * inv) @ vt
        tq = float(student_t.ppf(0.975, dof))
        # roughness at the scale of the 95 % region: first the noise-only region, then the
        # region it widens to (the larger of the two counts)
        roughness, rough_by_record = _roughness(problem, z, r0, jac, seed, kappa * s2 * unit_cov,
                                                tq)
        wider, wider_by_record = _roughness(problem, z, r0, jac, seed + 1,
                                            (kappa * s2 + roughness / tq**2) * unit_cov, tq)
        roughness = max(roughness, wider)
        rough_by_record = {k: max(v, wider_by_record[k]) for k, v in rough_by_record.items()}
        # 95 % region: Delta J <= t^2 kappa s^2 (noise) + roughness (jumps of the output error)
        spread = kappa * s2 + roughness / tq**2
        cov_z = spread * unit_cov
        null = vt[rank:] if rank < p else np.zeros((0, p))
        sd_all = np.sqrt(np.clip(np.diag(cov_z), 0.0, None))
        in_null = [bool(null.size) and float(np.max(np.abs(null[:, j]))) > 0.1 for j in range(p)]
        reasons: dict[str, str] = {}
        for j, sc in enumerate(scales):
            if in_null[j]:
                reasons[sc.symbol] = "along a singular direction of the sensitivity matrix"
            elif sd_all[j] > UNDETERMINED_SD:
                reasons[sc.symbol] = (f"standard error {sd_all[j]:.2f} of its (scaled) range > "
                                      f"{UNDETERMINED_SD}")
        calibrated = problem.with_z(z)
        sims = problem.outputs(z)
        notes = []
        # ---- profiles of the worst-determined parameters
        profiles: dict[str, ParameterProfile] = {}
        lows: list[tuple[float, np.ndarray]] = []
        if isinstance(profile, int):
            order = sorted(range(p), key=lambda j: (not in_null[j], -sd_all[j]))
            chosen = [scales[j].symbol for j in order[:max(profile, 0)]]
            if profile > 0:
                # an estimate at a bound, and the parameters it trades against, have a
                # one-sided Jacobian: their verdict comes from their profiles
                with np.errstate(invalid="ignore", divide="ignore"):
                    rho = cov_z / np.outer(sd_all, sd_all)
                for j in range(p):
                    if z[j] <= 1e-6 or z[j] >= 1 - 1e-6:
                        for k in range(p):
                            if (k == j or abs(float(rho[j, k])) > 0.8) \
                                    and scales[k].symbol not in chosen:
                                chosen.append(scales[k].symbol)
        else:
            chosen = [field_by_key(k).metadata["symbol"] for k in profile]
            for sym in chosen:
                if sym not in symbols:
                    raise HydroqftError(f"profile: {sym} is not among the fitted parameters "
                                        f"({', '.join(symbols)})")
        threshold = tq**2 * kappa * s2 + roughness
        for sym in chosen:
            j = symbols.index(sym)
            step = (0.125 if (in_null[j] or not math.isfinite(sd_all[j]))
                    else float(np.clip(0.5 * tq * sd_all[j], 0.01, 0.125)))
            prof, z_low = _profile(problem, z, cost, j, step, threshold, 4 * (p - 1) + 6)
            profiles[sym] = prof
            # a lower cost within the 95 % threshold is the jitter of a rough output
            # error (statistically the same fit); beyond it, the fit missed its minimum
            if z_low is not None and prof.lower_cost[0] < -threshold:
                lows.append((cost + prof.lower_cost[0], z_low))
                notes.append(f"the profile of {sym} found a lower cost ({prof.lower_cost[0]:.4g}) "
                             f"at {sym} = {prof.lower_cost[1]:.6g}: the fit stopped in a local "
                             "minimum; refit with --starts or from that value")
        if attempt == 1 or not lows:
            break
        # restart once from the lowest point a profile found, and redo the uncertainty
        old_cost = cost
        best_z, best_cost = _levenberg_marquardt(problem, min(lows, key=lambda t: t[0])[1],
                                                 max_nfev)
        restart_note = (f"a profile found a lower cost; the fit was restarted from there "
                        f"(cost {old_cost:.6g} -> {best_cost:.6g}) and its uncertainty "
                        "recomputed")
    if restart_note is not None:
        notes.insert(0, restart_note)
    estimates, intervals, sds, ident, source = {}, {}, {}, {}, {}
    for j, sc in enumerate(scales):
        sym = sc.symbol
        value = sc.to_value(float(z[j]))
        estimates[sym] = value
        sd_z = float(sd_all[j])
        prof = profiles.get(sym)
        ok = sym not in reasons
        if prof is not None and prof.verdict != "determined":
            ok = False
            reasons[sym] = (f"{prof.verdict} profile: the cost rises less than the 95 % "
                            "threshold " + ("on either side within the range"
                                            if prof.verdict == "flat" else "on one side"))
        elif prof is not None and not ok:
            ok = True                    # the profile closes where the Jacobian doubted
            reasons.pop(sym)
            intervals[sym], sds[sym], ident[sym], source[sym] = prof.interval, None, True, \
                "profile"
            continue
        ident[sym] = ok
        if not ok:
            intervals[sym] = None
            sds[sym] = None
            continue
        source[sym] = "jacobian"
        intervals[sym], sds[sym] = _interval(sc, value, tq * sd_z, sd_z)
    d = np.sqrt(np.clip(np.diag(cov_z), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_z / np.outer(d, d)
    for j, sym in enumerate(symbols):
        if not ident[sym] or source.get(sym) == "profile":
            corr[j, :] = corr[:, j] = math.nan
    fits = []
    for rec, sim in zip(recs, sims, strict=True):
        pct = {}
        for c in rec.outputs:
            y = rec.signals[c]
            den = float(np.linalg.norm(y - y.mean()))
            pct[c] = 100.0 * (1.0 - float(np.linalg.norm(y - sim[c])) / den) if den > 0 \
                else math.nan
        fits.append(RecordFit(rec.name, rec.t, dict(rec.signals), sim, pct))
    if rank < p:
        notes.append(f"the scaled Jacobian has rank {rank} of {p}: the records do not "
                     "separate the parameters marked not identifiable")
    if any(z[j] <= 1e-6 or z[j] >= 1 - 1e-6 for j in range(p)):
        at = [s.symbol for j, s in enumerate(scales) if z[j] <= 1e-6 or z[j] >= 1 - 1e-6]
        notes.append(f"estimate(s) at a bound: {', '.join(at)}; the interval is one-sided "
                     "information at best")
    if roughness > tq**2 * kappa * s2:
        worst = sorted(rough_by_record, key=rough_by_record.get, reverse=True)[:2]
        notes.append(f"the output error is rough (jumps of {roughness:.3g} within the 95 % "
                     f"region against a noise threshold of {tq**2 * kappa * s2:.3g}; "
                     "roughest record(s): " + ", ".join(
                         f"{k} {rough_by_record[k]:.3g}" for k in worst) + "): stick-slip "
                     "episodes flip with the parameters; the intervals carry the roughness, "
                     "and a local fit may stop in a wrong basin (use --starts, and records "
                     "faster than the stick-slip band, about 0.06 m/s)")
    boot: dict[str, tuple[float, float]] | None = None
    boot_ratio: dict[str, float] = {}
    if bootstrap:
        if bootstrap < 2:
            raise HydroqftError(f"bootstrap = {bootstrap}: give 2 or more replicates "
                                "(20 or more for a usable interval)")
        dzb = _bootstrap(problem, sims, jac, bootstrap, seed)
        dzb -= dzb.mean(axis=0)
        # the spread of the refits (noise, resampled with its correlation) plus the
        # roughness term of the Jacobian region, which a smooth refit cannot see
        var_noise = np.var(dzb, axis=0, ddof=1)
        ar1 = kappa * s2 * np.diag(unit_cov)
        boot_ratio = {sc.symbol: float(var_noise[j] / ar1[j]) if ar1[j] > 0 else math.nan
                      for j, sc in enumerate(scales)}
        var_b = var_noise + roughness / tq**2 * np.diag(unit_cov)
        boot = {sc.symbol: _interval(sc, sc.to_value(float(z[j])),
                                     tq * math.sqrt(float(var_b[j])),
                                     math.sqrt(float(var_b[j])))[0]
                for j, sc in enumerate(scales) if ident[sc.symbol]}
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
        bootstrap_intervals=boot, bootstrap_draws=bootstrap, notes=tuple(notes),
        scaled_std_errors={sc.symbol: float(sd_all[j]) for j, sc in enumerate(scales)},
        verdicts={sc.symbol: reasons.get(sc.symbol, "identifiable") for sc in scales},
        interval_sources=source, profiles=profiles, threshold=threshold,
        roughness_by_record=rough_by_record, bootstrap_variance_ratio=boot_ratio)


def _interval(sc: _Scale, value: float, half_z: float, sd_z: float
              ) -> tuple[tuple[float, float], float]:
    """A symmetric interval of half-width ``half_z`` in z around ``value`` and its SI
    standard error (asymmetric in SI for a log-scaled parameter)."""
    if sc.log:
        dlog = math.log(sc.high / sc.low)
        return ((value * math.exp(-half_z * dlog), value * math.exp(half_z * dlog)),
                value * sd_z * dlog)
    width = sc.high - sc.low
    lo, hi = value - half_z * width, value + half_z * width
    phys_lo = field_by_key(sc.symbol).metadata["lower"]
    if phys_lo is not None and lo < phys_lo:
        lo = float(phys_lo)
    return (float(lo), float(hi)), sd_z * width
