"""Controllers files: a designed controller as a first-class object.

A controllers file is JSON with the layout of ``reproduce``'s ``qft/controllers.json``::

    {"sample_rate_hz": 200.0,
     "source": "qft design force_nonlinear",
     "position": {"G": {"num": [...], "den": [...]}, "F": {"num": [...], "den": [...]}},
     "force":    {"G": {...}, "F": {...}}}

Coefficients are the continuous (s-domain) controller ``G`` and prefilter ``F``,
highest power first; the rig realizes them by the one Tustin/DF2T realization at
the rig's rate.  Either mode may be left out; ``F`` may be ``null`` (no prefilter).
``sample_rate_hz`` is optional: when present it states the rate the design assumed,
and a rig at another rate refuses the file (:meth:`ControllerSet.check_rate`).
Other keys of a transfer function (``"normalized"``, written for people) are ignored.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydroqft._io import atomic_write_json
from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction

__all__ = ["MODES", "ControllerPair", "ControllerSet", "read_controllers"]

#: the control modes a controllers file may hold
MODES = ("position", "force")
#: relative tolerance between a file's stated rate and the rig's
RATE_RTOL = 1e-9
#: largest controllers file read, bytes
MAX_BYTES = 1 << 20


@dataclass(frozen=True, eq=False)
class ControllerPair:
    """One mode's controller ``G`` and prefilter ``F`` (continuous, s-domain).

    Parameters
    ----------
    G : TransferFunction
        The feedback controller, e.g. V/N for force or V/m for position.
    F : TransferFunction or None
        The prefilter (None: the reference enters unfiltered).
    """

    G: TransferFunction
    F: TransferFunction | None = None

    def to_json(self) -> dict[str, Any]:
        """``{"G": tf, "F": tf or None}`` with each transfer function's ``to_json()``.

        Returns
        -------
        dict
            JSON-ready.
        """
        return {"G": self.G.to_json(), "F": None if self.F is None else self.F.to_json()}


@dataclass(frozen=True, eq=False)
class ControllerSet:
    """The controllers of a rig: one :class:`ControllerPair` per mode.

    Parameters
    ----------
    pairs : mapping of str to ControllerPair
        ``"position"`` and/or ``"force"``.
    sample_rate : float or None, Hz
        The rate the design assumed (None: not stated).
    source : str
        Where the controllers come from (a file, ``qft design ...``).
    path : str
        The file they were read from ("" when not read from a file); not written.
    """

    pairs: Mapping[str, ControllerPair]
    sample_rate: float | None = None
    source: str = ""
    path: str = ""

    @property
    def label(self) -> str:
        """How messages name the controllers: the file and, where it says more, its
        source (``"c.json (qft design position)"``)."""
        if self.path and self.source and self.source != self.path:
            return f"{self.path} ({self.source})"
        return self.path or self.source

    def __post_init__(self) -> None:
        unknown = [m for m in self.pairs if m not in MODES]
        if unknown:
            raise HydroqftError(f"controllers {self.label}: unknown mode {unknown[0]!r}; "
                                f"use {' or '.join(MODES)}")
        if not self.pairs:
            raise HydroqftError(f"controllers {self.label}: no mode; give 'position' "
                                "and/or 'force'")
        if self.sample_rate is not None and not (math.isfinite(self.sample_rate)
                                                 and self.sample_rate > 0):
            raise HydroqftError(f"controllers {self.label}: sample_rate_hz "
                                f"{self.sample_rate!r} must be a positive number of Hz")

    def __contains__(self, mode: object) -> bool:
        return mode in self.pairs

    def pair(self, mode: str) -> ControllerPair:
        """The pair of ``mode``; a one-line error naming the file when it has none.

        Parameters
        ----------
        mode : {"position", "force"}

        Returns
        -------
        ControllerPair
        """
        try:
            return self.pairs[mode]
        except KeyError:
            have = ", ".join(self.pairs)
            raise HydroqftError(f"controllers {self.label}: no {mode} controller (the file "
                                f"has {have}); add a {mode!r} entry") from None

    def check_rate(self, rig_rate: float, what: str = "the rig") -> None:
        """Refuse a file designed for another rate than the rig's.

        Parameters
        ----------
        rig_rate : float, Hz
            The rig's sample rate (its ``f_samp``).
        what : str
            How to name the rig in the message.

        Raises
        ------
        HydroqftError
            The file states a rate and it differs from ``rig_rate``.
        """
        if self.sample_rate is None:
            return
        if not math.isclose(self.sample_rate, rig_rate, rel_tol=RATE_RTOL):
            raise HydroqftError(f"controllers {self.label}: designed for "
                                f"{self.sample_rate:g} Hz but {what} runs at {rig_rate:g} Hz; "
                                f"redesign at {rig_rate:g} Hz or set the rig's f_samp")

    def to_json(self) -> dict[str, Any]:
        """The file's content.

        Returns
        -------
        dict
            ``{"sample_rate_hz"?, "source"?, mode: {"G", "F"}}``.
        """
        out: dict[str, Any] = {}
        if self.sample_rate is not None:
            out["sample_rate_hz"] = float(self.sample_rate)
        if self.source:
            out["source"] = self.source
        out.update({m: self.pairs[m].to_json() for m in MODES if m in self.pairs})
        return out

    def write(self, path: str | os.PathLike) -> Path:
        """Write the file atomically.

        Parameters
        ----------
        path : str or path-like
            Destination (``.json``).

        Returns
        -------
        pathlib.Path
            The file written.
        """
        path = Path(path)
        atomic_write_json(path, self.to_json())
        return path


def _coefficients(value: Any, where: str) -> list[float]:
    if not isinstance(value, list) or not value:
        raise HydroqftError(f"{where}: give a non-empty list of numbers, highest power of s "
                            "first")
    out = []
    for x in value:
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise HydroqftError(f"{where}: {x!r} is not a finite number")
        out.append(float(x))
    return out


def _transfer_function(value: Any, where: str) -> TransferFunction:
    if not isinstance(value, Mapping):
        raise HydroqftError(f"{where}: give {{\"num\": [...], \"den\": [...]}}")
    missing = [k for k in ("num", "den") if k not in value]
    if missing:
        raise HydroqftError(f"{where}: missing {missing[0]!r}; give \"num\" and \"den\" "
                            "(highest power of s first)")
    num = _coefficients(value["num"], f"{where}.num")
    den = _coefficients(value["den"], f"{where}.den")
    while len(den) > 1 and den[0] == 0.0:
        den = den[1:]
    while len(num) > 1 and num[0] == 0.0:
        num = num[1:]
    if all(d == 0.0 for d in den):
        raise HydroqftError(f"{where}.den: the denominator is zero")
    if len(num) > len(den):
        raise HydroqftError(f"{where}: improper ({len(num) - 1} zeros, {len(den) - 1} poles); "
                            "a controller the rig runs needs at least as many poles as zeros")
    return TransferFunction(num, den)


def controller_set(data: Any, source: str = "") -> ControllerSet:
    """A :class:`ControllerSet` from a controllers file's parsed JSON.

    Parameters
    ----------
    data : mapping
        The JSON object.
    source : str
        Its name, for messages.

    Returns
    -------
    ControllerSet
    """
    if not isinstance(data, Mapping):
        raise HydroqftError(f"controllers {source}: the file must hold a JSON object")
    known = {"sample_rate_hz", "source", *MODES}
    unknown = sorted(set(data) - known)
    if unknown:
        raise HydroqftError(f"controllers {source}: unknown key {unknown[0]!r}; the keys are "
                            f"{', '.join(sorted(known))}")
    rate = data.get("sample_rate_hz")
    if rate is not None and (isinstance(rate, bool) or not isinstance(rate, int | float)):
        raise HydroqftError(f"controllers {source}: sample_rate_hz must be a number of Hz, "
                            f"got {rate!r}")
    pairs = {}
    for mode in MODES:
        if mode not in data:
            continue
        entry = data[mode]
        where = f"controllers {source}: {mode}"
        if not isinstance(entry, Mapping) or "G" not in entry:
            raise HydroqftError(f"{where}: give {{\"G\": {{num, den}}, \"F\": {{num, den}} "
                                "or null}}")
        extra = sorted(set(entry) - {"G", "F"})
        if extra:
            raise HydroqftError(f"{where}: unknown key {extra[0]!r}; use G and F")
        F = entry.get("F")
        pairs[mode] = ControllerPair(_transfer_function(entry["G"], f"{where}.G"),
                                     None if F is None else
                                     _transfer_function(F, f"{where}.F"))
    label = str(data.get("source") or source)
    return ControllerSet(pairs, None if rate is None else float(rate), label)


def read_controllers(path: str | os.PathLike) -> ControllerSet:
    """Read a controllers file (``qft design --out``, the shaper's save, ``reproduce``).

    Parameters
    ----------
    path : str or path-like
        The JSON file.

    Returns
    -------
    ControllerSet
        Its ``source`` is the file's own ``"source"`` or its path; ``path`` the file.

    Raises
    ------
    HydroqftError
        The file is missing, too large, not JSON, or not a controllers file (the
        message names the entry and the fix).
    """
    p = Path(path)
    if not p.is_file():
        raise HydroqftError(f"controllers file {p} not found; give the JSON written by "
                            "'hydroqft qft design --out' or 'reproduce' (qft/controllers.json)")
    size = p.stat().st_size
    if size > MAX_BYTES:
        raise HydroqftError(f"controllers file {p} is {size} bytes, over the {MAX_BYTES} byte "
                            "limit of a controllers file")
    try:
        data = json.loads(p.read_text(encoding="utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise HydroqftError(f"controllers file {p} is not JSON ({exc}); fix the file") from None
    ctl = controller_set(data, str(p))
    return ControllerSet(ctl.pairs, ctl.sample_rate, ctl.source or str(p), path=str(p))
