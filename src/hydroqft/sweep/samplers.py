"""Samplers over a parameter box.

A *box* is an ordered mapping ``symbol -> (low, high)`` in SI units.  It can be
given as a dict, as an :class:`~hydroqft.params.uncertainty.UncertaintyBox`, or
by the name of a built-in box (``"4.2"``); :func:`normalize_box` turns any of
these into a plain ordered dict and validates it.

Every sampler returns ``(values, names)``: an ``(N, d)`` float array (one row
per sample, columns in the order of ``names``) and the tuple of symbols.
Random methods are reproducible for a given ``seed``.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from ..errors import HydroqftError

__all__ = ["METHODS", "BoxLike", "normalize_box", "sample_box", "scale", "unscale"]

#: Sampling methods understood by :func:`sample_box`.
METHODS = ("vertices", "grid", "random", "sobol", "lhs")

BoxLike = Mapping[str, Any] | str | Any


#: pseudo-parameter of a sweep box: fraction of the supply pressure lost during a run
#: (a linear ramp from p_s at t = 0 to (1 - p_s_drop) p_s at the end of the run)
SUPPLY_DROP = "p_s_drop"


def normalize_box(box: BoxLike, names: Iterable[str] | None = None,
                  check_parameters: bool = True) -> dict[str, tuple[float, float]]:
    """Validated ``{symbol: (low, high)}`` from a dict, an UncertaintyBox or a box name.

    ``names`` restricts the box to a subset of its symbols (each must be in the
    box).  With ``check_parameters`` every symbol must be an actuator parameter
    (``k_e``, ``p_s``, ... or a field name).  Raises :class:`HydroqftError` for
    an empty box, a non-finite bound, ``low > high`` or an unknown name.
    """
    from ..params.uncertainty import UncertaintyBox, load_box

    if isinstance(box, str):
        box = load_box(box)
    if isinstance(box, UncertaintyBox):
        raw: dict[str, Any] = {s: (box[s].low, box[s].high) for s in box.symbols}
    elif isinstance(box, Mapping):
        raw = dict(box)
    else:
        raise HydroqftError(f"a parameter box must be a dict symbol -> (low, high), an "
                            f"uncertainty box or a box name, got {type(box).__name__}")
    if not raw:
        raise HydroqftError("parameter box is empty")
    out: dict[str, tuple[float, float]] = {}
    for sym, bounds in raw.items():
        if hasattr(bounds, "low") and hasattr(bounds, "high"):
            bounds = (bounds.low, bounds.high)
        try:
            lo, hi = (float(b) for b in bounds)
        except (TypeError, ValueError):
            raise HydroqftError(f"parameter box: {sym} needs (low, high), got {bounds!r}") \
                from None
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise HydroqftError(f"parameter box: {sym} bounds ({lo!r}, {hi!r}) are not finite")
        if lo > hi:
            raise HydroqftError(f"parameter box: {sym} has min {lo:.6g} > max {hi:.6g}")
        out[str(sym)] = (lo, hi)
    if check_parameters:
        from ..params.actuator import field_by_key

        for sym in out:
            if sym == SUPPLY_DROP:
                lo, hi = out[sym]
                if not 0.0 <= lo <= hi < 1.0:
                    raise HydroqftError(f"{SUPPLY_DROP} is the fraction of supply pressure "
                                        f"lost during a run; its range must lie in [0, 1), "
                                        f"got [{lo}, {hi}]")
                continue
            field_by_key(sym)  # ParameterError (a HydroqftError) with a hint if unknown
    if names is not None:
        names = list(names)
        missing = [n for n in names if n not in out]
        if missing:
            raise HydroqftError(f"parameter {', '.join(map(repr, missing))} not in the box; "
                                f"it has {', '.join(out)}")
        out = {n: out[n] for n in names}
    return out


def _check_count(n: Any, what: str) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n <= 0:
        raise HydroqftError(f"{what} must be a positive integer, got {n!r}")
    return int(n)


def scale(unit: np.ndarray, box: Mapping[str, tuple[float, float]]) -> np.ndarray:
    """Map points of the unit cube ``[0, 1]^d`` to the box (clipped to it)."""
    lo = np.array([b[0] for b in box.values()])
    hi = np.array([b[1] for b in box.values()])
    z = np.clip(np.asarray(unit, dtype=float), 0.0, 1.0)
    return np.clip(lo + z * (hi - lo), lo, hi)


def unscale(values: np.ndarray, box: Mapping[str, tuple[float, float]]) -> np.ndarray:
    """Inverse of :func:`scale` (zero-width axes map to 0.5)."""
    lo = np.array([b[0] for b in box.values()])
    hi = np.array([b[1] for b in box.values()])
    width = hi - lo
    safe = np.where(width > 0, width, 1.0)
    return np.where(width > 0, (np.asarray(values, dtype=float) - lo) / safe, 0.5)


def _qmc(engine: Any, d: int, seed: int | None) -> Any:
    try:
        return engine(d, rng=np.random.default_rng(seed))
    except TypeError:  # scipy < 1.15
        return engine(d, seed=seed)


def sample_box(box: BoxLike, n: int | None = None, method: str = "lhs",
               seed: int | None = 0, check_parameters: bool = True
               ) -> tuple[np.ndarray, tuple[str, ...]]:
    """Sample the box; returns ``(values (N, d), names)``.

    Methods: ``vertices`` (all ``2^d`` corners, ``n`` ignored), ``grid`` (``n``
    points per axis, ``n^d`` points, bounds included), ``random`` (uniform),
    ``sobol`` (scrambled Sobol' sequence), ``lhs`` (Latin hypercube); the last
    three draw ``n`` points and are reproducible for a given ``seed``.
    ``check_parameters=False`` accepts symbols that are not actuator parameters.
    """
    b = normalize_box(box, check_parameters=check_parameters)
    names = tuple(b)
    d = len(names)
    if method not in METHODS:
        raise HydroqftError(f"unknown sampling method {method!r}; use one of "
                            f"{', '.join(METHODS)}")
    if method == "vertices":
        if d > 20:
            raise HydroqftError(f"vertices: 2^{d} corners is too many")
        corners = np.array(list(itertools.product((0.0, 1.0), repeat=d)), dtype=float)
        return scale(corners, b), names
    n = _check_count(n, "number of samples" if method != "grid" else "grid points per axis")
    if method == "grid":
        if n ** d > 10_000_000:
            raise HydroqftError(f"grid: {n}^{d} points is too many")
        axis = np.array([0.5]) if n == 1 else np.linspace(0.0, 1.0, n)
        unit = np.array(list(itertools.product(axis, repeat=d)), dtype=float)
        return scale(unit, b), names
    if method == "random":
        unit = np.random.default_rng(seed).random((n, d))
    else:
        from scipy.stats import qmc

        engine = _qmc(qmc.Sobol if method == "sobol" else qmc.LatinHypercube, d, seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Sobol' balance warning for n not a power of 2
            unit = engine.random(n)
    return scale(unit, b), names
