"""Rebounds on fig6.2's full sensor + environment model against where the environment
sits: the thesis's switch (confirm = 1) and hydroqft's contact confirmation.

Usage::

    python benchmarks/contact_confirmation.py [--controllers FILE] [--step MM]

For each pair (the thesis's G/F; ours: a controllers file, default the full reproduce's
reference kept pair), each confirmation (1, 2, 3 samples) and each position set-point
(45, 55, 65 mm: the approach speed), fig6.2's full-model run at environment positions
30 mm +- 2 mm (``--step``, default 0.05 mm: 81 positions) and the count of runs with a
rebound (contact lost in force control) and of runs where Filippov's condition fails at
a switch. Prints a Markdown table; the ratio column is against confirm = 1 of the same
pair and set-point, measured in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from hydroqft.contact import with_contact_confirmation
from hydroqft.sim.runner import run_scenario
from hydroqft.sim.scenario import load_scenario

HERE = Path(__file__).resolve().parent
KEPT = HERE / "reference" / "full" / "controllers.json"


def _count(sc, x_set: float, xs: np.ndarray) -> tuple[int, int]:
    label, setup = sc.runs[1]        # the full sensor + environment model
    rebounds = filippov_fails = 0
    sched = (dataclasses.replace(setup.schedule[0], position=x_set),)
    for x in xs:
        p = dataclasses.replace(setup.params, environment_position=float(x))
        r = run_scenario(dataclasses.replace(sc, runs=((label, dataclasses.replace(
            setup, params=p, schedule=sched)),)))
        m = r.metrics["runs"][label]
        rebounds += int(m["rebounds"] > 0)
        filippov_fails += int(not all(e["filippov_unique"] for e in m["contact_events"]))
    return rebounds, filippov_fails


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", default=str(KEPT))
    ap.add_argument("--step", type=float, default=0.05, help="environment step, mm")
    args = ap.parse_args()
    xs = 0.030 + np.arange(-2.0, 2.0 + 1e-9, args.step) * 1e-3
    t0 = time.perf_counter()
    print(f"fig6.2 full model, {len(xs)} environment positions 28-32 mm; runs with a "
          "rebound (ratio to confirm = 1), runs where Filippov fails\n")
    print("| pair | confirm | set-point mm | runs with a rebound | ratio | Filippov fails |")
    print("|---|---|---|---|---|---|")
    for pair, ctrl in (("thesis", None), ("ours", args.controllers)):
        base = load_scenario("fig6.2", controllers=ctrl)
        for x_set in (0.045, 0.055, 0.065):
            ref = None
            for confirm in (1, 2, 3):
                n, bad = _count(with_contact_confirmation(base, confirm), x_set, xs)
                ref = n if ref is None else ref
                ratio = f"{n / ref:.2f}" if ref else "-"
                print(f"| {pair} | {confirm} | {x_set * 1e3:.0f} | {n}/{len(xs)} | {ratio} "
                      f"| {bad} |", flush=True)
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
