"""``hydroqft export-c``: the discrete controllers as C99 source."""

from __future__ import annotations

import argparse
import math
from typing import Any

from hydroqft.cli.common import controllers, rig
from hydroqft.errors import HydroqftError

#: the library pair of each loop when neither ``--controllers`` nor the flag gives one
DEFAULT_PAIRS = {"position": "position", "force": "force-nonlinear"}


def _quantity(text: str, unit: str, what: str) -> float:
    from hydroqft.units import parse_quantity

    try:
        return float(parse_quantity(text, unit))
    except ValueError as exc:
        raise HydroqftError(f"{what}: {exc}") from None


def _library_pair(name: str) -> Any:
    from hydroqft.controllers.c_export import LoopDesign
    from hydroqft.controllers.library import PAIRS, get

    if name not in PAIRS:
        raise HydroqftError(f"unknown controller pair '{name}'; use one of {', '.join(PAIRS)}")
    g, f = PAIRS[name]
    return LoopDesign(get(g), get(f))


def _loops(args: argparse.Namespace, ctl: Any) -> dict[str, Any]:
    """Each loop from the controllers file or its ``--position`` / ``--force`` pair; a
    mode the file lacks needs the flag, a mode in both is refused."""
    loops = {}
    for mode in ("position", "force"):
        flag = getattr(args, mode)
        if ctl is not None and mode in ctl:
            if flag is not None:
                raise HydroqftError(f"--{mode} {flag}: the {mode} loop is in --controllers "
                                    f"{ctl.label}; give it once")
            continue
        if ctl is not None and flag is None:
            raise HydroqftError(f"--controllers {ctl.label} has no {mode} controller (it has "
                                f"{', '.join(ctl.pairs)}); add a {mode!r} entry or give "
                                f"--{mode} PAIR")
        loops[mode] = _library_pair(flag if flag is not None else DEFAULT_PAIRS[mode])
    return loops


def _rate(args: argparse.Namespace, params: Any) -> float:
    """The sample rate: ``--rate``, else the rig's ``f_samp``; both must agree."""
    if args.rate is None:
        return float(params.sample_rate)
    rate = _quantity(args.rate, "Hz", "--rate")
    if args.config and not math.isclose(rate, params.sample_rate, rel_tol=1e-9):
        raise HydroqftError(f"--rate {args.rate} differs from the rig's f_samp "
                            f"{params.sample_rate:g} Hz (--config {args.config}); leave "
                            "--rate out (the rig's rate is the controller's)")
    return rate


def cmd_export_c(args: argparse.Namespace) -> int:
    from hydroqft.controllers.c_export import export_c
    from hydroqft.params.actuator import ActuatorParameters

    params = rig(args.config) or ActuatorParameters.default()
    rate = _rate(args, params)
    ctl = controllers(args.controllers)
    if ctl is not None:
        ctl.check_rate(rate, f"the export (--rate {args.rate})" if args.rate else
                       f"the rig (--config {args.config})" if args.config else
                       "the default rig (give your rig: --config)")
    loops = _loops(args, ctl)
    u_max = float(params.u_max) if args.u_max is None else _quantity(args.u_max, "V",
                                                                         "--u-max")
    threshold = _quantity(args.threshold, "N", "--threshold")
    hysteresis = _quantity(args.hysteresis, "N", "--hysteresis")
    if u_max <= 0:
        raise HydroqftError(f"--u-max {args.u_max}: the saturation must be > 0 V")
    if threshold <= 0:
        raise HydroqftError(f"--threshold {args.threshold}: the switching force must be > 0 N")
    if not 0 <= hysteresis < threshold:
        raise HydroqftError(f"--hysteresis {args.hysteresis}: give 0 <= hysteresis < "
                            f"--threshold ({threshold:g} N)")
    libs = [f"{m}: library pair {getattr(args, m) or DEFAULT_PAIRS[m]}" for m in loops]
    if ctl is not None:
        libs.insert(0, f"controllers file {ctl.label}")
    source = "; ".join(libs)
    files = export_c(args.out, controllers=ctl, sample_rate=rate, u_max=u_max,
                     threshold=threshold, hysteresis=hysteresis, bumpless=args.bumpless,
                     source=source, **loops)
    for f in files:
        print(f)
    return 0


def add_parser(sub: Any) -> None:
    """Add ``export-c`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("export-c", help="write the discrete controllers as C99 source")
    p.add_argument("--out", default="hqft_c", help="output folder (default hqft_c)")
    p.add_argument("--controllers", metavar="FILE", help="controllers file (JSON of `qft "
                   "design --out`, the shaper or reproduce): its G/F are exported; its "
                   "sample_rate_hz must be the rate")
    p.add_argument("--config", help="TOML file of actuator parameters (your rig): its f_samp "
                   "is the rate and its u_max the saturation")
    p.add_argument("--rate", help="sample rate (default: the rig's f_samp, 200 Hz on the "
                   "default rig)")
    p.add_argument("--position", help="position controller pair (default position; with "
                   "--controllers only for a file without a position entry)")
    p.add_argument("--force", help="force controller pair (default force-nonlinear; with "
                   "--controllers only for a file without a force entry)")
    p.add_argument("--u-max", help="output saturation (default: the rig's u_max, 3 V)")
    p.add_argument("--threshold", default="50 N", help="contact switching force f_sw")
    p.add_argument("--hysteresis", default="20 N", help="switch-back hysteresis")
    p.add_argument("--bumpless", action="store_true", help="bumpless switching")
    p.set_defaults(func=cmd_export_c)
