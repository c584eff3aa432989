"""Numbers for the loop shaper's JSON: rounded lists with NaN/inf as ``null``."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["finite", "fixed", "rounded"]


def rounded(a, digits: int = 5) -> list:
    """A JSON-ready list with NaN/inf as None, to ``digits`` significant digits.

    Parameters
    ----------
    a : array_like
        Values.
    digits : int
        Significant digits kept.

    Returns
    -------
    list of float or None
    """
    a = np.asarray(a, dtype=float)
    out = np.where(np.isfinite(a), a, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        mag = np.where(out != 0, np.floor(np.log10(np.abs(out))), 0)
    scale = 10.0 ** (digits - 1 - np.nan_to_num(mag))
    r = np.round(out * scale) / scale
    return [x if math.isfinite(x) else None for x in r.ravel().tolist()]


def fixed(a, decimals: int = 3) -> list:
    """A JSON-ready list rounded to ``decimals`` (dB, degrees), NaN/inf as None.

    Parameters
    ----------
    a : array_like
        Values.
    decimals : int
        Decimals kept.

    Returns
    -------
    list of float or None
    """
    r = np.round(np.asarray(a, dtype=float), decimals).ravel().tolist()
    return [x if math.isfinite(x) else None for x in r]


def finite(x) -> float | None:
    """``float(x)``, or None where it is NaN or infinite.

    Parameters
    ----------
    x : float

    Returns
    -------
    float or None
    """
    x = float(x)
    return x if math.isfinite(x) else None
