"""Entry point for the ``hydroqft sweep`` command (wired by the CLI)."""

from __future__ import annotations

import io
from dataclasses import replace
from pathlib import Path
from typing import Any

from hydroqft._io import atomic_write_bytes, atomic_write_json
from hydroqft._safety import output_lock
from hydroqft.sweep.runner import DEFAULT_CHUNK_SIZE, SweepResult, run_sweep
from hydroqft.sweep.spec import PassSpec

__all__ = ["sweep_main"]


def sweep_main(scenario: Any, samples: int = 1000, method: str = "lhs", seed: int | None = 0,
               workers: int = 1, scheduler: str | None = None, out: str | Path | None = None,
               resume: bool = False, json: bool = False, *, box: Any = "4.2",
               metric: str | None = None, chunk_size: int = DEFAULT_CHUNK_SIZE,
               spec: PassSpec | None = None, plots: bool = False) -> SweepResult:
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
    otherwise the bar shows when stderr is a terminal.
    """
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
