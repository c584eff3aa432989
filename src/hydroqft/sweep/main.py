"""Entry point for the ``hydroqft sweep`` command (wired by the CLI)."""

from __future__ import annotations

import io
from dataclasses import replace
from pathlib import Path
from typing import Any

from hydroqft import budget
from hydroqft._io import atomic_write_bytes, atomic_write_json
from hydroqft._safety import output_lock
from hydroqft.sweep.runner import DEFAULT_CHUNK_SIZE, SweepResult, resolve_scenario, run_sweep
from hydroqft.sweep.spec import PassSpec

__all__ = ["DEFAULT_MAX_TIME", "RK4_STEPS_PER_SECOND", "ROW_COLUMNS", "check_sweep_budget",
           "sweep_main"]

#: default budget of a sweep's estimated wall time, s (24 h; ``--max-time`` raises it)
DEFAULT_MAX_TIME = 86400.0
#: an upper bound of one core's rate in estimated RK4 steps (:func:`hydroqft.sim.cost
#: .estimate_cost` over-counts the steps a run takes), so the time estimate is a lower one
RK4_STEPS_PER_SECOND = 1e7
#: columns of one sample's row besides its parameters (metrics, flags), for the estimate
ROW_COLUMNS = 40
#: rows held at once: the sample matrix, the results table and its sorted copy
ROW_COPIES = 3


def _sample_count(samples: int, method: str, dims: int) -> float:
    """How many points ``sample_box`` makes: ``samples`` (``n^d`` for a grid, ``2^d`` for
    the vertices)."""
    if method == "grid":
        return float(samples) ** dims
    if method == "vertices":
        return 2.0 ** dims
    return float(samples)


def check_sweep_budget(scenario: Any, box: Any, samples: int, method: str = "lhs",
                       workers: int = 1, *, max_memory: float = budget.DEFAULT_MEMORY_BUDGET,
                       max_time: float = DEFAULT_MAX_TIME, what: str = "sweep",
                       flag: str = "--samples", repeats: int = 1) -> Any:
    """Refuse a sweep whose memory or time is over budget, before it samples anything.

    The memory is ``points x (parameters + ROW_COLUMNS) x 8 B x ROW_COPIES``; the time
    ``points x rk4_steps / (RK4_STEPS_PER_SECOND x workers)``, with the first run's
    estimated RK4 steps (:func:`hydroqft.sim.closed_loop.run_cost`).

    Parameters
    ----------
    scenario : str, Path or Scenario
        What each sample runs.
    box : box name, file, mapping or UncertaintyBox
        The box swept.
    samples : int
        ``--samples`` (points, or points per axis for ``grid``).
    method : str
        The sampler.
    workers : int
        Local processes sharing the runs.
    max_memory : float, bytes
        Memory budget (``--max-memory``).
    max_time : float, s
        Budget of the estimated wall time (``--max-time``).
    what, flag : str
        The request and its count flag, in the messages.
    repeats : int, default 1
        Sweeps of that size run one after the other (the rounds of a rig design): the
        time counts them all, the memory one.

    Returns
    -------
    Scenario
        The resolved scenario.

    Raises
    ------
    hydroqft.budget.LimitError
        One line with the estimate, the limit and the flag that raises it.
    """
    from hydroqft.sim.closed_loop import run_cost
    from hydroqft.sweep.samplers import sweep_box

    sc = resolve_scenario(scenario)
    dims = len(sweep_box(box))
    most = budget.limit("sweep --samples").high
    samples = budget.check_count(flag, samples, most, low=1)
    points = _sample_count(samples, method, dims)
    if points > most:
        raise budget.LimitError(f"{what}: {method} of {flag} {samples} over {dims} parameters "
                                f"is {points:.3g} points, over the limit of {most:.0f}")
    budget.check_memory(f"{what} of {points:.3g} samples",
                        budget.estimate_bytes(points, dims + ROW_COLUMNS, copies=ROW_COPIES),
                        max_memory)
    seconds = repeats * points * run_cost(sc.runs[0][1]).rk4_steps / (RK4_STEPS_PER_SECOND
                                                             * max(workers, 1))
    budget.check_work(f"{what} of {repeats} x {points:.3g} samples", seconds, max_time,
                      "s of estimated wall time", "--max-time")
    return sc


def sweep_main(scenario: Any, samples: int = 1000, method: str = "lhs", seed: int | None = 0,
               workers: int = 1, scheduler: str | None = None, out: str | Path | None = None,
               resume: bool = False, json: bool = False, *, box: Any = "4.2",
               metric: str | None = None, chunk_size: int = DEFAULT_CHUNK_SIZE,
               spec: PassSpec | None = None, plots: bool = False,
               max_memory: float = budget.DEFAULT_MEMORY_BUDGET,
               max_time: float = DEFAULT_MAX_TIME) -> SweepResult:
    """Run a sweep, write its summary (and plots) under ``out``; returns the
    :class:`~hydroqft.sweep.runner.SweepResult`.

    Its :meth:`~hydroqft.sweep.runner.SweepResult.to_json` is the payload of
    ``hydroqft sweep --json`` and of ``out/summary.json``: ``samples``, ``passed``,
    ``pass_rate``, ``worst`` (sample index, metric, value, parameters), ``files``
    (written under ``out``: manifest, chunks, ``results.parquet``, plots,
    ``summary.json``), ``wall_time_s`` and the chunk counts. Bad input, an
    unreachable scheduler or an unusable ``out`` raise
    :class:`~hydroqft.errors.HydroqftError` (one-line message) before any work.
    ``json`` only turns the progress bar off (the caller prints the payload);
    otherwise the bar shows when stderr is a terminal.  The memory and time the sweep
    implies are checked first (:func:`check_sweep_budget`, `max_memory` bytes and
    `max_time` seconds).
    """
    check_sweep_budget(scenario, box, samples, method, workers,
                       max_memory=max_memory, max_time=max_time)
    if out is None:
        return _sweep(scenario, samples, method, seed, workers, scheduler, None, resume, json,
                      box, metric, chunk_size, spec, plots)
    with output_lock(out, "sweep"):  # the plots and summary.json too, not only the chunks
        return _sweep(scenario, samples, method, seed, workers, scheduler, out, resume, json,
                      box, metric, chunk_size, spec, plots)


def _sweep(scenario: Any, samples: int, method: str, seed: int | None, workers: int,
           scheduler: str | None, out: str | Path | None, resume: bool, json: bool, box: Any,
           metric: str | None, chunk_size: int, spec: PassSpec | None,
           plots: bool) -> SweepResult:
    result = run_sweep(scenario, box, samples, method, seed, workers=workers,
                       scheduler=scheduler, out_dir=out, resume=resume, chunk_size=chunk_size,
                       spec=spec, progress=False if json else None, metric=metric)
    summary = result.summary()
    files = list(result.files)
    if out is not None:
        out = Path(out)
        if plots:
            m = summary["worst"]["metric"] if summary["worst"] else None
            figs = {"histograms.png": result.plot("histograms")}
            if m is not None and len(result.names) >= 2:
                figs["pass_fail.png"] = result.plot("pass_fail", metric=m)
            for name, fig in figs.items():
                buf = io.BytesIO()
                fig.savefig(buf, format="png", dpi=120)
                atomic_write_bytes(out / name, buf.getvalue())
                files.append(str(out / name))
        files.append(str(out / "summary.json"))
    result = replace(result, files=tuple(files))
    if out is not None:
        atomic_write_json(out / "summary.json", result.to_json())
    return result
