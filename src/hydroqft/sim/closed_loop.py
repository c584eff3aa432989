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

from ..errors import ScenarioError
from ..lti import TransferFunction, tustin
from ..params.actuator import ActuatorParameters
from ..plant import layout as L
from . import loop
from .integrators import ACCURACY_LIMIT
from .profiles import Profile, Segment, schedule_arrays
from .result import SimulationResult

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
    """

    threshold: float = 50.0
    hysteresis: float = 20.0
    min_dwell: float = 0.0
    bumpless: bool = False


@dataclass(frozen=True)
class Controllers:
    """Continuous controllers and prefilters of the position and force loops."""

    position: TransferFunction | None = None
    position_prefilter: TransferFunction | None = None
    force: TransferFunction | None = None
    force_prefilter: TransferFunction | None = None


@dataclass(frozen=True)
class RigSetup:
    """Everything that defines one run of the virtual rig."""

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
        if not self.params.x_min < self.initial_position < self.params.x_max:
            raise ScenarioError(f"initial position {self.initial_position} m is outside the "
                                f"stroke [{self.params.x_min}, {self.params.x_max}] m")

    @property
    def period(self) -> float:
        return 1.0 / self.params.sampling_rate

    @property
    def n_samples(self) -> int:
        return int(round(self.duration * self.params.sampling_rate)) + 1


@dataclass(frozen=True, eq=False)
class PreparedRun:
    """Flat arrays the compiled kernel (and the scipy reference) read."""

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
        s = self.setup
        sw = s.switching
        return (self.control_mode, self.u_open, self.seg_t, self.seg_x, self.seg_f, self.cb,
                self.ca, self.cn, float(sw.threshold), float(sw.hysteresis),
                float(sw.min_dwell), bool(sw.bumpless), float(s.params.u_max), self.sensor,
                self.noise)


def initial_state(setup: RigSetup) -> np.ndarray:
    """Initial state: at rest at ``initial_position``; rod-side pressure at the mean of
    supply and return, blind side from the static force balance with gravity, contact
    and external force (unless ``initial_pressures`` is given)."""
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
    d = tustin(tf, fs)
    n = len(d.a) - 1
    if n > MAX_FILTER_ORDER:
        raise ScenarioError(f"{name} has order {n}; at most {MAX_FILTER_ORDER} is supported")
    b[: n + 1] = d.b
    a[: n + 1] = d.a
    return b, a, n


def prepare(setup: RigSetup) -> PreparedRun:
    """Discretize controllers, pack parameters and tables, draw seeded noise."""
    pr = setup.params
    fs = pr.sampling_rate
    contact = _CONTACT[setup.contact_model]
    p = L.pack_parameters(pr, valve_order=setup.valve_order, contact=contact,
                          supply=_SUPPLY[setup.supply], friction=setup.friction)
    n_sub = setup.substeps or 0
    sup = setup.supply_profile or Profile.constant(pr.supply_pressure)
    ext = setup.external_force or Profile.constant(0.0)
    n = setup.n_samples
    u_open = np.zeros(n)
    if setup.voltage is not None:
        u_open = setup.voltage(np.arange(n) * setup.period)
    seg_t, seg_x, seg_f = schedule_arrays(setup.schedule)
    c = setup.controllers
    slots = [(c.position, "position controller"), (c.force, "force controller"),
             (c.position_prefilter, "position prefilter"), (c.force_prefilter, "force prefilter")]
    cb = np.zeros((4, MAX_FILTER_ORDER + 1))
    ca = np.zeros((4, MAX_FILTER_ORDER + 1))
    cn = np.zeros(4, dtype=np.int64)
    for i, (tf, name) in enumerate(slots):
        cb[i], ca[i], cn[i] = _filter_slot(tf, fs, name)
    sensor = np.zeros(loop.N_SENSOR)
    sensor[loop.S_ENC] = pr.encoder_resolution
    sensor[loop.S_FLSB] = pr.force_range / 2 ** pr.force_bits if pr.force_bits > 0 else 0.0
    sensor[loop.S_FHALF] = pr.force_range / 2
    sensor[loop.S_PLSB] = pr.pressure_range / 2 ** pr.pressure_bits if pr.pressure_bits > 0 \
        else 0.0
    sensor[loop.S_PRANGE] = pr.pressure_range
    rng = np.random.default_rng(setup.seed)
    noise = rng.standard_normal((n, 5)) * np.array(
        [pr.position_noise, pr.force_noise, pr.pressure_noise, pr.pressure_noise,
         pr.pressure_noise])
    return PreparedRun(setup, initial_state(setup), p, sup.times, sup.values, ext.times,
                       ext.values, int(n_sub), _CONTROL[setup.control], u_open, seg_t, seg_x,
                       seg_f, cb, ca, cn, sensor, noise)


def simulate(setup: RigSetup) -> SimulationResult:
    """Run the sampled-data closed loop on the compiled kernel."""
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
