"""``hydroqft qft analyze|design|frontier|shape``: QFT design files."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from hydroqft.cli.common import (
    Parser,
    check_counts,
    clean,
    controllers,
    max_memory,
    max_time,
    rig,
    user_scenario,
    warn_overrides,
)
from hydroqft.errors import HydroqftError


def cmd_qft(args: argparse.Namespace) -> int:
    """``qft analyze``, ``qft design`` (with ``--rig``: through the rig) and ``qft shape``."""
    from hydroqft import qft  # noqa: F401  (the engine loaded before any subcommand)

    if args.qft_command == "shape":
        return _qft_shape(args)
    if args.qft_command == "analyze":
        return _qft_analyze(args)
    if args.qft_command == "frontier":
        from hydroqft.cli.qft_frontier import run_frontier

        return run_frontier(args)
    if args.rig is not None or args.box is not None:
        return _qft_design_on_rig(args)
    return _qft_design(args)


def _rig_rate(params: Any) -> float:
    """The rig's ``f_samp`` (the default rig's without ``--config``), Hz."""
    if params is None:
        from hydroqft.params.actuator import ActuatorParameters

        params = ActuatorParameters.default()
    return float(params.sample_rate)


def _file_pair(args: argparse.Namespace, problem: Any, params: Any) -> tuple[Any, Any, str]:
    """(G, F, source) of ``qft analyze --controllers FILE``: the file's pair of the design's
    mode (the file's only pair when the design does not say), at the rig's rate."""
    from hydroqft.studies.design_report import design_mode

    if args.controller or args.prefilter:
        raise HydroqftError("give --controllers FILE or --controller/--prefilter, not both")
    ctl = controllers(args.controllers)
    ctl.check_rate(_rig_rate(params))
    mode = design_mode(problem)
    if mode is None:
        if len(ctl.pairs) != 1:
            raise HydroqftError(f"design {problem.name!r} does not say whether it is a force "
                                f"or a position design and --controllers {ctl.label} holds "
                                "both; set [design] output_unit = \"N\" or \"m\"")
        mode = next(iter(ctl.pairs))
    pair = ctl.pair(mode)
    return pair.G, pair.F, f"{ctl.label} ({mode})"


def _qft_analyze(args: argparse.Namespace) -> int:
    """``qft analyze FILE``: verify the file's G/F (or ``--controller``, or the pair of
    ``--controllers``) over its family, at the rig's (``--config``) rate."""
    from hydroqft import qft as qd

    params = rig(args.config)
    problem = qd.load_design(args.file, rig=params)
    G = F = None
    given = None
    if args.controllers:
        G, F, given = _file_pair(args, problem, params)
    elif args.controller:
        from hydroqft.controllers.library import get

        G = get(args.controller)
        F = get(args.prefilter) if args.prefilter else None
    result = qd.analyze(problem, G=G, F=F)
    payload = result.to_json()
    if given is not None:
        payload = {**payload, "controllers": given}
    files: list[str] = []
    if getattr(args, "out", None):
        from hydroqft._io import atomic_write_json

        path = Path(args.out) / f"{Path(str(args.file)).stem}_{args.qft_command}.json"
        atomic_write_json(path, payload)
        files.append(str(path))
    payload = {**payload, "files": files}
    if args.json:
        print(json.dumps(clean(payload), indent=2))
        return 0
    for line in result.summary_lines():
        print(line)
    for f in files:
        print(f"wrote {f}")
    return 0


def _qft_design(args: argparse.Namespace) -> int:
    """``qft design FILE``: design G/F, verify them and the thesis's pair side by side."""
    from hydroqft import qft as qd
    from hydroqft.qft.corners import corner_report
    from hydroqft.studies import design_report as report

    problem = qd.load_design(args.file, rig=rig(args.config))
    mode = _design_mode(args, problem) if args.out else None
    if not args.json:
        print(f"designing {problem.name} ({len(problem.family)} plants) ...",
              file=sys.stderr, flush=True)
    comparison = report.compare(problem, progress=not args.json)
    files = []
    if args.out:
        ours = comparison.hydroqft
        ctl = report.designed_controllers(problem, ours.controller, ours.prefilter, mode,
                                          _design_source(args))
        files = report.write_outputs(comparison, args.out, plots=not args.no_plot,
                                     controllers=ctl)
    if args.json:
        result = comparison.to_json()
        payload = {**result["hydroqft"], "thesis": result["thesis"], "table": result["table"],
                   "files": files}
        print(json.dumps(clean(payload), indent=2))
        return 0
    print(report.format_table(comparison))
    print("\n".join(corner_report(problem, comparison)))
    for f in files:
        print(f"wrote {f}")
    return 0


def _design_mode(args: argparse.Namespace, problem: Any) -> str:
    """The mode of ``qft design --out``'s controllers file: ``--mode``, else the design's."""
    from hydroqft.studies.design_report import design_mode

    own = design_mode(problem)
    if args.mode is not None and own is not None and args.mode != own:
        raise HydroqftError(f"--mode {args.mode}: design {problem.name!r} is a {own} design "
                            "(its output unit, model or thesis pair); leave --mode out")
    mode = args.mode or own
    if mode is None:
        raise HydroqftError(f"design {problem.name!r}: cannot tell whether G is a force or a "
                            "position controller; give --mode force|position or set "
                            "[design] output_unit = \"N\" or \"m\"")
    return mode


def _design_source(args: argparse.Namespace) -> str:
    """The ``source`` of a designed controllers file: the command that made it."""
    flags = [f"--{k} {v}" for k, v in (("config", args.config), ("rig", args.rig),
                                        ("box", args.box)) if v is not None]
    return " ".join(["qft design", str(args.file), *flags])


def _check_rig_mode(args: argparse.Namespace, problem: Any, mode: str) -> None:
    """Refuse, before any work, a design for one loop closed through a rig scenario that
    runs the other (a force design on a position scenario)."""
    from hydroqft.studies.design_report import design_mode

    own = design_mode(problem)
    if own is not None and mode in ("force", "position") and own != mode:
        raise HydroqftError(f"design {problem.name!r} is a {own} design and --rig {args.rig} "
                            f"runs {mode} control; pick a {own} scenario (e.g. "
                            f"{'fig4.20' if own == 'force' else 'fig5.7'}) or a {mode} design")


def _qft_design_on_rig(args: argparse.Namespace) -> int:
    """``qft design FILE --rig SCENARIO --box BOX``: the design loop through the rig."""
    from hydroqft import qft as qd
    from hydroqft.studies.rig_design import design_on_rig

    if args.rig is None or args.box is None:
        raise HydroqftError("--rig and --box go together: give the rig scenario (e.g. --rig "
                            "fig5.7) and its uncertainty box (e.g. --box 5.1)")
    check_counts(args, "qft design", ("rounds", "samples", "workers", "seed"))
    from hydroqft.qft.design_file import design_rig

    # the rig swept: --config, else the rig the design file is for, else the default
    scenario = user_scenario(args.rig, config=args.config or design_rig(args.file))
    mode = scenario.runs[0][1].control
    if args.mode is not None and args.mode != mode:
        raise HydroqftError(f"--mode {args.mode}: --rig {args.rig} runs {mode} control; leave "
                            "--mode out or pick a scenario of that mode")
    problem = qd.load_design(args.file, rig=scenario.runs[0][1].params)
    _check_rig_mode(args, problem, mode)
    from hydroqft.sweep.main import DEFAULT_MAX_TIME, check_sweep_budget

    check_sweep_budget(scenario, args.box, args.samples, "lhs", args.workers,
                       max_memory=max_memory(args.max_memory),
                       max_time=max_time(args.max_time, DEFAULT_MAX_TIME),
                       what="qft design --rig", repeats=args.rounds)
    if args.config:
        from hydroqft.sweep import sweep_box

        warn_overrides([*scenario.overrides,
                        *sweep_box(args.box).overrides(scenario.runs[0][1].params)])
    result = design_on_rig(problem, scenario, args.box, rounds=args.rounds,
                           samples=args.samples, seed=args.seed, workers=args.workers,
                           family=args.family, progress=not args.json)
    payload = result.to_json()
    files: list[str] = []
    if args.out:
        from hydroqft._io import atomic_write_bytes, atomic_write_csv, atomic_write_json

        out = Path(args.out)
        stem = f"{Path(str(args.file)).stem}_rig"
        files = [str(out / f"{stem}.json"), str(out / f"{stem}_rounds.csv")]
        if not args.no_plot:
            import io

            buf = io.BytesIO()
            result.plot().savefig(buf, format="png", dpi=120)
            atomic_write_bytes(out / f"{stem}.png", buf.getvalue())
            files.append(str(out / f"{stem}.png"))
        atomic_write_csv(out / f"{stem}_rounds.csv", result.to_pandas())
        from hydroqft.studies.design_report import CONTROLLERS_FILE, designed_controllers

        designed_controllers(problem, result.controller, result.prefilter, mode,
                             _design_source(args)).write(out / CONTROLLERS_FILE)
        files.append(str(out / CONTROLLERS_FILE))
        atomic_write_json(out / f"{stem}.json", {**payload, "files": files})
    payload = {**payload, "files": files}
    if args.json:
        print(json.dumps(clean(payload), indent=2))
        return 0
    print(f"{'round':>5} {'family':>18} {'plants':>6} {'LTI':>4} {'pass':>7} "
          f"{'worst Ts':>9} {'worst OS':>9} {'mean Ts':>8} {'|u|max':>7} {'worst case':>11}")
    def s(v: float | None, fmt: str) -> str:
        return "n/a" if v is None else format(v, fmt)

    for r in result.rounds:
        wc = r.worst_case
        print(f"{r.round:>5} {r.family_source:>18} {r.family_size:>6} "
              f"{'ok' if r.lti_ok else 'no':>4} "
              f"{100 * r.pass_rate:>6.1f}% {s(r.worst_settling_time, '.3f'):>8}s "
              f"{s(r.worst_overshoot_percent, '.2f'):>8}% {s(r.mean_settling_time, '.3f'):>7}s "
              f"{s(r.peak_control_voltage, '.2f'):>6}V "
              f"{'pass' if wc.passed else 'FAIL':>5} {wc.value:>5.3g}")
    print(result.message)
    print(f"G(s) = {result.controller.to_normalized()}")
    if result.prefilter is not None:
        print(f"F(s) = {result.prefilter.to_normalized()}")
    for f in files:
        print(f"wrote {f}")
    return 0


def _qft_shape(args: argparse.Namespace) -> int:
    """``qft shape``: serve the loop shaper until Ctrl-C."""
    from hydroqft.shaper import serve

    print(f"opening {args.file} ...", file=sys.stderr, flush=True)
    handle = serve(args.file, rig=args.config, box=args.box, port=args.port,
                   save_path=args.save)
    try:
        session = handle.session
        print(f"hydroqft: {session.rig_setup.summary(len(session.design.family))}",
              file=sys.stderr, flush=True)
        warn_overrides(session.rig_setup.override_lines())
        print(f"hydroqft loop shaper of {handle.session.design.name}: {handle.url}", flush=True)
        print("(Ctrl-C stops it)", file=sys.stderr, flush=True)
        if not args.no_browser and not handle.open_browser():
            print("no web browser found: open the URL above", file=sys.stderr, flush=True)
        handle.wait()
    finally:
        handle.stop()
    return 0


def add_parser(sub: Any) -> None:
    """Add ``qft`` (its flags and help) to the subcommands ``sub``."""
    p = sub.add_parser("qft", help="QFT design files: analyze a given G/F or design them")
    qsub = p.add_subparsers(dest="qft_command", parser_class=Parser, required=True)
    q = qsub.add_parser("analyze", help="verify G and F (the file's, or --controller) over "
                        "the family")
    q.add_argument("file", help="design file (TOML) or shipped name: force_nonlinear, "
                   "force_nonlinear_relaxed, position")
    q.add_argument("--controller", help="library controller, e.g. G_4.54")
    q.add_argument("--prefilter", help="library prefilter, e.g. F_4.55")
    q.add_argument("--controllers", metavar="FILE", help="verify this controllers file's pair "
                   "(of the design's mode; JSON of qft design --out, the shaper or reproduce)")
    q.add_argument("--config", help="TOML file of actuator parameters (your rig): its f_samp "
                   "is the sampled loop's rate")
    q.add_argument("--out", help="folder for the JSON report")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_qft)
    q = qsub.add_parser("design", help="design G and F automatically, verify them and the "
                        "thesis's pair side by side")
    q.add_argument("file", help="design file (TOML) or shipped name: force_linear, "
                   "force_nonlinear, force_nonlinear_relaxed, position")
    q.add_argument("--out", help="folder for the JSON report, the table, the figures and "
                   "controllers.json (the designed G/F, for simulate/sweep/export-c "
                   "--controllers)")
    q.add_argument("--mode", choices=("force", "position"), help="the loop G is for, in "
                   "controllers.json (default: the design's output unit, model or thesis "
                   "pair; with --rig the scenario's)")
    q.add_argument("--no-plot", action="store_true", help="with --out: no figures")
    q.add_argument("--rig", help="close the loop through the nonlinear rig: a force or "
                   "position scenario (e.g. fig4.20, fig5.7); needs --box")
    q.add_argument("--box", help="with --rig: uncertainty box of the rig sweep (4.2, 5.1 "
                   "or a box TOML of rig parameters)")
    q.add_argument("--config", help="TOML file of actuator parameters (your rig; its f_samp "
                   "is the loop's rate; with --rig the rig swept, e.g. a calibrated rig.toml) "
                   "or a built-in rig name")
    q.add_argument("--rounds", type=int, default=4, help="with --rig: most designs "
                   "(default 4)")
    q.add_argument("--samples", type=int, default=400, help="with --rig: LHS samples of "
                   "each rig sweep (default 400)")
    q.add_argument("--family", choices=("auto", "model", "rig"), default="auto",
                   help="with --rig: what later rounds design over: the model family plus "
                   "the identified plants, the rig's surveyed and identified plants, or "
                   "auto (the rig's once round 1 misses its margins; default)")
    q.add_argument("--seed", type=int, default=0, help="with --rig: seed of the sweeps and "
                   "the worst-case search")
    q.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="with --rig: local processes (default 2)")
    q.add_argument("--max-memory", metavar="SIZE", help="with --rig: memory budget of one "
                   "round's sweep, e.g. 8GiB (default 2GiB; see docs/robustness.md)")
    q.add_argument("--max-time", metavar="DURATION", help="with --rig: budget of the "
                   "estimated wall time of the sweeps, e.g. 48h (default 24h)")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_qft)
    from hydroqft.cli.qft_frontier import add_frontier_parser

    add_frontier_parser(qsub)
    qsub.choices["frontier"].set_defaults(func=cmd_qft)
    q = qsub.add_parser("shape", help="interactive loop shaping in the browser (a local web "
                        "app on 127.0.0.1)")
    q.add_argument("file", help="design file (TOML), family design or shipped name")
    q.add_argument("--port", type=int, default=0, help="TCP port (default: any free one)")
    q.add_argument("--no-browser", action="store_true", help="only print the URL")
    q.add_argument("--save", metavar="PATH", help="where 'save' writes the design file "
                   "(default NAME_shaped.toml here; the controllers file NAME_shaped_"
                   "controllers.json goes next to it)")
    q.add_argument("--config", help="TOML file of actuator parameters (your rig) or a "
                   "built-in rig name: its f_samp is the loop's rate; the rig runs, sweeps, "
                   "rig design and C export use it (default: the built-in default actuator)")
    q.add_argument("--box", help="uncertainty box of the sweeps and the rig design (4.2, "
                   "5.1 or a box TOML of rig parameters; default: the thesis table of the "
                   "loop, with --config its relative ranges about your rig's values)")
    q.set_defaults(func=cmd_qft)
