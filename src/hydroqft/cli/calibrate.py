"""``hydroqft calibrate``: fit parameters of the nonlinear rig to logged experiments."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from hydroqft.cli.common import clean, heartbeat
from hydroqft.errors import HydroqftError

#: the global stage's default Sobol' points (hydroqft.ident.calibration.optimize's; kept
#: here so that building the parser imports no numerical module)
GLOBAL_POINTS = 64

#: ranges of calibrate's counts: (option, low, high, what it is)
LIMITS = (("starts", 1, 64, "starting points"), ("seed", 0, 2**32 - 1, "seed"),
          ("profile", 0, 32, "profiled parameters"),
          ("global_points", 0, 4096, "Sobol' points of the global stage (0: none)"),
          ("bootstrap", 0, 5000, "bootstrap replicates (0: none, else 2 or more)"))


def _check_counts(args: argparse.Namespace) -> None:
    """One-line refusals of calibrate's counts outside their ranges."""
    for name, low, high, what in LIMITS:
        value = getattr(args, name)
        if not low <= value <= high:
            raise HydroqftError(f"--{name} {value}: give {what} from {low} to {high}")
    if args.bootstrap == 1:
        raise HydroqftError("--bootstrap 1: give 0 (none) or 2 or more replicates")


def parse_bounds(texts: list[str], source: str = "--bounds") -> dict[str, tuple[float, float]]:
    """Fit ranges from ``NAME=LOW:HIGH`` items (units accepted on either end).

    Parameters
    ----------
    texts : list of str
        Items, each one or more comma-separated ``NAME=LOW:HIGH`` (``d=100:2000``,
        ``beta=0.3 GPa:1.8 GPa``, ``k_e=10 kN/m:1 MN/m``).
    source : str, optional
        Where they come from, for messages.

    Returns
    -------
    dict of str to tuple of float
        Thesis symbol to ``(low, high)``, SI.

    Raises
    ------
    hydroqft.errors.HydroqftError
        One line naming the item and the fix.
    """
    from hydroqft.params.actuator import field_by_key
    from hydroqft.units import parse_quantity

    out: dict[str, tuple[float, float]] = {}
    for item in (i.strip() for text in texts for i in text.split(",") if i.strip()):
        name, eq, rng = item.partition("=")
        low, colon, high = rng.partition(":")
        if not eq or not colon or not low.strip() or not high.strip():
            raise HydroqftError(f"{source} '{item}': give NAME=LOW:HIGH, e.g. d=100:2000 or "
                                "beta=0.3 GPa:1.8 GPa")
        f = field_by_key(name.strip())
        unit = f.metadata["unit"]
        try:
            lo, hi = (parse_quantity(v.strip(), unit) for v in (low, high))
        except HydroqftError as exc:
            raise HydroqftError(f"{source} '{item}': {exc}") from None
        if not lo < hi:
            raise HydroqftError(f"{source} '{item}': the low end must be below the high end")
        out[f.metadata["symbol"]] = (lo, hi)
    return out


def file_bounds(path: str | None) -> dict[str, tuple[float, float]]:
    """``[calibration.bounds]`` of the rig file: ``NAME = ["LOW unit", "HIGH unit"]``.

    Parameters
    ----------
    path : str or None
        The ``--config`` rig file (None: no bounds).

    Returns
    -------
    dict of str to tuple of float
        Thesis symbol to ``(low, high)``, SI.
    """
    if not path:
        return {}
    from hydroqft.errors import ParameterFileError
    from hydroqft.params.actuator import rig_path
    from hydroqft.schema import read_toml

    doc = read_toml(rig_path(path), what="parameter file", error=ParameterFileError)
    table = (doc.get("calibration") or {}).get("bounds") or {}
    if not isinstance(table, dict):
        raise HydroqftError(f"{path}: [calibration.bounds] must be a table of NAME = "
                            "[low, high]")
    items = []
    for name, pair in table.items():
        if not isinstance(pair, list) or len(pair) != 2:
            raise HydroqftError(f"{path}: calibration.bounds.{name}: give [low, high], e.g. "
                                '["0.3 GPa", "1.8 GPa"]')
        items.append(f"{name}={pair[0]}:{pair[1]}")
    return parse_bounds(items, f"{path}: calibration.bounds")


_file_bounds = file_bounds     # the name cli/commission.py imported first


def cmd_calibrate(args: argparse.Namespace) -> int:
    from hydroqft.ident.calibrate import calibrate
    from hydroqft.ident.calibration import read_log
    from hydroqft.params.actuator import ActuatorParameters

    _check_counts(args)
    params = ActuatorParameters.from_toml(args.config) if args.config else None
    symbols = [s.strip() for s in args.fit.split(",") if s.strip()]
    bounds = {**file_bounds(args.config), **parse_bounds(args.bounds or [])}
    logs = [read_log(p) for p in args.logs]
    with heartbeat(f"calibrate ({len(logs)} record(s), fitting {', '.join(symbols)})",
                   enabled=not args.json):
        res = calibrate(logs, params=params, fit=symbols, bounds=bounds or None,
                        starts=args.starts, seed=args.seed, bootstrap=args.bootstrap,
                        profile=args.profile, loop_sensors=not args.ideal_sensors,
                        global_points=args.global_points)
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
              f"{r.name} {r.mean_fit_percent:.1f} %" + ("" if r.used else " (left out)")
              for r in res.records))
    for line in leverage_lines(res):
        print(line)
    for note in res.notes:
        print(f"note: {note}")
    for f in files:
        print(f"wrote {f}")
    return 0


def leverage_lines(res: Any) -> list[str]:
    """The table of which record determines which parameter (each used record's
    ``leverage``); none for a single record.

    Parameters
    ----------
    res : CalibrationResult
        The fit.

    Returns
    -------
    list of str
    """
    used = [r for r in res.records if r.leverage]
    if len(used) < 2:
        return []
    width = max(len(r.name) for r in used)
    return (["standard error without the record / with it (which record determines what):",
             " " * (width + 2) + "".join(f"{s:>9}" for s in res.symbols)]
            + [f"  {r.name:<{width}}" + "".join(f"{r.leverage[s]:>9.3g}" for s in res.symbols)
               for r in used])


def add_parser(sub: Any) -> None:
    """Add ``calibrate`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("calibrate", help="fit parameters of the nonlinear rig to logged "
                       "experiments (docs/calibration.md)")
    p.add_argument("logs", nargs="+", metavar="LOG.csv", help="log file(s): a TOML '#' header "
                   "naming the experiment, columns 'name [unit]'")
    p.add_argument("--fit", required=True, help="parameters to fit, comma-separated thesis "
                   "symbols: --fit k_e,tau,d")
    p.add_argument("--config", help="TOML file of actuator parameters: the rig and start "
                   "(fit ranges in a [calibration.bounds] table: d = [\"100 N*s/m\", "
                   "\"2000 N*s/m\"])")
    p.add_argument("--bounds", action="append", metavar="NAME=LOW:HIGH", help="fit range of "
                   "a parameter, units accepted (beta=0.3 GPa:1.8 GPa); repeat or separate "
                   "by commas; default: the plausible ranges of docs/calibration.md")
    p.add_argument("--out", help="folder for rig.toml, box.toml, calibration.json/.png")
    p.add_argument("--starts", type=int, default=1, help="accurate local fits, from the "
                   "best optima of the global stage (default 1)")
    p.add_argument("--global-points", type=int, default=GLOBAL_POINTS, help="Sobol' points "
                   "over the ranges (log-scaled) costed on a coarse model before the local "
                   f"fit (default {GLOBAL_POINTS}; 0: none, then --starts adds Sobol' "
                   "starting points)")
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
