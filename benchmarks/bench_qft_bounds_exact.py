#!/usr/bin/env python
"""Bigger run of the exactness property test of the tracking bound.

Random templates (as in ``tests/test_qft_bounds_exact.py``), each at one phase with a
multi-valued bound (where there is one) and random phases; every point of a 0.001 dB
scan over [-40, 60] dB is classified by the spread condition evaluated directly and
compared with the computed allowed set.  Prints the number of checks and of
misclassified points (target: 0).

Usage::

    python benchmarks/bench_qft_bounds_exact.py [--templates N] [--phases M] [--seed S]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))

from test_qft_bounds_exact import (  # noqa: E402
    XG,
    brute_allowed,
    computed_allowed,
    random_template,
)

from hydroqft.qft.specs import BoundGrid, Tracking  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--templates", type=int, default=200)
    ap.add_argument("--phases", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    phases = np.radians(np.arange(-360.0, 0.5, 1.0))
    checked = wrong = multi_checked = 0
    t0 = time.perf_counter()
    for _ in range(args.templates):
        p = random_template(rng)
        delta = float(10.0 ** (rng.uniform(0.1, 6.0) / 20.0))
        grid = BoundGrid(np.array([1.0]), phases, p[None, :], np.array([1.0 + 0j]))
        lo, hi, cnt = Tracking(Tu=delta, Tl=1.0).bound(grid, np.array([True]))
        multi = np.flatnonzero(cnt[0] > 1)
        pick = rng.choice(phases.size, args.phases, replace=False)
        if multi.size:
            pick[0] = multi[rng.integers(multi.size)]
            multi_checked += 1
        for j in pick:
            got, near = computed_allowed(lo[0, j], hi[0, j], int(cnt[0, j]), XG)
            ref = brute_allowed(p, float(phases[j]), delta, XG)
            checked += int(np.count_nonzero(~near))
            wrong += int(np.count_nonzero((got != ref) & ~near))
    print(f"templates={args.templates} phases/template={args.phases} "
          f"(multi-valued bound checked on {multi_checked})")
    print(f"checks={checked}  misclassified={wrong}  ({time.perf_counter() - t0:.1f} s)")
    return 0 if wrong == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
