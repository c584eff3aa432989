"""Time profiles (piecewise-linear tables) for supply pressure, external force and
open-loop valve voltage, and set-point schedules."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioError


@dataclass(frozen=True, eq=False)
class Profile:
    """A piecewise-linear function of time, constant beyond its ends.

    A time repeated twice makes a step.  ``times`` must be non-decreasing and
    every entry finite.
    """

    times: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float).ravel()
        v = np.asarray(self.values, dtype=float).ravel()
        if t.shape != v.shape or t.size == 0:
            raise ScenarioError(f"profile needs equally many times and values (got {t.size} and "
                                f"{v.size}), at least one")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ScenarioError("profile contains NaN or inf; give finite times and values")
        if np.any(np.diff(t) < 0):
            raise ScenarioError("profile times must be non-decreasing")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)

    @classmethod
    def constant(cls, value: float) -> Profile:
        return cls(np.array([0.0]), np.array([float(value)]))

    @classmethod
    def steps(cls, initial: float, steps: Sequence[tuple[float, float]]) -> Profile:
        """Start at ``initial``; at each (time, value) jump to value."""
        t, v = [0.0], [float(initial)]
        for time, value in sorted(steps):
            t += [float(time), float(time)]
            v += [v[-1], float(value)]
        return cls(np.array(t), np.array(v))

    @classmethod
    def sine(cls, offset: float, amplitude: float, frequency_hz: float, duration: float,
             start: float = 0.0, points_per_period: int = 64) -> Profile:
        """offset + amplitude sin(2 pi f (t - start)) for t >= start, offset before."""
        if frequency_hz <= 0 or duration <= 0:
            raise ScenarioError("sine profile needs frequency > 0 and duration > 0")
        n = max(2, int(math.ceil((duration - start) * frequency_hz * points_per_period)) + 1)
        tt = np.linspace(start, duration, n)
        vv = offset + amplitude * np.sin(2 * np.pi * frequency_hz * (tt - start))
        if start > 0:
            tt = np.concatenate([[0.0], tt])
            vv = np.concatenate([[offset], vv])
        return cls(tt, vv)

    @classmethod
    def square(cls, low: float, high: float, period: float, duration: float,
               start_high: bool = True) -> Profile:
        """A square wave between low and high with the given period."""
        if period <= 0:
            raise ScenarioError("square wave needs period > 0")
        steps, level, t = [], start_high, period / 2
        while t < duration:
            level = not level
            steps.append((t, high if level else low))
            t += period / 2
        return cls.steps(high if start_high else low, steps)

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """Evaluate (a step at a repeated time takes the later value)."""
        t = np.asarray(t, dtype=float)
        idx = np.searchsorted(self.times, t, side="right")
        out = np.interp(t, self.times, self.values)
        # np.interp takes the first of duplicated abscissae; use the later value at steps
        dup = np.isin(t, self.times[:-1][np.diff(self.times) == 0])
        if np.any(dup):
            out = np.where(dup, self.values[np.clip(idx - 1, 0, self.values.size - 1)], out)
        return out


@dataclass(frozen=True)
class Segment:
    """One step of a set-point schedule (Table 6.1): from ``start`` (s) hold the
    position ``position`` (m) and/or force ``force`` (N); None = no set-point of that kind."""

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
    """Segment start times, positions, forces (NaN where absent), sorted by start."""
    segs = sorted(schedule, key=lambda s: s.start)
    t = np.array([s.start for s in segs], dtype=float)
    x = np.array([math.nan if s.position is None else s.position for s in segs], dtype=float)
    f = np.array([math.nan if s.force is None else s.force for s in segs], dtype=float)
    return t, x, f
