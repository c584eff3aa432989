#!/usr/bin/env python
"""Benchmark of automatic QFT design (hydroqft.qft.design.design) on the thesis's problems.

For each shipped design file (linear force (4.18) over Table 4.1, nonlinear force (4.46)
with (4.53), position (5.9) with (5.15)) it times the whole automatic design: bounds at
every bound frequency, loop shaping (differential evolution + polish), prefilter fit,
verification-driven refinement rounds and the final dense verification.  As a baseline
measured in the same run it times one dense verification of the thesis's own G/F over
the same family (:func:`analyze`), so the ratio says how many verifications one design
costs on this machine.

Target: each design <= 30 s on one core.

Usage::

    python benchmarks/bench_qft_design.py [--repeats N] [--designs force_nonlinear,...]
"""

from __future__ import annotations

import os

for _v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

from hydroqft.qft.design import analyze, design, load_design  # noqa: E402

TARGET_S = 30.0
DESIGNS = ("force_linear", "force_nonlinear", "position")


def _median_time(fn, repeats: int):
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--designs", default=",".join(DESIGNS))
    args = ap.parse_args(argv)
    names = [n for n in args.designs.split(",") if n]
    analyze(load_design(names[0]))                  # warm numba caches / imports
    rows = []
    for name in names:
        d = load_design(name)
        t_ver, _ = _median_time(lambda d=d: analyze(d), args.repeats)
        t_des, r = _median_time(lambda d=d: design(d), args.repeats)
        worst = min(c.worst_margin_db for c in r.verification.checks)
        rows.append((name, len(d.family), t_des, t_ver, r.satisfied, worst,
                     len(r.optimizer.rounds)))
    print(f"{'design':<16}{'plants':>7}{'design [s]':>12}{'verify [s]':>12}{'ratio':>8}"
          f"{'rounds':>8}{'all specs met':>15}{'worst margin dB':>17}{'<= 30 s':>9}")
    ok_all = True
    for name, n, td, tv, sat, worst, rounds in rows:
        ok = td <= TARGET_S
        ok_all &= ok
        print(f"{name:<16}{n:>7}{td:>12.2f}{tv:>12.3f}{td / tv:>8.1f}{rounds:>8}"
              f"{str(sat):>15}{worst:>17.3f}{'PASS' if ok else 'FAIL':>9}")
    print(f"(medians of {args.repeats}; ratio = design time / one dense verification of "
          "the thesis pair)")
    return 0 if ok_all else 1


if __name__ == "__main__":
    raise SystemExit(main())
