"""``hydroqft sweep``: Monte Carlo / grid sweep of a scenario over an uncertainty box."""

from __future__ import annotations

import argparse
import json
import re
from typing import Any

from hydroqft.cli.common import (
    add_rig_arguments,
    check_counts,
    clean,
    max_memory,
    max_time,
    rig_scenario,
)
from hydroqft.errors import HydroqftError

#: a dask scheduler address: [protocol://]host:port (or an in-process address)
_SCHEDULER_ADDRESS = re.compile(r"(?:(?:tcp|tls|ucx|ws|wss)://)?[A-Za-z0-9._\-]+:[0-9]{1,5}"
                                r"|(?:tcp|tls|ucx|ws|wss)://\[[0-9A-Fa-f:.]+\]:[0-9]{1,5}"
                                r"|inproc://\S+")


def cmd_sweep(args: argparse.Namespace) -> int:
    from hydroqft.sweep import sweep_main
    from hydroqft.sweep.main import DEFAULT_MAX_TIME

    check_counts(args, "sweep", ("samples", "workers", "seed"))
    budgets = {"max_memory": max_memory(args.max_memory),
               "max_time": max_time(args.max_time, DEFAULT_MAX_TIME)}
    if args.scheduler is not None and not _SCHEDULER_ADDRESS.fullmatch(args.scheduler):
        raise HydroqftError(f"--scheduler {args.scheduler!r} is not a dask scheduler address; "
                            "give e.g. tcp://host:8786 or host:8786")
    scenario, box = rig_scenario(args)
    result = sweep_main(scenario, args.samples, args.method, args.seed, args.workers,
                        args.scheduler, args.out, args.resume, args.json, box=box,
                        metric=args.metric, plots=args.out is not None and not args.no_plot,
                        **budgets)
    if args.json:
        print(json.dumps(clean(result.to_json()), indent=2))
    else:
        for line in result.summary_lines():
            print(line)
    return 0


def add_parser(sub: Any) -> None:
    """Add ``sweep`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("sweep", help="Monte Carlo / grid sweep of a scenario over an "
                       "uncertainty box")
    p.add_argument("scenario")
    p.add_argument("--samples", type=int, default=1000)
    p.add_argument("--method", default="lhs",
                   choices=["sobol", "lhs", "random", "grid", "vertices"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--box", default="4.2", help="uncertainty box of rig parameters: 4.2, "
                   "5.1 or a TOML file (4.1 holds the linear model's coefficients)")
    add_rig_arguments(p)
    p.add_argument("--workers", type=int, default=1, help="local processes")
    p.add_argument("--scheduler", help="dask scheduler address, e.g. tcp://host:8786")
    p.add_argument("--metric", help="metric that ranks the worst sample")
    p.add_argument("--out", help="folder for Parquet chunks, results and plots")
    p.add_argument("--resume", action="store_true", help="continue an interrupted sweep")
    p.add_argument("--no-plot", action="store_true",
                   help="with --out: no figures (histograms.png, pass_fail.png)")
    p.add_argument("--max-memory", metavar="SIZE", help="memory budget of the sweep's "
                   "tables, e.g. 8GiB (default 2GiB; see docs/robustness.md)")
    p.add_argument("--max-time", metavar="DURATION", help="budget of the estimated wall "
                   "time, e.g. 48h (default 24h)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_sweep)
