"""``hydroqft worst-case``: search the box for the worst value of a metric."""

from __future__ import annotations

import argparse
import json
import os
import shlex
from pathlib import Path
from typing import Any

from hydroqft.cli.common import add_rig_arguments, check_counts, clean, rig_scenario
from hydroqft.errors import HydroqftError


def _read_sweep_table(path: str) -> Any:
    """A sweep table (``results.parquet`` or a sweep CSV) for ``worst-case --start``."""
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise HydroqftError(f"--start {p}: no such file; give the results.parquet (or CSV) "
                            "of a sweep of the same scenario and box")
    try:
        table = pd.read_csv(p) if p.suffix.lower() == ".csv" else pd.read_parquet(p)
    except Exception as exc:  # unreadable: one line
        raise HydroqftError(f"--start {p}: cannot read it as a sweep table "
                            f"({type(exc).__name__}); give a results.parquet or CSV") from None
    for c in ("failed", "error"):
        if c in table.columns:
            table[c] = table[c].astype(object).fillna("").astype(str)
    return table


def cmd_worst_case(args: argparse.Namespace) -> int:
    from hydroqft.sweep import worst_case

    check_counts(args, "worst-case", ("seed-samples", "starts", "generations", "maxiter",
                                      "workers", "seed"), upper_only=True)

    if args.workers < 1:
        raise HydroqftError(f"--workers {args.workers} must be >= 1")
    start = None
    if args.start is not None:
        start = _read_sweep_table(args.start)
    scenario, box = rig_scenario(args)
    wc = worst_case(scenario, box, args.metric, n_starts=args.starts,
                    maxiter=args.maxiter, seed=args.seed, method=args.method,
                    seed_samples=0 if start is not None else args.seed_samples,
                    generations=args.generations, workers=args.workers, start=start)
    payload = wc.to_json()
    if args.json:
        print(json.dumps(clean(payload), indent=2))
    else:
        how = (f"{wc.method.replace('_', ' ')}, {wc.evaluations} runs"
               + (f", {wc.generations} generations" if wc.generations else "")
               + f", {wc.starts} starts from the seeding sweep's worst"
               + (f" of {wc.seed_samples} LHS samples (worst {wc.sweep_worst:.6g})"
                  if wc.sweep_worst is not None else ""))
        verdict = "" if wc.passed is None else (
            ": passes the sweep limits" if wc.passed else
            f": FAILS the sweep limits ({', '.join(wc.failed)})")
        print(f"worst {wc.metric} = {wc.value:.6g} ({how}){verdict}; at")
        for k, v in wc.parameters.items():
            print(f"  {k} = {v:.6g}")
        from hydroqft.params.actuator import field_by_key

        def with_unit(key: str, value: float) -> str:
            unit = field_by_key(key).metadata["unit"]
            return f"{value:.6g}" if unit == "1" else f"{value:.6g}{unit}"

        sets = " ".join(f"--set {k}={with_unit(k, v)}" for k, v in wc.parameters.items())
        rig = "".join(f" --{flag} {shlex.quote(value)}" for flag, value in (
            ("config", args.config), ("controllers", args.controllers)) if value)
        print(f"replay: hydroqft simulate {args.scenario}{rig} {sets}")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``worst-case`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("worst-case", help="search the box for the worst value of a metric")
    p.add_argument("scenario")
    p.add_argument("--metric", required=True)
    p.add_argument("--box", default="4.2", help="uncertainty box of rig parameters: 4.2, 5.1 or a "
                   "TOML file (4.1 holds the linear model's coefficients)")
    add_rig_arguments(p)
    p.add_argument("--method", default="differential_evolution",
                   choices=["differential_evolution", "multistart"],
                   help="global search (default) or Powell from the sweep's worst samples")
    p.add_argument("--seed-samples", type=int, default=200,
                   help="LHS samples of the seeding sweep (default 200; 0: none)")
    p.add_argument("--start", help="seed with a sweep already run over the same scenario "
                   "and box instead (its results.parquet or CSV)")
    p.add_argument("--starts", type=int, default=3,
                   help="worst seeding samples that start the search")
    p.add_argument("--generations", type=int, default=15,
                   help="differential-evolution generations (default 15)")
    p.add_argument("--maxiter", type=int, default=200,
                   help="runs per local search (the polish, or each multistart search)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="local processes (default 2, or 1 on a one-core machine)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_worst_case)
