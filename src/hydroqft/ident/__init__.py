"""System identification: Golubev's method (Sec. 4.2.1) and rig characterization (Sec. 2.2)."""

# calibrate from its module path, which binds the package's name after loading the module
# (a submodule imported later would otherwise replace the function)
from hydroqft.ident.calibrate import CalibrationResult, Calibrator, calibrate
from hydroqft.ident.calibration import CalibrationRecord, read_log
from hydroqft.ident.characterization import (
    SteadyRuns,
    TustinFit,
    fit_orifice,
    fit_tustin,
    friction_force,
)
from hydroqft.ident.golubev import MIN_SAMPLES_PER_PARAMETER, GolubevEstimator

__all__ = ["MIN_SAMPLES_PER_PARAMETER", "CalibrationRecord", "CalibrationResult", "Calibrator",
           "GolubevEstimator", "SteadyRuns", "TustinFit", "calibrate", "fit_orifice",
           "fit_tustin", "friction_force", "read_log"]
