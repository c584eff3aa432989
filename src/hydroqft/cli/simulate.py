"""``hydroqft simulate``: run a scenario on the virtual rig."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from hydroqft.budget import check_number, limit
from hydroqft.cli.common import clean, max_memory, parse_sets, user_scenario, warn_overrides


def cmd_simulate(args: argparse.Namespace) -> int:
    from hydroqft._safety import output_lock
    from hydroqft.sim.runner import run_scenario

    start = time.perf_counter()
    budget: dict[str, float] = {}
    if args.max_steps is not None:
        budget["max_steps"] = check_number("--max-steps", args.max_steps, 1.0,
                                           limit("simulate --max-steps").high)
    if args.max_memory is not None:
        budget["max_memory"] = max_memory(args.max_memory)
    overrides = parse_sets(args.set or [])
    scenario = user_scenario(args.scenario, config=args.config,
                             controllers_file=args.controllers, overrides=overrides)
    warn_overrides(scenario.overrides)
    out_dir = Path(args.out) if args.out else Path("runs") / scenario.name
    with output_lock(out_dir, "simulate"):   # the whole command: a second one fails at once
        result = run_scenario(scenario, progress=not args.json, **budget)
        files = result.save(out_dir, plot=not args.no_plot)
    metrics = dict(result.metrics)
    if len(result.results) == 1:
        metrics = {**metrics["runs"][result.results[0][0]], **metrics}
    payload = {
        "scenario": scenario.name,
        "title": scenario.title,
        "controllers": scenario.controllers_source or None,
        "overrides": list(scenario.overrides),
        "parameters": scenario.runs[0][1].params.to_symbol_dict(),
        "runs": [{"label": label, "parameters": setup.params.to_symbol_dict()}
                 for label, setup in scenario.runs] if len(scenario.runs) > 1 else None,
        "metrics": metrics,
        "files": files,
        "wall_time_s": time.perf_counter() - start,
    }
    if args.json:
        print(json.dumps(clean(payload), indent=2))
    else:
        print(f"{scenario.name}: {scenario.title}")
        run_items = [] if scenario.voltages else result.metrics["runs"].items()
        for label, rm in run_items:
            shown = {k: v for k, v in rm.items() if k in (
                "rise_time", "settling_time", "overshoot_percent", "steady_state_error",
                "peak_control_voltage", "contact_time", "approach_velocity", "rebounds")}
            text = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                             for k, v in shown.items() if v is not None)
            print(f"  {label}: {text}")
            for step in rm.get("steps", []):
                print(f"    step at {step['start']:g} s: {step['controlled']} -> "
                      f"{step.get('target')}, final {step.get('final_value', float('nan')):.4g}"
                      f", settling {step.get('settling_time') or float('nan'):.3g} s")
        if "steady_velocity" in result.metrics:
            for (v, vel), rm in zip(result.metrics["steady_velocity"],
                                    result.metrics["runs"].values(), strict=True):
                note = "  (stick-slip)" if rm["velocity_std"] > 0.01 * abs(vel) else ""
                print(f"  u = {v:+.2f} V: v = {vel * 1e3:+.1f} mm/s{note}")
        print(f"wrote {len(files)} files to {out_dir}/ in {payload['wall_time_s']:.2f} s")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``simulate`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("simulate", help="run a scenario on the virtual rig")
    p.add_argument("scenario", help="built-in scenario name (see `hydroqft scenarios`) or a "
                   ".toml file")
    p.add_argument("--out", help="output folder (default runs/NAME)")
    p.add_argument("--set", action="append", metavar="SYMBOL=VALUE",
                   help="override a parameter: --set p_s=1500psi; a bare number is SI and "
                   "is refused for Pa, m^2, m^3, m^3/s (give the unit)")
    p.add_argument("--config", help="TOML file of actuator parameters (your rig)")
    p.add_argument("--controllers", metavar="FILE", help="controllers file (JSON of `qft "
                   "design --out`, the shaper or reproduce) the runs use instead of the "
                   "scenario's; its sample_rate_hz must be the rig's f_samp")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--no-plot", action="store_true", help="skip the figure")
    p.add_argument("--max-steps", type=float, metavar="N",
                   help="budget of each run in RK4 steps (default 2e8, see docs/reliability.md)")
    p.add_argument("--max-memory", metavar="SIZE",
                   help="budget of each run's arrays, e.g. 8GiB (default 2GiB)")
    p.set_defaults(func=cmd_simulate)
