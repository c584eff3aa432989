"""System identification from input-output records (Niksefat 2002, section 4.2.1)."""

from hydroqft.ident.golubev import MIN_SAMPLES_PER_PARAMETER, GolubevEstimator

__all__ = ["MIN_SAMPLES_PER_PARAMETER", "GolubevEstimator"]
