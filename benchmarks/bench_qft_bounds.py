#!/usr/bin/env python
"""Benchmark of the QFT bound computation (hydroqft.qft.compute_bounds).

Thesis force family (eq. 4.46) P = a1/((s+a2)(s+a3)), a1 in [1.7e4, 2.59e5],
a2 in [-0.0025, 0.048], a3 in [17.3, 45.6]: 1000 plants (10x10x10 grid),
11 design frequencies, 1 deg phase grid (-360..0), four specs: stability
M = 1.4, sensitivity M_D2 = 1.2, input disturbance |P2/(1+L)| <=
|750 jw/(jw+100)^2| with P2 = P, tracking with the thesis Tu/Tl.

Target: median <= 1 s on one core, after compilation.

Usage::

    python benchmarks/bench_qft_bounds.py [--repeats N]
"""

from __future__ import annotations

import os

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from hydroqft.lti import TransferFunction  # noqa: E402
from hydroqft.qft import (  # noqa: E402
    InputDisturbance,
    PlantFamily,
    RobustStability,
    Sensitivity,
    Tracking,
    compute_bounds,
)

OMEGA = [0.01, 0.05, 0.1, 1, 5, 7, 10, 30, 50, 70, 100]
BOX = {"a1": (1.7e4, 2.59e5), "a2": (-0.0025, 0.048), "a3": (17.3, 45.6)}
TARGET_S = 1.0


def force_plant(a1, a2, a3):
    return TransferFunction([a1], np.polymul([1.0, a2], [1.0, a3]))


def problem():
    fam = PlantFamily.from_box(force_plant, BOX, sampling="grid", n=10)
    tu = TransferFunction([1 / 2.8, 1.0],
                          np.polymul(np.polymul([1 / 4, 1], [1 / 7, 1]), [1 / 8, 1]))
    tl = TransferFunction([1.0],
                          np.polymul(np.polymul([1 / 4.8, 1], [1 / 80, 1]),
                                     [1 / 50, 9.6 / 50, 1]))
    wd = TransferFunction([750.0, 0.0], [1.0, 200.0, 1e4])
    specs = [RobustStability(M=1.4), Sensitivity(M=1.2), InputDisturbance(W=wd),
             Tracking(Tu=tu, Tl=tl)]
    return fam, specs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    fam, specs = problem()
    t0 = time.perf_counter()
    bs = compute_bounds(fam, specs, OMEGA)
    print(f"first call (incl. numba compile / cache load): {time.perf_counter() - t0:.3f} s")
    times = {}
    for label, sp in [("all 4 specs", specs)] + [(s.kind, [s]) for s in specs]:
        ts = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            compute_bounds(fam, sp, OMEGA)
            ts.append(time.perf_counter() - t0)
        times[label] = statistics.median(ts)
    print(f"plants={len(fam)} freqs={len(OMEGA)} phases={bs.phases.size} specs={len(specs)}")
    for label, t in times.items():
        print(f"  median {label:<20s} {t * 1e3:8.1f} ms")
    ok = times["all 4 specs"] <= TARGET_S
    print(f"target <= {TARGET_S:.1f} s: {'PASS' if ok else 'FAIL'} "
          f"({times['all 4 specs']:.3f} s)")
    print("max intervals per (freq, phase):",
          {k: int(b.count.max()) for k, b in bs.specs.items()},
          "composite", int(bs.composite.count.max()))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
