"""``hydroqft commission``: a new actuator from its logs to certified C code, one command
(docs/commissioning.md)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

#: exit code when a stage's result fails (a design that does not pass the rig, a contact
#: controller not certified, a stage that could not run)
EXIT_NOT_OK = 1


def parse_bounds(items: list[str] | None) -> dict[str, tuple[float, float]]:
    """``NAME=LOW:HIGH`` items (units accepted: ``k_e=10kN/m:1MN/m``) as SI ranges.

    Raises
    ------
    HydroqftError
        A malformed item, an unknown parameter, a unit of the wrong kind or LOW >= HIGH.
    """
    from hydroqft.errors import HydroqftError
    from hydroqft.params.actuator import field_by_key
    from hydroqft.units import parse_quantity

    out: dict[str, tuple[float, float]] = {}
    for item in items or []:
        name, eq, rng = item.partition("=")
        lo_text, colon, hi_text = rng.partition(":")
        if not (eq and colon and name.strip() and lo_text.strip() and hi_text.strip()):
            raise HydroqftError(f"--bounds {item!r}: write NAME=LOW:HIGH, e.g. "
                                "k_sp=2e-5:1e-3 or k_e=10kN/m:1MN/m")
        f = field_by_key(name.strip())
        unit = f.metadata["unit"]
        lo, hi = (parse_quantity(v.strip(), unit) for v in (lo_text, hi_text))
        if not lo < hi:
            raise HydroqftError(f"--bounds {item!r}: LOW must be below HIGH")
        out[f.metadata["symbol"]] = (lo, hi)
    return out


def cmd_commission(args: argparse.Namespace) -> int:
    from hydroqft.studies.commission import commission

    fit = [s.strip() for s in args.fit.split(",") if s.strip()]
    result = commission(args.logs, args.out, config=args.config, box=args.box, fit=fit,
                        bounds=parse_bounds(args.bounds),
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
                   "calibration's range of a fitted parameter, units accepted (repeat the "
                   "flag per parameter; default: the calibration's plausible ranges)")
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
