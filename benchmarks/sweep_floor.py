"""The floor of the 100 000-run sweep (issue "Fast enough to iterate") in the right-hand
side evaluations alone: what no restructuring around the RK4 kernel can go below.

One fig4.20 run (the sweep's scenario, the thesis rig) is simulated; its RK4 steps are
chosen by :func:`hydroqft.sim.integrators.local_substeps` (omega h <= 1: at omega h = 1
RK4 keeps 0.994 of an undamped mode's amplitude per step, at 2 only 0.745, so the step
rule is the physics' accuracy, not a tuning knob).  The script measures

* the run's right-hand-side evaluations (``SimulationResult.rhs_evaluations``) and kernel
  time (median of ``--repeats``);
* the cost of one :func:`hydroqft.plant.model.derivatives` call in a compiled loop at the
  run's final state, sliding (the integrator's usual mode), median of ``--repeats``;

and prints, for ``--samples`` runs on ``--cores`` cores: the time of the derivative
calls alone (evaluations x cost / cores) and of the kernel (kernel time / cores), against
``--target`` seconds.

    python benchmarks/sweep_floor.py [--samples 100000] [--cores 2] [--target 60]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

from hydroqft.plant.layout import V
from hydroqft.plant.model import derivatives
from hydroqft.sim import loop
from hydroqft.sim.closed_loop import MAX_FILTER_ORDER, prepare, simulate
from hydroqft.sim.scenario import load_scenario


@njit(cache=False)
def _calls(n, t, y, u, p, sup_t, sup_v, ext_t, ext_v, dy, sdir):
    acc = 0.0
    for i in range(n):
        y[V] += 1e-15 * (i & 1)          # a state that the compiler cannot hoist
        acc += derivatives(t, y, u, False, p, sup_t, sup_v, ext_t, ext_v, dy, sdir)
    return acc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--target", type=float, default=60.0)
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args(argv)

    setup = load_scenario("fig4.20").runs[0][1]
    res = simulate(setup)
    evals = res.rhs_evaluations
    kernel_s = statistics.median(simulate(setup).wall_time for _ in range(args.repeats))

    # the state at the run's end (in contact, the force settled): the kernel moves y0 there
    run = prepare(setup)
    y = run.y0.copy()
    out = np.zeros((setup.n_samples, loop.N_OUT))
    cs, zc = loop.new_controller_state(MAX_FILTER_ORDER + 1)
    loop.run_loop(y, run.p, run.sup_t, run.sup_v, run.ext_t, run.ext_v, setup.n_samples,
                  setup.period, run.n_sub, float(setup.accuracy), *run.control_args(), cs, zc,
                  out)
    dy = np.zeros_like(y)
    u = float(out[-1, loop.OUT_U])
    n = 2_000_000
    _calls(10, 0.0, y.copy(), u, run.p, run.sup_t, run.sup_v, run.ext_t, run.ext_v, dy, 1.0)
    per_call = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        _calls(n, 0.0, y.copy(), u, run.p, run.sup_t, run.sup_v, run.ext_t, run.ext_v, dy,
               1.0)
        per_call.append((time.perf_counter() - t0) / n)
    call_s = statistics.median(per_call)

    rhs_total = args.samples * evals * call_s / args.cores
    kernel_total = args.samples * kernel_s / args.cores
    print(f"fig4.20, one run ({setup.duration:g} s, {setup.n_samples} samples): "
          f"{evals} right-hand-side evaluations, kernel {1e3 * kernel_s:.2f} ms "
          f"(median of {args.repeats})")
    print(f"derivatives(): {1e9 * call_s:.1f} ns per call (median of {args.repeats} x {n})")
    print()
    print(f"| {args.samples} runs on {args.cores} cores | s | ratio to the {args.target:g} s "
          "target |")
    print("|---|---:|---:|")
    print(f"| derivative calls alone | {rhs_total:.1f} | {rhs_total / args.target:.2f} |")
    print(f"| whole kernel (one run after another per core) | {kernel_total:.1f} | "
          f"{kernel_total / args.target:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
