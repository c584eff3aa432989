#!/usr/bin/env python
"""Benchmark of the contact-task stability certificate for the thesis families.

Target (issue 16): the whole certificate (both modes' Lyapunov certificates, the
dwell time with reset and with bumpless switching, the transition checks on
Table 6.1, the bouncing validation) in <= 30 s on 2 cores.

Usage::

    python benchmarks/bench_certificate.py [--repeats 3] [--no-bounce] [--json PATH]

Prints a table of the median (and min/max) of each stage over the repeats; the
first, untimed run warms the numba cache of the rig.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys

os.environ.setdefault("OMP_NUM_THREADS", "2")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "2")
os.environ.setdefault("MKL_NUM_THREADS", "2")

TARGET_S = 30.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-bounce", action="store_true")
    ap.add_argument("--json", help="write the timings to this file")
    args = ap.parse_args(argv)

    from hydroqft.contact.certificate.report import certify_contact

    certify_contact(bounce=False)                  # warm-up (numba cache, imports)
    runs = [certify_contact(bounce=not args.no_bounce) for _ in range(args.repeats)]
    stages = list(runs[0].seconds)
    rows = []
    for st in stages:
        vals = [r.seconds[st] for r in runs]
        rows.append((st, statistics.median(vals), min(vals), max(vals)))
    print(f"contact certificate, thesis families, {args.repeats} runs, "
          f"{os.cpu_count()} CPUs visible")
    print(f"{'stage':<12} {'median s':>9} {'min s':>9} {'max s':>9}")
    for st, med, lo, hi in rows:
        print(f"{st:<12} {med:9.2f} {lo:9.2f} {hi:9.2f}")
    total = dict((r[0], r[1]) for r in rows)["total"]
    ok = total <= TARGET_S
    c = runs[0]
    print(f"dwell (reset) {c.dwell['reset'].dwell_samples} samples, (bumpless) "
          f"{c.dwell['bumpless'].dwell_samples} samples")
    print(f"target total <= {TARGET_S:g} s: {'met' if ok else 'MISSED'} ({total:.2f} s)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"repeats": args.repeats, "stages": {r[0]: {"median": r[1], "min": r[2],
                                                                  "max": r[3]} for r in rows},
                       "target_s": TARGET_S, "met": ok}, fh, indent=2)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
