"""``hydroqft scenarios``: list the built-in scenarios."""

from __future__ import annotations

import argparse
import json
from typing import Any


def cmd_scenarios(args: argparse.Namespace) -> int:
    from hydroqft.sim.scenario import builtin_names, load_scenario

    rows = []
    for name in builtin_names():
        sc = load_scenario(name)
        rows.append((name, sc.title))
    if args.json:
        print(json.dumps([{"name": n, "title": t} for n, t in rows], indent=2))
        return 0
    width = max(len(n) for n, _ in rows)
    for name, title in rows:
        print(f"{name:<{width}}  {title}")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``scenarios`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_scenarios)
