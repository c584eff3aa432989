"""The ``--config`` file of ``hydroqft reproduce``: your actuator and its uncertainty.

Schema (every table optional; unknown keys are errors)::

    [parameters]               # actuator overrides on the thesis rig, as `simulate --config`
    p_s = "1200 psi"           # symbol = number (SI) or "value unit"
    k_e = "50 kN/m"

    [uncertainty]              # the boxes the equivalent families are sampled over
    force = "4.2"              # a built-in box (4.1, 4.2, 5.1) or a box TOML path
    position = "my_box.toml"   # (relative to this file)

    [uncertainty.force.k_e]    # ... or the entries inline (same layout as a box file)
    nominal = 70
    range = [30, 100]
    unit = "kN/m"

    [families]
    samples = 25               # parameter sets per family (quick: 4)
    outputs = 4                # acceptable outputs per set (quick: 2)
    seed = 0

    [qft]
    maxiter = 120              # loop-shaping iterations (quick: 30; default: the file's)
    seed = 0

    [scenarios]
    names = ["fig4.20", "fig5.7"]      # scenarios of step 3 (default: all closed-loop ones)

    [contact]
    scenarios = ["fig6.2", "fig6.3", "table6.1"]

Values of the box override ``[parameters]`` for the symbols the box holds
while a family is built; the other parameters apply everywhere (families,
scenarios, contact task).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import HydroqftError

__all__ = ["CONTACT_SCENARIOS", "QUICK_SCENARIOS", "ReproduceConfig", "load_config"]

#: step 3 subset of --quick
QUICK_SCENARIOS = ("fig4.20", "fig5.7", "table6.1")
#: step 4: the contact task of Ch. 6 (Figs. 6.2-6.4)
CONTACT_SCENARIOS = ("fig6.2", "fig6.3", "table6.1")

_TOP = {"parameters", "uncertainty", "families", "qft", "scenarios", "contact"}
_SECTIONS = {"families": {"samples", "outputs", "seed"}, "qft": {"maxiter", "seed"},
             "scenarios": {"names"}, "contact": {"scenarios"}}


class ConfigError(HydroqftError):
    """A reproduce config file is malformed or holds unknown keys or bad values."""


@dataclass(frozen=True)
class ReproduceConfig:
    """Parsed config; ``None`` fields take the mode's default (quick or full)."""

    source: str = ""
    parameters: dict[str, Any] = field(default_factory=dict)
    boxes: dict[str, Any] = field(default_factory=dict)        # kind -> UncertaintyBox
    samples: int | None = None
    outputs: int | None = None
    family_seed: int = 0
    maxiter: int | None = None
    qft_seed: int | None = None
    scenarios: tuple[str, ...] | None = None
    contact_scenarios: tuple[str, ...] | None = None

    def params(self):
        """The actuator: the thesis rig with ``[parameters]`` applied."""
        from ..params.actuator import ActuatorParameters

        base = ActuatorParameters.default()
        return base.with_overrides(**self.parameters) if self.parameters else base

    def to_json(self) -> dict[str, Any]:
        return {"source": self.source, "parameters": dict(self.parameters),
                "boxes": {k: getattr(b, "name", str(b)) for k, b in self.boxes.items()},
                "samples": self.samples, "outputs": self.outputs,
                "family_seed": self.family_seed, "maxiter": self.maxiter,
                "qft_seed": self.qft_seed,
                "scenarios": None if self.scenarios is None else list(self.scenarios),
                "contact_scenarios": None if self.contact_scenarios is None
                else list(self.contact_scenarios)}


def _int(value: Any, where: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"{where} must be a whole number >= {low}, got {value!r}")
    return value


def _names(value: Any, where: str) -> tuple[str, ...]:
    from ..sim.scenario import builtin_names, load_scenario

    if not isinstance(value, list) or not all(isinstance(v, str) for v in value) or not value:
        raise ConfigError(f"{where} must be a non-empty list of scenario names")
    known = set(builtin_names())
    for name in value:
        if name not in known:
            load_scenario(name)  # a path, or the scenario loader's one-line error
    return tuple(value)


def _box(value: Any, kind: str, base_dir: Path):
    from ..params.uncertainty import box_from_document, load_box

    where = f"[uncertainty] {kind}"
    if isinstance(value, str):
        path = Path(value)
        if path.suffix == ".toml" and not path.is_absolute():
            path = base_dir / path
        return load_box(str(path) if path.suffix == ".toml" else value)
    if isinstance(value, dict):
        return box_from_document({"parameters": value}, f"config:{kind}")
    raise ConfigError(f"{where}: expected a box name, a .toml path or a table of entries")


def load_config(path: str | Path | None) -> ReproduceConfig:
    """Read and validate a config file (``None``: the built-in thesis rig)."""
    if path is None:
        return ReproduceConfig()
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"malformed TOML in {path}: {exc}") from None
    src = path.name
    bad = set(doc) - _TOP
    if bad:
        raise ConfigError(f"{src}: unknown key(s) {', '.join(sorted(bad))}; use "
                          f"{', '.join(sorted(_TOP))}")
    for sec, keys in _SECTIONS.items():
        table = doc.get(sec, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{src}: [{sec}] must be a table")
        unknown = set(table) - keys
        if unknown:
            raise ConfigError(f"{src}: [{sec}] unknown key(s) {', '.join(sorted(unknown))}; "
                              f"use {', '.join(sorted(keys))}")
    params = doc.get("parameters", {})
    if not isinstance(params, dict):
        raise ConfigError(f"{src}: [parameters] must be a table")
    unc = doc.get("uncertainty", {})
    if not isinstance(unc, dict) or set(unc) - {"force", "position"}:
        raise ConfigError(f"{src}: [uncertainty] holds force and/or position only")
    try:
        cfg = ReproduceConfig(
            source=str(path), parameters=dict(params),
            boxes={k: _box(v, k, path.parent) for k, v in unc.items()},
            samples=(None if "samples" not in doc.get("families", {})
                     else _int(doc["families"]["samples"], "[families] samples", 1)),
            outputs=(None if "outputs" not in doc.get("families", {})
                     else _int(doc["families"]["outputs"], "[families] outputs", 1)),
            family_seed=_int(doc.get("families", {}).get("seed", 0), "[families] seed", 0),
            maxiter=(None if "maxiter" not in doc.get("qft", {})
                     else _int(doc["qft"]["maxiter"], "[qft] maxiter", 1)),
            qft_seed=(None if "seed" not in doc.get("qft", {})
                      else _int(doc["qft"]["seed"], "[qft] seed", 0)),
            scenarios=(None if "names" not in doc.get("scenarios", {})
                       else _names(doc["scenarios"]["names"], "[scenarios] names")),
            contact_scenarios=(None if "scenarios" not in doc.get("contact", {})
                               else _names(doc["contact"]["scenarios"],
                                           "[contact] scenarios")),
        )
        cfg.params()      # validates every override (unknown symbol, unit, range)
    except ConfigError:
        raise
    except HydroqftError as exc:
        raise ConfigError(f"{src}: {exc}") from None
    return cfg
