"""One entry point for a run of the virtual rig: :func:`simulate`.

The model (what to integrate: :mod:`hydroqft.plant`), the integrator (how to
step: :mod:`hydroqft.sim.integrators`) and the controller/sampler (when to act:
:mod:`hydroqft.sim.loop`) are separate; :class:`RigSetup` describes one run and
:func:`prepare` turns it into the flat arrays the compiled kernel reads.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from hydroqft.errors import HydroqftError, ScenarioError
from hydroqft.lti import TransferFunction, implementation
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.plant import layout as L
from hydroqft.sim import loop
from hydroqft.sim.cost import MAX_RECORD_BYTES, MAX_RK4_STEPS, RunCost, check_budget, estimate_cost
from hydroqft.sim.integrators import ACCURACY_LIMIT
from hydroqft.sim.profiles import Profile, Segment, schedule_arrays
from hydroqft.sim.result import SimulationResult

ControlMode = Literal["open_loop", "position", "force", "contact"]
_CONTROL = {"open_loop": loop.OPEN_LOOP, "position": loop.POSITION, "force": loop.FORCE,
            "contact": loop.CONTACT}
_CONTACT = {"none": L.CONTACT_NONE, "lumped": L.CONTACT_LUMPED, "full": L.CONTACT_FULL}
_SUPPLY = {"constant": L.SUPPLY_CONSTANT, "profile": L.SUPPLY_PROFILE, "pump": L.SUPPLY_PUMP}
MAX_FILTER_ORDER = 8


@dataclass(frozen=True)
class SwitchingConfig:
    """Contact-task switching (6.1)-(6.2).

    Attributes
    ----------
    threshold : float, N
        f_sw: switch to force control when the measured force reaches it.
    hysteresis : float, N
        Return to position control only below f_sw - hysteresis.
    min_dwell : float, s
        Minimum time in force mode before switching back.
    bumpless : bool
        Controller state at a switch: False resets the incoming controller
        (the thesis's plain switch), True sets it to hold the last output.
    confirm : int
        Contact confirmation: the switch to force control needs the measured force at
        least ``threshold`` and, on the ``confirm - 1`` samples before, at least the
        release level ``threshold - hysteresis`` (default 1: the first sample at the
        threshold, the thesis's switch). More lets an impact's force spike, with the
        sensor and environment mass bouncing apart after it, pass in position control
        (:mod:`hydroqft.contact.confirmation`).
    """

    threshold: float = 50.0
    hysteresis: float = 20.0
    min_dwell: float = 0.0
    bumpless: bool = False
    confirm: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.confirm, bool) or not isinstance(self.confirm, int | np.integer) \
                or not 1 <= self.confirm <= 1000:
            raise ScenarioError(f"switching confirm = {self.confirm!r}: give a whole number "
                                "of samples from 1 (switch at the first sample at the "
                                "threshold) to 1000")


@dataclass(frozen=True)
class Controllers:
    """Continuous controllers and prefilters of the position and force loops.

    Each is discretized by Tustin at the rig's sampling rate when the run is
    prepared (:func:`prepare`); ``None`` means absent (an absent prefilter is 1).

    Parameters
    ----------
    position : TransferFunction, optional, V/m
        Position controller G_p (error in m to valve input in V).
    position_prefilter : TransferFunction, optional, -
        Position prefilter F_p (m/m).
    force : TransferFunction, optional, V/N
        Force controller G_f (error in N to valve input in V).
    force_prefilter : TransferFunction, optional, -
        Force prefilter F_f (N/N).
    """

    position: TransferFunction | None = None
    position_prefilter: TransferFunction | None = None
    force: TransferFunction | None = None
    force_prefilter: TransferFunction | None = None


@dataclass(frozen=True)
class RigSetup:
    """Everything that defines one run of the virtual rig.

    Parameters
    ----------
    params : ActuatorParameters
        Physical parameters, SI; the sampling rate ``f_samp`` sets the
        controller period.
    duration : float, s
        Length of the run (``> 0``).
    control : {"open_loop", "position", "force", "contact"}, optional
        Control mode (default ``"force"``); ``"contact"`` is the switching
        controller (6.1)-(6.2).
    schedule : tuple of Segment, optional
        Set-point schedule (positions in m, forces in N); required except in
        open loop.
    voltage : Profile, optional, V
        Valve input over time, required in open loop.
    controllers : Controllers, optional
        Controllers and prefilters the control mode needs.
    switching : SwitchingConfig, optional
        Switching thresholds of the contact mode.
    valve_order : {1, 3}, optional
        First-order (2.11, default) or third-order (2.9) servovalve.
    contact_model : {"none", "lumped", "full"}, optional
        No environment, the lumped spring-damper of Ch. 4 (default), or the
        Volpe-Khosla sensor + environment mass (2.2)-(2.3).
    supply : {"constant", "profile", "pump"}, optional
        Supply pressure model (default constant p_s).
    supply_profile : Profile, optional, Pa
        Supply pressure over time, required with ``supply="profile"``.
    external_force : Profile, optional, N
        External force on the piston over time (positive against extension).
    friction : bool, optional
        Whether the Tustin dry friction acts (default True).
    initial_position : float, optional, m
        Piston position at t = 0, strictly between the end stops (default 0).
    initial_pressures : tuple of float, optional, Pa
        (p_i, p_o) at t = 0; by default from the static force balance
        (:func:`initial_state`).
    seed : int, optional
        Seed of the sensor noise (default 0): same seed, same run.
    substeps : int, optional
        Fixed number of RK4 steps per sample (``>= 1``); by default chosen per
        sample from the fastest local modes.
    accuracy : float, optional, -
        Target omega*h of the automatic step choice, in (0, 2]
        (default :data:`hydroqft.sim.integrators.ACCURACY_LIMIT`).
    name : str, optional
        Label of the run in results and messages.

    Raises
    ------
    hydroqft.errors.ScenarioError
        An unknown mode or model name, a missing controller, schedule or
        profile, or a value out of range; the message names the field.
    """

    params: ActuatorParameters
    duration: float
    control: ControlMode = "force"
    schedule: tuple[Segment, ...] = ()
    voltage: Profile | None = None
    controllers: Controllers = field(default_factory=Controllers)
    switching: SwitchingConfig = field(default_factory=SwitchingConfig)
    valve_order: int = 1
    contact_model: Literal["none", "lumped", "full"] = "lumped"
    supply: Literal["constant", "profile", "pump"] = "constant"
    supply_profile: Profile | None = None
    external_force: Profile | None = None
    friction: bool = True
    initial_position: float = 0.0
    initial_pressures: tuple[float, float] | None = None
    seed: int = 0
    substeps: int | None = None
    accuracy: float = ACCURACY_LIMIT
    name: str = "run"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ScenarioError(f"duration = {self.duration} s must be a positive number")
        if self.control not in _CONTROL:
            raise ScenarioError(f"unknown control mode '{self.control}'; use one of "
                                f"{', '.join(_CONTROL)}")
        if self.contact_model not in _CONTACT:
            raise ScenarioError(f"unknown contact model '{self.contact_model}'; use one of "
                                f"{', '.join(_CONTACT)}")
        if self.supply not in _SUPPLY:
            raise ScenarioError(f"unknown supply model '{self.supply}'; use one of "
                                f"{', '.join(_SUPPLY)}")
        if self.valve_order not in (1, 3):
            raise ScenarioError(f"valve_order = {self.valve_order}: use 1 (2.11) or 3 (2.9)")
        if self.supply == "profile" and self.supply_profile is None:
            raise ScenarioError("supply = 'profile' needs a supply pressure profile")
        if self.control == "open_loop" and self.voltage is None:
            raise ScenarioError("open-loop control needs a voltage profile")
        if self.control in ("position", "contact") and self.controllers.position is None:
            raise ScenarioError(f"{self.control} control needs a position controller")
        if self.control in ("force", "contact") and self.controllers.force is None:
            raise ScenarioError(f"{self.control} control needs a force controller")
        if self.control != "open_loop" and not self.schedule:
            raise ScenarioError(f"{self.control} control needs a set-point schedule")
        if self.substeps is not None and self.substeps < 1:
            raise ScenarioError(f"substeps = {self.substeps} must be >= 1")
        if not 0 < self.accuracy <= 2.0:
            raise ScenarioError(f"accuracy = {self.accuracy} (omega*h) must be in (0, 2]")
        for seg in self.schedule:
            if seg.position is not None and not self.params.x_min <= seg.position \
                    <= self.params.x_max:
                raise ScenarioError(f"position set-point {seg.position:g} m at t = "
                                    f"{seg.start:g} s is outside the stroke "
                                    f"[{self.params.x_min}, {self.params.x_max}] m")
        if not self.params.x_min < self.initial_position < self.params.x_max:
            raise ScenarioError(f"initial position {self.initial_position} m is outside the "
                                f"stroke [{self.params.x_min}, {self.params.x_max}] m")

    @property
    def period(self) -> float:
        """Controller sampling period 1/f_samp, s."""
        return 1.0 / self.params.sample_rate

    @property
    def n_samples(self) -> int:
        """Number of samples of the run, t = 0 and t = duration included."""
        return int(round(self.duration * self.params.sample_rate)) + 1


@dataclass(frozen=True, eq=False)
class PreparedRun:
    """Flat arrays the compiled kernel (and the scipy reference) read.

    Built by :func:`prepare`; the field layouts are those of
    :mod:`hydroqft.plant.layout` and :mod:`hydroqft.sim.loop`.

    Parameters
    ----------
    setup : RigSetup
        The run described.
    y0 : ndarray, shape (N_STATES,)
        Initial state, SI (:func:`initial_state`).
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).
    sup_t, sup_v : ndarray, s and Pa
        Supply-pressure table.
    ext_t, ext_v : ndarray, s and N
        External-force table.
    n_sub : int
        Fixed RK4 steps per sample; 0 for the automatic choice.
    control_mode : int
        :data:`hydroqft.sim.loop.OPEN_LOOP`, ``POSITION``, ``FORCE`` or
        ``CONTACT``.
    u_open : ndarray, V
        Open-loop valve input, one value per sample.
    seg_t, seg_x, seg_f : ndarray, s, m and N
        Set-point schedule: start times, positions and forces (NaN: none).
    cb, ca : ndarray, shape (4, MAX_FILTER_ORDER + 1)
        Tustin numerator and denominator coefficients (``a[0] = 1``) of the
        position controller, force controller, position prefilter and force
        prefilter, in that order.
    cn : ndarray of int, shape (4,)
        Orders of those four filters.
    sensor : ndarray, shape (N_SENSOR,)
        Encoder step (m), force and pressure quantization steps and ranges
        (N, Pa).
    noise : ndarray, shape (n_samples, 5)
        Seeded sensor noise already scaled: position (m), force (N), three
        pressures (Pa).
    """

    setup: RigSetup
    y0: np.ndarray
    p: np.ndarray
    sup_t: np.ndarray
    sup_v: np.ndarray
    ext_t: np.ndarray
    ext_v: np.ndarray
    n_sub: int
    control_mode: int
    u_open: np.ndarray
    seg_t: np.ndarray
    seg_x: np.ndarray
    seg_f: np.ndarray
    cb: np.ndarray
    ca: np.ndarray
    cn: np.ndarray
    sensor: np.ndarray
    noise: np.ndarray

    def control_args(self) -> tuple:
        """The controller arguments of :func:`hydroqft.sim.loop.run_loop`, in its order.

        Returns
        -------
        tuple
            ``(control_mode, u_open, seg_t, seg_x, seg_f, cb, ca, cn, f_sw (N),
            hysteresis (N), min_dwell (s), bumpless, confirm (samples), u_max (V), sensor,
            noise)``.
        """
        s = self.setup
        sw = s.switching
        return (self.control_mode, self.u_open, self.seg_t, self.seg_x, self.seg_f, self.cb,
                self.ca, self.cn, float(sw.threshold), float(sw.hysteresis),
                float(sw.min_dwell), bool(sw.bumpless), int(sw.confirm),
                float(s.params.u_max), self.sensor, self.noise)


def control_code(setup: RigSetup) -> int:
    """The kernel's code of the run's control mode.

    Parameters
    ----------
    setup : RigSetup
        The run.

    Returns
    -------
    int
        :data:`hydroqft.sim.loop.OPEN_LOOP`, ``POSITION``, ``FORCE`` or ``CONTACT``.
    """
    return _CONTROL[setup.control]


def initial_state(setup: RigSetup) -> np.ndarray:
    """Initial state of a run.

    At rest at ``initial_position``; rod-side pressure at the mean of supply and
    return, blind side from the static force balance with gravity, contact and
    external force (unless ``initial_pressures`` is given), clipped to
    [p_e, p_s].

    Parameters
    ----------
    setup : RigSetup
        The run.

    Returns
    -------
    ndarray, shape (N_STATES,)
        SI state vector (:mod:`hydroqft.plant.layout`).
    """
    pr = setup.params
    y = np.zeros(L.N_STATES)
    x0 = setup.initial_position
    y[L.X] = x0
    y[L.XE] = pr.environment_position
    y[L.PS] = pr.supply_pressure
    if setup.initial_pressures is not None:
        y[L.PI], y[L.PO] = setup.initial_pressures
    else:
        f0 = 0.0
        if setup.contact_model == "lumped" and x0 > pr.environment_position:
            f0 = pr.environment_stiffness * (x0 - pr.environment_position)
        p_s0 = (setup.supply_profile(0.0).item() if setup.supply == "profile"
                else pr.supply_pressure)
        f_ext0 = setup.external_force(0.0).item() if setup.external_force is not None else 0.0
        p_o = 0.5 * (p_s0 + pr.return_pressure)
        p_i = (p_o * pr.area_rod - pr.mass * pr.gravity + f0 + f_ext0) / pr.area_blind
        y[L.PI] = min(max(p_i, pr.return_pressure), p_s0)
        y[L.PO] = p_o
    return y


def _filter_slot(tf: TransferFunction | None, fs: float, name: str) -> tuple[np.ndarray, ...]:
    b = np.zeros(MAX_FILTER_ORDER + 1)
    a = np.zeros(MAX_FILTER_ORDER + 1)
    if tf is None:
        b[0] = a[0] = 1.0   # identity (used for an absent prefilter)
        return b, a, 0
    if not tf.is_proper:
        raise ScenarioError(f"{name} is not proper (numerator degree above denominator); "
                            "it cannot be implemented")
    try:
        d = implementation(tf, fs, what=name)
    except HydroqftError as exc:
        raise ScenarioError(str(exc)) from None
    n = len(d.a) - 1
    if n > MAX_FILTER_ORDER:
        raise ScenarioError(f"{name} has order {n}; at most {MAX_FILTER_ORDER} is supported")
    b[: n + 1] = d.b
    a[: n + 1] = d.a
    return b, a, n


def packed_parameters(setup: RigSetup) -> np.ndarray:
    """The run's parameters packed for the compiled kernel.

    Parameters
    ----------
    setup : RigSetup
        The run.

    Returns
    -------
    ndarray, shape (N_PARAMS,)
        :func:`hydroqft.plant.layout.pack_parameters` with the run's model options.
    """
    return L.pack_parameters(setup.params, valve_order=setup.valve_order,
                             contact=_CONTACT[setup.contact_model],
                             supply=_SUPPLY[setup.supply], friction=setup.friction)


def run_cost(setup: RigSetup) -> RunCost:
    """The estimated cost of a run, before it starts (:func:`hydroqft.sim.cost.estimate_cost`).

    Parameters
    ----------
    setup : RigSetup
        The run.

    Returns
    -------
    RunCost
        Samples, RK4 substeps per sample, RK4 steps and memory of the records.
    """
    return estimate_cost(initial_state(setup), packed_parameters(setup),
                         n_samples=setup.n_samples, period=setup.period,
                         accuracy=setup.accuracy, substeps=setup.substeps,
                         u_max=setup.params.u_max)


def prepare(setup: RigSetup) -> PreparedRun:
    """Discretize controllers, pack parameters and tables, draw seeded noise.

    Parameters
    ----------
    setup : RigSetup
        The run.

    Returns
    -------
    PreparedRun
        The flat arrays of the run.

    Raises
    ------
    hydroqft.errors.ScenarioError
        A controller or prefilter is improper or above order
        :data:`MAX_FILTER_ORDER`.
    """
    pr = setup.params
    fs = pr.sample_rate
    p = packed_parameters(setup)
    n_sub = setup.substeps or 0
    sup = setup.supply_profile or Profile.constant(pr.supply_pressure)
    ext = setup.external_force or Profile.constant(0.0)
    n = setup.n_samples
    u_open = np.zeros(n)
    if setup.voltage is not None:
        u_open = setup.voltage(np.arange(n) * setup.period)
    seg_t, seg_x, seg_f = schedule_arrays(setup.schedule)
    cb, ca, cn = filter_arrays(setup.controllers, fs)
    return PreparedRun(setup, initial_state(setup), p, sup.times, sup.values, ext.times,
                       ext.values, int(n_sub), _CONTROL[setup.control], u_open, seg_t, seg_x,
                       seg_f, cb, ca, cn, sensor_vector(pr), sensor_noise(setup))


def filter_arrays(controllers: Controllers, fs: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Tustin DF2T coefficients of the four filter slots, as :func:`prepare` packs them.

    Parameters
    ----------
    controllers : Controllers
        The run's controllers and prefilters.
    fs : float, Hz
        Sampling rate.

    Returns
    -------
    cb, ca : ndarray, shape (4, MAX_FILTER_ORDER + 1)
        Numerator and denominator coefficients (``a[0] = 1``) of the position
        controller, force controller, position prefilter and force prefilter.
    cn : ndarray of int, shape (4,)
        Their orders.

    Raises
    ------
    hydroqft.errors.ScenarioError
        A controller or prefilter is improper or above order :data:`MAX_FILTER_ORDER`.
    """
    c = controllers
    slots = [(c.position, "position controller"), (c.force, "force controller"),
             (c.position_prefilter, "position prefilter"), (c.force_prefilter, "force prefilter")]
    cb = np.zeros((4, MAX_FILTER_ORDER + 1))
    ca = np.zeros((4, MAX_FILTER_ORDER + 1))
    cn = np.zeros(4, dtype=np.int64)
    for i, (tf, name) in enumerate(slots):
        cb[i], ca[i], cn[i] = _filter_slot(tf, fs, name)
    return cb, ca, cn


def sensor_vector(pr: ActuatorParameters) -> np.ndarray:
    """The sensor configuration the kernel reads (:data:`hydroqft.sim.loop.N_SENSOR`).

    Parameters
    ----------
    pr : ActuatorParameters
        The rig's parameters.

    Returns
    -------
    ndarray, shape (N_SENSOR,)
        Encoder step (m), force LSB and half range (N), pressure LSB and range (Pa).
    """
    sensor = np.zeros(loop.N_SENSOR)
    sensor[loop.S_ENC] = pr.encoder_resolution
    sensor[loop.S_FLSB] = pr.force_range / 2 ** pr.force_bits if pr.force_bits > 0 else 0.0
    sensor[loop.S_FHALF] = pr.force_range / 2
    sensor[loop.S_PLSB] = pr.pressure_range / 2 ** pr.pressure_bits if pr.pressure_bits > 0 \
        else 0.0
    sensor[loop.S_PRANGE] = pr.pressure_range
    return sensor


def sensor_noise(setup: RigSetup) -> np.ndarray:
    """The run's seeded sensor noise, one row per sample.

    Parameters
    ----------
    setup : RigSetup
        The run (its ``seed``, sample count and the parameters' noise levels).

    Returns
    -------
    ndarray, shape (n_samples, 5)
        Position (m), force (N), p_i, p_o, p_s (Pa).
    """
    pr = setup.params
    rng = np.random.default_rng(setup.seed)
    return rng.standard_normal((setup.n_samples, 5)) * np.array(
        [pr.position_noise, pr.force_noise, pr.pressure_noise, pr.pressure_noise,
         pr.pressure_noise])


def simulate(setup: RigSetup, *, max_steps: float = MAX_RK4_STEPS,
             max_memory: float = MAX_RECORD_BYTES) -> SimulationResult:
    """Run the sampled-data closed loop on the compiled kernel.

    The cost is estimated first (:func:`run_cost`) and a run above the budget is
    refused before anything is allocated.

    Parameters
    ----------
    setup : RigSetup
        The run.
    max_steps : float, optional
        Budget in RK4 steps (default :data:`hydroqft.sim.cost.MAX_RK4_STEPS`).
    max_memory : float, optional, bytes
        Budget of the run's arrays (default :data:`hydroqft.sim.cost.MAX_RECORD_BYTES`).

    Returns
    -------
    SimulationResult
        Every signal at the controller rate, SI units.

    Raises
    ------
    hydroqft.errors.ScenarioError
        A controller or prefilter cannot be discretized (:func:`prepare`), or
        the integration diverged (non-finite state).
    hydroqft.sim.cost.BudgetError
        The estimated cost exceeds ``max_steps`` or ``max_memory``.

    See Also
    --------
    hydroqft.sim.reference.simulate_reference : The same loop on scipy's Radau/BDF.
    """
    check_budget(run_cost(setup), setup.name, max_steps=max_steps, max_memory=max_memory)
    run = prepare(setup)
    y = run.y0.copy()
    out = np.zeros((setup.n_samples, loop.N_OUT))
    cs, zc = loop.new_controller_state(MAX_FILTER_ORDER + 1)
    start = time.perf_counter()
    loop.run_loop(y, run.p, run.sup_t, run.sup_v, run.ext_t, run.ext_v, setup.n_samples,
                  setup.period, run.n_sub, float(setup.accuracy), *run.control_args(), cs, zc,
                  out)
    wall = time.perf_counter() - start
    if not np.all(np.isfinite(out[:, [loop.OUT_X, loop.OUT_V, loop.OUT_PI, loop.OUT_PO]])):
        raise ScenarioError(f"{setup.name}: the simulation diverged (non-finite state); "
                            "check the parameters or fix a smaller step with substeps")
    return SimulationResult.from_array(setup, out, wall_time=wall,
                                       switches=int(cs[loop.C_SWITCHES]))
