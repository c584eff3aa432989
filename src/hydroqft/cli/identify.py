"""``hydroqft identify``: fit a transfer function to measured I/O records (Golubev)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from hydroqft.cli.common import EXIT_POOR_FIT, clean, read_records
from hydroqft.errors import HydroqftError


def cmd_identify(args: argparse.Namespace) -> int:
    from hydroqft.ident import GolubevEstimator

    if args.min_fit is not None and not (math.isfinite(args.min_fit) and args.min_fit <= 100):
        raise HydroqftError(f"--min-fit {args.min_fit:g}: give a fit threshold in percent, "
                            "at most 100")
    records = read_records(args.data, args.time, args.input, args.output, args.record)
    _check_samples(records)
    est = GolubevEstimator(args.num_order, args.den_order, window=_window(args.window))
    if args.min_fit is not None:
        est.min_fit_percent = args.min_fit
    try:
        est.fit_many([(t, u, y) for _, t, u, y in records])
    except HydroqftError as exc:
        raise HydroqftError(f"identification failed: {exc}") from None
    files: list[str] = []
    if args.out:
        files = _identify_plot(args.out, est, records)
    issues = est.quality_issues_
    payload = {"num": list(map(float, est.num_)), "den": list(map(float, est.den_)),
               "fit_percent": float(est.fit_percent_), "residual": float(est.residual_),
               "records": len(records),
               "fit_percent_per_record": list(map(float, est.fit_percents_)),
               "separate_fit_percent_per_record": list(map(float,
                                                           est.separate_fit_percents_)),
               "stable": est.stable_, "condition_number": est.condition_number_,
               "joint_consistent": est.joint_consistent_, "acceptable": not issues,
               "issues": issues, "window_s": est.window_s_,
               "transfer_function": str(est.tf_), "files": files}
    if args.json:
        print(json.dumps(clean(payload), indent=2))
    else:
        print(f"P(s) = {est.tf_}")
        print(f"fit {est.fit_percent_:.2f} % over {len(records)} record(s), "
              f"residual {est.residual_:.3g}, condition number {est.condition_number_:.3g}, "
              f"{'stable' if est.stable_ else 'UNSTABLE'}")
        if est.window_s_ is not None:
            print(f"  fitted over windows of {est.window_s_:.4g} s, each window's initial "
                  "conditions eliminated (the fit from the record's start was poor)")
        if len(records) > 1:
            print("  per record, joint model: " + ", ".join(
                f"{v:.2f} %" for v in est.fit_percents_) + "; each alone: " + ", ".join(
                f"{v:.2f} %" for v in est.separate_fit_percents_))
        for f in files:
            print(f"wrote {f}")
    if issues:
        print(f"hydroqft: warning: poor fit: {'; '.join(issues)}"
              f"{'' if args.allow_poor_fit else ' (exit 3; --allow-poor-fit accepts it)'}",
              file=sys.stderr)
        if not args.allow_poor_fit:
            return EXIT_POOR_FIT
    return 0


def _check_samples(records: list) -> None:
    """The records' total length against :data:`hydroqft.budget.LIMITS` ("identify samples"),
    before the regression is built."""
    from hydroqft.budget import LimitError, limit

    total = sum(len(t) for _, t, _, _ in records)
    most = limit("identify samples").high
    if total > most:
        raise LimitError(f"the records hold {total:,} samples, over the limit of {most:,.0f} "
                         "for identify; decimate them or fit a part of the log")


def _window(text: str) -> float | str | None:
    """``--window``: ``auto``, ``off`` (the thesis's fit only) or a length in s."""
    from hydroqft.units import parse_quantity

    if text in ("auto", "off"):
        return None if text == "off" else "auto"
    try:
        value = parse_quantity(text, "s")
    except HydroqftError as exc:
        raise HydroqftError(f"--window {text}: {exc}; give auto, off or a length "
                            "such as '5 s'") from None
    if not (math.isfinite(value) and value > 0):
        raise HydroqftError(f"--window {text}: give auto, off or a length > 0 such as '5 s'")
    return value


def _identify_plot(out: str, est: Any, records: list) -> list[str]:
    from hydroqft._io import staged_directory
    from hydroqft.plotting.ident import plot_identification
    from hydroqft.plotting.rig import save_figure

    fig = plot_identification((name, t, y, est.predict(t, u)) for name, t, u, y in records)
    with staged_directory(Path(out)) as tmp:
        save_figure(fig, Path(tmp) / "identify.png")
    return [str(Path(out) / "identify.png")]


def add_parser(sub: Any) -> None:
    """Add ``identify`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("identify", help="fit a transfer function to measured I/O records "
                       "(Golubev's method)")
    p.add_argument("data", nargs="+", help="CSV file(s), one record each unless --record")
    p.add_argument("--input", required=True, help="input column (e.g. valve voltage)")
    p.add_argument("--output", required=True, help="output column (e.g. force)")
    p.add_argument("--time", help="time column in s (default: sample index)")
    p.add_argument("--record", help="column naming the record of each row")
    p.add_argument("--num-order", type=int, required=True)
    p.add_argument("--den-order", type=int, required=True)
    p.add_argument("--out", help="folder for the measured-vs-fitted plot")
    p.add_argument("--min-fit", type=float, metavar="PERCENT",
                   help="fit threshold in percent (default "
                   "hydroqft.ident.golubev.MIN_FIT_PERCENT, 80)")
    p.add_argument("--allow-poor-fit", action="store_true", help="exit 0 even when the "
                   "model is unstable, ill-conditioned or below the fit threshold (exit 3)")
    p.add_argument("--window", default="auto", metavar="auto|off|LENGTH",
                   help="auto (default): the fit from each record's start, and when it is "
                   "poor (a long record), fits over ever shorter windows with their initial "
                   "conditions eliminated; off: the former only; or a window length, e.g. "
                   "'5 s'")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_identify)
