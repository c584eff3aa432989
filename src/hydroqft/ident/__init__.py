"""System identification: Golubev's method (Sec. 4.2.1) and rig characterization (Sec. 2.2)."""

from hydroqft.ident.characterization import (
    SteadyRuns,
    TustinFit,
    fit_orifice,
    fit_tustin,
    friction_force,
)
from hydroqft.ident.golubev import MIN_SAMPLES_PER_PARAMETER, GolubevEstimator

__all__ = ["MIN_SAMPLES_PER_PARAMETER", "GolubevEstimator", "SteadyRuns", "TustinFit",
           "fit_orifice", "fit_tustin", "friction_force"]
