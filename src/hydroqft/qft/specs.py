"""QFT closed-loop specifications (Niksefat 2002, eqs. 3.2-3.5).

Each spec applies on ``w_lo <= omega <= w_hi``.  A weight is a positive
number, an array aligned with the design frequencies, or a
:class:`TransferFunction` (its magnitude ``|W(j omega)|`` is used).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction

__all__ = ["ControlEffort", "InputDisturbance", "RobustStability", "SensorNoise",
           "Sensitivity", "Tracking", "weight_magnitude"]


def _check_weight(w, name: str):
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
    """``|W(j omega)|`` as a float array of ``omega``'s length."""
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


def _check_range(w_lo, w_hi):
    w_lo, w_hi = float(w_lo), float(w_hi)
    if math.isnan(w_lo) or math.isnan(w_hi) or w_lo < 0 or w_lo > w_hi:
        raise HydroqftError(f"frequency range [{w_lo}, {w_hi}] is invalid; need "
                            "0 <= w_lo <= w_hi")
    return w_lo, w_hi


@dataclass(frozen=True)
class _Spec:
    w_lo: float = field(default=0.0, kw_only=True)
    w_hi: float = field(default=math.inf, kw_only=True)

    kind = "spec"

    def __post_init__(self):
        lo, hi = _check_range(self.w_lo, self.w_hi)
        object.__setattr__(self, "w_lo", lo)
        object.__setattr__(self, "w_hi", hi)

    def active(self, omega) -> np.ndarray:
        omega = np.asarray(omega, dtype=float)
        return (omega >= self.w_lo) & (omega <= self.w_hi)


@dataclass(frozen=True)
class RobustStability(_Spec):
    """``|L/(1+L)| <= M`` for every plant (eq. 3.2); gain margin ``>= 1 + 1/M``."""

    M: object = 1.2
    kind = "stability"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "M", _check_weight(self.M, "RobustStability.M"))


@dataclass(frozen=True)
class SensorNoise(_Spec):
    """``|L/(1+L)| <= W`` (complementary sensitivity with a frequency weight)."""

    W: object = 1.0
    kind = "sensor_noise"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "W", _check_weight(self.W, "SensorNoise.W"))


@dataclass(frozen=True)
class Sensitivity(_Spec):
    """``|1/(1+L)| <= M`` (eq. 3.5, disturbance at the plant output)."""

    M: object = 2.0
    kind = "sensitivity"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "M", _check_weight(self.M, "Sensitivity.M"))


@dataclass(frozen=True)
class InputDisturbance(_Spec):
    """``|P2/(1+L)| <= W`` (eq. 3.4).

    ``disturbance_plant``: ``None`` (``P2 = P`` plant by plant), one
    :class:`TransferFunction` for all plants, or a
    :class:`~hydroqft.qft.templates.PlantFamily` with one ``P2`` per plant.
    """

    W: object = 1.0
    disturbance_plant: object = None
    kind = "input_disturbance"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "W", _check_weight(self.W, "InputDisturbance.W"))


@dataclass(frozen=True)
class ControlEffort(_Spec):
    """``|G/(1+L)| <= W`` with ``G = L0/P0``."""

    W: object = 1.0
    kind = "control_effort"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "W", _check_weight(self.W, "ControlEffort.W"))


@dataclass(frozen=True)
class Tracking(_Spec):
    """``Tl <= |F T| <= Tu`` (eq. 3.3).

    The bound on ``L0`` limits the spread ``max_k |T_k| / min_k |T_k| <=
    |Tu|/|Tl|``; the prefilter ``F`` then places the band.  ``slack_db`` (bounds
    only) asks the loop for a spread smaller by ``min(slack_db, delta_dB / 2)``, which
    leaves a low-order prefilter room; verification always uses ``Tu``/``Tl`` as given.
    """

    Tu: object = 1.0
    Tl: object = 1.0
    slack_db: float = field(default=0.0, kw_only=True)
    kind = "tracking"

    def __post_init__(self):
        super().__post_init__()
        if not (np.isfinite(self.slack_db) and self.slack_db >= 0):
            raise HydroqftError("Tracking.slack_db must be a finite number >= 0 (dB)")
        object.__setattr__(self, "Tu", _check_weight(self.Tu, "Tracking.Tu"))
        object.__setattr__(self, "Tl", _check_weight(self.Tl, "Tracking.Tl"))
        a, b = self.Tu, self.Tl
        if isinstance(a, TransferFunction) or isinstance(b, TransferFunction):
            # check on a dense log grid inside the spec's range
            lo = max(self.w_lo, 1e-4)
            hi = min(self.w_hi, 1e5)
            grid = np.geomspace(lo, max(hi, lo), 2000)
            tu = np.abs(a.freqresp(grid)) if isinstance(a, TransferFunction) else None
            tl = np.abs(b.freqresp(grid)) if isinstance(b, TransferFunction) else None
            if tu is None and np.ndim(a) == 0:
                tu = np.full(grid.shape, float(a))
            if tl is None and np.ndim(b) == 0:
                tl = np.full(grid.shape, float(b))
            if tu is not None and tl is not None and np.any(tl > tu * (1.0 + 1e-9)):
                w = grid[np.argmax(tl > tu * (1.0 + 1e-9))]
                raise HydroqftError(f"Tracking: |Tl| > |Tu| at {w:g} rad/s; the lower bound "
                                    "must not exceed the upper bound")
        elif np.shape(a) != np.shape(b) and np.ndim(a) and np.ndim(b):
            raise HydroqftError("Tracking: Tu and Tl arrays differ in length; give one value "
                                "per design frequency")
        elif np.any(np.asarray(b) > np.asarray(a)):
            raise HydroqftError("Tracking: Tl > Tu; the lower bound must not exceed "
                                "the upper bound")

    def delta(self, omega) -> np.ndarray:
        """Allowed spread ``|Tu|/|Tl|`` (>= 1) at ``omega``."""
        tu = weight_magnitude(self.Tu, omega, "Tracking.Tu")
        tl = weight_magnitude(self.Tl, omega, "Tracking.Tl")
        bad = tl > tu * (1.0 + 1e-12)
        if np.any(bad):
            w = np.asarray(omega, dtype=float)[bad][0]
            raise HydroqftError(f"Tracking: |Tl| > |Tu| at {w:g} rad/s; the lower bound must "
                                "not exceed the upper bound")
        d = np.maximum(tu / tl, 1.0)
        if self.slack_db > 0:
            ddb = 20.0 * np.log10(d)
            d = 10.0 ** ((ddb - np.minimum(self.slack_db, 0.5 * ddb)) / 20.0)
        return d
