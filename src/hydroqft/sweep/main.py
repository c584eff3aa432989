"""Entry point for the ``hydroqft sweep`` command (wired by the CLI)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from .._io import atomic_write_bytes, atomic_write_json, json_ready
from .runner import DEFAULT_CHUNK_SIZE, _sweep, summarize
from .spec import PassSpec

__all__ = ["sweep_main"]


def sweep_main(scenario: str, samples: int = 1000, method: str = "lhs", seed: int | None = 0,
               workers: int = 1, scheduler: str | None = None, out: str | Path | None = None,
               resume: bool = False, json: bool = False, *, box: Any = "4.2",
               metric: str | None = None, chunk_size: int = DEFAULT_CHUNK_SIZE,
               spec: PassSpec | None = None, plots: bool = False) -> tuple[int, dict[str, Any]]:
    """Run a sweep and summarize it; returns ``(exit_code, payload)``.

    ``payload``: ``samples``, ``passed``, ``pass_rate``, ``worst`` (sample index,
    metric, value, parameters), ``files`` (written under ``out``: manifest,
    chunks, ``results.parquet``, ``summary.json``, plots) and ``wall_time_s``.
    The exit code is 0 when the sweep completed (whatever its pass rate); bad
    input, an unreachable scheduler or an unusable ``out`` raise
    :class:`~hydroqft.errors.HydroqftError` (one-line message) before any work.
    ``json`` only turns the progress bar off (the caller prints the payload);
    otherwise the bar shows when stderr is a terminal.
    """
    outcome = _sweep(scenario, box, samples, method, seed, workers=workers,
                     scheduler=scheduler, out_dir=out, resume=resume, chunk_size=chunk_size,
                     spec=spec, progress=False if json else None)
    summary = summarize(outcome.table, metric, outcome.names)
    files = list(outcome.files)
    if out is not None:
        out = Path(out)
        if plots:
            from ..plotting.sweep import plot_histograms, plot_pass_fail_map

            m = summary["worst"]["metric"] if summary["worst"] else None
            figs = {"histograms.png": plot_histograms(outcome.table)}
            if m is not None and len(outcome.names) >= 2:
                figs["pass_fail.png"] = plot_pass_fail_map(outcome.table, m, outcome.names)
            for name, fig in figs.items():
                buf = io.BytesIO()
                fig.savefig(buf, format="png", dpi=120)
                atomic_write_bytes(out / name, buf.getvalue())
                files.append(str(out / name))
        files.append(str(out / "summary.json"))
    payload = json_ready({**summary, "files": files, "wall_time_s": outcome.wall_time_s,
                          "computed_chunks": outcome.computed_chunks,
                          "resumed_chunks": outcome.resumed_chunks})
    if out is not None:
        atomic_write_json(out / "summary.json", payload)
    return 0, payload
