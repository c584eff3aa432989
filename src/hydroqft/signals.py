"""Time profiles: piecewise-linear tables of a quantity over time.

A :class:`Profile` describes an input of the actuator model that changes during a
run (supply pressure, external force, open-loop valve voltage).  It lives at the
bottom of the package so that the plant model (:mod:`hydroqft.plant.inverse`) and
the virtual rig (:mod:`hydroqft.sim`) can both use it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hydroqft.errors import ScenarioError

__all__ = ["Profile"]


@dataclass(frozen=True, eq=False)
class Profile:
    """A piecewise-linear function of time, constant beyond its ends.

    A time repeated twice makes a step.  ``times`` must be non-decreasing and
    every entry finite.

    Parameters
    ----------
    times : array_like, s
        Breakpoint times, non-decreasing.
    values : array_like
        Value at each breakpoint, in the quantity's SI unit (Pa for a supply
        pressure, N for a force, V for a valve voltage).

    Raises
    ------
    ScenarioError
        On unequal lengths, an empty table, NaN/inf or decreasing times.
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
        """A profile that never changes.

        Parameters
        ----------
        value : float
            The value, in the quantity's SI unit (Pa, N or V).

        Returns
        -------
        Profile
            One breakpoint at ``t = 0``.
        """
        return cls(np.array([0.0]), np.array([float(value)]))

    @classmethod
    def steps(cls, initial: float, steps: Sequence[tuple[float, float]]) -> Profile:
        """Start at ``initial``; at each (time, value) jump to value.

        Parameters
        ----------
        initial : float
            Value from ``t = 0``, in the quantity's SI unit (Pa, N or V).
        steps : sequence of (float, float)
            ``(time in s, new value)`` pairs, in any order.

        Returns
        -------
        Profile
            The staircase (each step a repeated time).
        """
        t, v = [0.0], [float(initial)]
        for time, value in sorted(steps):
            t += [float(time), float(time)]
            v += [v[-1], float(value)]
        return cls(np.array(t), np.array(v))

    @classmethod
    def sine(cls, offset: float, amplitude: float, frequency_hz: float, duration: float,
             start: float = 0.0, points_per_period: int = 64) -> Profile:
        """offset + amplitude sin(2 pi f (t - start)) for t >= start, offset before.

        Parameters
        ----------
        offset, amplitude : float
            Mean and amplitude, in the quantity's SI unit (Pa, N or V).
        frequency_hz : float, Hz
            Frequency of the sine (> 0).
        duration : float, s
            End time of the table (> 0).
        start : float, s
            Time the sine starts.
        points_per_period : int
            Breakpoints per period of the piecewise-linear table.

        Returns
        -------
        Profile
            The sampled sine.
        """
        if frequency_hz <= 0 or duration <= 0:
            raise ScenarioError("sine profile needs frequency > 0 and duration > 0")
        n = max(2, int(math.ceil((duration - start) * frequency_hz * points_per_period)) + 1)
        _check_points(n, f"sine profile of {frequency_hz:g} Hz over {duration:g} s")
        tt = np.linspace(start, duration, n)
        vv = offset + amplitude * np.sin(2 * np.pi * frequency_hz * (tt - start))
        if start > 0:
            tt = np.concatenate([[0.0], tt])
            vv = np.concatenate([[offset], vv])
        return cls(tt, vv)

    @classmethod
    def square(cls, low: float, high: float, period: float, duration: float,
               start_high: bool = True) -> Profile:
        """A square wave between low and high with the given period.

        Parameters
        ----------
        low, high : float
            The two levels, in the quantity's SI unit (Pa, N or V).
        period : float, s
            Period of the wave (> 0).
        duration : float, s
            Length of the wave.
        start_high : bool
            Start at ``high`` (else at ``low``).

        Returns
        -------
        Profile
            The wave as steps.
        """
        if period <= 0:
            raise ScenarioError("square wave needs period > 0")
        _check_points(4 * math.ceil(duration / period) + 1,
                      f"square wave of period {period:g} s over {duration:g} s")
        steps, level, t = [], start_high, period / 2
        while t < duration:
            level = not level
            steps.append((t, high if level else low))
            t += period / 2
        return cls.steps(high if start_high else low, steps)

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """Evaluate (a step at a repeated time takes the later value).

        Parameters
        ----------
        t : float or array_like, s
            Time(s).

        Returns
        -------
        numpy.ndarray
            The value(s) at ``t``, in the profile's unit.
        """
        t = np.asarray(t, dtype=float)
        idx = np.searchsorted(self.times, t, side="right")
        out = np.interp(t, self.times, self.values)
        # np.interp takes the first of duplicated abscissae; use the later value at steps
        dup = np.isin(t, self.times[:-1][np.diff(self.times) == 0])
        if np.any(dup):
            out = np.where(dup, self.values[np.clip(idx - 1, 0, self.values.size - 1)], out)
        return out


#: most table points a generated profile (sine, square wave) may hold: 1e7 points, 160 MB
MAX_PROFILE_POINTS = 10_000_000


def _check_points(n: float, what: str) -> None:
    if n > MAX_PROFILE_POINTS:
        raise ScenarioError(f"{what} needs {n:.3g} table points, above the limit of "
                            f"{MAX_PROFILE_POINTS:.0e}; lower the frequency or the duration")
