"""Set-point schedules of the virtual rig (Table 6.1) and the time profiles they run with.

:class:`~hydroqft.signals.Profile` (supply pressure, external force, open-loop valve
voltage over time) is defined in :mod:`hydroqft.signals`, below both the plant and
the rig, and is part of this module's public surface too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hydroqft.errors import ScenarioError
from hydroqft.signals import Profile

__all__ = ["Profile", "Segment", "schedule_arrays"]


@dataclass(frozen=True)
class Segment:
    """One step of a set-point schedule (Table 6.1): from ``start`` (s) hold the
    position ``position`` (m) and/or force ``force`` (N); None = no set-point of that kind.

    Attributes
    ----------
    start : float, s
        Time from which the step holds.
    position : float or None, m
        Position set-point (``None``: none).
    force : float or None, N
        Force set-point (``None``: none).

    Raises
    ------
    ScenarioError
        A value is not finite, or the step has neither set-point.
    """

    start: float
    position: float | None = None
    force: float | None = None

    def __post_init__(self) -> None:
        for name in ("start", "position", "force"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ScenarioError(f"schedule {name} = {value} is not finite")
        if self.position is None and self.force is None:
            raise ScenarioError(f"schedule step at t = {self.start} s has neither a position "
                                "nor a force set-point")


def schedule_arrays(schedule: Sequence[Segment]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segment start times, positions, forces (NaN where absent), sorted by start.

    Parameters
    ----------
    schedule : sequence of Segment
        The set-point schedule, in any order.

    Returns
    -------
    t : numpy.ndarray, s
        Start times, increasing.
    x : numpy.ndarray, m
        Position set-points (NaN where a segment has none).
    f : numpy.ndarray, N
        Force set-points (NaN where a segment has none).
    """
    segs = sorted(schedule, key=lambda s: s.start)
    t = np.array([s.start for s in segs], dtype=float)
    x = np.array([math.nan if s.position is None else s.position for s in segs], dtype=float)
    f = np.array([math.nan if s.force is None else s.force for s in segs], dtype=float)
    return t, x, f
