"""Weights of QFT specifications: a number, an array over frequency or a transfer function.

:func:`check_weight` validates a weight as a spec stores it, :func:`weight_magnitude`
and :func:`weight_at` give ``|W(j omega)|``, :func:`check_range` a spec's frequency
range.
"""

from __future__ import annotations

import math

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction

__all__ = ["check_range", "check_weight", "is_aligned", "weight_at", "weight_magnitude"]


def check_weight(w, name: str):
    """``w`` as a spec stores it: a positive float, a read-only 1-D array or a
    :class:`TransferFunction` (python-control systems converted); else a one-line error
    naming ``name``."""
    from hydroqft.lti.transfer import as_transfer_function, is_control_system

    if is_control_system(w):
        w = as_transfer_function(w, name)
    if isinstance(w, TransferFunction):
        if not np.any(w.num_coeffs):
            raise HydroqftError(f"{name} transfer function is identically zero; give a "
                                "positive weight")
        return w
    if isinstance(w, bool):
        raise HydroqftError(f"{name} must be a number, an array or a TransferFunction")
    try:
        arr = np.asarray(w, dtype=float)
    except (TypeError, ValueError):
        raise HydroqftError(f"{name} must be a number, an array or a TransferFunction") from None
    if arr.ndim > 1 or arr.size == 0:
        raise HydroqftError(f"{name} must be a scalar or a 1-D array over frequency")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise HydroqftError(f"{name} must be finite and > 0 everywhere")
    if arr.ndim == 0:
        return float(arr)
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


def weight_magnitude(w, omega, name: str = "weight") -> np.ndarray:
    """``|W(j omega)|`` as a float array of ``omega``'s length.

    Parameters
    ----------
    w : float, array_like or TransferFunction
        The weight: a positive number, one positive value per frequency of
        ``omega``, or a transfer function (its magnitude is used).
    omega : array_like, rad/s
        Frequencies.
    name : str
        Name of the weight in error messages.

    Returns
    -------
    numpy.ndarray
        ``|W(j omega)|`` (in the weight's own unit, linear, not dB), one value
        per frequency.

    Raises
    ------
    HydroqftError
        When an array weight has another length than ``omega``, or the
        magnitude is zero, negative or non-finite somewhere.
    """
    omega = np.asarray(omega, dtype=float)
    if isinstance(w, TransferFunction):
        mag = np.abs(w.freqresp(omega))
    elif np.ndim(w) == 0:
        mag = np.full(omega.shape, float(w))
    else:
        mag = np.asarray(w, dtype=float)
        if mag.shape != omega.shape:
            raise HydroqftError(f"{name} array has {mag.size} values but there are "
                                f"{omega.size} design frequencies; give one per frequency")
    if not np.all(np.isfinite(mag)) or np.any(mag <= 0):
        raise HydroqftError(f"{name} is zero, negative or non-finite at a design frequency")
    return mag


def check_range(w_lo, w_hi):
    """``(w_lo, w_hi)`` as floats (rad/s), ``0 <= w_lo <= w_hi``."""
    w_lo, w_hi = float(w_lo), float(w_hi)
    if math.isnan(w_lo) or math.isnan(w_hi) or w_lo < 0 or w_lo > w_hi:
        raise HydroqftError(f"frequency range [{w_lo}, {w_hi}] is invalid; need "
                            "0 <= w_lo <= w_hi")
    return w_lo, w_hi


def weight_at(w, omega: np.ndarray, select, name: str) -> np.ndarray:
    """``|w|`` at ``omega[select]``; an array weight is aligned with ``omega`` itself."""
    if select is None:
        return weight_magnitude(w, omega, name)
    if isinstance(w, TransferFunction) or np.ndim(w) == 0:
        return weight_magnitude(w, omega[select], name)
    return weight_magnitude(w, omega, name)[select]


def is_aligned(w) -> bool:
    """True for an array weight (one value per design frequency)."""
    return not isinstance(w, TransferFunction) and np.ndim(w) > 0
