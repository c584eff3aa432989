"""Model runs of the calibration: the rig setup that reproduces a record, its simulated
outputs, and what the records imply before any fit (noise scales, settling times)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.ident.calibration.logs import CHANNELS, CalibrationRecord, LogError
from hydroqft.params.actuator import ActuatorParameters

__all__ = ["MAX_STEPS_PER_RUN", "MAX_SUBSTEPS", "SUBSTEP_TOLERANCE", "converged_substeps",
           "ideal_sensors", "noise_scale", "record_controllers", "record_outputs",
           "record_params", "record_setup",
           "settling_time", "simulate_record", "simulate_record_many", "substeps_at",
           "virtual_log"]

#: accuracy the fit's record simulations must meet: the step doubling stops at the first
#: n whose difference max |y_n - y_2n| on every fitted channel is at most this fraction of
#: the channel's noise scale sigma (:func:`noise_scale`, floored by the sensor's
#: quantization step), and the fit runs at 2n; with the (at worst) first-order
#: convergence of stick-slip events the error of y_2n is about that difference
SUBSTEP_TOLERANCE = 0.25
#: largest RK4 step count per sample the fit runs at
MAX_SUBSTEPS = 1024
#: largest RK4 steps of one record simulation of the fit (about 2 s of the compiled loop on
#: one core, and the fit simulates every record tens to hundreds of times): a long record's
#: step doubling stops below it, converged or not (the note on the result says by how much)
MAX_STEPS_PER_RUN = 2e7

def record_controllers(record: CalibrationRecord) -> Any:
    """The controllers a closed-loop record names.

    Parameters
    ----------
    record : CalibrationRecord
        A force or position step (``controller``, optional ``prefilter``).

    Returns
    -------
    hydroqft.sim.closed_loop.Controllers
        The controller, by name or as a pair of :mod:`hydroqft.controllers.library`.

    Raises
    ------
    LogError
        The record's controller or prefilter is unknown (naming the record).
    """
    from hydroqft.controllers.library import PAIRS, controller_mode, get
    from hydroqft.sim.closed_loop import Controllers

    mode = "force" if record.experiment == "force_step" else "position"
    if record.controllers_file:
        from hydroqft.controllers.file import read_controllers

        try:
            pair = read_controllers(record.controllers_file).pairs.get(mode)
        except HydroqftError as exc:
            raise LogError(f"record {record.name}: controllers: {exc}") from None
        if pair is None:
            raise LogError(f"record {record.name}: controllers file {record.controllers_file} "
                           f"has no {mode} controller; give a file with one")
        return Controllers(**{mode: pair.G, f"{mode}_prefilter": pair.F})
    name = record.controller or ""
    named = controller_mode(name)
    if named is not None and named != mode:
        raise LogError(f"record {record.name}: controller = '{name}' is a {named} controller; "
                       f"a {record.experiment} record needs a {mode} controller ("
                       f"{', '.join(k for k in PAIRS if controller_mode(k) == mode)}, or a "
                       "controllers file)")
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


def record_params(record: CalibrationRecord, params: ActuatorParameters
                  ) -> ActuatorParameters:
    """The rig a record was run on: ``params`` with the record's stated facts on top.

    Parameters
    ----------
    record : CalibrationRecord
        The record (its :attr:`~CalibrationRecord.rig`).
    params : ActuatorParameters
        The rig.

    Returns
    -------
    ActuatorParameters
    """
    return params.with_overrides(**record.rig) if record.rig else params


def ideal_sensors(params: ActuatorParameters) -> ActuatorParameters:
    """The rig with noise-free, unquantized sensors.

    Parameters
    ----------
    params : ActuatorParameters
        The rig.

    Returns
    -------
    ActuatorParameters
        The same, with sensor noise, encoder resolution and converter bits zero.
    """
    return replace(params, position_noise=0.0, force_noise=0.0, pressure_noise=0.0,
                   encoder_resolution=0.0, force_bits=0.0, pressure_bits=0.0)


def record_setup(record: CalibrationRecord, params: ActuatorParameters, *,
                 duration: float | None = None, substeps: int | None = None,
                 seed: int = 0, ideal: bool = False) -> Any:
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
    ideal : bool, optional
        Run with ideal sensors (:func:`ideal_sensors`, after the record's facts).

    Returns
    -------
    RigSetup
        The run.
    """
    from hydroqft.signals import Profile
    from hydroqft.sim.closed_loop import RigSetup
    from hydroqft.sim.profiles import Segment

    dur = record.duration if duration is None else duration
    params = record_params(record, params)
    if ideal:
        params = ideal_sensors(params)
    common = dict(contact_model=record.contact_model, initial_position=record.initial_position,
                  valve_order=record.valve_order, substeps=substeps, seed=seed,
                  name=record.name, supply=record.supply)
    if not record.closes_loop:        # open loop, or a closed-loop record's logged input
        t = np.append(record.t, max(dur, record.duration) + 1.0)
        u = np.append(record.signals["u"], record.signals["u"][-1])
        return RigSetup(params, dur, control="open_loop", voltage=Profile(t, u), **common)
    seg = (Segment(0.0, force=record.set_point) if record.experiment == "force_step"
           else Segment(0.0, position=record.set_point))
    control = "force" if record.experiment == "force_step" else "position"
    return RigSetup(params, dur, control=control, schedule=(seg,),
                    controllers=record_controllers(record), **common)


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

    sensors = loop_sensors and record.closes_loop
    res = simulate(record_setup(record, params, substeps=substeps, seed=0, ideal=not sensors))
    return record_outputs(record, res, loop_sensors=loop_sensors)


def record_outputs(record: CalibrationRecord, res: Any, *, loop_sensors: bool = False
                   ) -> dict[str, np.ndarray]:
    """The model outputs of a record from a finished run of its setup.

    Parameters
    ----------
    record : CalibrationRecord
        The experiment (its sample times and output channels).
    res : hydroqft.sim.result.SimulationResult
        The run of :func:`record_setup` (ideal sensors, or the rig's in the loop of a
        closed-loop record with ``loop_sensors``).
    loop_sensors : bool, optional
        As :func:`simulate_record`: the true channels of a closed-loop run with the
        sensors in the loop, else the (ideal) measured ones.

    Returns
    -------
    dict of str to ndarray
        One array per output channel of the record, at its sample times (SI).
    """
    if loop_sensors and record.closes_loop:
        return {c: np.interp(record.t, res.t, res[_TRUE[c]]) for c in record.outputs}
    return {c: np.interp(record.t, res.t, res[CHANNELS[c][1]]) for c in record.outputs}


def simulate_record_many(record: CalibrationRecord, rigs: Sequence[ActuatorParameters], *,
                         substeps: int, loop_sensors: bool = False, threads: int = 1
                         ) -> list[dict[str, np.ndarray] | HydroqftError]:
    """:func:`simulate_record` of one record at many parameter sets, in one batched call
    of the compiled rig (:func:`hydroqft.sim.batch.simulate_batch`; bit-identical to
    one :func:`simulate_record` per set).

    The runs share one setup but for the parameters (controllers, filters, input profile
    and sensor noise are prepared once), so the kernel takes them in one call.

    Parameters
    ----------
    record : CalibrationRecord
        The experiment.
    rigs : sequence of ActuatorParameters
        The parameter sets (before the record's own facts).
    substeps : int
        Fixed RK4 steps per sample.
    loop_sensors : bool, optional
        As :func:`simulate_record`.
    threads : int, optional
        Threads of the compiled kernel (1 off the main thread).

    Returns
    -------
    list
        Per set, the outputs (one array per output channel) or the error the run raised
        (a diverged run, a parameter set the rig refuses).
    """
    from hydroqft.sim.batch import simulate_batch

    sensors = loop_sensors and record.closes_loop
    template = record_setup(record, rigs[0], substeps=substeps, seed=0, ideal=not sensors)
    out: list[Any] = [None] * len(rigs)
    setups, where = [], []
    for k, rig in enumerate(rigs):
        try:
            p = record_params(record, rig)
            setups.append(replace(template, params=p if sensors else ideal_sensors(p)))
            where.append(k)
        except HydroqftError as exc:
            out[k] = exc
    for k, res in zip(where, simulate_batch(setups, threads=threads), strict=True):
        if isinstance(res, HydroqftError):
            out[k] = res
        elif isinstance(res, Exception):
            raise res
        else:
            out[k] = record_outputs(record, res, loop_sensors=loop_sensors)
    return out


def converged_substeps(record: CalibrationRecord, params: ActuatorParameters,
                       sigma: dict[str, float], *, loop_sensors: bool = False,
                       tolerance: float = SUBSTEP_TOLERANCE, cap: int = MAX_SUBSTEPS
                       ) -> tuple[int, float]:
    """The fixed RK4 step count per sample that simulates a record to a stated accuracy.

    Step doubling from the rig's automatic count (its largest over the run): the first
    n with ``max |y_n - y_2n| / sigma`` over the record's fitted channels at most
    ``tolerance`` gives the count 2n; the doubling stops at ``cap``.  In stick-slip the
    events converge irregularly and at first order only (a 0.3 V open-loop run needs
    more than 1000 steps per sample for 0.25 sigma of a 10 um encoder noise), so such a
    record can reach the cap; the difference returned says by how much.

    Parameters
    ----------
    record : CalibrationRecord
        The experiment.
    params : ActuatorParameters
        The rig at the start values.
    sigma : dict of str to float, SI unit of each channel
        Noise scale per fitted channel (:func:`noise_scale`).
    loop_sensors : bool, optional
        As :func:`simulate_record`.
    tolerance : float, optional, -
        Accepted step-doubling difference in units of sigma.
    cap : int, optional
        Largest step count tried; at most :data:`MAX_STEPS_PER_RUN` over the record's
        samples.

    Returns
    -------
    tuple
        ``(2n, error)``: the step count and the step-doubling difference of its last
        halving in units of sigma (above ``tolerance`` only when ``cap`` was reached).
    """
    from hydroqft.sim.closed_loop import simulate

    cap = max(2, min(cap, int(MAX_STEPS_PER_RUN // max(record.t.size, 1))))
    auto = simulate(record_setup(record, params, ideal=True))
    n = max(2, min(int(math.ceil(float(np.max(auto["substeps"])))), cap // 2))
    y_n = simulate_record(record, params, substeps=n, loop_sensors=loop_sensors)
    while True:
        y_2n = simulate_record(record, params, substeps=2 * n, loop_sensors=loop_sensors)
        err = _sigmas_apart(record, y_n, y_2n, sigma)
        if err <= tolerance or 4 * n > cap:
            return 2 * n, err
        n, y_n = 2 * n, y_2n


def _sigmas_apart(record: CalibrationRecord, a: dict[str, np.ndarray],
                  b: dict[str, np.ndarray], sigma: dict[str, float]) -> float:
    """Largest difference of two simulations over the record's fitted channels, in
    units of each channel's noise scale."""
    return max(float(np.max(np.abs(b[c] - a[c]))) / sigma[c] for c in record.outputs)


def substeps_at(record: CalibrationRecord, params: ActuatorParameters, substeps: int,
                sigma: dict[str, float], *, loop_sensors: bool = False
                ) -> tuple[int, float] | None:
    """A step count chosen elsewhere (at the start values), checked at ``params``.

    Its accuracy there is the step-doubling difference between half the count and the
    count, in units of sigma, as :func:`converged_substeps` states it; within
    :data:`SUBSTEP_TOLERANCE` the count stands (None), else :func:`converged_substeps` at
    ``params`` gives the count (never fewer than ``substeps``) and its difference.

    Parameters
    ----------
    record : CalibrationRecord
        The experiment.
    params : ActuatorParameters
        The rig where the count is checked.
    substeps : int
        The count (>= 2).
    sigma : dict of str to float, SI unit of each channel
        Noise scale per fitted channel.
    loop_sensors : bool, optional
        As :func:`simulate_record`.

    Returns
    -------
    tuple or None
        ``(count, difference)`` when the count must rise, else None.
    """
    half = simulate_record(record, params, substeps=max(1, substeps // 2),
                           loop_sensors=loop_sensors)
    full = simulate_record(record, params, substeps=substeps, loop_sensors=loop_sensors)
    if _sigmas_apart(record, half, full, sigma) <= SUBSTEP_TOLERANCE:
        return None
    n, err = converged_substeps(record, params, sigma, loop_sensors=loop_sensors)
    return (n, err) if n > substeps else None


def noise_scale(record: CalibrationRecord, channel: str, params: ActuatorParameters) -> float:
    """Noise level sigma of one channel of a record, in the channel's SI unit.

    Where the rig states the channel's sensor noise (``sigma_x``, ``sigma_f``,
    ``sigma_p`` > 0): ``sqrt(sigma^2 + lsb^2 / 12)``, the stated noise with the sensor's
    quantization.  Else from the data: the robust MAD of second differences, floored by
    lsb/sqrt(12) and 1e-4 of the channel's spread (in a stick-slip record the signal's
    own jerks fill the second differences: at 0.5 V open loop the MAD read 0.35 MPa for
    a 20 kPa pressure noise, so state the sensors' noise in the rig file).

    Parameters
    ----------
    record : CalibrationRecord
        The log.
    channel : str
        One of its output channels.
    params : ActuatorParameters
        The rig (sensor resolutions).

    Returns
    -------
    float, SI unit of the channel
    """
    y = record.signals[channel]
    params = record_params(record, params)
    d2 = np.diff(y, 2)
    mad = 1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / math.sqrt(6.0)
    p_lsb = params.pressure_range / 2 ** params.pressure_bits if params.pressure_bits else 0.0
    lsb = {"x": params.encoder_resolution,
           "f": params.force_range / 2 ** params.force_bits if params.force_bits else 0.0,
           "p_i": p_lsb, "p_o": p_lsb}.get(channel, 0.0)
    spec = {"x": params.position_noise, "f": params.force_noise, "p_i": params.pressure_noise,
            "p_o": params.pressure_noise}.get(channel, 0.0)
    if spec > 0.0:
        # the sensor's stated noise and quantization: what the data alone cannot give
        # where the signal's own curvature fills every sample (stick-slip)
        return math.sqrt(spec**2 + lsb**2 / 12.0)
    floor = 1e-4 * max(float(np.std(y)), 1e-300)
    return max(mad, lsb / math.sqrt(12.0), floor)


def settling_time(record: CalibrationRecord, params: ActuatorParameters) -> float:
    """The model's settling time of a record's experiment.

    Parameters
    ----------
    record : CalibrationRecord
        The log.
    params : ActuatorParameters
        The rig (run with ideal sensors).

    Returns
    -------
    float, s
        The step's settling time (inf: it does not settle); four valve time constants
        for an open-loop record and for one replaying its logged input (``drive``).
    """
    if not record.closes_loop:
        return 4.0 * record_params(record, params).valve_time_constant
    from hydroqft.sim.closed_loop import simulate
    from hydroqft.sim.metrics import step_metrics

    res = simulate(record_setup(record, params, ideal=True,
                                duration=max(2.0 * record.duration, 4.0)))
    chan = "f_meas" if record.experiment == "force_step" else "x_meas"
    st = step_metrics(res.t, res[chan], float(record.set_point))["settling_time"]
    return float(st) if math.isfinite(st) else math.inf


def virtual_log(truth: ActuatorParameters, name: str, experiment: str, duration: float,
                channels: list[str], *, seed: int = 0, volts: Any = None,
                substeps: int | None = None, **kw: Any) -> CalibrationRecord:
    """A log recorded on the virtual rig: the experiment run on ``truth`` with its sensors
    (noise, quantization), sampled at its ``f_samp`` (the logs of the benchmarks and
    tests, made with values the calibration does not know).

    Parameters
    ----------
    truth : ActuatorParameters
        The rig that records.
    name, experiment : str
        The record's name and kind (``force_step``, ``position_step``, ``open_loop``).
    duration : float, s
        Length of the record.
    channels : list of str
        Logged channels (``"f"``, ``"x"``, ...).
    seed : int
        Seed of the sensor noise.
    volts : callable, optional
        ``u(t)`` (V) of an open-loop record.
    substeps : int, optional
        Fixed RK4 steps per sample (default the rig's automatic count).
    **kw
        The record's header facts (``set_point``, ``controller``, ``contact``, ...); with
        ``drive = "logged_u"`` the loop still runs on the rig, and the record replays the
        logged ``u`` (put ``"u"`` in ``channels``).

    Returns
    -------
    CalibrationRecord
    """
    from hydroqft.sim.closed_loop import simulate

    fs = float(truth.sample_rate)
    t = np.arange(int(round(duration * fs)) + 1) / fs
    sig = {}
    if experiment == "open_loop":
        if volts is None:
            raise HydroqftError(f"virtual_log {name!r}: an open-loop record needs volts(t)")
        sig["u"] = volts(t)
    stub = CalibrationRecord(name, experiment, t, {**sig, **{c: 0 * t for c in channels}},
                             **{**kw, "drive": "controller"})      # the rig runs its loop
    res = simulate(record_setup(stub, truth, seed=seed, substeps=substeps))
    for c in channels:
        sig[c] = np.interp(t, res.t, res[CHANNELS[c][1]])
    return CalibrationRecord(name, experiment, t, sig, **kw)
