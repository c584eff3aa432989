"""Ctrl-C at random instants of ``hydroqft reproduce --quick`` or of a calibration (issue
28): each must stop within 2 s with exit 130, one line, no traceback, and leave the output
folder as it was.

    python benchmarks/interrupt_reproduce.py [--command reproduce|calibrate]
                                             [--instants 50] [--seed 0] [--span 45]

Prints one row per instant and a summary (median and worst stop time).  The CI tests
(``tests/test_interrupt_gc.py``) run two instants of a reproduce and three of a
calibration (two logs of the virtual rig, fitting tau and d); this runs as many as asked.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_interrupt_gc import (  # noqa: E402
    _published,
    calibration_inputs,
    check_interrupted,
    interrupt_command,
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--command", choices=("reproduce", "calibrate"), default="reproduce")
    ap.add_argument("--instants", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--span", type=float, default=45.0, help="latest instant, s")
    args = ap.parse_args()
    delays = np.sort(np.random.default_rng(args.seed).uniform(0.2, args.span, args.instants))
    stops, failures, finished = [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        out.mkdir()
        argv = (["reproduce", "--quick"] if args.command == "reproduce"
                else calibration_inputs(Path(tmp)))
        (out / "keep.txt").write_text("a previous run")
        before = _published(out)
        print(f"{'instant s':>9} {'exit':>5} {'stop s':>7}  verdict")
        for delay in delays:
            r = interrupt_command([*argv, "--out", str(out)], Path(tmp), float(delay))
            verdict = "ok"
            try:
                check_interrupted(r)
                if _published(out) != before:
                    verdict = "FAIL: output folder changed"
            except AssertionError:
                verdict = "FAIL: " + (r["stderr"].strip().splitlines() or ["?"])[-1][:80]
            if r["finished_before"]:
                finished += 1
                verdict = "finished before the signal"
                before = _published(out)
            else:
                stops.append(r["stop_s"])
            if verdict.startswith("FAIL"):
                failures.append((delay, r))
            print(f"{delay:9.2f} {r['code']:>5} {r['stop_s']:7.2f}  {verdict}", flush=True)
    print(f"\n{len(delays)} instants: {len(stops)} interrupted, {finished} finished first, "
          f"{len(failures)} failed; stop time median {statistics.median(stops):.2f} s, "
          f"worst {max(stops):.2f} s (target < 2 s)")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
