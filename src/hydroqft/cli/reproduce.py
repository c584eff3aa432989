"""``hydroqft reproduce``: the thesis end to end, one HTML report."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from hydroqft.cli.common import clean


def cmd_reproduce(args: argparse.Namespace) -> int:
    from hydroqft.reproduce import reproduce

    res = reproduce(args.out, quick=args.quick, config=args.config, box=args.box,
                    controllers=args.controllers, progress=True)
    if args.json:
        print(json.dumps(clean(res.to_json()), indent=2))
    else:
        for line in res.summary_lines():
            print(line)
    if not res.ok:
        print(res.failure_line(), file=sys.stderr)
        return 1
    return 0


def add_parser(sub: Any) -> None:
    """Add ``reproduce`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("reproduce", help="the thesis end to end: families, QFT designs, "
                       "scenarios, contact task, HTML report")
    p.add_argument("--quick", action="store_true", help="small families, one design per "
                   "mode, a subset of the scenarios (under a minute)")
    p.add_argument("--config", help="TOML file: your actuator parameters, uncertainty boxes, "
                   "family sizes, scenarios (see docs/reproduce.md)")
    p.add_argument("--box", help="uncertainty box of the force and position families and "
                   "sweeps: 4.1, 4.2, 5.1 or a box TOML (replaces the config's "
                   "[uncertainty]; default with --config: Tables 4.2 / 5.1's relative "
                   "ranges about your rig's values)")
    p.add_argument("--controllers", metavar="FILE", help="a controllers file (JSON: qft "
                   "design --out, the shaper's save, a run's qft/controllers.json): its G/F "
                   "run the scenarios, sweeps and contact task instead of hydroqft's designs")
    p.add_argument("--out", default="reproduce_out", help="output folder (default "
                   "reproduce_out)")
    p.add_argument("--json", action="store_true", help="print a summary JSON on stdout")
    p.set_defaults(func=cmd_reproduce)
