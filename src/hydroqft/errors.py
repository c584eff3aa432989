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


class ConfigError(HydroqftError):
    """A configuration file is unreadable, malformed or holds an unknown key or a bad value.

    Raised by the config-schema layer (:mod:`hydroqft.schema`) for every TOML file
    hydroqft reads; the message is one line naming the file, the key path and what
    was expected.
    """


class ScenarioError(ConfigError):
    """A scenario file is malformed or names something that does not exist."""


class ParameterFileError(ConfigError, ParameterError):
    """A parameter (rig) file is malformed: a :class:`ConfigError` and a :class:`ParameterError`."""
