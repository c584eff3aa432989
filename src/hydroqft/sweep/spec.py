"""Pass/fail specification of one sweep sample."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["PassSpec"]


def _bad(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


@dataclass(frozen=True)
class PassSpec:
    """Limits a run must meet to pass; ``None`` disables a check.

    A check applies only when the run has that metric (e.g. ``envelope_*`` only
    for scenarios with ``envelope = true``, ``rebounds`` only for contact runs);
    a metric the run has but could not compute (``None``/NaN, e.g. a response
    that never settles) fails.  A sample whose simulation raised fails.

    Attributes
    ----------
    settling_time : float
        Largest 2 % settling time, s (default 1.5 s).
    overshoot_percent : float
        Largest overshoot, % (default 5 %).
    steady_state_error_fraction : float
        Largest ``|steady_state_error|`` as a fraction of ``|target|`` (default 2 %).
    envelope_tolerance_fraction : float
        Largest excursion outside the Tu/Tl envelope (either side) as a fraction of
        ``|target|`` (default 2 %).
    max_rebounds : int
        Largest number of contact losses in force control (default 0).
    """

    settling_time: float | None = 1.5
    overshoot_percent: float | None = 5.0
    steady_state_error_fraction: float | None = 0.02
    envelope_tolerance_fraction: float | None = 0.02
    max_rebounds: int | None = 0

    def failures(self, metrics: dict[str, Any]) -> list[str]:
        """Names of the checks that one run's metrics fail.

        Parameters
        ----------
        metrics : dict
            One run's metrics (SI: ``settling_time`` in s, ``steady_state_error``
            and ``envelope_*`` in the unit of ``target``, m or N).

        Returns
        -------
        list of str
            Names of the failed metrics (``settling_time``, ``overshoot_percent``,
            ``steady_state_error``, ``envelope_above``, ``envelope_below``,
            ``rebounds``); empty when the run passes.
        """
        out = []
        target = metrics.get("target")
        scale = abs(target) if isinstance(target, int | float) and target else 1.0

        def check(key: str, limit: float | None, transform=lambda v: v) -> None:
            if limit is None or key not in metrics:
                return
            v = metrics[key]
            if _bad(v) or not transform(v) <= limit:
                out.append(key)

        check("settling_time", self.settling_time)
        check("overshoot_percent", self.overshoot_percent)
        if self.steady_state_error_fraction is not None:
            check("steady_state_error", self.steady_state_error_fraction * scale, abs)
        if self.envelope_tolerance_fraction is not None:
            tol = self.envelope_tolerance_fraction * scale
            check("envelope_above", tol)
            check("envelope_below", tol)
        check("rebounds", self.max_rebounds)
        return out

    def ratios(self, metrics: dict[str, Any]) -> dict[str, float]:
        """Each applicable check's value over its limit: above 1 fails.

        Parameters
        ----------
        metrics : dict
            One run's metrics (see :meth:`failures`).

        Returns
        -------
        dict of str to float
            By check name (the names of :meth:`failures`): ``value / limit``
            (``|steady_state_error|`` over its limit in N or m); ``inf`` for a metric
            the run could not compute (NaN/None) and, for a zero limit, for any value
            above it (0 otherwise). A check fails when its ratio exceeds 1 (up to
            rounding at the limit itself).
        """
        out: dict[str, float] = {}
        target = metrics.get("target")
        scale = abs(target) if isinstance(target, int | float) and target else 1.0

        def ratio(key: str, limit: float | None, transform=lambda v: v) -> None:
            if limit is None or key not in metrics:
                return
            v = metrics[key]
            if _bad(v):
                out[key] = math.inf
                return
            v = float(transform(v))
            if limit > 0:
                out[key] = v / limit
            else:
                out[key] = 0.0 if v <= limit else math.inf

        ratio("settling_time", self.settling_time)
        ratio("overshoot_percent", self.overshoot_percent)
        if self.steady_state_error_fraction is not None:
            ratio("steady_state_error", self.steady_state_error_fraction * scale, abs)
        if self.envelope_tolerance_fraction is not None:
            tol = self.envelope_tolerance_fraction * scale
            ratio("envelope_above", tol)
            ratio("envelope_below", tol)
        ratio("rebounds", self.max_rebounds)
        return out

    def limit_ratio(self, metrics: dict[str, Any]) -> float:
        """The largest of :meth:`ratios`: how close one run comes to failing.

        Parameters
        ----------
        metrics : dict
            One run's metrics (see :meth:`failures`).

        Returns
        -------
        float
            ``max(ratios(metrics).values())`` (0 when no check applies); the run
            passes when it is at most 1 (``inf``: a metric not computed).
        """
        return max(self.ratios(metrics).values(), default=0.0)

    def passes(self, metrics: dict[str, Any]) -> bool:
        """Whether one run's metrics meet every applicable limit.

        Parameters
        ----------
        metrics : dict
            One run's metrics (see :meth:`failures`).

        Returns
        -------
        bool
            True when :meth:`failures` is empty.
        """
        return not self.failures(metrics)
