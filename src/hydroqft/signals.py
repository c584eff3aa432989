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

    @classmethod
    def prbs(cls, low: float, high: float, bit_time: float, duration: float, *,
             order: int = 0, seed: int = 1) -> Profile:
        """A pseudo-random binary sequence between low and high: a maximum-length
        sequence of a linear-feedback shift register, one bit every ``bit_time``.

        The register of ``order`` n (Fibonacci form, feedback taps of a primitive
        polynomial of degree n) repeats after 2^n - 1 bits, with one more high bit than
        low ones; its power spectrum follows sinc^2(f bit_time), 3 dB down at about
        0.44 / bit_time.  ``order`` 0 picks the least n whose period covers
        ``duration``.

        Parameters
        ----------
        low, high : float
            The two levels, in the quantity's SI unit (Pa, N or V).
        bit_time : float, s
            Length of one bit (> 0); a multiple of the rig's sample period keeps the
            switching on its samples.
        duration : float, s
            Length of the sequence (> 0).
        order : int, optional
            Register length, 2 to 20 (0: automatic).
        seed : int, optional
            Initial register state, 1 to 2^n - 1 (a shift of the same sequence).

        Returns
        -------
        Profile
            The sequence as steps, starting at its first bit's level.
        """
        if bit_time <= 0 or duration <= 0:
            raise ScenarioError("PRBS needs bit_time > 0 and duration > 0")
        n_bits = int(math.ceil(duration / bit_time - 1e-9))
        _check_points(2 * n_bits + 1, f"PRBS of {bit_time:g} s bits over {duration:g} s")
        if order == 0:
            order = next((n for n in sorted(_PRBS_TAPS) if 2 ** n - 1 >= n_bits), 20)
        if order not in _PRBS_TAPS:
            raise ScenarioError(f"PRBS order {order} is not supported; use 2 to 20 (or 0)")
        if not 1 <= seed < 2 ** order:
            raise ScenarioError(f"PRBS seed {seed} is not a nonzero state of a {order}-bit "
                                f"register; use 1 to {2 ** order - 1}")
        taps = _PRBS_TAPS[order]
        state, bits = seed, []
        for _ in range(n_bits):
            bits.append(state & 1)
            fb = 0
            for tap in taps:
                fb ^= (state >> (order - tap)) & 1
            state = (state >> 1) | (fb << (order - 1))
        levels = [high if b else low for b in bits]
        return cls.steps(levels[0], [(k * bit_time, levels[k]) for k in range(1, n_bits)
                                     if levels[k] != levels[k - 1]])

    @classmethod
    def chirp(cls, offset: float, amplitude: float, f0: float, f1: float, duration: float,
              *, logarithmic: bool = True, points_per_period: int = 32) -> Profile:
        """A swept sine from f0 to f1 Hz over ``duration``: offset + amplitude
        sin(phi(t)), the instantaneous frequency rising exponentially (``logarithmic``,
        equal time per decade) or linearly.

        Parameters
        ----------
        offset, amplitude : float
            Mean and amplitude, in the quantity's SI unit (Pa, N or V).
        f0, f1 : float, Hz
            Start and end frequency (> 0, f1 > f0).
        duration : float, s
            Length of the sweep (> 0).
        logarithmic : bool, optional
            Exponential sweep (default) or linear.
        points_per_period : int, optional
            Table points per period at the highest frequency.

        Returns
        -------
        Profile
            The sampled sweep.
        """
        if not (0 < f0 < f1) or duration <= 0:
            raise ScenarioError("chirp needs 0 < f0 < f1 and duration > 0")
        n = max(2, int(math.ceil(duration * f1 * points_per_period)) + 1)
        _check_points(n, f"chirp to {f1:g} Hz over {duration:g} s")
        t = np.linspace(0.0, duration, n)
        if logarithmic:
            k = math.log(f1 / f0) / duration
            phase = 2 * np.pi * f0 * np.expm1(k * t) / k
        else:
            phase = 2 * np.pi * (f0 * t + 0.5 * (f1 - f0) / duration * t ** 2)
        return cls(t, offset + amplitude * np.sin(phase))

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

#: feedback taps of a maximum-length shift register per order (primitive polynomials;
#: the period 2^n - 1 is checked in tests/test_signals_excitation.py)
_PRBS_TAPS = {2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6),
              8: (8, 6, 5, 4), 9: (9, 5), 10: (10, 7), 11: (11, 9), 12: (12, 11, 10, 4),
              13: (13, 12, 11, 8), 14: (14, 13, 12, 2), 15: (15, 14), 16: (16, 15, 13, 4),
              17: (17, 14), 18: (18, 11), 19: (19, 18, 17, 14), 20: (20, 17)}


def _check_points(n: float, what: str) -> None:
    if n > MAX_PROFILE_POINTS:
        raise ScenarioError(f"{what} needs {n:.3g} table points, above the limit of "
                            f"{MAX_PROFILE_POINTS:.0e}; lower the frequency or the duration")
