"""``hydroqft parameters``: list every actuator parameter (symbol, default, unit)."""

from __future__ import annotations

import argparse
import json
from typing import Any


def cmd_parameters(args: argparse.Namespace) -> int:
    from hydroqft.params.actuator import (
        ActuatorParameters,
        field_by_key,
        parameter_table,
        range_text,
    )

    values = ActuatorParameters.default().to_symbol_dict()
    rows = parameter_table()
    if args.json:
        print(json.dumps([{**r, "default": values[r["symbol"]]} for r in rows], indent=2))
        return 0
    for r in rows:
        allowed = range_text(field_by_key(r["symbol"]))
        print(f"{r['symbol']:<9} {values[r['symbol']]:<12.6g} {r['unit']:<7} {allowed:<24} "
              f"{r['description']}")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``parameters`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("parameters", help="list actuator parameters (symbol, default, unit)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_parameters)
