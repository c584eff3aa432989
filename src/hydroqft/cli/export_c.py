"""``hydroqft export-c``: the discrete controllers as C99 source."""

from __future__ import annotations

import argparse
from typing import Any

from hydroqft.errors import HydroqftError


def cmd_export_c(args: argparse.Namespace) -> int:
    from hydroqft.controllers.c_export import LoopDesign, export_c
    from hydroqft.controllers.library import PAIRS, get

    def pair(name: str) -> LoopDesign:
        if name not in PAIRS:
            raise HydroqftError(f"unknown controller pair '{name}'; use one of "
                                f"{', '.join(PAIRS)}")
        g, f = PAIRS[name]
        return LoopDesign(get(g), get(f))

    from hydroqft.units import parse_quantity

    def q(text: str, unit: str, what: str) -> float:
        try:
            return float(parse_quantity(text, unit))
        except ValueError as exc:
            raise HydroqftError(f"{what}: {exc}") from None

    u_max = q(args.u_max, "V", "--u-max")
    threshold = q(args.threshold, "N", "--threshold")
    hysteresis = q(args.hysteresis, "N", "--hysteresis")
    if u_max <= 0:
        raise HydroqftError(f"--u-max {args.u_max}: the saturation must be > 0 V")
    if threshold <= 0:
        raise HydroqftError(f"--threshold {args.threshold}: the switching force must be > 0 N")
    if not 0 <= hysteresis < threshold:
        raise HydroqftError(f"--hysteresis {args.hysteresis}: give 0 <= hysteresis < "
                            f"--threshold ({threshold:g} N)")
    files = export_c(args.out, position=pair(args.position), force=pair(args.force),
                     sampling_rate=q(args.rate, "Hz", "--rate"), u_max=u_max,
                     threshold=threshold, hysteresis=hysteresis, bumpless=args.bumpless)
    for f in files:
        print(f)
    return 0


def add_parser(sub: Any) -> None:
    """Add ``export-c`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("export-c", help="write the discrete controllers as C99 source")
    p.add_argument("--out", default="hqft_c", help="output folder (default hqft_c)")
    p.add_argument("--rate", default="200 Hz", help="sampling rate (default 200 Hz)")
    p.add_argument("--position", default="position", help="position controller pair")
    p.add_argument("--force", default="force-nonlinear", help="force controller pair")
    p.add_argument("--u-max", default="3 V", help="output saturation (default 3 V)")
    p.add_argument("--threshold", default="50 N", help="contact switching force f_sw")
    p.add_argument("--hysteresis", default="20 N", help="switch-back hysteresis")
    p.add_argument("--bumpless", action="store_true", help="bumpless switching")
    p.set_defaults(func=cmd_export_c)
