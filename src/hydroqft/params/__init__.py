"""Typed parameter sets and uncertainty boxes."""

from hydroqft.params.actuator import ActuatorParameters, parameter_table

__all__ = ["ActuatorParameters", "parameter_table"]
