"""Scenario files: the thesis's experiments as editable TOML.

A scenario describes one experiment: the control mode and controllers, the
set-point schedule, the model options, parameter overrides, and optionally
several *runs* that vary something (stiffness, set-point, supply pressure),
drawn together as in the thesis's figures.  Example::

    name = "fig4.20"
    title = "Step responses with different environmental stiffnesses"
    figure = "4.20"
    duration = "5 s"
    control = "force"
    controller = "force-nonlinear"          # a pair of hydroqft.controllers.PAIRS ...

    [controllers]                           # ... or each by library name
    force = "G_4.54"
    force_prefilter = "F_4.55"

    [model]
    valve_order = 1            # 1: (2.11), 3: (2.9)
    contact = "lumped"         # none | lumped | full
    supply = "constant"        # constant | profile | pump
    friction = true

    [parameters]               # overrides of the default rig, units allowed
    x_star = "0 m"

    [[schedule]]
    start = "0 s"
    force = "1000 N"

    [[runs]]
    label = "k_e = 35 kN/m"
    parameters = { k_e = "35 kN/m" }

Profiles (``supply_profile``, ``external_force``, ``voltage``) are tables with
``kind = "constant" | "steps" | "table" | "sine" | "square" | "prbs" | "chirp"``.

The file is validated by :data:`SCENARIO` (the config schema of
:mod:`hydroqft.schema`): unknown keys are refused with the nearest valid name,
booleans must be ``true``/``false``, whole numbers TOML integers, quantities a
number in SI or a string with a unit; each error is one line naming the file and
the key path (``docs/configuration.md``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any, get_args

from hydroqft.budget import limit
from hydroqft.controllers import library
from hydroqft.controllers.file import ControllerSet, read_controllers
from hydroqft.errors import HydroqftError, ScenarioError
from hydroqft.params.actuator import PARAMETERS, ActuatorParameters
from hydroqft.schema import (
    Bool,
    Choice,
    Custom,
    Either,
    Field,
    Float,
    Int,
    ListOf,
    Quantity,
    Schema,
    Str,
    Table,
    Tagged,
    Tuple,
    Where,
    read_toml,
)
from hydroqft.sim.closed_loop import Controllers, ControlMode, RigSetup, SwitchingConfig
from hydroqft.sim.profiles import Profile, Segment


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario: common setup plus labelled runs.

    Attributes
    ----------
    envelope : bool
        Draw and check the (4.22) tracking bounds Tu/Tl scaled to the step.
    voltages : tuple of float
        Fig. 2.4-style characterization: one open-loop run per voltage.
    overrides : tuple of str
        When loaded onto a user's rig (``base``): one line per rig parameter that the
        scenario's own values replace (``"k_e: scenario table6.1 35 kN/m overrides rig
        1000 kN/m"``), for stderr and the report.
    controllers_source : str
        The controllers file the runs use ("" for library controllers).
    """

    name: str
    title: str
    figure: str
    description: str
    runs: tuple[tuple[str, RigSetup], ...]
    envelope: bool = False
    voltages: tuple[float, ...] = ()
    source: str = ""
    overrides: tuple[str, ...] = ()
    controllers_source: str = ""


def builtin_dir() -> Path:
    """Folder of the built-in scenario files.

    Returns
    -------
    pathlib.Path
        The package's ``sim/data/scenarios`` folder.
    """
    return Path(str(resources.files("hydroqft.sim").joinpath("data/scenarios")))


def builtin_names() -> list[str]:
    """Names of the built-in scenarios, sorted the way the thesis numbers its figures.

    Returns
    -------
    list of str
        File stems (``fig5.10``, ``table6.1``...), figures first, tables last.
    """
    def key(name: str) -> tuple:
        parts = []
        for chunk in name.replace("fig", "").replace("table", "9").replace("-", ".").split("."):
            parts.append(int(chunk) if chunk.isdigit() else 0)
        return tuple(parts)

    return sorted((p.stem for p in builtin_dir().glob("*.toml")), key=key)


def load_scenario(name_or_path: str | Path, *, overrides: dict[str, Any] | None = None,
                  base: ActuatorParameters | None = None,
                  controllers: ControllerSet | str | Path | None = None) -> Scenario:
    """Load a built-in scenario by name or a scenario file by path.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A built-in name (``"fig4.20"``) or the path of a ``.toml`` scenario file.
    overrides : dict, optional
        Symbol -> value (units allowed), applied on top of the file's own parameters
        to every run.
    base : ActuatorParameters, optional
        Replaces the default rig; the scenario's own parameter values that change it
        are listed in :attr:`Scenario.overrides`.
    controllers : ControllerSet, str or path-like, optional
        A controllers file (or its contents) that replaces the scenario's controllers;
        a file that states another rate than a run's ``f_samp`` is refused.

    Returns
    -------
    Scenario
        The validated scenario.

    Raises
    ------
    ScenarioError
        Unknown name, unreadable or malformed file, unknown key or bad value (one line
        naming the file and the key path).
    """
    path = Path(name_or_path)
    if not path.suffix == ".toml" or not path.exists():
        candidate = builtin_dir() / f"{name_or_path}.toml"
        if candidate.exists():
            path = candidate
        elif path.suffix == ".toml":
            raise ScenarioError(f"scenario file not found: {path}")
        else:
            known = ", ".join(builtin_names())
            raise ScenarioError(f"unknown scenario '{name_or_path}'; built-in: {known} "
                                "(or give a path to a .toml file)")
    doc = read_toml(path, what="scenario file", error=ScenarioError)
    values = SCENARIO.read(doc, Where(path.name, error=ScenarioError))
    try:
        return _build(values, str(path), overrides or {}, base, controllers)
    except HydroqftError as exc:
        raise type(exc)(f"{path.name}: {exc}") from None


# ------------------------------------------------------------------------ the schema
def _library_tf(value: Any, where: Where) -> Any:
    try:
        return library.get(value)
    except HydroqftError as exc:
        raise where.fail(str(exc)) from None


_CONTROLLER = Custom(_library_tf, "a controller name of hydroqft.controllers.library "
                     "(e.g. 'G_4.54')", accepts=lambda v: isinstance(v, str))


def _profile_type(unit: str) -> Either:
    """A profile in ``unit``: a constant quantity or a ``kind = ...`` table."""
    q = Quantity(unit)
    t = Quantity("s")
    return Either(q, Tagged("kind", {
        "constant": Schema({"value": Field(q, required=True, doc="the constant value")}),
        "steps": Schema({
            "initial": Field(q, required=True, doc="value before the first step"),
            "steps": Field(ListOf(Tuple(t, q, names=("time", "value"))), default=[],
                           doc="[time, value] pairs"),
        }),
        "table": Schema({
            "times": Field(ListOf(t), required=True, doc="breakpoint times"),
            "values": Field(ListOf(q), required=True, doc="values at the times (linear "
                            "interpolation)"),
        }),
        "sine": Schema({
            "offset": Field(q, default=0.0, doc="mean value"),
            "amplitude": Field(q, required=True, doc="amplitude"),
            "frequency": Field(Quantity("Hz"), required=True, doc="frequency, Hz"),
            "start": Field(t, default=0.0, doc="start time"),
        }),
        "square": Schema({
            "low": Field(q, required=True, doc="low level"),
            "high": Field(q, required=True, doc="high level"),
            "period": Field(t, required=True, doc="period"),
            "start_high": Field(Bool(), default=True, doc="start at the high level"),
        }),
        "prbs": Schema({
            "low": Field(q, required=True, doc="low level"),
            "high": Field(q, required=True, doc="high level"),
            "bit_time": Field(t, required=True, doc="length of one bit"),
            "order": Field(Int(), default=0, doc="shift-register length, 2-20 (0: the "
                           "least covering the run)"),
            "seed": Field(Int(), default=1, doc="initial register state"),
        }),
        "chirp": Schema({
            "offset": Field(q, default=0.0, doc="mean value"),
            "amplitude": Field(q, required=True, doc="amplitude"),
            "f0": Field(Quantity("Hz"), required=True, doc="start frequency"),
            "f1": Field(Quantity("Hz"), required=True, doc="end frequency"),
            "logarithmic": Field(Bool(), default=True, doc="exponential sweep (else "
                                 "linear)"),
        }),
    }, default="table"))


#: profiles a scenario or a run may give, with the SI unit of their values
_PROFILES = {"supply_profile": "Pa", "external_force": "N", "voltage": "V"}

_SCHEDULE = ListOf(Table(Schema({
    "start": Field(Quantity("s"), default=0.0, doc="start time of the step"),
    "position": Field(Quantity("m"), doc="position set-point"),
    "force": Field(Quantity("N"), doc="force set-point"),
})))

_SWITCHING = Table(Schema({
    "threshold": Field(Quantity("N"), doc="f_sw: switch to force control at this force"),
    "hysteresis": Field(Quantity("N"), doc="back to position control below f_sw - this"),
    "min_dwell": Field(Quantity("s", 0.0, limit("min_dwell").high),
                       doc="minimum time in force mode"),
    "bumpless": Field(Bool(), doc="hold the last output at a switch (false: reset)"),
    "confirm": Field(Int(1, 1000), doc="samples at or above f_sw before the switch to "
                     "force control (1: the first)"),
}))

#: scenario key -> RigSetup field of the [model] table
_MODEL_FIELDS = {"valve_order": "valve_order", "contact": "contact_model", "supply": "supply",
                 "friction": "friction", "accuracy": "accuracy", "substeps": "substeps"}
_MODEL = Table(Schema({
    "valve_order": Field(Choice((1, 3)), doc="1: first-order valve (2.11), 3: (2.9)"),
    "contact": Field(Choice(("none", "lumped", "full")), doc="contact model"),
    "supply": Field(Choice(("constant", "profile", "pump")), doc="supply model"),
    "friction": Field(Bool(), doc="Tustin friction on or off"),
    "accuracy": Field(Float(0.0, 2.0, low_open=True), doc="omega*h of the integrator"),
    "substeps": Field(Int(1), doc="integrator substeps per controller period"),
}))

_RUN_FIELDS: dict[str, Field] = {
    "parameters": Field(PARAMETERS, doc="actuator parameter overrides (symbol = value)"),
    "schedule": Field(_SCHEDULE, doc="set-point steps ([[schedule]])"),
    **{key: Field(_profile_type(unit), doc=f"profile in {unit}")
       for key, unit in _PROFILES.items()},
    "initial_position": Field(Quantity("m"), doc="initial piston position"),
    "seed": Field(Int(0), doc="seed of the sensor noise"),
    "switching": Field(_SWITCHING, doc="contact-task switching (6.1)-(6.2)"),
    "model": Field(_MODEL, doc="model options"),
}

_RUN = Schema({"label": Field(Str(), doc="legend label"), **_RUN_FIELDS})

#: the schema of a scenario file (see the module docstring and docs/configuration.md)
SCENARIO = Schema({
    "name": Field(Str(nonempty=True), doc="scenario name (default: the file name)"),
    "title": Field(Str(), doc="figure title"),
    "figure": Field(Str(), doc="thesis figure number"),
    "description": Field(Str(), doc="what the experiment shows"),
    "duration": Field(Quantity("s", 0.0, limit("duration").high, low_open=True),
                      required=True,
                      doc='run length, e.g. duration = "5 s"'),
    "control": Field(Choice(get_args(ControlMode)), default="force", doc="control mode"),
    "controller": Field(Choice(tuple(library.PAIRS)), doc="a controller + prefilter pair"),
    "controllers": Field(Table(Schema({
        key: Field(_CONTROLLER, doc=f"{key.replace('_', ' ')} by library name")
        for key in ("position", "position_prefilter", "force", "force_prefilter")})),
        doc="controllers by library name"),
    "controllers_file": Field(Str(nonempty=True),
                              doc="a controllers file (JSON: qft design --out, the shaper's "
                                  "save, reproduce's qft/controllers.json), relative to the "
                                  "scenario file"),
    "voltages": Field(ListOf(Quantity("V")), default=[],
                      doc="open-loop characterization: one run per constant voltage"),
    "envelope": Field(Bool(), default=False, doc="draw and check the Tu/Tl envelope"),
    "runs": Field(ListOf(Table(_RUN)), doc="labelled runs ([[runs]])"),
    **_RUN_FIELDS,
}, exclusive=[("voltages", "runs"), ("controllers_file", "controller"),
              ("controllers_file", "controllers")])


# ----------------------------------------------------------------------- the builder
def rig_controllers(ctl: ControllerSet) -> Controllers:
    """The rig's :class:`Controllers` of a controllers file's pairs.

    Parameters
    ----------
    ctl : ControllerSet
        The controllers (continuous; the rig realizes them at its own rate).

    Returns
    -------
    Controllers
        Modes the file does not hold stay empty.
    """
    tfs: dict[str, Any] = {}
    for mode, pair in ctl.pairs.items():
        tfs[mode], tfs[f"{mode}_prefilter"] = pair.G, pair.F
    return Controllers(**tfs)


def _controllers(values: dict[str, Any], ctl: ControllerSet | None = None) -> Controllers:
    if ctl is not None:
        return rig_controllers(ctl)
    tfs: dict[str, Any] = {}
    pair = values.get("controller")
    if pair is not None:
        g, f = library.PAIRS[pair]
        kind = "position" if pair == "position" else "force"
        tfs[kind], tfs[f"{kind}_prefilter"] = library.get(g), library.get(f)
    tfs.update(values.get("controllers", {}))
    return Controllers(**tfs)


def _profile(spec: Any, duration: float) -> Profile:
    if not isinstance(spec, dict):
        return Profile.constant(spec)
    kind = spec["kind"]
    if kind == "constant":
        return Profile.constant(spec["value"])
    if kind == "steps":
        return Profile.steps(spec["initial"], [tuple(s) for s in spec["steps"]])
    if kind == "table":
        return Profile(spec["times"], spec["values"])
    if kind == "sine":
        return Profile.sine(spec["offset"], spec["amplitude"], spec["frequency"], duration,
                            start=spec["start"])
    if kind == "prbs":
        return Profile.prbs(spec["low"], spec["high"], spec["bit_time"], duration,
                            order=spec["order"], seed=spec["seed"])
    if kind == "chirp":
        return Profile.chirp(spec["offset"], spec["amplitude"], spec["f0"], spec["f1"],
                             duration, logarithmic=spec["logarithmic"])
    return Profile.square(spec["low"], spec["high"], spec["period"], duration,
                          start_high=spec["start_high"])


def _schedule(items: list[dict[str, Any]]) -> tuple[Segment, ...]:
    return tuple(Segment(item["start"], item.get("position"), item.get("force"))
                 for item in items)


def _run_options(values: dict[str, Any], duration: float, kw: dict[str, Any]) -> None:
    """Apply the keys a scenario and a run share (except parameters) to ``kw``."""
    if "schedule" in values:
        kw["schedule"] = _schedule(values["schedule"])
        late = [seg.start for seg in kw["schedule"] if not seg.start < duration]
        if late:
            raise ScenarioError(f"a [[schedule]] step starts at {late[0]:g} s, at or after "
                                f"the end of the run (duration {duration:g} s); make the "
                                "duration longer or remove the step")
    for key in _PROFILES:
        if key in values:
            kw[key] = _profile(values[key], duration)
    for key in ("initial_position", "seed"):
        if key in values:
            kw[key] = values[key]
    if "switching" in values:
        kw["switching"] = replace(kw["switching"], **values["switching"])
    kw.update({_MODEL_FIELDS[k]: v for k, v in values.get("model", {}).items()})


def _overridden(name: str, base: ActuatorParameters, params: ActuatorParameters,
                 where: str) -> list[str]:
    """One line per parameter that a scenario's values change of the user's rig."""
    from hydroqft.params.actuator import field_by_key
    from hydroqft.units import format_quantity, parse_quantity

    lines = []
    for f in dataclasses.fields(ActuatorParameters):
        old, new = getattr(base, f.name), getattr(params, f.name)
        if old == new:
            continue
        unit = f.metadata["unit"]
        shown = {"Pa": "MPa", "N/m": "kN/m", "s": "ms" if max(abs(old), abs(new)) < 1 else "s"
                 }.get(unit, unit)
        scale = parse_quantity(f"1 {shown}")
        sym = field_by_key(f.name).metadata["symbol"]
        lines.append(f"{sym}: scenario {name}{where} {format_quantity(new / scale, shown)} "
                     f"overrides rig {format_quantity(old / scale, shown)}")
    return lines


def _file_controllers(values: dict[str, Any], source: str,
                      controllers: ControllerSet | str | Path | None) -> ControllerSet | None:
    if controllers is not None:
        return controllers if isinstance(controllers, ControllerSet) \
            else read_controllers(controllers)
    if "controllers_file" not in values:
        return None
    path = Path(values["controllers_file"])
    if not path.is_absolute():
        path = Path(source).parent / path
    return read_controllers(path)


#: fewest controller periods a run lasts (a shorter one has no response to measure)
MIN_PERIODS = 10


def _check_duration(source: str, duration: float, rate: float) -> None:
    """Refuse a run of fewer than :data:`MIN_PERIODS` controller periods."""
    if duration * rate < MIN_PERIODS:
        raise ScenarioError(f"duration {duration:g} s is "
                            f"{duration * rate:.3g} controller periods at {rate:g} Hz; give "
                            f"at least {MIN_PERIODS} periods ({MIN_PERIODS / rate:g} s)")


def _build(values: dict[str, Any], source: str, overrides: dict[str, Any],
           base: ActuatorParameters | None,
           controllers: ControllerSet | str | Path | None = None) -> Scenario:
    name = values.get("name", Path(source).stem)
    duration = values["duration"]
    params = (base or ActuatorParameters.default()).with_overrides(**values.get("parameters",
                                                                                 {}))
    _check_duration(source, duration, params.sample_rate)
    voltages = tuple(values["voltages"])
    ctl = _file_controllers(values, source, controllers)
    common: dict[str, Any] = {"duration": duration, "control": values["control"],
                              "controllers": _controllers(values, ctl), "schedule": (),
                              "switching": SwitchingConfig()}
    _run_options(values, duration, common)
    run_specs: list[dict[str, Any]] = values.get("runs") or [{}]
    if voltages:
        run_specs = [{"label": f"u = {v:g} V", "voltage": v} for v in voltages]
        common["control"] = "open_loop"
    runs = []
    replaced: list[str] = []
    for spec in run_specs:
        kw = dict(common)
        run_params = params.with_overrides(**spec.get("parameters", {}))
        label = spec.get("label", name if len(run_specs) == 1 else f"run {len(runs) + 1}")
        if any(label == other for other, _ in runs):
            raise ScenarioError(f"two runs are labelled {label!r}; give each [[runs]] entry "
                                "its own label (metrics and files are keyed by it)")
        if base is not None:
            where = f" (run '{label}')" if "parameters" in spec else ""
            replaced += [ln for ln in _overridden(name, base, run_params, where)
                         if ln not in replaced]
        run_params = run_params.with_overrides(**overrides)
        if ctl is not None:
            ctl.check_rate(run_params.sample_rate, f"run '{label}'")
        _run_options(spec, duration, kw)
        for mode in (m for m in ("position", "force") if ctl is not None
                     and kw["control"] in (m, "contact")):
            ctl.pair(mode)      # a file without the mode the run needs: one line naming it
        runs.append((label, RigSetup(params=run_params, name=f"{name}:{label}", **kw)))
    return Scenario(name=name, title=values.get("title", name),
                    figure=values.get("figure", ""), description=values.get("description", ""),
                    runs=tuple(runs), envelope=values["envelope"], voltages=voltages,
                    source=source, overrides=tuple(replaced),
                    controllers_source=ctl.source if ctl is not None else "")
