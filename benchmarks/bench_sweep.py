"""Benchmark of the parameter sweep (issues "Robustness at scale", "Fast enough to iterate").

The 5 s force step "fig4.20" (first run) over Table 4.2, results streamed to Parquet,
three ways, each measured here in the same run (medians of ``--repeats``):

* ``per-run pool``: the path before the batched kernel, one ``simulate`` per sample
  (``sample_metrics``) in a pool of ``--workers`` processes (the baseline of the ratios);
* ``batch pool``: the batched kernel (``hydroqft.sim.batch``), one call per chunk, in a
  pool of ``--workers`` processes, one thread each (what ``run_sweep(workers=K)`` does);
* ``batch prange``: the batched kernel in this process, its runs spread over
  ``--workers`` threads by numba's prange (``run_sweep(workers=1)``).

Then ``--samples`` (default 100 000) runs with the faster batched way, Parquet
included: target <= ``--target`` s (60).  Also the kernel time of one run (the floor:
samples x kernel time / cores) and the machine's load average before and after.

    python benchmarks/bench_sweep.py [--samples 100000] [--small 4000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from hydroqft.params.uncertainty import load_box
from hydroqft.sweep import run_sweep


def _per_run_batch_metrics(scenario: Any, rows: Any, **_: Any) -> list[Any]:
    """The pre-batch chunk: one ``sample_metrics`` (one ``simulate``) per sample."""
    from hydroqft.sweep.runner import sample_metrics

    out: list[Any] = []
    for row in rows:
        try:
            out.append(sample_metrics(scenario, row))
        except Exception as exc:  # as the chunk did: the sample fails, the sweep goes on
            out.append(exc)
    return out


def _timed(n: int, workers: int, out: Path, per_run: bool = False) -> tuple[float, Any]:
    import hydroqft.sweep.runner as R

    real = R.batch_metrics
    if per_run:        # forked workers inherit the patch
        R.batch_metrics = _per_run_batch_metrics
    try:
        t0 = time.perf_counter()
        result = run_sweep("fig4.20", load_box("4.2"), n, "lhs", seed=0, workers=workers,
                           out_dir=out, progress=False)
        return time.perf_counter() - t0, result
    finally:
        R.batch_metrics = real


def _kernel_ms() -> float:
    from hydroqft.sim.closed_loop import simulate
    from hydroqft.sim.scenario import load_scenario

    setup = load_scenario("fig4.20").runs[0][1]
    simulate(setup)
    return 1e3 * statistics.median(simulate(setup).wall_time for _ in range(20))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--small", type=int, default=4000, help="samples of the comparison")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--target", type=float, default=60.0, help="seconds for --samples")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    load0 = os.getloadavg()
    kernel = _kernel_ms()
    modes = {"per-run pool": (args.workers, True), "batch pool": (args.workers, False),
             "batch prange": (1, False)}
    walls: dict[str, list[float]] = {m: [] for m in modes}
    tables = {}
    with tempfile.TemporaryDirectory() as tmp:
        _timed(50, 1, Path(tmp) / "warm")          # compile everything first
        for rep in range(args.repeats):            # interleaved: the same load for each
            for mode, (workers, per_run) in modes.items():
                wall, res = _timed(args.small, workers, Path(tmp) / f"{mode}-{rep}", per_run)
                walls[mode].append(wall)
                tables[mode] = res.table
                print(f"{mode} #{rep + 1}: {args.small} runs in {wall:.1f} s", flush=True)
        same = all(tables[m].equals(tables["per-run pool"]) for m in modes)
        med = {m: statistics.median(w) for m, w in walls.items()}
        best = min(("batch pool", "batch prange"), key=med.get)
        large = None
        if args.samples:
            wl, res = _timed(args.samples, modes[best][0], Path(tmp) / "large")
            size = sum(f.stat().st_size for f in (Path(tmp) / "large").iterdir())
            large = {"samples": args.samples, "mode": best, "wall_s": round(wl, 2),
                     "runs_per_s": round(args.samples / wl, 1), "bytes_written": size,
                     "pass_rate": res.summary()["pass_rate"], "target_s": args.target,
                     "within_target": wl <= args.target}
    load1 = os.getloadavg()
    base = med["per-run pool"]
    print(f"\nfig4.20 over Table 4.2, {args.small} five-second runs with Parquet, "
          f"{args.workers} cores, medians of {args.repeats}; load average "
          f"{load0[0]:.2f} before, {load1[0]:.2f} after")
    print("| path | median s | runs/s | ms per run | speed-up vs per-run pool |")
    print("|---|---:|---:|---:|---:|")
    for m in modes:
        print(f"| {m} | {med[m]:.1f} | {args.small / med[m]:.0f} | "
              f"{1e3 * med[m] / args.small:.2f} | {base / med[m]:.2f}x |")
    print(f"| (kernel alone, one run, one core) | | | {kernel:.2f} | floor with "
          f"{args.workers} cores: {kernel / args.workers:.2f} ms per run |")
    print(f"tables identical across the three paths: {same}")
    if large is not None:
        est = base * args.samples / args.small
        print(f"\n{args.samples} runs ({best}, with Parquet): {large['wall_s']:.1f} s "
              f"({large['runs_per_s']:.0f} runs/s), target {args.target:g} s: "
              f"{'OK' if large['within_target'] else 'MISSED'}; the per-run pool would "
              f"take about {est:.0f} s (scaled from its median)")
    report = {"small": args.small, "repeats": args.repeats, "walls_s": walls,
              "medians_s": med, "kernel_ms": kernel, "tables_identical": same,
              "large": large, "load_before": load0, "load_after": load1}
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=1))
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
