"""``hydroqft commission``: a new actuator from its logs to certified C code, one command
(docs/commissioning.md)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

#: exit code when a stage's result fails (a design that does not pass the rig, a contact
#: controller not certified, a stage that could not run)
EXIT_NOT_OK = 1


def cmd_commission(args: argparse.Namespace) -> int:
    from hydroqft.cli.calibrate import file_bounds, parse_bounds
    from hydroqft.studies.commission import commission

    fit = [s.strip() for s in args.fit.split(",") if s.strip()]
    # the fit's ranges as `calibrate` takes them: the rig file's [calibration.bounds],
    # then --bounds over them
    bounds = {**file_bounds(args.config), **parse_bounds(args.bounds or [])}
    result = commission(args.logs, args.out, config=args.config, box=args.box, fit=fit,
                        bounds=bounds or None,
                        position=args.position, force=args.force, samples=args.samples,
                        rounds=args.rounds, seed=args.seed, workers=args.workers,
                        starts=args.starts, cert_points=args.cert_points,
                        family_samples=args.family_samples,
                        note=lambda line: print(f"hydroqft: {line}", file=sys.stderr))
    v = result.verdict()
    print(f"verdict: {'ok' if v['ok'] else 'NOT ok'}")
    for line in v["stages"]:
        print(f"  {line}")
    print(f"wrote {args.out}/ ({', '.join(result.files)})")
    return 0 if result.ok else EXIT_NOT_OK


def add_parser(sub: Any) -> None:
    """Add ``commission`` (its flags and help) to the subcommands ``sub``."""
    from hydroqft.studies.commission import DEFAULT_FIT

    p = sub.add_parser("commission", help="a new actuator end to end: calibrate, box, "
                       "design, certify, export C (docs/commissioning.md)")
    p.add_argument("logs", nargs="+", metavar="LOG.csv", help="logged experiments "
                   "(docs/calibration.md's log format)")
    p.add_argument("--config", help="TOML file of your rig: the start of the calibration")
    p.add_argument("--box", help="box TOML of your operating ranges (actuator parameters "
                   "only); default: the thesis tables' relative ranges about the "
                   "calibrated rig")
    p.add_argument("--out", required=True, help="folder for rig.toml, box.toml, "
                   "controllers.json, certificate.json, c/, report.html, summary.json")
    p.add_argument("--fit", default=",".join(DEFAULT_FIT), help="parameters to calibrate, "
                   f"comma-separated thesis symbols (default {','.join(DEFAULT_FIT)})")
    p.add_argument("--bounds", action="append", metavar="NAME=LOW:HIGH", help="the "
                   "calibration's range of a fitted parameter, units accepted (as "
                   "`calibrate --bounds`; over the rig file's [calibration.bounds]; default: "
                   "the calibration's plausible ranges)")
    p.add_argument("--position", help="position design file (default: the shipped "
                   "'position')")
    p.add_argument("--force", help="force design file (default: the shipped "
                   "'force_nonlinear')")
    p.add_argument("--family-samples", type=int, default=25, help="parameter sets per "
                   "LTI-equivalent family of the calibrated rig (default 25)")
    p.add_argument("--samples", type=int, default=100, help="rig sweep samples per design "
                   "round (default 100)")
    p.add_argument("--rounds", type=int, default=3, help="design rounds through the rig "
                   "(default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sweeps and the "
                   "calibration's starts")
    p.add_argument("--workers", type=int, default=1, help="worker processes of the sweeps")
    p.add_argument("--starts", type=int, default=1, help="calibration starting points")
    p.add_argument("--cert-points", type=int, default=8, help="most parameter points of "
                   "the certificate: the box's vertices when no more, else this many "
                   "Latin-hypercube points (default 8; the dwell check's memory grows "
                   "with their square)")
    p.set_defaults(func=cmd_commission)
