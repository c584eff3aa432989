"""hydroqft: robust (QFT) control of electro-hydraulic actuators.

A nonlinear servovalve-cylinder-environment model (Niksefat 2002, Ch. 2), a
compiled sampled-data virtual test rig, and the thesis's experiments as
scenarios.  ``import hydroqft`` does not import matplotlib.
"""

from .errors import HydroqftError, ParameterError, ScenarioError
from .params.actuator import ActuatorParameters

__version__ = "0.1.0"

__all__ = ["ActuatorParameters", "HydroqftError", "ParameterError", "ScenarioError",
           "__version__"]
