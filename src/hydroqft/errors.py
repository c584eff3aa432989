"""Exception types of hydroqft.

Every error raised for bad user input derives from :class:`HydroqftError`
(a :class:`ValueError`), so the CLI can turn it into one clear line on
stderr and a non-zero exit code without a traceback.
"""

from __future__ import annotations


class HydroqftError(ValueError):
    """Base class of all input and configuration errors."""


class ParameterError(HydroqftError):
    """A physical parameter is missing, unknown, non-finite or out of range."""


class ScenarioError(HydroqftError):
    """A scenario file is malformed or names something that does not exist."""
