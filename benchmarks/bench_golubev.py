#!/usr/bin/env python
"""Benchmark of one Golubev-Horowitz fit (hydroqft.ident.GolubevEstimator).

Record: 2000 samples of the thesis's force-plant shape 1.6e5/((s+0.03)(s+33))
driven by a smooth ramp-step (2nd order, numerator order 0).  Target: one fit
<= 5 ms.  ``fit_percent_`` is computed lazily (scipy.signal.lsim, far slower
than the fit), so it is timed separately.

Usage::

    python benchmarks/bench_golubev.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy import signal

from hydroqft.ident import GolubevEstimator

TARGET_S = 5e-3


def _record(n: int = 2000):
    t = np.linspace(0.0, 20.0, n)
    x = np.clip(t, 0.0, 1.0)
    u = x * x * (3.0 - 2.0 * x)
    _, y, _ = signal.lsim(([1.6e5], np.polymul([1.0, 0.03], [1.0, 33.0])), u, t)
    return t, u, np.asarray(y)


def _time(fn, repeats: int) -> list[float]:
    fn()  # warm-up
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    args = ap.parse_args()
    t, u, y = _record()

    def fit():
        return GolubevEstimator(0, 2).fit(t, u, y)

    def fit_and_percent():
        return GolubevEstimator(0, 2).fit(t, u, y).fit_percent_

    rows = [
        ("fit (2000 samples, m=0, n=2)", _time(fit, args.repeats), TARGET_S),
        ("fit + fit_percent_ (lsim)", _time(fit_and_percent, args.repeats), None),
    ]
    est = fit()
    print(f"num_={est.num_}, den_={est.den_}, fit_percent_={est.fit_percent_:.6f}")
    print(f"{'case':<32} {'median ms':>10} {'min ms':>8} {'target ms':>10} {'ratio':>7}")
    for name, ts, target in rows:
        med = statistics.median(ts)
        tgt = f"{target * 1e3:.1f}" if target else "-"
        ratio = f"{med / target:.3f}" if target else "-"
        print(f"{name:<32} {med * 1e3:>10.3f} {min(ts) * 1e3:>8.3f} {tgt:>10} {ratio:>7}")


if __name__ == "__main__":
    main()
