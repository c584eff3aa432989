"""Typed parameter sets and uncertainty boxes."""

from .actuator import ActuatorParameters, parameter_table

__all__ = ["ActuatorParameters", "parameter_table"]
