"""Coefficient helpers shared by the modules of :mod:`hydroqft.lti` (package-private)."""

from __future__ import annotations

import numbers

import control
import numpy as np

# Relative tolerance of the consistency check B(1) u0 == A(1) y0 in steady_state().
STEADY_RTOL = 1e-9
EPS = float(np.finfo(float).eps)


def is_real_scalar(x) -> bool:
    """A real number (not a bool)."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def as_coeffs(x, name: str) -> np.ndarray:
    """Convert ``x`` to a 1-D finite real float array (no trimming)."""
    arr = np.asarray(x)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D coefficient sequence, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} is empty")
    if np.iscomplexobj(arr):
        if np.any(np.imag(arr) != 0):
            raise ValueError(f"{name} has complex coefficients; only real systems are supported")
        arr = np.real(arr)
    try:
        arr = arr.astype(float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must contain real numbers") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def strip_leading(a: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(a)
    if nz.size == 0:
        return np.zeros(1)
    return a[nz[0] :].copy()


def trailing_zeros(a: np.ndarray) -> int:
    """Number of exact zero coefficients at the low-order end (roots at s = 0)."""
    nz = np.flatnonzero(a)
    if nz.size == 0:
        return 0
    return int(a.size - 1 - nz[-1])


def readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


def siso_control_tf(sys):
    """A python-control SISO TransferFunction from a TransferFunction or StateSpace."""
    if isinstance(sys, control.StateSpace):
        sys = control.ss2tf(sys)
    if not isinstance(sys, control.TransferFunction):
        raise TypeError(f"expected a control.TransferFunction, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(f"only SISO systems are supported, got {sys.noutputs}x{sys.ninputs}")
    return sys
