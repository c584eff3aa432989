"""Worst-case search: maximize a metric over a parameter box.

The search works in the normalized box ``[0, 1]^d`` (each axis scaled to its
range, points clipped to it).  It is seeded with a sweep: a sweep table given as
``start``, or ``seed_samples`` Latin-hypercube samples run here.  The seeding
samples count as evaluated points, so **the worst case returned is never better
than the worst seeding sample** (by construction: the search only replaces it by
a larger value).

Methods (:data:`SEARCH_METHODS`):

``differential_evolution`` (default)
    scipy's differential evolution, fixed seed, ``updating="deferred"`` (the same
    result whatever the number of workers), its first population the ``n_starts``
    worst seeding samples plus Latin-hypercube points, then a bounded Powell polish
    of the best point found.  A global method: the rig's metrics are not smooth in
    the parameters (dead-band, friction, saturation, the 2 % band's jumps), so a
    local search from a few starts stalls on the first plateau it finds.
``multistart``
    bounded Powell from each of the ``n_starts`` worst seeding samples (or
    Latin-hypercube points without a seeding sweep).

A metric that a run cannot compute (NaN, e.g. a response that never settles) and
a run that fails count as the worst value, ``inf``, as in
:func:`~hydroqft.sweep.runner.summarize`.  The pseudo-metric :data:`LIMIT_RATIO`
is :meth:`PassSpec.limit_ratio <hydroqft.sweep.spec.PassSpec.limit_ratio>`: the
largest ratio of a checked metric to its limit (above 1: the run fails).
The simulations of a generation (and of a seeding sweep) run together in the batched
kernel (:func:`hydroqft.sim.batch.simulate_batch`), threaded over ``workers`` cores.
"""

from __future__ import annotations

import contextlib
import inspect
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from hydroqft._safety import interrupt_in
from hydroqft.errors import HydroqftError
from hydroqft.params.uncertainty import UncertaintyBox
from hydroqft.sweep.samplers import BoxLike, sweep_box
from hydroqft.sweep.spec import PassSpec

__all__ = ["LIMIT_RATIO", "SEARCH_METHODS", "WorstCase", "limit_ratios", "worst_case"]

#: search methods of :func:`worst_case`
SEARCH_METHODS = ("differential_evolution", "multistart")
#: pseudo-metric: the largest ratio of a checked metric to its pass/fail limit
LIMIT_RATIO = "limit_ratio"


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
        Its largest value found, in the metric's unit (e.g. s for ``settling_time``;
        ``inf``: a run that never settled or failed).
    evaluations : int
        Simulations (objective evaluations) run, the seeding samples run here included.
    scenario : str
        Name of the scenario.
    method : str
        One of :data:`SEARCH_METHODS`.
    starts : int
        Seeding samples that started the search (first population members or local
        searches).
    seed_samples : int
        Samples of the seeding sweep (given table or run here).
    sweep_worst : float or None
        The largest metric among the seeding samples (``None``: no seeding sweep);
        ``value >= sweep_worst`` always.
    generations : int
        Differential-evolution generations run (0 for ``multistart``).
    found_by : str
        ``"search"`` or ``"sweep sample N"`` (no point beat the seeding sweep's worst).
    passed : bool or None
        The worst point passes the pass/fail limits (``None`` for a custom objective).
    failed : tuple of str
        The checks it fails.
    wall_time_s : float, s
        Wall time of the search.
    """

    parameters: dict[str, float]
    metric: str
    value: float
    evaluations: int
    scenario: str = ""
    method: str = ""
    starts: int = 0
    seed_samples: int = 0
    sweep_worst: float | None = None
    generations: int = 0
    found_by: str = "search"
    passed: bool | None = None
    failed: tuple[str, ...] = ()
    wall_time_s: float = 0.0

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
            ``{scenario, metric, value, parameters (SI), evaluations, method, starts,
            seed_samples, sweep_worst, generations, found_by, passed, failed,
            wall_time_s (s)}``; a NaN or infinite ``value`` becomes ``None``.
        """
        def num(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else float(v)

        return {"scenario": self.scenario, "metric": self.metric, "value": num(self.value),
                "parameters": self.as_overrides(), "evaluations": self.evaluations,
                "method": self.method, "starts": self.starts,
                "seed_samples": self.seed_samples, "sweep_worst": num(self.sweep_worst),
                "generations": self.generations, "found_by": self.found_by,
                "passed": self.passed, "failed": list(self.failed),
                "wall_time_s": self.wall_time_s}


def limit_ratios(table: pd.DataFrame, spec: PassSpec | None = None) -> np.ndarray:
    """:data:`LIMIT_RATIO` of every row of a sweep table.

    Parameters
    ----------
    table : pandas.DataFrame
        A sweep table (:meth:`SweepResult.to_pandas <hydroqft.sweep.SweepResult.to_pandas>`).
    spec : PassSpec, optional
        The limits (default :class:`PassSpec()`).

    Returns
    -------
    numpy.ndarray
        One ratio per row; ``inf`` for a row whose simulation raised.
    """
    spec = spec or PassSpec()
    fixed = {"sample", "passed", "failed", "error"}
    cols = [c for c in table.columns if c not in fixed]
    out = []
    for rec in table[cols].to_dict("records"):
        out.append(spec.limit_ratio(rec))
    ratios = np.asarray(out, dtype=float)
    if "error" in table.columns:
        ratios[(table["error"].astype(str) != "").to_numpy()] = math.inf
    return ratios


# --------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class _Job:
    scenario: Any
    metric: str
    spec: PassSpec
    names: tuple[str, ...]


def _value(job: _Job, values: Mapping[str, float]) -> float:
    """The metric of one simulation; ``inf`` for NaN or a failed run."""
    from hydroqft.sweep.runner import sample_metrics

    try:
        m = sample_metrics(job.scenario, values)
    except Exception as exc:       # a run that cannot be simulated is a failure: the worst
        return _metric_value(job, exc)
    return _metric_value(job, m)


def _metric_value(job: _Job, m: Mapping[str, Any] | Exception) -> float:
    """The metric of one run's metrics, ``inf`` for NaN or an error (re-raising an
    interrupt)."""
    from hydroqft.sweep.runner import flatten_metrics

    if isinstance(m, Exception):
        interrupt = interrupt_in(m)
        if interrupt is not None:
            raise interrupt from None
        return math.inf
    v = job.spec.limit_ratio(m) if job.metric == LIMIT_RATIO else \
        flatten_metrics(m).get(job.metric, math.nan)
    return math.inf if math.isnan(v) else float(v)


def _batch_values(job: _Job, rows: list[dict[str, float]],
                  threads: int | None = None) -> list[float]:
    """:func:`_value` of many points, simulated together
    (:func:`hydroqft.sweep.runner.batch_metrics`)."""
    from hydroqft.sweep.runner import batch_metrics

    return [_metric_value(job, m)
            for m in batch_metrics(job.scenario, rows, threads=threads)]


class _Evaluator:
    """Evaluates points (SI mappings) one by one or in batches: the simulations of a
    batch run together in the batched kernel, over ``workers`` threads (all of numba's
    when 1); measured faster than a process pool of as many workers
    (``benchmarks/bench_sweep.py``, issue 27)."""

    def __init__(self, one: Callable[[dict[str, float]], float], job: _Job | None,
                 workers: int) -> None:
        self.one, self.job = one, job
        self.threads = workers if workers > 1 else None

    def __enter__(self) -> _Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def batch(self, rows: list[dict[str, float]]) -> list[float]:
        if self.job is not None and len(rows) > 1:
            return _batch_values(self.job, rows, self.threads)
        return [self.one(r) for r in rows]


def _de_rng_kwargs(seed: int | None) -> dict[str, Any]:
    from scipy.optimize import differential_evolution

    if "rng" in inspect.signature(differential_evolution).parameters:
        return {"rng": np.random.default_rng(seed)}
    return {"seed": seed}       # scipy < 1.15


def _positive_int(what: str, v: Any, zero: bool = False) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < (0 if zero else 1):
        raise HydroqftError(f"worst_case: {what} must be a "
                            f"{'non-negative' if zero else 'positive'} integer, got {v!r}")


def _check_arguments(method: str, counts: Mapping[str, int], seed_samples: int,
                     population: int | None) -> None:
    """One-line errors for a bad count or an unknown method."""
    for what, v in counts.items():
        _positive_int(what, v)
    _positive_int("seed_samples", seed_samples, zero=True)
    if population is not None:
        _positive_int("population", population)
    if method not in SEARCH_METHODS:
        raise HydroqftError(f"worst_case: unknown method {method!r}; use one of "
                            f"{', '.join(SEARCH_METHODS)}")


def _objective(scenario: Any, b: UncertaintyBox, metric: str, spec: PassSpec,
               objective: Callable[[dict[str, float]], float] | None
               ) -> tuple[Callable[[dict[str, float]], float], _Job | None, str]:
    """(one-point objective, the simulation job or ``None``, the scenario's name)."""
    if objective is not None:
        name = getattr(scenario, "name", "" if scenario is None else str(scenario))

        def custom(values: dict[str, float]) -> float:
            v = float(objective(values))
            return math.inf if math.isnan(v) else v

        return custom, None, name
    from hydroqft.sweep.runner import check_metric, resolve_scenario, sample_metrics

    sc = resolve_scenario(scenario)
    nominal = {k: float(iv.nominal) for k, iv in b.items()}
    if metric == LIMIT_RATIO:
        sample_metrics(sc, nominal)       # compiles the simulator before any fork
    else:
        check_metric(sc, metric, nominal)
    job = _Job(sc, metric, spec, b.symbols)

    def simulated(values: dict[str, float]) -> float:
        return _value(job, values)

    return simulated, job, sc.name


class _Search:
    """The running maximum over every point evaluated (seeding samples included), in
    the normalized box ``[0, 1]^d``; ``f`` and ``mapper`` are what scipy minimizes."""

    def __init__(self, b: UncertaintyBox, one: Callable[[dict[str, float]], float],
                 ev: _Evaluator) -> None:
        self.b, self.names, self.one, self.ev = b, b.symbols, one, ev
        self.value, self.x, self.by = -math.inf, None, "search"
        self.count = 0

    def si(self, z: np.ndarray) -> dict[str, float]:
        x = self.b.scale(np.clip(np.asarray(z, dtype=float), 0.0, 1.0))
        return {n: float(v) for n, v in zip(self.names, x, strict=True)}

    def record(self, x: dict[str, float], value: float, by: str = "search") -> float:
        if value > self.value:
            self.value, self.x, self.by = value, dict(x), by
        return -value if math.isfinite(value) else -1e300

    def f(self, z: np.ndarray) -> float:
        x = self.si(z)
        self.count += 1
        return self.record(x, self.one(x))

    def mapper(self, _func: Any, zs: Any) -> list[float]:
        zs = [np.asarray(z, dtype=float) for z in zs]
        rows = [self.si(z) for z in zs]
        vals = self.ev.batch(rows)
        self.count += len(rows)
        return [self.record(x, v) for x, v in zip(rows, vals, strict=True)]

    def powell(self, z0: np.ndarray, maxiter: int) -> None:
        """A bounded Powell search from ``z0``."""
        from scipy.optimize import minimize

        minimize(self.f, z0, method="Powell", bounds=[(0.0, 1.0)] * len(self.names),
                 options={"maxfev": maxiter, "xtol": 1e-4, "ftol": 1e-8})


def _seed_from_table(search: _Search, start: pd.DataFrame, metric: str,
                     spec: PassSpec) -> tuple[np.ndarray, np.ndarray]:
    """The seeding samples of a sweep table: (normalized points, metric values)."""
    names = search.names
    if metric == LIMIT_RATIO and metric not in start.columns:
        start = start.assign(**{LIMIT_RATIO: limit_ratios(start, spec)})
    missing = [c for c in (*names, metric) if c not in start.columns]
    if missing:
        raise HydroqftError(f"worst_case: start table lacks {', '.join(missing)}")
    seed_x = start[list(names)].to_numpy(dtype=float)
    seed_v = start[metric].to_numpy(dtype=float).copy()
    if "error" in start.columns:
        seed_v[(start["error"].astype(str) != "").to_numpy()] = math.inf
    seed_v[np.isnan(seed_v)] = math.inf
    labels = (start["sample"].to_numpy() if "sample" in start.columns
              else np.arange(len(start)))
    for x, v, lab in zip(seed_x, seed_v, labels, strict=True):
        search.record(dict(zip(names, (float(c) for c in x), strict=True)), float(v),
                      f"sweep sample {int(lab)}")
    return np.clip(search.b.unscale(seed_x), 0.0, 1.0), seed_v


def _seed_by_sampling(search: _Search, n: int, seed: int | None) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """``n`` Latin-hypercube seeding samples run here: (normalized points, values)."""
    seed_z = UncertaintyBox.unit(search.names).lhs(n, seed).values
    rows = [search.si(z) for z in seed_z]
    seed_v = np.asarray(search.ev.batch(rows), dtype=float)
    search.count += len(rows)
    for i, (x, v) in enumerate(zip(rows, seed_v, strict=True)):
        search.record(x, float(v), f"sweep sample {i}")
    return seed_z, seed_v


def _differential_evolution(search: _Search, starts: np.ndarray, *, generations: int,
                            population: int | None, maxiter: int,
                            seed: int | None) -> tuple[int, int]:
    """Differential evolution from ``starts`` plus LHS points, then a Powell polish of
    the best point; returns (generations run, starts used)."""
    from scipy.optimize import differential_evolution

    names = search.names
    d = len(names)
    pop = max(5, population or max(10, 2 * d))
    fill = pop - min(len(starts), pop)
    init = np.vstack([starts[:pop], UncertaintyBox.unit(names).lhs(
        fill, None if seed is None else seed + 1).values if fill else np.empty((0, d))])
    with _warnings_off():
        res = differential_evolution(
            search.f, [(0.0, 1.0)] * d, init=init, maxiter=generations, polish=False,
            tol=0.0, updating="deferred", workers=search.mapper, **_de_rng_kwargs(seed))
    if search.x is not None:
        z0 = np.clip(search.b.unscale(np.array([search.x[n] for n in names])), 0.0, 1.0)
        search.powell(z0, maxiter)
    return int(res.nit), min(len(starts), pop)


def _multistart(search: _Search, starts: np.ndarray, *, n_starts: int, maxiter: int,
                seed: int | None) -> int:
    """Bounded Powell from each start (LHS points without any); returns starts used."""
    if not len(starts):
        starts = UncertaintyBox.unit(search.names).lhs(n_starts, seed).values
        for z0 in starts:
            search.f(z0)
    for z0 in starts:
        search.powell(z0, maxiter)
    return len(starts)


def _verdict(job: _Job | None, spec: PassSpec,
             x: dict[str, float]) -> tuple[bool | None, tuple[str, ...]]:
    """(passes, failed checks) of the simulated worst point (``None`` for a custom
    objective)."""
    if job is None:
        return None, ()
    from hydroqft.sweep.runner import sample_metrics

    try:
        fails = spec.failures(sample_metrics(job.scenario, x))
    except Exception as exc:
        interrupt = interrupt_in(exc)
        if interrupt is not None:
            raise interrupt from None
        fails = ["error"]
    return not fails, tuple(fails)


def worst_case(scenario: Any, box: BoxLike, metric: str = "settling_time", *,
               start: pd.DataFrame | None = None, seed_samples: int = 0,
               method: str = "differential_evolution", n_starts: int = 3,
               maxiter: int = 200, generations: int = 15, population: int | None = None,
               seed: int | None = 0, workers: int = 1, spec: PassSpec | None = None,
               objective: Callable[[dict[str, float]], float] | None = None) -> WorstCase:
    """Largest value of ``metric`` over ``box`` for the scenario's first run.

    Parameters
    ----------
    scenario : str, Path or Scenario
        Scenario to simulate (ignored when ``objective`` is given, except for its name).
    box : dict symbol -> (low, high), UncertaintyBox or box name
        Search region (SI).
    metric : str
        Metric to maximize (a column of the sweep table) or :data:`LIMIT_RATIO`.
    start : DataFrame, optional
        A sweep table of the same scenario and box: its rows are the seeding samples.
    seed_samples : int
        Without ``start``: Latin-hypercube samples (seed ``seed``) run first as the
        seeding sweep (0: none).
    method : str
        One of :data:`SEARCH_METHODS` (see the module docstring).
    n_starts : int
        Worst seeding samples that start the search (population members or local
        searches).
    maxiter : int
        Objective evaluations allowed per local search (the polish after
        differential evolution, or each multistart search).
    generations : int
        Most differential-evolution generations.
    population : int, optional
        Differential-evolution population (default ``max(10, 2 d)`` for ``d``
        parameters; at least 5).
    seed : int or None
        Seed of the Latin-hypercube points and of differential evolution.
    workers : int
        Threads of the batched kernel that simulates a seeding sweep and each
        generation (1: all of numba's threads, ``NUMBA_NUM_THREADS``); a custom
        ``objective`` is evaluated point by point.
    spec : PassSpec, optional
        Pass/fail limits of :data:`LIMIT_RATIO` and of the verdict at the worst point
        (default :class:`PassSpec()`).
    objective : callable, optional
        ``f(values: dict) -> float`` to maximize instead of simulating (for tests or
        custom metrics); NaN counts as ``inf``.

    Returns
    -------
    WorstCase
        The largest-metric parameter set found, never better than the worst seeding
        sample, with the method, evaluations and starts.

    Raises
    ------
    HydroqftError
        An unknown method or metric, a bad count, or a start table without the
        parameters or the metric.
    """
    t0 = time.perf_counter()
    b = sweep_box(box, check_parameters=objective is None)
    _check_arguments(method, {"n_starts": n_starts, "maxiter": maxiter,
                              "generations": generations, "workers": workers},
                     seed_samples, population)
    spec = spec or PassSpec()
    one, job, name = _objective(scenario, b, metric, spec, objective)
    with _Evaluator(one, job, workers) as ev:
        search = _Search(b, one, ev)
        seed_z, seed_v = np.empty((0, len(b.symbols))), np.empty(0)
        if start is not None and len(start):
            seed_z, seed_v = _seed_from_table(search, start, metric, spec)
        elif seed_samples:
            seed_z, seed_v = _seed_by_sampling(search, seed_samples, seed)
        starts = seed_z[np.argsort(-seed_v, kind="stable")[:n_starts]]
        gens = 0
        if method == "differential_evolution":
            gens, n_used = _differential_evolution(
                search, starts, generations=generations, population=population,
                maxiter=maxiter, seed=seed)
        else:
            n_used = _multistart(search, starts, n_starts=n_starts, maxiter=maxiter,
                                 seed=seed)
    if search.x is None:
        raise HydroqftError(f"worst_case: no point evaluated for metric {metric!r}")
    passed, failed = _verdict(job, spec, search.x)
    n_seed = len(seed_v)
    return WorstCase(dict(search.x), metric, float(search.value), search.count, name,
                     method=method, starts=int(n_used), seed_samples=int(n_seed),
                     sweep_worst=float(np.max(seed_v)) if n_seed else None,
                     generations=gens, found_by=search.by, passed=passed, failed=failed,
                     wall_time_s=time.perf_counter() - t0)


@contextlib.contextmanager
def _warnings_off() -> Any:
    """Silence scipy's notes that ``workers`` and ``updating`` interact (by design)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield
