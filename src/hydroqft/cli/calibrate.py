"""``hydroqft calibrate``: fit parameters of the nonlinear rig to logged experiments."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from hydroqft.cli.common import clean
from hydroqft.errors import HydroqftError


def cmd_calibrate(args: argparse.Namespace) -> int:
    from hydroqft.ident.calibrate import calibrate
    from hydroqft.ident.calibration import read_log
    from hydroqft.params.actuator import ActuatorParameters

    params = ActuatorParameters.from_toml(args.config) if args.config else None
    symbols = [s.strip() for s in args.fit.split(",") if s.strip()]
    if args.starts < 1:
        raise HydroqftError(f"--starts {args.starts} must be >= 1")
    res = calibrate([read_log(p) for p in args.logs], params=params, fit=symbols,
                    starts=args.starts, seed=args.seed, bootstrap=args.bootstrap,
                    profile=args.profile, loop_sensors=not args.ideal_sensors)
    files = res.write(args.out, sources=[Path(p).name for p in args.logs],
                      plot=not args.no_plot) if args.out else []
    if args.json:
        print(json.dumps(clean({**res.to_json(), "files": files}), indent=2))
        return 0
    for s in res.symbols:
        iv = res.intervals[s]
        span = (f"[{iv[0]:.5g}, {iv[1]:.5g}]" if iv is not None
                else f"not identifiable ({res.verdicts[s]})")
        if iv is not None and res.interval_sources.get(s) == "profile":
            span += " (profile)"
        boot = res.bootstrap_intervals
        extra = (f"; bootstrap [{boot[s][0]:.5g}, {boot[s][1]:.5g}]"
                 if boot and s in boot else "")
        print(f"{s:>10} = {res.estimates[s]:<12.6g} 95 % {span}{extra}")
    for s, prof in res.profiles.items():
        ends = ", ".join(f"{side} {v:.5g}" if v is not None else f"{side} open"
                         for side, v in (("lower", prof.lower), ("upper", prof.upper)))
        print(f"profile {s}: {prof.verdict} ({ends}; {len(prof.values)} points, threshold "
              f"Delta J {prof.threshold:.4g})")
    print(f"rank {res.rank} of {len(res.symbols)}, condition number "
          f"{res.condition_number:.3g}; fit " + ", ".join(
              f"{k} {v:.1f} %" for k, v in res.fit_percent.items()))
    for note in res.notes:
        print(f"note: {note}")
    for f in files:
        print(f"wrote {f}")
    return 0


def add_parser(sub: Any) -> None:
    """Add ``calibrate`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("calibrate", help="fit parameters of the nonlinear rig to logged "
                       "experiments (docs/calibration.md)")
    p.add_argument("logs", nargs="+", metavar="LOG.csv", help="log file(s): a TOML '#' header "
                   "naming the experiment, columns 'name [unit]'")
    p.add_argument("--fit", required=True, help="parameters to fit, comma-separated thesis "
                   "symbols: --fit k_e,tau,d")
    p.add_argument("--config", help="TOML file of actuator parameters: the rig and start")
    p.add_argument("--out", help="folder for rig.toml, box.toml, calibration.json/.png")
    p.add_argument("--starts", type=int, default=1, help="starting points (start values + "
                   "Sobol' points), default 1")
    p.add_argument("--seed", type=int, default=0, help="seed of the Sobol' points and the "
                   "bootstrap")
    p.add_argument("--bootstrap", type=int, default=0, help="replicates of the moving-block "
                   "residual bootstrap over segments, each a refit (default 0: none; 20 or "
                   "more for a usable interval)")
    p.add_argument("--profile", type=int, default=1, help="profile likelihoods of the N "
                   "worst-determined parameters (default 1; 0: none)")
    p.add_argument("--ideal-sensors", action="store_true", help="closed-loop records run "
                   "with ideal sensors (default: the rig's noise and quantization in the "
                   "feedback path, as the real loop had)")
    p.add_argument("--no-plot", action="store_true", help="skip the figure")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_calibrate)
