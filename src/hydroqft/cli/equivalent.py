"""``hydroqft equivalent``: the LTI-equivalent plant family of a loop."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from hydroqft.cli.common import check_counts, clean, read_records
from hydroqft.cli.common import rig as common_rig
from hydroqft.errors import HydroqftError


def cmd_equivalent(args: argparse.Namespace) -> int:
    from hydroqft._io import atomic_write_json, staged_directory
    from hydroqft.ident.equivalent import KINDS, model_based_family
    from hydroqft.ident.family_file import write_family_file

    kind = args.family
    if kind not in KINDS:
        raise HydroqftError(f"unknown family '{kind}'; use one of {', '.join(KINDS)}")
    check_counts(args, "equivalent", ("samples", "outputs", "seed"))
    if (args.config or args.box) and args.method != "model":
        raise HydroqftError("--config and --box go with --method model (the rig the family "
                            "is computed on, the box its parameters vary over)")
    if args.method == "logs":
        from hydroqft.ident.equivalent import family_from_records

        if not args.logs or not args.input or not args.output:
            raise HydroqftError("--method logs needs --logs FILE [FILE ...], --input COL and "
                                "--output COL (and --time COL, --record COL as for identify)")
        fam = family_from_records(kind, read_records(args.logs, args.time, args.input,
                                                      args.output, args.record))
    elif args.logs:
        raise HydroqftError("--logs goes with --method logs")
    elif args.method == "experiment":
        if kind not in ("force", "position"):
            raise HydroqftError("--method experiment is available for the force and position "
                                "families")
        from hydroqft.ident.experiment import experimental_family

        fam = experimental_family(seed=args.seed, kind=kind)
    else:
        rig, box = _rig_and_box(args)
        fam = model_based_family(kind, samples=args.samples, outputs_per_sample=args.outputs,
                                 seed=args.seed, params=rig, box=box)
    payload = fam.to_json()
    files = []
    if args.out:
        from hydroqft.plotting.ident import plot_family_pairs
        from hydroqft.plotting.rig import save_figure

        out = Path(args.out)             # (checked by main before the work)
        names = [f"{kind}_family.toml", f"{kind}_family.json", f"{kind}_bode.png"]
        with staged_directory(out) as tmp:
            write_family_file(tmp / names[0], fam, source=args.method)
            atomic_write_json(tmp / names[1], {**payload, "alphas": fam.alphas.tolist(),
                                               "fit_percent": fam.fit_percent.tolist()})
            save_figure(fam.plot(), tmp / names[2])
            if getattr(fam, "examples", ()):
                names.append(f"{kind}_pairs.png")
                save_figure(plot_family_pairs(fam), tmp / names[3])
        files = [str(out / n) for n in names]
    payload["files"] = files
    if args.json:
        print(json.dumps(clean(payload), indent=2))
    else:
        for line in fam.summary_lines():
            print(line)
        for f in files:
            print(f"  wrote {f}")
    return 0


def _rig_and_box(args: argparse.Namespace) -> tuple[Any, Any]:
    """The rig of ``--config`` and the box of ``--box`` (or the default box about the
    rig); what the box replaces of the rig, or the default box's relative ranges, go to
    stderr once."""
    from hydroqft.ident.equivalent import default_box, relative_ranges_text
    from hydroqft.params.actuator import ActuatorParameters, rig_path
    from hydroqft.params.uncertainty import load_box

    rig = common_rig(args.config)
    if args.box:
        box = load_box(args.box)
        for line in box.overrides(rig or ActuatorParameters.default()):
            print(line, file=sys.stderr)
        return rig, box
    if rig is None:
        return None, None
    box = default_box(args.family, rig)
    table = default_box(args.family)
    print(f"box: {table.name}'s relative ranges about {rig_path(args.config).name}: "
          f"{relative_ranges_text(box)}", file=sys.stderr)
    return rig, box


def add_parser(sub: Any) -> None:
    """Add ``equivalent`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("equivalent", help="LTI-equivalent plant family (inverse model + "
                       "Golubev)")
    p.add_argument("family", choices=["force", "position", "force-disturbance",
                                      "position-disturbance"])
    p.add_argument("--method", default="model", choices=["model", "experiment", "logs"],
                   help="model: inverse model + Golubev; experiment: P loop on the virtual "
                   "rig; logs: your measured records (--logs)")
    p.add_argument("--logs", nargs="+", metavar="CSV", help="with --method logs: measured "
                   "records, one per file unless --record")
    p.add_argument("--input", help="with --logs: input column (valve voltage, or the "
                   "disturbance force)")
    p.add_argument("--output", help="with --logs: output column (force or position)")
    p.add_argument("--time", help="with --logs: time column in s (default: sample index)")
    p.add_argument("--record", help="with --logs: column naming the record of each row")
    p.add_argument("--config", help="with --method model: TOML file of actuator parameters "
                   "(your rig, e.g. a calibrated rig.toml) or a built-in rig name")
    p.add_argument("--box", help="with --method model: uncertainty box the parameter sets "
                   "are drawn from: 4.1, 4.2, 5.1 or a TOML file such as a calibrated "
                   "box.toml (default 4.2 for force, 5.1 for position families; with "
                   "--config, their relative ranges about your rig's values)")
    p.add_argument("--samples", type=int, default=25, help="parameter sets (default 25)")
    p.add_argument("--outputs", type=int, default=4, help="acceptable outputs per set")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="folder for the family file (<kind>_family.toml), the JSON "
                   "summary and the plots")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_equivalent)
