"""Batch runner: simulate a scenario at every sample of a parameter box.

Every sample takes the *first* run of the scenario, overrides the sampled
parameters (``ActuatorParameters.with_overrides``), simulates it and computes the
same metrics as :func:`hydroqft.sim.runner.run_metrics_for` (less the
non-deterministic ``wall_time_s``), plus ``passed`` against a :class:`PassSpec`.

Samples are cut into chunks of ``chunk_size`` consecutive samples.  A chunk runs
in-process (``workers=1``), in a pool of local processes (``workers=K``, each
worker compiles the simulator once), or on a dask.distributed cluster
(``scheduler="tcp://host:port"``).  With ``out_dir`` every finished chunk is
written at once, atomically, to ``out_dir/chunk-00012.parquet`` next to a
manifest ``sweep.json``; ``resume=True`` keeps the chunks already on disk and
computes only the others.  The final table (also ``results.parquet``) is the
concatenation of all chunks sorted by sample index: it is the same whatever the
execution mode, chunk size or interruption history.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from hydroqft._display import fmt, html_table, qty, short_repr
from hydroqft._io import atomic_write_bytes, atomic_write_json, json_ready
from hydroqft._safety import (
    clean_leftovers,
    content_sha256,
    in_background,
    interrupt_in,
    output_lock,
    start_child,
)
from hydroqft.errors import HydroqftError
from hydroqft.progress import progress_bar
from hydroqft.sweep.samplers import BoxLike, sample_box, sweep_box
from hydroqft.sweep.spec import PassSpec

__all__ = ["DEFAULT_CHUNK_SIZE", "SweepResult", "batch_metrics", "check_metric",
           "flatten_metrics", "resolve_scenario", "run_samples", "run_sweep", "sample_metrics",
           "sample_setup", "summarize"]

DEFAULT_CHUNK_SIZE = 250
#: Seconds to wait for a dask scheduler before giving up.
SCHEDULER_TIMEOUT_S = 5.0
MANIFEST = "sweep.json"
RESULTS = "results.parquet"
_FORMAT = "hydroqft-sweep/1"


# ------------------------------------------------------------------ one sample
_ENVELOPES: dict[tuple, dict[str, np.ndarray] | None] = {}


def resolve_scenario(scenario: Any) -> Any:
    """The scenario to sweep: a :class:`~hydroqft.sim.scenario.Scenario` as it is, a
    built-in scenario name or a scenario file loaded with
    :func:`~hydroqft.sim.scenario.load_scenario`.

    Parameters
    ----------
    scenario : str, Path or Scenario

    Returns
    -------
    Scenario
    """
    from hydroqft.sim.scenario import Scenario, load_scenario

    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str | Path):
        return load_scenario(scenario)
    raise HydroqftError(f"expected a scenario name, path or Scenario, got "
                        f"{type(scenario).__name__}")


def _run_metrics(scenario: Any, res: Any) -> dict[str, Any]:
    """``run_metrics_for`` with the (parameter-independent) Tu/Tl envelope cached."""
    from hydroqft.sim import metrics as M
    from hydroqft.sim.runner import run_metrics_for, scenario_envelope

    setup = res.setup
    if not scenario.envelope:
        out = run_metrics_for(scenario, res)
    else:
        out = run_metrics_for(replace(scenario, envelope=False), res)
        if len(setup.schedule) == 1 and setup.control in ("force", "position"):
            seg, t = setup.schedule[0], res.t
            key = (scenario.name, setup.control, seg.start, seg.force, seg.position,
                   setup.initial_position, t.size, float(t[0]), float(t[-1]))
            if key not in _ENVELOPES:
                _ENVELOPES[key] = scenario_envelope(scenario, res)
            env = _ENVELOPES[key]
            if env is not None:
                y = res["f"] if setup.control == "force" else res["x"]
                v = M.envelope_violation(t, y, env.lower, env.upper)
                out["envelope_above"] = v["max_above"]
                out["envelope_below"] = v["max_below"]
    out.pop("wall_time_s", None)
    return out


def sample_setup(scenario: Any, overrides: Mapping[str, float]) -> Any:
    """The scenario's first run with ``overrides`` (symbol -> SI value; the supply drop
    :data:`~hydroqft.sweep.samplers.SUPPLY_DROP` ramps p_s down over the run).

    Parameters
    ----------
    scenario : str, Path or Scenario
    overrides : mapping of str to float

    Returns
    -------
    RigSetup
    """
    from hydroqft.sim.profiles import Profile
    from hydroqft.sweep.samplers import SUPPLY_DROP

    scenario = resolve_scenario(scenario)
    _, setup = scenario.runs[0]
    values = {k: float(v) for k, v in overrides.items()}
    drop = values.pop(SUPPLY_DROP, None)
    params = setup.params.with_overrides(**values)
    setup = replace(setup, params=params)
    if drop is not None:
        # time variation of the supply during the run: p_s ramps down by `drop`
        p0 = params.supply_pressure
        setup = replace(setup, supply="profile",
                        supply_profile=Profile([0.0, setup.duration], [p0, p0 * (1 - drop)]))
    return setup


def sample_metrics(scenario: Any, overrides: Mapping[str, float]) -> dict[str, Any]:
    """Metrics of the scenario's first run with ``overrides`` (symbol -> SI value)."""
    from hydroqft.sim.closed_loop import simulate

    scenario = resolve_scenario(scenario)
    return _run_metrics(scenario, simulate(sample_setup(scenario, overrides)))


def batch_metrics(scenario: Any, rows: Sequence[Mapping[str, float]], *,
                  threads: int | None = None) -> list[dict[str, Any] | Exception]:
    """:func:`sample_metrics` of many parameter points, the runs simulated together in
    one compiled call (:func:`hydroqft.sim.batch.simulate_batch`: bit-identical runs).

    Parameters
    ----------
    scenario : str, Path or Scenario
    rows : sequence of mapping of str to float
        Parameter points (symbol -> SI value).
    threads : int, optional
        Threads of the batched kernel (default: all of numba's).

    Returns
    -------
    list of dict or Exception
        Per row, in order: its metrics, or the error its run raised (the other rows
        go on).
    """
    from hydroqft.sim.batch import runs_per_call, simulate_batch

    scenario = resolve_scenario(scenario)
    out: list[Any] = [None] * len(rows)
    setups, where = [], []
    for i, row in enumerate(rows):
        try:
            setups.append(sample_setup(scenario, row))
        except Exception as exc:     # a point that cannot be set up fails alone
            out[i] = exc
            continue
        where.append(i)
    # one kernel call's worth at a time: the records of a slice are dropped once measured
    step = runs_per_call(setups[0].n_samples) if setups else 1
    for j in range(0, len(setups), step):
        results = simulate_batch(setups[j:j + step], threads=threads)
        for i, res in zip(where[j:j + step], results, strict=True):
            if isinstance(res, Exception):
                out[i] = res
                continue
            try:
                out[i] = _run_metrics(scenario, res)
            except Exception as exc:
                out[i] = exc
    return out


def _scalar(v: Any) -> float | None:
    if v is None:
        return math.nan
    if isinstance(v, bool | int | float | np.number):
        return float(v)
    return None


def flatten_metrics(metrics: Mapping[str, Any]) -> dict[str, float]:
    """One run's metrics as the flat scalar columns of a sweep table.

    Parameters
    ----------
    metrics : mapping
        Metrics of one run (:func:`hydroqft.sim.runner.run_metrics_for`).

    Returns
    -------
    dict of str to float
        Every scalar metric (bools and ints as floats, None as NaN); the per-step
        metrics of a schedule become ``step1_<name>``, ``step2_<name>``, ...; lists
        and other non-scalars are left out.
    """
    out: dict[str, float] = {}
    for key, v in metrics.items():
        if key == "steps" and isinstance(v, list):
            for i, step in enumerate(v, 1):
                for k2, v2 in step.items():
                    s = _scalar(v2)
                    if s is not None:
                        out[f"step{i}_{k2}"] = s
            continue
        s = _scalar(v)
        if s is not None:
            out[key] = s
    return out


@dataclass(frozen=True)
class _Job:
    scenario: Any
    names: tuple[str, ...]
    spec: PassSpec


def _run_chunk(job: _Job, start: int, values: np.ndarray,
               threads: int | None = None) -> pd.DataFrame:
    values = np.asarray(values, dtype=float)
    points = [dict(zip(job.names, (float(x) for x in row), strict=True)) for row in values]
    rows = []
    for i, (overrides, m) in enumerate(zip(points, batch_metrics(job.scenario, points,
                                                                 threads=threads),
                                           strict=True)):
        rec: dict[str, Any] = {"sample": start + i, **overrides}
        if isinstance(m, Exception):  # a sample that cannot be simulated fails, the sweep goes on
            interrupt = interrupt_in(m)   # Ctrl-C inside compiled code: not a failed sample
            if interrupt is not None:
                raise interrupt from None
            rec.update(passed=False, failed="error", error=f"{type(m).__name__}: {m}")
        else:
            fails = job.spec.failures(m)
            rec.update(flatten_metrics(m))
            rec.update(passed=not fails, failed=";".join(fails), error="")
        rows.append(rec)
    return _canonical(pd.DataFrame(rows), job.names)


def _canonical(df: pd.DataFrame, names: Sequence[str]) -> pd.DataFrame:
    """Fixed column order and dtypes, so every execution mode gives the same table."""
    fixed = ["sample", *names, "passed", "failed", "error"]
    metrics = sorted(c for c in df.columns if c not in fixed)
    for c in fixed:
        if c not in df.columns:
            df[c] = "" if c in ("failed", "error") else math.nan
    df = df[["sample", *names, *metrics, "passed", "failed", "error"]].copy()
    df["sample"] = df["sample"].astype("int64")
    for c in (*names, *metrics):
        df[c] = df[c].astype("float64")
    df["passed"] = df["passed"].astype(bool)
    for c in ("failed", "error"):
        df[c] = df[c].fillna("").astype(str)
    return df.sort_values("sample", kind="stable").reset_index(drop=True)


# ---------------------------------------------------------------- execution
_WORKER_JOB: _Job | None = None


def _init_worker(job: _Job, parent_pid: int) -> None:
    """Worker start (:func:`~hydroqft._safety.start_child`: numba's lock of its own, die
    with the parent, Ctrl-C and SIGTERM left to it), keep the job."""
    global _WORKER_JOB

    start_child(parent_pid)
    _WORKER_JOB = job


def _worker_chunk(start: int, values: np.ndarray) -> pd.DataFrame:
    assert _WORKER_JOB is not None
    return _run_chunk(_WORKER_JOB, start, values, threads=1)   # the pool has the cores


Chunk = tuple[int, int, np.ndarray]  # (chunk id, first sample index, values)
Done = Callable[[int, pd.DataFrame], None]


def _execute_inprocess(job: _Job, chunks: list[Chunk], done: Done) -> None:
    for cid, start, values in chunks:
        done(cid, _run_chunk(job, start, values))


def _start_method() -> str:
    """fork (Linux, no other threads) starts workers with hydroqft already imported; spawn
    is the safe choice elsewhere (macOS, Windows, or threads that fork could corrupt)."""
    return "fork" if sys.platform == "linux" and threading.active_count() == 1 else "spawn"


def _stop_workers(pool: Any) -> None:
    """Kill the pool's worker processes now (not after their current chunk)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.kill()
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.join(5.0)


def _warm_serial_kernel(job: _Job, first: np.ndarray) -> None:
    """Compile (or load from numba's cache) the workers' batched kernel here, before the
    fork, so that every forked worker inherits it instead of loading it again: a
    two-sample run of the first point."""
    from hydroqft.sim.batch import simulate_batch

    with contextlib.suppress(Exception):   # a failing point fails in its worker, as before
        setup = sample_setup(job.scenario, dict(zip(job.names, map(float, first), strict=True)))
        simulate_batch([replace(setup, duration=setup.period)], threads=1)


def _execute_processes(job: _Job, chunks: list[Chunk], workers: int, done: Done,
                       method: str = "spawn") -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context(method)
    if method == "fork" and chunks:
        _warm_serial_kernel(job, chunks[0][2][0])
    attempts = {c[0]: 0 for c in chunks}
    pending = list(chunks)
    while pending:
        failed: list[Chunk] = []
        pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=ctx,
                                   initializer=_init_worker, initargs=(job, os.getpid()))
        try:
            futures = {pool.submit(_worker_chunk, start, values): (cid, start, values)
                       for cid, start, values in pending}
            for fut in as_completed(futures):
                chunk = futures[fut]
                try:
                    df = fut.result()
                except BrokenProcessPool:
                    failed.append(chunk)
                    continue
                done(chunk[0], df)
        except BaseException:
            _stop_workers(pool)
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
        for cid, _, _ in failed:
            attempts[cid] += 1
            if attempts[cid] > 1:
                raise HydroqftError(f"sweep chunk {cid} failed twice: a worker process died "
                                    "(out of memory?)")
        pending = sorted(failed, key=lambda c: c[0])


def _connect(scheduler: Any) -> Any:
    try:
        from distributed import Client
    except ImportError:
        raise HydroqftError("a dask scheduler needs dask: pip install 'hydroqft[dask]'"
                            ) from None
    if isinstance(scheduler, Client):
        return scheduler
    try:
        return Client(scheduler, timeout=SCHEDULER_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise HydroqftError(f"cannot reach dask scheduler {scheduler!r} within "
                            f"{SCHEDULER_TIMEOUT_S:g} s: {msg}") from None


def _execute_dask(job: _Job, chunks: list[Chunk], client: Any, done: Done) -> None:
    from distributed import as_completed

    if not chunks:
        return
    with client.as_current():
        job_future = client.scatter(job, broadcast=True)
        futures = {client.submit(_run_chunk, job_future, start, values, retries=2,
                                 pure=False): cid for cid, start, values in chunks}
        try:
            for fut in as_completed(list(futures)):
                done(futures[fut], fut.result())
        except BaseException:
            client.cancel(list(futures))
            raise


# ----------------------------------------------------------------- the sweep
@dataclass(frozen=True)
class SweepResult:
    """A finished sweep (what :func:`run_sweep` and :func:`run_samples` return).

    Attributes
    ----------
    table : pandas.DataFrame
        One row per sample, sorted by ``sample``: the parameters (SI units), every scalar
        metric, ``passed``, ``failed`` and ``error`` (see :func:`run_sweep`).
    names : tuple of str
        The swept parameters (columns of ``table``).
    files : tuple of str
        Files written (manifest, chunks, ``results.parquet``; plots and ``summary.json``
        for :func:`~hydroqft.sweep.main.sweep_main`).
    wall_time_s : float, s
        Wall time of the sweep.
    computed_chunks, resumed_chunks : int
        Chunks simulated in this call, and kept from an earlier one (``resume``).
    metric : str, optional
        The metric that ranks the worst sample in :meth:`summary` (default
        ``settling_time`` when the table has it).
    """

    table: pd.DataFrame = field(repr=False)
    names: tuple[str, ...]
    files: tuple[str, ...] = ()
    wall_time_s: float = 0.0
    computed_chunks: int = 0
    resumed_chunks: int = 0
    metric: str | None = None

    def to_pandas(self) -> pd.DataFrame:
        """The sweep table (a copy; the same as ``results.parquet``)."""
        return self.table.copy()

    def __repr__(self) -> str:
        js = self.summary()
        worst = js.get("worst") or {}
        items: list[tuple[str, Any]] = [("parameters", ", ".join(self.names)),
                                        ("wall_time", qty(self.wall_time_s, "s")),
                                        ("files", len(self.files))]
        if worst:
            items.insert(0, ("worst", f"sample {worst['sample']} {worst['metric']} = "
                                      f"{fmt(worst['value'])}"))
        rate = js["pass_rate"]
        return short_repr(type(self).__name__, f"{js['samples']} samples, {js['passed']} "
                          f"passed ({fmt(100 * rate)} %)", items)

    def _repr_html_(self) -> str:
        return html_table(self)

    def summary(self) -> dict[str, Any]:
        """Samples, passed, pass rate and the worst sample (:func:`summarize`)."""
        return summarize(self.table, self.metric, self.names)

    def to_json(self) -> dict[str, Any]:
        """:meth:`summary` plus ``files``, ``wall_time_s`` and the chunk counts, JSON-safe
        (NaN/inf as None): the payload of ``hydroqft sweep --json`` and ``summary.json``."""
        return json_ready({**self.summary(), "files": list(self.files),
                       "wall_time_s": self.wall_time_s,
                       "computed_chunks": self.computed_chunks,
                       "resumed_chunks": self.resumed_chunks})

    def summary_lines(self) -> list[str]:
        """The text ``hydroqft sweep`` prints: samples, passed, pass rate (%) and wall time
        (s); the worst sample (its metric, value and parameters, SI units); the files.

        Returns
        -------
        list of str
            One line each, from :meth:`to_json` (the values ``--json`` prints).
        """
        js = self.to_json()
        worst = js.get("worst") or {}
        lines = [f"{js['samples']} samples, {js['passed']} passed "
                 f"({100 * js['pass_rate']:.1f} %) in {js['wall_time_s']:.1f} s"]
        if worst:
            lines.append(f"worst: sample {worst.get('sample')} {worst.get('metric')} = "
                         f"{worst.get('value')}  {worst.get('parameters')}")
        return lines + [f"wrote {f}" for f in js.get("files", [])]

    def plot(self, kind: str = "histograms", *, metric: str | None = None,
             ax: Any = None) -> Any:
        """A figure of the sweep via :mod:`hydroqft.plotting.sweep`.

        Parameters
        ----------
        kind : {"histograms", "pass_fail", "metric_vs_parameters"}
            Histograms of every varying metric; the pass/fail map on the two parameters
            most correlated with ``metric``; or ``metric`` against each parameter.
        metric : str, optional
            For ``pass_fail`` and ``metric_vs_parameters`` (default: the worst-ranking
            metric of :meth:`summary`).
        ax : matplotlib.axes.Axes, optional
            Axes to draw into (``histograms``: one per metric; ``pass_fail``: one).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from hydroqft.plotting import sweep as figures

        if kind == "histograms":
            return figures.plot_histograms(self.table, ax=ax)
        if kind not in ("pass_fail", "metric_vs_parameters"):
            raise HydroqftError(f"unknown sweep plot {kind!r}; use histograms, pass_fail or "
                                "metric_vs_parameters")
        if metric is None:
            worst = self.summary()["worst"]
            if worst is None:
                raise HydroqftError("no metric to rank by; pass metric=NAME")
            metric = worst["metric"]
        if kind == "pass_fail":
            from hydroqft.sweep.influence import influence

            top = list(influence(self.table, metric, self.names).index[:2])
            return figures.plot_pass_fail_map(self.table, top, metric=metric, ax=ax)
        return figures.plot_metric_vs_parameters(self.table, metric, self.names, ax=ax)


def _chunk_path(out_dir: Path, cid: int) -> Path:
    return out_dir / f"chunk-{cid:05d}.parquet"


def _read_chunk(path: Path, start: int, n: int) -> pd.DataFrame | None:
    try:
        df = pd.read_parquet(path)
    except Exception:  # unreadable: compute it again
        return None
    if len(df) != n or "sample" not in df or int(df["sample"].min()) != start:
        return None
    return df


def run_samples(scenario: Any, names: Sequence[str], values: np.ndarray, *,
                spec: PassSpec | None = None, workers: int = 1, scheduler: Any = None,
                out_dir: str | Path | None = None, resume: bool = False,
                chunk_size: int = DEFAULT_CHUNK_SIZE, progress: bool | None = None,
                manifest: Mapping[str, Any] | None = None,
                metric: str | None = None) -> SweepResult:
    """Simulate the given samples (``values`` is ``(N, len(names))``); see :func:`run_sweep`."""
    t0 = time.perf_counter()
    scenario = resolve_scenario(scenario)
    names = tuple(names)
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or values.shape[1] != len(names):
        raise HydroqftError(f"samples must be an (N, {len(names)}) array, got {values.shape}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise HydroqftError(f"workers must be a positive integer, got {workers!r}")
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise HydroqftError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    if resume and out_dir is None:
        raise HydroqftError("resume needs an output directory")
    if scheduler is not None and workers != 1:
        raise HydroqftError("give either workers (local processes) or a dask scheduler")
    spec = spec or PassSpec()
    job = _Job(scenario, names, spec)
    n = len(values)
    chunks: list[Chunk] = [(cid, s, values[s:s + chunk_size])
                           for cid, s in enumerate(range(0, n, chunk_size))]

    # connect first: an unreachable scheduler must leave nothing behind
    if out_dir is not None and Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise HydroqftError(f"output path {out_dir} exists and is not a directory")
    client = _connect(scheduler) if scheduler is not None else None
    own_client = client is not None and client is not scheduler
    try:
        if metric is not None:      # before any sample runs: a bad name fails at once
            check_metric(scenario, metric, dict(zip(names, values[0], strict=True)) if n
                         else {})
        with output_lock(out_dir, "sweep") if out_dir is not None else contextlib.nullcontext():
            return _run(job, chunks, values, workers, client, out_dir, resume, chunk_size,
                        progress, manifest, t0, metric)
    finally:
        if own_client:
            client.close()


def check_metric(scenario: Any, metric: str, overrides: Mapping[str, float] | None = None
                 ) -> None:
    """Refuse, before a sweep runs, a ranking metric that its table will not have.

    The metric names come from one dry evaluation of the scenario (at ``overrides``,
    the first sample); when that run itself fails the check is left to the end of the
    sweep (:func:`summarize`).

    Parameters
    ----------
    scenario : str, Path or Scenario
        The swept scenario.
    metric : str
        The metric that is to rank the worst sample.
    overrides : mapping of str to float, optional
        Parameter values (SI) of the dry run.

    Raises
    ------
    HydroqftError
        No such metric; the message lists the scenario's metrics.
    """
    scenario = resolve_scenario(scenario)
    if metric in ("sample", "passed", "failed", "error"):
        raise HydroqftError(f"{metric!r} is a column of the sweep table, not a metric; give "
                            "a metric name with --metric")
    try:
        names = sorted(flatten_metrics(sample_metrics(scenario, overrides or {})))
    except Exception as exc:
        interrupt = interrupt_in(exc)
        if interrupt is not None:
            raise interrupt from None
        return
    if metric not in names:
        raise HydroqftError(f"no metric {metric!r} in sweeps of {scenario.name}; it has "
                            f"{', '.join(names)}")


def _run(job: _Job, chunks: list[Chunk], values: np.ndarray, workers: int, client: Any,
         out_dir: str | Path | None, resume: bool, chunk_size: int, progress: bool | None,
         manifest: Mapping[str, Any] | None, t0: float, metric: str | None) -> SweepResult:
    frames: dict[int, pd.DataFrame] = {}
    files: list[str] = []
    out = Path(out_dir) if out_dir is not None else None
    resumed = 0
    if out is not None:
        clean_leftovers(out)        # temporary files of a killed earlier run
        extra = dict(manifest or {})
        hashes = {"scenario": content_sha256(job.scenario), "spec": content_sha256(job.spec),
                  **extra.pop("content_sha256", {})}
        doc = {"format": _FORMAT, "scenario": job.scenario.name, "parameters": list(job.names),
               "samples": len(values), "chunk_size": chunk_size,
               "samples_sha256": hashlib.sha256(values.tobytes()).hexdigest(),
               "spec": asdict(job.spec), **extra, "content_sha256": hashes}
        mpath = out / MANIFEST
        existing = sorted(out.glob("chunk-*.parquet")) if out.is_dir() else []
        if resume and mpath.exists():
            try:
                old = json.loads(mpath.read_text())
            except (OSError, ValueError):
                raise HydroqftError(f"cannot read {mpath}; cannot resume") from None
            diff = _manifest_diff(old, doc)
            if diff:
                raise HydroqftError(f"{out} holds a different sweep ({'; '.join(diff)} "
                                    f"changed); cannot resume it: choose a new --out, or "
                                    f"delete {out} to start over")
            for cid, start, vals in chunks:
                path = _chunk_path(out, cid)
                if path.exists():
                    df = _read_chunk(path, start, len(vals))
                    if df is not None:
                        frames[cid] = df
            resumed = len(frames)
        elif mpath.exists() or existing:
            raise HydroqftError(f"{out} already holds a sweep; pass resume=True to continue it "
                                "or choose another directory")
        else:
            atomic_write_json(mpath, doc)
    todo = [c for c in chunks if c[0] not in frames]

    start_method = _start_method()  # before tqdm starts its monitor thread
    bar = progress_bar(total=len(values), initial=sum(len(f) for f in frames.values()),
                       desc=f"sweep {job.scenario.name}", unit="run",
                       enabled=progress is not False, smoothing=0.1)

    def done(cid: int, df: pd.DataFrame) -> None:
        if out is not None:
            buf = io.BytesIO()
            df.to_parquet(buf, index=False, engine="pyarrow")
            atomic_write_bytes(_chunk_path(out, cid), buf.getvalue())
        frames[cid] = df
        if bar is not None:
            bar.update(len(df))

    try:
        if client is not None:
            _execute_dask(job, todo, client, done)
        elif workers > 1 and len(todo) > 1 and not in_background():
            _execute_processes(job, todo, workers, done, start_method)
        else:
            _execute_inprocess(job, todo, done)
    except KeyboardInterrupt as exc:
        if out is not None:
            exc.add_note(f"kept {len(frames)} of {len(chunks)} finished chunks and {MANIFEST} "
                         f"in {out}; run the same command with --resume to continue")
        raise
    finally:
        if bar is not None:
            bar.close()

    parts = [frames[c[0]] for c in chunks]
    table = _canonical(pd.concat(parts, ignore_index=True), job.names) if parts else \
        _canonical(pd.DataFrame({"sample": []}), job.names)
    if out is not None:
        files = [str(_chunk_path(out, c[0])) for c in chunks]
        buf = io.BytesIO()
        table.to_parquet(buf, index=False, engine="pyarrow")
        atomic_write_bytes(out / RESULTS, buf.getvalue())
        files = [str(out / MANIFEST), *files, str(out / RESULTS)]
    return SweepResult(table, job.names, tuple(files), time.perf_counter() - t0,
                       computed_chunks=len(todo), resumed_chunks=resumed, metric=metric)


_MANIFEST_LABELS = {
    "format": "file format", "scenario": "scenario name", "parameters": "swept parameters",
    "samples": "number of samples", "chunk_size": "chunk size",
    "samples_sha256": "sampled values", "spec": "pass/fail limits", "method": "method",
    "seed": "seed", "box": "box"}
_CONTENT_LABELS = {"scenario": "scenario content (file, parameters or controllers)",
                   "spec": "pass/fail limits", "box": "box", "sampler": "sampler settings"}


def _manifest_diff(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """What differs between a sweep's manifest on disk and the one of this call."""
    diff = [label for key, label in _MANIFEST_LABELS.items()
            if key in new and old.get(key) != new[key]]
    old_hash = old.get("content_sha256")
    if not isinstance(old_hash, dict):
        return [*diff, "content hash (absent: written by an older hydroqft)"]
    for key, value in new["content_sha256"].items():
        label = _CONTENT_LABELS.get(key, key)
        if old_hash.get(key) != value and label not in diff:
            diff.append(label)
    return diff


def run_sweep(scenario: Any, box: BoxLike, n_samples: int | None = 1000, method: str = "lhs",
              seed: int | None = 0, *, workers: int = 1, scheduler: Any = None,
              out_dir: str | Path | None = None, resume: bool = False,
              chunk_size: int = DEFAULT_CHUNK_SIZE, spec: PassSpec | None = None,
              progress: bool | None = None, metric: str | None = None) -> SweepResult:
    """Sample ``box`` and simulate the scenario's first run at every sample.

    Parameters
    ----------
    scenario : str, Path or Scenario
        Built-in scenario name, scenario file, or a loaded scenario.
    box : dict symbol -> (low, high), UncertaintyBox or box name ("4.2")
        The parameters to vary (SI units).
    n_samples, method, seed
        See :func:`hydroqft.sweep.samplers.sample_box` (``grid``: points per axis).
    workers : int
        1 runs in-process; K > 1 uses K local processes (in-process, on one thread, in
        a :class:`hydroqft._safety.Background` child; the same results).
    scheduler : str or distributed.Client, optional
        Address of a dask.distributed scheduler (``"tcp://host:port"``); an
        unreachable one raises :class:`HydroqftError` within a few seconds, before
        anything is written.  Needs the dask extra (``pip install 'hydroqft[dask]'``);
        without it, a one-line :class:`HydroqftError` says so.
    out_dir : path, optional
        Stream chunks to ``out_dir/chunk-NNNNN.parquet`` (each written atomically),
        then write ``results.parquet``.
    resume : bool
        Keep the chunks of the same sweep already in ``out_dir``.
    chunk_size : int
        Samples per chunk (also the unit of resumption).
    spec : PassSpec
        Pass/fail limits (default :class:`PassSpec()`).
    progress : bool, optional
        Progress on stderr (default True): a tqdm bar on a terminal, a line every 10 s
        elsewhere (:func:`hydroqft.progress.progress_bar`); False: none.
    metric : str, optional
        The metric that ranks the worst sample in :meth:`SweepResult.summary`.

    Returns
    -------
    SweepResult
        Its :meth:`~SweepResult.to_pandas` table has one row per sample, sorted by
        ``sample``: the parameters, every scalar metric, ``passed``, ``failed`` (names
        of the failed checks, ``;``-joined) and ``error`` (empty unless the simulation
        raised).
    """
    scenario = resolve_scenario(scenario)
    b = sweep_box(box)
    values, names = sample_box(b, n_samples, method, seed)
    box_doc = {k: [float(iv.low), float(iv.high)] for k, iv in b.items()}
    manifest = {"method": method, "seed": seed, "box": box_doc,
                "content_sha256": {"box": content_sha256(box_doc), "sampler": content_sha256(
                    {"method": method, "seed": seed, "n_samples": n_samples,
                     "chunk_size": chunk_size})}}
    return run_samples(scenario, names, values, manifest=manifest, workers=workers,
                       scheduler=scheduler, out_dir=out_dir, resume=resume,
                       chunk_size=chunk_size, spec=spec, progress=progress, metric=metric)


def summarize(table: pd.DataFrame, metric: str | None = None,
              names: Sequence[str] | None = None) -> dict[str, Any]:
    """Samples, passed, pass_rate and the worst sample by ``metric`` (largest value;
    a sample where the metric is undefined, e.g. never settled, counts as worst).
    Default metric: ``settling_time`` when present."""
    n = int(len(table))
    passed = int(table["passed"].sum()) if n else 0
    out: dict[str, Any] = {"samples": n, "passed": passed,
                           "pass_rate": passed / n if n else math.nan, "worst": None}
    fixed = {"sample", "passed", "failed", "error"}
    metric_cols = [c for c in table.columns if c not in fixed
                   and pd.api.types.is_float_dtype(table[c])]
    if metric is None:
        metric = "settling_time" if "settling_time" in table.columns else None
    if metric is not None and metric not in table.columns:
        raise HydroqftError(f"no metric {metric!r} in the sweep; it has "
                            f"{', '.join(metric_cols)}")
    if n and metric is not None:
        ranked = table[metric].fillna(math.inf)
        i = int(ranked.to_numpy().argmax())
        row = table.iloc[i]
        value = row[metric]
        out["worst"] = {"sample": int(row["sample"]), "metric": metric,
                        "value": None if pd.isna(value) else float(value),
                        "passed": bool(row["passed"])}
        if names is not None:
            out["worst"]["parameters"] = {k: float(row[k]) for k in names}
    return out
