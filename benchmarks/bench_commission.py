#!/usr/bin/env python
"""Benchmark of ``hydroqft commission`` on actuators that are not the thesis's.

Targets (issue 23, "your actuator, end to end"):

* ``commission`` on 10 logs takes <= 10 minutes on 2 cores (stages timed);
* on two test actuators unlike the thesis rig (a large, slow cylinder at 500 Hz and a
  small, fast one at 1 kHz) whose valve time constant, valve gain and environment
  stiffness are *hidden* (the rig file given to ``commission`` states catalogue values,
  the logs are made by the rig with the true ones), the commissioned controllers, run on
  the hidden true actuator over the declared operating ranges (``--eval-samples``
  Latin-hypercube points, default 48, position step ``fig5.7`` and force step
  ``fig4.20``), pass the sweep's limits (:class:`hydroqft.sweep.spec.PassSpec`) on >= 99 %
  of runs, and do at least as well as the thesis's pairs run on the same actuator.

Per actuator the script

1. writes the stated rig file (``stated.toml``) and the declared operating ranges
   (``ranges.toml``: payload mass, supply pressure, environment stiffness);
2. makes 10 logs on the *true* rig (stated values with the hidden ones on top), with the
   rig's own sensor noise and quantization, sampled at the rig's ``f_samp``: three force
   steps (500, 1000, 1500 N) and a 800 N step with the thesis's nonlinear force pair, three
   position steps (20, 30, -40 mm) with the thesis's position pair, three open-loop
   voltage runs in free space;
3. runs :func:`hydroqft.studies.commission.commission` on them (default ``--fit``
   ``k_e,tau,k_sp``, ``--box ranges.toml``) and times each stage;
4. runs the commissioned controllers and the thesis's pairs on the true actuator over the
   declared ranges with the same samples (``run_sweep``, same seed for both).

Usage::

    python benchmarks/bench_commission.py [--actuators big500,small1k] [--samples 100]
        [--rounds 3] [--eval-samples 48] [--workers 2] [--out DIR] [--markdown FILE]

``--samples`` / ``--rounds`` are the design loop's (commission's defaults 100 / 3);
``--markdown`` writes the result tables (``docs/commissioning.md`` quotes them).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hydroqft import ActuatorParameters
from hydroqft.cli.calibrate import parse_bounds
from hydroqft.ident.calibration.logs import write_log
from hydroqft.ident.calibration.runs import virtual_log
from hydroqft.params.uncertainty import UncertaintyBox
from hydroqft.studies.commission import STAGES

SCENARIOS = {"position": "fig5.7", "force": "fig4.20"}


@dataclass(frozen=True)
class TestActuator:
    """A test actuator: what its rig file states, what only the logs know, and the
    operating ranges its user declares."""

    name: str
    description: str
    stated: dict[str, float]
    hidden: dict[str, float]
    ranges: dict[str, tuple[float, float]]
    #: open-loop runs: (volts before, volts after the switch at 0.5 s), start position m
    open_loop: tuple = (((1.2, -1.2), -0.03), ((0.6, -0.9), -0.02), ((-1.0, 1.5), 0.03))

    def stated_params(self) -> ActuatorParameters:
        return ActuatorParameters.default().with_overrides(**self.stated)

    def truth(self) -> ActuatorParameters:
        return self.stated_params().with_overrides(**self.hidden)


ACTUATORS = {
    "big500": TestActuator(
        "big500", "90 kg, 2x the thesis's piston areas, 1500 psi, a 2x wider valve, 500 Hz",
        stated=dict(m_a=90.0, A_i=0.00228, A_o=0.00126, V_i0=4.2e-4, V_o0=2.5e-4,
                    p_s=10.3e6, Q_p=6.3e-4, w=0.02, d=800.0, f_c=40.0, f_s=500.0,
                    x_min=-0.15, x_max=0.15, sigma_f=5.0, sigma_x=1e-5, f_samp=500.0,
                    tau=0.030, k_sp=1.45e-4, k_e=70e3),
        hidden=dict(tau=0.036, k_sp=0.9e-4, k_e=150e3),
        ranges={"m_a": (80.0, 110.0), "p_s": (9.3e6, 11.3e6), "k_e": (100e3, 250e3)}),
    "small1k": TestActuator(
        "small1k", "3 kg, 0.44x the thesis's blind-side area, 14 MPa, a fast valve, 1 kHz",
        stated=dict(m_a=3.0, A_i=0.0005, A_o=0.0003, V_i0=3.5e-5, V_o0=2.2e-5, p_s=14e6,
                    Q_p=2e-4, w=0.006, d=150.0, f_c=10.0, f_s=120.0, x_min=-0.05,
                    x_max=0.05, sigma_f=2.0, sigma_x=5e-6, f_samp=1000.0, tau=0.008,
                    k_sp=1.45e-4, k_e=70e3),
        hidden=dict(tau=0.006, k_sp=2.6e-4, k_e=40e3),
        ranges={"m_a": (2.5, 4.0), "p_s": (12e6, 15e6), "k_e": (25e3, 80e3)},
        # a fast valve on a small piston: +-1 V would hit the +-50 mm stops within 0.2 s
        open_loop=(((0.3, -0.3), -0.02), ((0.2, -0.25), -0.015), ((-0.25, 0.3), 0.02))),
}


def _rig_toml(values: dict[str, float]) -> str:
    return "[parameters]\n" + "".join(f"{k} = {v!r}\n" for k, v in values.items())


def _ranges_box(act: TestActuator) -> UncertaintyBox:
    nominal = act.stated_params()
    from hydroqft.params.actuator import field_by_key

    return UncertaintyBox({s: (min(max(getattr(nominal, field_by_key(s).name), lo), hi), lo, hi)
                           for s, (lo, hi) in act.ranges.items()}, name=f"{act.name} ranges")


def make_logs(truth: ActuatorParameters, folder: Path, seed: int = 0,
              open_loop: tuple = ACTUATORS["big500"].open_loop) -> list[Path]:
    """The 10 logs of the module docstring, written in the log format.

    The logs are the true actuator's: simulated at a converged RK4 step (at most 10 us,
    the coverage study's; the rig's automatic count is not converged in stick-slip)."""
    substeps = max(64, math.ceil(1.0 / (truth.sample_rate * 1e-5)))

    def square(v1: float, v2: float):
        return lambda t: np.where(t < 0.05, 0.0, np.where(t < 0.5, v1, v2))

    recs = [virtual_log(truth, f"force{f}", "force_step", 2.0, ["f"], seed=seed + i,
                        set_point=float(f), controller="force-nonlinear", substeps=substeps)
            for i, f in enumerate((500, 1000, 1500, 800))]
    recs += [virtual_log(truth, f"pos{int(1000 * x)}", "position_step", 1.5, ["x"],
                         seed=seed + 10 + i, set_point=x, controller="position",
                         substeps=substeps)
             for i, x in enumerate((0.02, 0.03, -0.04))]
    recs += [virtual_log(truth, f"open{i}", "open_loop", 1.0, ["x"], seed=seed + 20 + i,
                         volts=square(*v), contact="none", initial_position=x0,
                         substeps=substeps)
             for i, (v, x0) in enumerate(open_loop)]
    folder.mkdir(parents=True, exist_ok=True)
    return [write_log(folder / f"{r.name}.csv", r) for r in recs]


def _stat(fn, column) -> float:
    """``fn`` over the finite values (NaN when none: e.g. no run settles)."""
    v = np.asarray(column, float)
    return float(fn(v)) if np.isfinite(v).any() else float("nan")


def evaluate(truth: ActuatorParameters, box: UncertaintyBox, controllers, samples: int,
             seed: int, workers: int) -> dict[str, dict[str, float]]:
    """Pass rate and median settling time of each mode's step on the true actuator."""
    from hydroqft.sim.scenario import load_scenario
    from hydroqft.sweep.runner import run_sweep

    out = {}
    for mode, name in SCENARIOS.items():
        sc = load_scenario(name, base=truth, controllers=controllers)
        b = box if mode == "force" else box.subset([s for s in box.symbols if s != "k_e"])
        r = run_sweep(sc, b, samples, "lhs", seed, workers=workers, progress=False)
        df = r.to_pandas()
        out[mode] = {"pass_rate": float(df["passed"].mean()), "runs": int(len(df)),
                     "settling_median_s": _stat(np.nanmedian, df["settling_time"]),
                     "settling_max_s": _stat(np.nanmax, df["settling_time"]),
                     "overshoot_max_percent": _stat(np.nanmax, df["overshoot_percent"]),
                     "failed": sorted({c for f in df["failed"] if f for c in f.split(";")})}
    return out


def bench_one(act: TestActuator, folder: Path, args: argparse.Namespace) -> dict:
    from hydroqft.controllers.file import read_controllers
    from hydroqft.studies.commission import box_toml, commission

    folder.mkdir(parents=True, exist_ok=True)
    (folder / "stated.toml").write_text(_rig_toml(act.stated))
    box = _ranges_box(act)
    (folder / "ranges.toml").write_text(box_toml(box, f"{act.name}: declared ranges"))
    truth = act.truth()
    t0 = time.perf_counter()
    logs = make_logs(truth, folder / "logs", seed=args.seed, open_loop=act.open_loop)
    t_logs = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = commission(logs, folder / "out", config=folder / "stated.toml",
                     box=folder / "ranges.toml", bounds=parse_bounds(args.bounds or []) or None,
                     samples=args.samples, rounds=args.rounds,
                     seed=args.seed, workers=args.workers,
                     note=(lambda line: print("  " + line, flush=True)) if args.verbose
                     else None)
    wall = time.perf_counter() - t0
    summary = json.loads((folder / "out" / "summary.json").read_text())
    cal = summary["stages"]["calibrate"]["parameters"]
    ours = None
    if (folder / "out" / "controllers.json").is_file():
        ctl = read_controllers(folder / "out" / "controllers.json")
        ours = evaluate(truth, box, ctl, args.eval_samples, args.seed + 1, args.workers)
    thesis = evaluate(truth, box, None, args.eval_samples, args.seed + 1, args.workers)
    return {"actuator": act.name, "description": act.description, "logs": len(logs),
            "log_seconds": t_logs, "commission_seconds": wall, "verdict": res.verdict(),
            "stages": {s.name: s.seconds for s in res.stages},
            "calibrated": {s: {"truth": act.hidden.get(s), "stated": act.stated.get(s),
                               "estimate": p["estimate"], "interval_95": p["interval_95"]}
                           for s, p in cal.items()},
            "ours": ours, "thesis": thesis}


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def tables(results: list[dict], args: argparse.Namespace) -> str:
    lines = ["<!-- generated by benchmarks/bench_commission.py --markdown; do not edit -->",
             "# `benchmarks/bench_commission.py` results", "",
             "Regenerate: `python benchmarks/bench_commission.py --bounds k_sp=2e-5:1e-3 "
             "--markdown benchmarks/commission_results.md` (about 20 minutes on 2 cores).",
             "",
             f"Measured on commit {_commit()}, {time.strftime('%Y-%m-%d')}, "
             f"{platform.machine()}, {os.cpu_count()} cores, "
             f"`--samples {args.samples} --rounds {args.rounds} --eval-samples "
             f"{args.eval_samples} --workers {args.workers} --seed {args.seed}"
             + "".join(f" --bounds {b}" for b in args.bounds or []) + "`.", "",
             "| actuator | logs | " + " | ".join(STAGES) + " | commission total | verdict |",
             "|---" * (len(STAGES) + 4) + "|"]
    for r in results:
        st = r["stages"]
        lines.append(f"| {r['actuator']} | {r['logs']} | "
                     + " | ".join(f"{st[s]:.1f} s" for s in STAGES)
                     + f" | {r['commission_seconds']:.1f} s | "
                     f"{'ok' if r['verdict']['ok'] else 'NOT ok'} |")
    lines += ["", "| actuator | parameter | stated | truth (hidden) | calibrated | 95 % "
              "interval |", "|---" * 6 + "|"]
    for r in results:
        for s, c in r["calibrated"].items():
            iv = c["interval_95"]
            ivs = "not identifiable" if iv is None else f"[{iv[0]:.4g}, {iv[1]:.4g}]"
            lines.append(f"| {r['actuator']} | {s} | {c['stated']:.4g} | {c['truth']:.4g} | "
                         f"{c['estimate']:.4g} | {ivs} |")
    lines += ["", "| actuator | step | controllers | pass | runs | settling median | "
              "settling max | overshoot max | failed checks |", "|---" * 9 + "|"]
    for r in results:
        for who in ("ours", "thesis"):
            if r[who] is None:
                continue
            for mode, e in r[who].items():
                lines.append(
                    f"| {r['actuator']} | {mode} ({SCENARIOS[mode]}) | "
                    f"{'commissioned' if who == 'ours' else 'thesis pair'} | "
                    f"{100 * e['pass_rate']:.1f} % | {e['runs']} | "
                    f"{e['settling_median_s']:.3f} s | {e['settling_max_s']:.3f} s | "
                    f"{e['overshoot_max_percent']:.2f} % | {', '.join(e['failed']) or '-'} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--actuators", default=",".join(ACTUATORS))
    ap.add_argument("--samples", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--eval-samples", type=int, default=48)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bounds", action="append", default=None, metavar="NAME=LOW:HIGH",
                    help="the calibration's range of a fitted parameter (commission's "
                    "--bounds); default: the calibration's own plausible ranges")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--markdown", type=Path, default=None)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--verbose", action="store_true")
    args = ap.parse_args()
    names = [n.strip() for n in args.actuators.split(",") if n.strip()]
    unknown = [n for n in names if n not in ACTUATORS]
    if unknown:
        ap.error(f"unknown actuator {unknown[0]!r}; choose from {', '.join(ACTUATORS)}")
    root = args.out or Path(tempfile.mkdtemp(prefix="bench-commission-"))
    results = []
    for n in names:
        print(f"{n}: {ACTUATORS[n].description}", flush=True)
        results.append(bench_one(ACTUATORS[n], root / n, args))
    text = tables(results, args)
    print(text)
    if args.markdown:
        args.markdown.write_text(text)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
