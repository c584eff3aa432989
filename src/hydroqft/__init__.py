"""hydroqft: robust (QFT) control of electro-hydraulic actuators.

A nonlinear servovalve-cylinder-environment model (Niksefat 2002, Ch. 2), a
compiled sampled-data virtual test rig with the thesis's experiments as
scenarios, identification, and the QFT design engine.

The most used entry points are available here and imported on first use
(``import hydroqft`` stays light and never imports matplotlib)::

    import hydroqft as hq
    result = hq.run_scenario(hq.load_scenario("fig4.20"))
"""

from importlib import import_module
from typing import Any

from hydroqft._version import __version__  # noqa: E402
from hydroqft.errors import HydroqftError, ParameterError, ScenarioError
from hydroqft.params.actuator import ActuatorParameters

_LAZY = {
    "RigSetup": "hydroqft.sim.closed_loop",
    "Controllers": "hydroqft.sim.closed_loop",
    "SwitchingConfig": "hydroqft.sim.closed_loop",
    "simulate": "hydroqft.sim.closed_loop",
    "simulate_reference": "hydroqft.sim.reference",
    "Segment": "hydroqft.sim.profiles",
    "Profile": "hydroqft.signals",
    "load_scenario": "hydroqft.sim.scenario",
    "builtin_names": "hydroqft.sim.scenario",
    "run_scenario": "hydroqft.sim.runner",
    "TransferFunction": "hydroqft.lti",
    "normalized": "hydroqft.lti",
    "tustin": "hydroqft.lti",
    "implementation": "hydroqft.lti",
    "GolubevEstimator": "hydroqft.ident",
    "load_box": "hydroqft.params.uncertainty",
}

__all__ = ["ActuatorParameters", "HydroqftError", "ParameterError", "ScenarioError",
           "__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'hydroqft' has no attribute '{name}'")
