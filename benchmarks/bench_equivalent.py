#!/usr/bin/env python
"""Benchmark of the model-based force family (hydroqft.ident.equivalent.model_based_family).

``model_based_family("force", samples=50, outputs_per_sample=4)``: 200 input-output pairs,
each inverted (:mod:`hydroqft.plant.inverse`, 2001-point grid) and fitted by Golubev's
method.  Target: <= 10 s on one core.  One Golubev identification share (one fit of one
inverted pair, with its fit percentage) is timed separately.

Usage::

    python benchmarks/bench_equivalent.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from hydroqft.ident import GolubevEstimator, acceptable
from hydroqft.ident.equivalent import model_based_family
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.plant.inverse import inverse_force

TARGET_S = 10.0


def _time(fn, repeats: int) -> list[float]:
    fn()  # warm-up (also loads the numba cache)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _pair():
    pr = ActuatorParameters.default().with_overrides(d_e=0.0, deadband=0.0)
    t = np.linspace(0.0, 2.0, 2001)
    y, dy, ddy, dddy = acceptable.force_acceptable(1000.0, 10.0, t, order=3)
    return t, inverse_force(pr, t, y, dy, ddy, dddy)["u"], y


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    t, u, y = _pair()

    def family():
        return model_based_family("force", samples=50, outputs_per_sample=4)

    def share():
        return GolubevEstimator(0, 2, form="alpha").fit(t, u, y).fit_percent_

    rows = [
        ("model_based_family force 50 x 4 (200 pairs)", _time(family, args.repeats), TARGET_S),
        ("Golubev share: fit + fit_percent_ (1 pair)", _time(share, max(args.repeats, 20)),
         None),
    ]
    print(f"{'case':<46} {'median s':>10} {'min s':>10} {'target s':>9} {'ratio':>7}")
    for name, times, target in rows:
        med = statistics.median(times)
        tgt = f"{target:9.3g}" if target else f"{'-':>9}"
        ratio = f"{med / target:7.2f}" if target else f"{'-':>7}"
        print(f"{name:<46} {med:10.4g} {min(times):10.4g} {tgt} {ratio}")


if __name__ == "__main__":
    main()
