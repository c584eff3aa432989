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
    controller = "force-nonlinear"          # a pair of hydroqft.control.PAIRS ...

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
``kind = "constant" | "steps" | "table" | "sine" | "square"``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from ..control import library
from ..errors import HydroqftError, ScenarioError
from ..params.actuator import ActuatorParameters
from ..units import parse_quantity
from .closed_loop import Controllers, RigSetup, SwitchingConfig
from .profiles import Profile, Segment

_TOP_KEYS = {"name", "title", "figure", "description", "duration", "control", "controller",
             "controllers", "model", "parameters", "schedule", "runs", "supply_profile",
             "external_force", "voltage", "voltages", "switching", "initial_position", "seed",
             "envelope"}
_RUN_KEYS = {"label", "parameters", "schedule", "supply_profile", "external_force", "voltage",
             "initial_position", "seed", "switching", "model"}


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario: common setup plus labelled runs.

    Attributes
    ----------
    envelope : bool
        Draw and check the (4.22) tracking bounds Tu/Tl scaled to the step.
    voltages : tuple of float
        Fig. 2.4-style characterization: one open-loop run per voltage.
    """

    name: str
    title: str
    figure: str
    description: str
    runs: tuple[tuple[str, RigSetup], ...]
    envelope: bool = False
    voltages: tuple[float, ...] = ()
    source: str = ""


def builtin_dir() -> Path:
    """Folder of the built-in scenario files."""
    return Path(str(resources.files("hydroqft.sim").joinpath("data/scenarios")))


def builtin_names() -> list[str]:
    """Names of the built-in scenarios, sorted the way the thesis numbers its figures."""
    def key(name: str) -> tuple:
        parts = []
        for chunk in name.replace("fig", "").replace("table", "9").replace("-", ".").split("."):
            parts.append(int(chunk) if chunk.isdigit() else 0)
        return tuple(parts)

    return sorted((p.stem for p in builtin_dir().glob("*.toml")), key=key)


def load_scenario(name_or_path: str | Path, *, overrides: dict[str, Any] | None = None,
                  base: ActuatorParameters | None = None) -> Scenario:
    """Load a built-in scenario by name or a scenario file by path.

    ``overrides`` (symbol -> value, units allowed) apply on top of the file's own
    parameters, to every run; ``base`` replaces the default rig.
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
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"malformed TOML in {path}: {exc}") from None
    except OSError as exc:
        raise ScenarioError(f"cannot read {path}: {exc.strerror}") from None
    try:
        return _build(doc, str(path), overrides or {}, base)
    except HydroqftError as exc:
        raise type(exc)(f"{path.name}: {exc}") from None


# ----------------------------------------------------------------- builders
def _q(value: Any, unit: str, what: str) -> float:
    try:
        v = float(parse_quantity(value, unit))
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{what}: {exc}") from None
    if not math.isfinite(v):
        raise ScenarioError(f"{what} = {value} is not finite")
    return v


def _profile(spec: Any, unit: str, what: str, duration: float) -> Profile:
    if not isinstance(spec, dict):
        return Profile.constant(_q(spec, unit, what))
    kind = spec.get("kind", "table")
    try:
        if kind == "constant":
            return Profile.constant(_q(spec["value"], unit, what))
        if kind == "steps":
            steps = [(_q(s[0], "s", f"{what} step time"), _q(s[1], unit, f"{what} step value"))
                     for s in spec.get("steps", [])]
            return Profile.steps(_q(spec["initial"], unit, f"{what} initial"), steps)
        if kind == "table":
            times = [_q(t, "s", f"{what} time") for t in spec["times"]]
            values = [_q(v, unit, f"{what} value") for v in spec["values"]]
            return Profile(times, values)
        if kind == "sine":
            return Profile.sine(_q(spec.get("offset", 0.0), unit, f"{what} offset"),
                                _q(spec["amplitude"], unit, f"{what} amplitude"),
                                _q(spec["frequency"], "Hz", f"{what} frequency"),
                                duration, start=_q(spec.get("start", 0.0), "s", f"{what} start"))
        if kind == "square":
            return Profile.square(_q(spec["low"], unit, f"{what} low"),
                                  _q(spec["high"], unit, f"{what} high"),
                                  _q(spec["period"], "s", f"{what} period"), duration,
                                  start_high=bool(spec.get("start_high", True)))
    except KeyError as exc:
        raise ScenarioError(f"{what}: profile of kind '{kind}' needs key {exc}") from None
    except (TypeError, IndexError):
        raise ScenarioError(f"{what}: malformed '{kind}' profile") from None
    raise ScenarioError(f"{what}: unknown profile kind '{kind}'; use constant, steps, table, "
                        "sine or square")


def _schedule(items: Any) -> tuple[Segment, ...]:
    if not isinstance(items, list):
        raise ScenarioError("schedule must be an array of tables ([[schedule]])")
    segs = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ScenarioError(f"schedule step {i + 1} must be a table")
        unknown = set(item) - {"start", "position", "force"}
        if unknown:
            raise ScenarioError(f"schedule step {i + 1}: unknown key(s) {sorted(unknown)}; use "
                                "start, position, force")
        segs.append(Segment(
            _q(item.get("start", 0.0), "s", f"schedule step {i + 1} start"),
            None if "position" not in item else _q(item["position"], "m",
                                                    f"schedule step {i + 1} position"),
            None if "force" not in item else _q(item["force"], "N",
                                                 f"schedule step {i + 1} force")))
    return tuple(segs)


def _controllers(doc: dict[str, Any]) -> Controllers:
    names: dict[str, str] = {}
    pair = doc.get("controller")
    if pair is not None:
        if pair not in library.PAIRS:
            raise ScenarioError(f"unknown controller pair '{pair}'; use one of "
                                f"{', '.join(library.PAIRS)} or a [controllers] table")
        g, f = library.PAIRS[pair]
        kind = "position" if pair == "position" else "force"
        names[kind], names[f"{kind}_prefilter"] = g, f
    table = doc.get("controllers", {})
    if not isinstance(table, dict):
        raise ScenarioError("[controllers] must be a table")
    for key, value in table.items():
        if key not in ("position", "position_prefilter", "force", "force_prefilter"):
            raise ScenarioError(f"[controllers]: unknown key '{key}'; use position, "
                                "position_prefilter, force, force_prefilter")
        names[key] = value
    return Controllers(**{k: library.get(v) for k, v in names.items()})


def _switching(spec: Any, base: SwitchingConfig) -> SwitchingConfig:
    if spec is None:
        return base
    if not isinstance(spec, dict):
        raise ScenarioError("[switching] must be a table")
    known = {"threshold": "N", "hysteresis": "N", "min_dwell": "s"}
    changes: dict[str, Any] = {}
    for key, value in spec.items():
        if key == "bumpless":
            changes[key] = bool(value)
        elif key in known:
            changes[key] = _q(value, known[key], f"switching {key}")
        else:
            raise ScenarioError(f"[switching]: unknown key '{key}'; use threshold, hysteresis, "
                                "min_dwell, bumpless")
    return replace(base, **changes)


def _model(spec: Any) -> dict[str, Any]:
    if spec is None:
        return {}
    if not isinstance(spec, dict):
        raise ScenarioError("[model] must be a table")
    mapping = {"valve_order": "valve_order", "contact": "contact_model", "supply": "supply",
               "friction": "friction", "accuracy": "accuracy", "substeps": "substeps"}
    out = {}
    for key, value in spec.items():
        if key not in mapping:
            raise ScenarioError(f"[model]: unknown key '{key}'; use {', '.join(mapping)}")
        out[mapping[key]] = value
    return out


def _check_keys(table: dict[str, Any], allowed: set[str], where: str) -> None:
    unknown = set(table) - allowed
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")


def _build(doc: dict[str, Any], source: str, overrides: dict[str, Any],
           base: ActuatorParameters | None) -> Scenario:
    _check_keys(doc, _TOP_KEYS, "scenario")
    name = str(doc.get("name", Path(source).stem))
    if "duration" not in doc:
        raise ScenarioError("scenario needs a duration (e.g. duration = \"5 s\")")
    duration = _q(doc["duration"], "s", "duration")
    params = (base or ActuatorParameters.default()).with_overrides(**doc.get("parameters", {}))
    control = doc.get("control", "force")
    controllers = _controllers(doc)
    voltages = tuple(_q(v, "V", "voltages") for v in doc.get("voltages", []))
    common: dict[str, Any] = {
        "duration": duration, "control": control, "controllers": controllers,
        "schedule": _schedule(doc.get("schedule", [])),
        "switching": _switching(doc.get("switching"), SwitchingConfig()),
        **_model(doc.get("model")),
    }
    for key, unit in (("supply_profile", "Pa"), ("external_force", "N"), ("voltage", "V")):
        if key in doc:
            common[key] = _profile(doc[key], unit, key, duration)
    if "initial_position" in doc:
        common["initial_position"] = _q(doc["initial_position"], "m", "initial_position")
    if "seed" in doc:
        common["seed"] = int(doc["seed"])

    run_specs = doc.get("runs") or [{}]
    if voltages:
        if "runs" in doc:
            raise ScenarioError("give either voltages (characterization) or runs, not both")
        run_specs = [{"label": f"u = {v:g} V", "voltage": {"kind": "constant", "value": v}}
                     for v in voltages]
        common["control"] = "open_loop"
    runs = []
    for i, spec in enumerate(run_specs):
        if not isinstance(spec, dict):
            raise ScenarioError(f"run {i + 1} must be a table ([[runs]])")
        _check_keys(spec, _RUN_KEYS, f"run {i + 1}")
        kw = dict(common)
        run_params = params.with_overrides(**spec.get("parameters", {}))
        run_params = run_params.with_overrides(**overrides)
        if "schedule" in spec:
            kw["schedule"] = _schedule(spec["schedule"])
        for key, unit in (("supply_profile", "Pa"), ("external_force", "N"), ("voltage", "V")):
            if key in spec:
                kw[key] = _profile(spec[key], unit, f"run {i + 1} {key}", duration)
        if "initial_position" in spec:
            kw["initial_position"] = _q(spec["initial_position"], "m", "initial_position")
        if "seed" in spec:
            kw["seed"] = int(spec["seed"])
        if "switching" in spec:
            kw["switching"] = _switching(spec["switching"], kw["switching"])
        kw.update(_model(spec.get("model")))
        label = str(spec.get("label", name if len(run_specs) == 1 else f"run {i + 1}"))
        runs.append((label, RigSetup(params=run_params, name=f"{name}:{label}", **kw)))
    return Scenario(name=name, title=str(doc.get("title", name)),
                    figure=str(doc.get("figure", "")), description=str(doc.get("description",
                                                                                 "")),
                    runs=tuple(runs), envelope=bool(doc.get("envelope", False)),
                    voltages=voltages, source=source)
