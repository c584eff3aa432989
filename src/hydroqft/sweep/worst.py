"""Worst-case search: maximize a metric over a parameter box.

The search works in the normalized box ``[0, 1]^d`` (each axis scaled to its
range, points clipped to it) with bounded Powell from several starts: the
sweep's worst samples by the metric when a sweep table is given, else a Latin
hypercube.  Every evaluation is remembered; the best one found is returned.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..errors import HydroqftError
from ..params.uncertainty import UncertaintyBox
from .samplers import BoxLike, sweep_box

__all__ = ["WorstCase", "worst_case"]


@dataclass(frozen=True)
class WorstCase:
    """The worst parameter set found and its metric value.

    Parameters
    ----------
    parameters : dict of str to float
        ``{symbol: value}`` in SI units.
    metric : str
        The maximized metric.
    value : float
        Its largest value found, in the metric's unit (e.g. s for ``settling_time``).
    evaluations : int
        Number of objective evaluations.
    scenario : str
        Name of the scenario.
    """

    parameters: dict[str, float]
    metric: str
    value: float
    evaluations: int
    scenario: str = ""

    def as_overrides(self) -> dict[str, float]:
        """The worst parameters as scenario overrides.

        Returns
        -------
        dict of str to float
            ``{symbol: SI value}`` for ``load_scenario(name, overrides=...)``.
        """
        return dict(self.parameters)

    def to_json(self) -> dict[str, Any]:
        """The result as JSON-ready data.

        Returns
        -------
        dict
            ``{scenario, metric, value, parameters (SI), evaluations}``; a NaN
            ``value`` becomes ``None``.
        """
        return {"scenario": self.scenario, "metric": self.metric,
                "value": None if math.isnan(self.value) else self.value,
                "parameters": self.as_overrides(), "evaluations": self.evaluations}


def _metric_objective(scenario: Any, metric: str) -> Callable[[dict[str, float]], float]:
    from .runner import flatten_metrics, resolve_scenario, sample_metrics

    scenario = resolve_scenario(scenario)

    def objective(values: dict[str, float]) -> float:
        m = flatten_metrics(sample_metrics(scenario, values))
        if metric not in m:
            raise HydroqftError(f"scenario {scenario.name!r} has no metric {metric!r}; it has "
                                f"{', '.join(sorted(m))}")
        return m[metric]

    return objective


def worst_case(scenario: Any, box: BoxLike, metric: str = "settling_time", *,
               start: pd.DataFrame | None = None, n_starts: int = 3, maxiter: int = 200,
               seed: int | None = 0,
               objective: Callable[[dict[str, float]], float] | None = None) -> WorstCase:
    """Largest value of ``metric`` over ``box`` for the scenario's first run.

    Parameters
    ----------
    scenario : str, Path or Scenario
        Scenario to simulate (ignored when ``objective`` is given, except for its name).
    box : dict symbol -> (low, high), UncertaintyBox or box name
        Search region (SI).
    metric : str
        Metric to maximize (a column of the sweep table).
    start : DataFrame, optional
        A sweep table: the ``n_starts`` samples with the largest metric start the search.
    n_starts : int
        Number of local searches.
    maxiter : int
        Objective evaluations allowed per local search.
    seed : int or None
        Seed of the Latin-hypercube starts (used without ``start``).
    objective : callable, optional
        ``f(values: dict) -> float`` to maximize instead of simulating (for tests or
        custom metrics).  NaN values are ignored (treated as -inf).

    Returns
    -------
    WorstCase
        The best (largest-metric) parameter set found.

    Raises
    ------
    HydroqftError
        When the metric is unknown or undefined at every point tried.
    """
    from scipy.optimize import minimize

    b = sweep_box(box, check_parameters=objective is None)
    names = b.symbols
    for what, v in (("n_starts", n_starts), ("maxiter", maxiter)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise HydroqftError(f"worst_case: {what} must be a positive integer, got {v!r}")
    if objective is None:
        objective = _metric_objective(scenario, metric)
        name = getattr(scenario, "name", str(scenario))
    else:
        name = getattr(scenario, "name", "" if scenario is None else str(scenario))

    # starting points in the unit cube
    if start is not None and len(start):
        missing = [c for c in (*names, metric) if c not in start.columns]
        if missing:
            raise HydroqftError(f"worst_case: start table lacks {', '.join(missing)}")
        top = start.assign(_rank=start[metric].fillna(-math.inf)) \
            .sort_values(["_rank", "sample"] if "sample" in start else ["_rank"],
                         ascending=[False, True] if "sample" in start else [False])
        starts = b.unscale(top[list(names)].to_numpy(dtype=float)[:n_starts])
    else:
        starts = UncertaintyBox.unit(names).lhs(n_starts, seed).values
    starts = np.clip(starts, 0.0, 1.0)

    best: dict[str, Any] = {"value": -math.inf, "z": None}
    count = [0]

    def f(z: np.ndarray) -> float:
        z = np.clip(z, 0.0, 1.0)
        x = b.scale(z)
        value = float(objective(dict(zip(names, (float(v) for v in x), strict=True))))
        count[0] += 1
        if math.isnan(value):
            value = -math.inf
        if value > best["value"]:
            best.update(value=value, z=z.copy())
        return -value if math.isfinite(value) else 1e300

    for z0 in starts:
        f(z0)
        minimize(f, z0, method="Powell", bounds=[(0.0, 1.0)] * len(names),
                 options={"maxfev": maxiter, "xtol": 1e-4, "ftol": 1e-8})
    if best["z"] is None:
        raise HydroqftError(f"worst_case: metric {metric!r} was undefined at every point tried")
    x = b.scale(best["z"])
    return WorstCase({n: float(v) for n, v in zip(names, x, strict=True)}, metric,
                     float(best["value"]), count[0], name)

