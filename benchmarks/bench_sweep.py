"""Benchmark of the parameter sweep (issue "Robustness at scale").

1. N runs (default 10000) of the 5 s force step "fig4.20" (first run) over Table 4.2
   with 2 local workers, results streamed to Parquet: target <= 60 s in all.
2. 1 vs 2 local workers on a smaller sweep (--small, default 1000): speed-up ratio.
3. Peak memory (ru_maxrss of this process and of its finished children) after the
   small and after the large sweep.

    python benchmarks/bench_sweep.py [--samples 10000] [--small 1000] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

from hydroqft.params.uncertainty import load_box
from hydroqft.sweep import run_sweep


def _peak_mib() -> dict[str, float]:
    scale = 1024.0 if sys.platform != "darwin" else 1024.0 ** 2  # ru_maxrss: KiB on Linux
    return {"self_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / scale,
            "children_mib": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / scale}


def _timed(n: int, workers: int, out: Path | None) -> tuple[float, dict]:
    box = load_box("4.2")
    t0 = time.perf_counter()
    result = run_sweep("fig4.20", box, n, "lhs", seed=0, workers=workers, out_dir=out,
                       progress=False)
    wall = time.perf_counter() - t0
    return wall, result.summary()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10000)
    ap.add_argument("--small", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--target", type=float, default=60.0, help="seconds for --samples")
    args = ap.parse_args(argv)

    report: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        w1, _ = _timed(args.small, 1, None)
        w2, _ = _timed(args.small, args.workers, None)
        report["small"] = {"samples": args.small, "wall_1_worker_s": round(w1, 2),
                           f"wall_{args.workers}_workers_s": round(w2, 2),
                           "speedup": round(w1 / w2, 2), "peak": _peak_mib()}
        print(f"small sweep ({args.small}): 1 worker {w1:.1f} s, {args.workers} workers "
              f"{w2:.1f} s, speed-up x{w1 / w2:.2f}", flush=True)
        wl, summary = _timed(args.samples, args.workers, Path(tmp) / "sweep")
        files = sorted((Path(tmp) / "sweep").iterdir())
        size = sum(f.stat().st_size for f in files)
        report["large"] = {"samples": args.samples, "workers": args.workers,
                           "wall_s": round(wl, 2), "runs_per_s": round(args.samples / wl, 1),
                           "files": len(files), "bytes_written": size,
                           "pass_rate": summary["pass_rate"], "worst": summary["worst"],
                           "peak": _peak_mib(), "target_s": args.target,
                           "within_target": wl <= args.target}
        print(f"large sweep ({args.samples}, {args.workers} workers, with Parquet): "
              f"{wl:.1f} s ({args.samples / wl:.0f} runs/s), target {args.target:g} s: "
              f"{'OK' if wl <= args.target else 'MISSED'}", flush=True)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
