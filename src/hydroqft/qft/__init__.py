"""QFT design engine: plant templates, specifications and bounds on ``L0``."""

from hydroqft.qft.bounds import BoundSet, IntervalBound, compute_bounds
from hydroqft.qft.specs import (
    ControlEffort,
    InputDisturbance,
    RobustStability,
    Sensitivity,
    SensorNoise,
    Tracking,
    weight_magnitude,
)
from hydroqft.qft.templates import ParameterBox, PlantFamily

__all__ = ["BoundSet", "ControlEffort", "InputDisturbance", "IntervalBound", "ParameterBox",
           "PlantFamily", "RobustStability", "SensorNoise", "Sensitivity", "Tracking",
           "compute_bounds", "weight_magnitude"]
