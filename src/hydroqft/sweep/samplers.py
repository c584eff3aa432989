"""The sweep's use of an uncertainty box.

A sweep box is an :class:`~hydroqft.params.uncertainty.UncertaintyBox` whose
symbols are actuator parameters (``k_e``, ``p_s``, ...) or the pseudo-parameter
:data:`SUPPLY_DROP`.  It can be given as a box, by the name of a built-in box
(``"4.2"``) or a TOML file, or as ``{symbol: (low, high)}`` (SI);
:func:`sweep_box` turns any of these into a validated box.

Sweeps sample in normalized coordinates: the unit box
(:meth:`UncertaintyBox.unit`, nominal 0.5) is sampled with the box's samplers
and the points are mapped with :meth:`UncertaintyBox.scale`.  So ``grid`` with
one point per axis is the centre of every range, and the worst-case search
works in the same coordinates.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.params.uncertainty import METHODS, UncertaintyBox, as_box

__all__ = ["METHODS", "SUPPLY_DROP", "BoxLike", "sample_box", "sweep_box"]

BoxLike = UncertaintyBox | Mapping[str, Any] | str | Path

#: pseudo-parameter of a sweep box: fraction of the supply pressure lost during a run
#: (a linear ramp from p_s at t = 0 to (1 - p_s_drop) p_s at the end of the run)
SUPPLY_DROP = "p_s_drop"


def sweep_box(box: BoxLike, names: Iterable[str] | None = None,
              check_parameters: bool = True) -> UncertaintyBox:
    """Validated sweep box from a box, a box name or file, or ``{symbol: (low, high)}``.

    Parameters
    ----------
    box : UncertaintyBox, str, Path or mapping of str to (low, high), SI units
        The parameters to vary.
    names : iterable of str, optional
        Restrict the box to these symbols (each must be in it), in this order.
    check_parameters : bool
        Require every symbol to be an actuator parameter (or :data:`SUPPLY_DROP`).

    Returns
    -------
    UncertaintyBox

    Raises
    ------
    HydroqftError
        An empty box, a non-finite bound, ``low > high``, an unknown symbol, or a
        :data:`SUPPLY_DROP` range outside ``[0, 1)``.
    """
    b = as_box(box, name="sweep")
    if check_parameters:
        from hydroqft.params.actuator import field_by_key

        for sym, iv in b.items():
            if sym == SUPPLY_DROP:
                if not 0.0 <= iv.low <= iv.high < 1.0:
                    raise HydroqftError(f"{SUPPLY_DROP} is the fraction of supply pressure "
                                        f"lost during a run; its range must lie in [0, 1), "
                                        f"got [{iv.low}, {iv.high}]")
                continue
            try:
                field_by_key(sym)
            except HydroqftError as exc:
                label = f"box {box}" if isinstance(box, str | os.PathLike) else "the box"
                linear = (" (Table 4.1's box holds the linear model's coefficients K_s, K_p "
                          "and C, not rig parameters)" if sym in ("K_s", "K_p", "C") else "")
                raise HydroqftError(f"{label}: {exc}{linear}; a rig sweep varies rig "
                                    "parameters: give 4.2, 5.1 or a box TOML of them "
                                    "(`hydroqft parameters` lists them)") from None
    if names is not None:
        b = b.subset(list(names))
    return b


def sample_box(box: BoxLike, n: int | None = None, method: str = "lhs",
               seed: int | None = 0, check_parameters: bool = True
               ) -> tuple[np.ndarray, tuple[str, ...]]:
    """Sample a sweep box in normalized coordinates; returns ``(values (N, d), names)``.

    Parameters
    ----------
    box : UncertaintyBox, str, Path or mapping of str to (low, high), SI units
        See :func:`sweep_box`.
    n : int, optional
        ``grid``: points per axis; ``edges``: points per edge; ``random``, ``sobol``,
        ``lhs``: number of points; ignored by ``vertices``.
    method : str
        One of :data:`METHODS`.
    seed : int or None
        Seed of the random methods (same seed, same points).
    check_parameters : bool
        See :func:`sweep_box`.

    Returns
    -------
    values : numpy.ndarray, SI units
        One row per sample, columns in the order of ``names``.
    names : tuple of str
        The box's symbols.
    """
    b = sweep_box(box, check_parameters=check_parameters)
    unit = UncertaintyBox.unit(b.symbols).sample(method, n, seed)
    return b.scale(unit.values), b.symbols
