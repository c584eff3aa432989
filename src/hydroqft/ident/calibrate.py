"""The calibration's entry points at their first path; the code is in
:mod:`hydroqft.ident.calibration` (:class:`~hydroqft.ident.calibration.Calibrator`, the
estimator, and :func:`~hydroqft.ident.calibration.calibrate`, its one-call form).

Not a redirect: ``hydroqft.ident`` imports this module before it binds the function
``calibrate``, so that ``hydroqft.ident.calibrate`` stays the function once a script
imports this path (a submodule imported later would replace the package's attribute).
The two bootstrap helpers that were private here, ``_block_length`` and
``_block_resample``, are :func:`~hydroqft.ident.calibration.bootstrap.block_length` and
:func:`~hydroqft.ident.calibration.bootstrap.block_resample` now; their old names warn
and go in 0.4.
"""

from __future__ import annotations

import warnings
from typing import Any

from hydroqft.ident.calibration import (
    UNDETERMINED_SD,
    CalibrationResult,
    Calibrator,
    ParameterProfile,
    RecordFit,
    calibrate,
    parameter_bounds,
    record_setup,
    simulate_record,
)

__all__ = ["UNDETERMINED_SD", "CalibrationResult", "Calibrator", "ParameterProfile",
           "RecordFit", "calibrate", "parameter_bounds", "record_setup", "simulate_record"]

#: old private name -> its public name in hydroqft.ident.calibration.bootstrap
_RENAMED = {"_block_length": "block_length", "_block_resample": "block_resample"}


def __getattr__(name: str) -> Any:
    if name not in _RENAMED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from hydroqft.ident.calibration import bootstrap

    new = _RENAMED[name]
    warnings.warn(f"{__name__}.{name} is hydroqft.ident.calibration.bootstrap.{new}; the old "
                  "name goes in hydroqft 0.4", DeprecationWarning, stacklevel=2)
    return getattr(bootstrap, new)
