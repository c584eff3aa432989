"""The ``hydroqft`` command.

    hydroqft reproduce [--quick] [--config RIG.toml] [--out DIR] [--json]
                                            the thesis end to end, one HTML report
    hydroqft scenarios                      list the built-in scenarios
    hydroqft parameters [--json]            list every actuator parameter
    hydroqft simulate NAME_OR_FILE [--out DIR] [--set SYMBOL=VALUE ...]
                      [--config RIG.toml] [--json] [--no-plot]
    hydroqft identify DATA.csv... --input COL --output COL [--time COL] [--record COL]
                      --num-order M --den-order N [--out DIR] [--json]
                      [--min-fit PERCENT] [--allow-poor-fit]
    hydroqft calibrate LOG.csv... --fit SYMBOLS [--config RIG.toml] [--out DIR]
                       [--starts N] [--bootstrap N] [--profile N] [--ideal-sensors]
                       [--no-plot] [--json]
    hydroqft sweep SCENARIO --samples N [--method lhs] [--workers K | --scheduler ADDR]
                   [--out DIR] [--resume] [--json]
    hydroqft worst-case SCENARIO --metric NAME [--box 4.2] [--method differential_evolution]
                        [--seed-samples 200 | --start results.parquet] [--workers 2] [--json]
    hydroqft equivalent {force,position,force-disturbance,position-disturbance}
                        [--method model|experiment] [--samples N] [--out DIR] [--json]
    hydroqft qft analyze FILE [--controller G] [--prefilter F] [--json]
    hydroqft qft design FILE [--out DIR] [--no-plot] [--json]
    hydroqft qft design FILE --rig SCENARIO --box BOX [--config RIG.toml] [--rounds N]
                    [--samples N] [--json]
    hydroqft qft shape FILE [--port N] [--no-browser] [--save PATH]
    hydroqft export-c [--out DIR] [--rate 200Hz] [--bumpless] ...
    hydroqft contact certify [--config RIG.toml] [--scenario NAME] [--no-bounce] [--json]

Bad input (unknown scenario or parameter, a value out of range, malformed
TOML) prints one line on stderr and exits with code 2; nothing is written.  So does
an output folder that another hydroqft command is writing into (it is locked while a
command writes).  Ctrl-C exits with code 130 and SIGTERM with 143, each with one line
saying what was kept (see docs/reliability.md).
``identify`` exits with code 3 (one warning line) when the fitted model is unstable,
the regression ill-conditioned, the fit below the threshold or a joint fit of several
records much worse than the records fitted one at a time, unless ``--allow-poor-fit``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hydroqft.errors import HydroqftError

EXIT_USAGE = 2
#: ``identify``: the model is unstable, ill-conditioned or below the fit threshold
EXIT_POOR_FIT = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        print(f"hydroqft: error: {message} (see hydroqft --help)", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _parse_sets(items: Sequence[str]) -> dict[str, str]:
    """``--set SYMBOL=VALUE`` items as a dict; a bare number is refused where the SI unit
    is not what users type (:func:`hydroqft.units.require_unit`)."""
    from hydroqft.params.actuator import field_by_key
    from hydroqft.units import require_unit

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise HydroqftError(f"--set expects SYMBOL=VALUE (e.g. --set p_s=1500psi), got "
                                f"'{item}'")
        key, value = key.strip(), value.strip()
        require_unit(value, field_by_key(key).metadata["unit"], key)
        out[key] = value
    return out


_BYTE_UNITS = {"": 1, "B": 1, "KB": 1e3, "MB": 1e6, "GB": 1e9, "TB": 1e12, "KIB": 2**10,
               "MIB": 2**20, "GIB": 2**30, "TIB": 2**40}


def _bytes(text: str) -> float:
    """``--max-memory`` text (``"2GiB"``, ``"500 MB"``, ``"1e9"``) in bytes."""
    match = re.fullmatch(r"\s*([0-9.eE+-]+)\s*([A-Za-z]*)\s*", text)
    factor = _BYTE_UNITS.get(match[2].upper()) if match else None
    try:
        value = float(match[1]) * factor if match and factor else math.nan
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise HydroqftError(f"--max-memory {text!r}: give a size such as 2GiB, 500MB or "
                            "4e9 (bytes)")
    return value


def _clean(obj: Any) -> Any:
    """JSON-safe copy (:func:`hydroqft._io.json_ready`, imported on use)."""
    from hydroqft._io import json_ready

    return json_ready(obj)


def cmd_scenarios(args: argparse.Namespace) -> int:
    from hydroqft.sim.scenario import builtin_names, load_scenario

    rows = []
    for name in builtin_names():
        sc = load_scenario(name)
        rows.append((name, sc.title))
    if args.json:
        print(json.dumps([{"name": n, "title": t} for n, t in rows], indent=2))
        return 0
    width = max(len(n) for n, _ in rows)
    for name, title in rows:
        print(f"{name:<{width}}  {title}")
    return 0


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


def cmd_simulate(args: argparse.Namespace) -> int:
    from hydroqft._safety import output_lock
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import load_scenario

    start = time.perf_counter()
    overrides = _parse_sets(args.set or [])
    base = ActuatorParameters.from_toml(args.config) if args.config else None
    scenario = load_scenario(args.scenario, overrides=overrides, base=base)
    budget = {}
    if args.max_steps is not None:
        if not (math.isfinite(args.max_steps) and args.max_steps > 0):
            raise HydroqftError(f"--max-steps {args.max_steps:g}: give a positive number of "
                                "RK4 steps, e.g. 1e9")
        budget["max_steps"] = args.max_steps
    if args.max_memory is not None:
        budget["max_memory"] = _bytes(args.max_memory)
    out_dir = Path(args.out) if args.out else Path("runs") / scenario.name
    with output_lock(out_dir, "simulate"):   # the whole command: a second one fails at once
        result = run_scenario(scenario, progress=not args.json, **budget)
        files = result.save(out_dir, plot=not args.no_plot)
    metrics = dict(result.metrics)
    if len(result.results) == 1:
        metrics = {**metrics["runs"][result.results[0][0]], **metrics}
    payload = {
        "scenario": scenario.name,
        "title": scenario.title,
        "parameters": scenario.runs[0][1].params.to_symbol_dict(),
        "runs": [{"label": label, "parameters": setup.params.to_symbol_dict()}
                 for label, setup in scenario.runs] if len(scenario.runs) > 1 else None,
        "metrics": metrics,
        "files": files,
        "wall_time_s": time.perf_counter() - start,
    }
    if args.json:
        print(json.dumps(_clean(payload), indent=2))
    else:
        print(f"{scenario.name}: {scenario.title}")
        run_items = [] if scenario.voltages else result.metrics["runs"].items()
        for label, rm in run_items:
            shown = {k: v for k, v in rm.items() if k in (
                "rise_time", "settling_time", "overshoot_percent", "steady_state_error",
                "peak_control_voltage", "contact_time", "approach_velocity", "rebounds")}
            text = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                             for k, v in shown.items() if v is not None)
            print(f"  {label}: {text}")
            for step in rm.get("steps", []):
                print(f"    step at {step['start']:g} s: {step['controlled']} -> "
                      f"{step.get('target')}, final {step.get('final_value', float('nan')):.4g}"
                      f", settling {step.get('settling_time') or float('nan'):.3g} s")
        if "steady_velocity" in result.metrics:
            for (v, vel), rm in zip(result.metrics["steady_velocity"],
                                    result.metrics["runs"].values(), strict=True):
                note = "  (stick-slip)" if rm["velocity_std"] > 0.01 * abs(vel) else ""
                print(f"  u = {v:+.2f} V: v = {vel * 1e3:+.1f} mm/s{note}")
        print(f"wrote {len(files)} files to {out_dir}/ in {payload['wall_time_s']:.2f} s")
    return 0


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


def _read_records(paths: Sequence[str], time_col: str | None, in_col: str, out_col: str,
                  record_col: str | None) -> list[tuple[str, Any, Any, Any]]:
    import numpy as np
    import pandas as pd

    records = []
    for path in paths:
        try:
            df = pd.read_csv(path)
        except FileNotFoundError:
            raise HydroqftError(f"data file not found: {path}") from None
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise HydroqftError(f"cannot read {path} as CSV: {str(exc).splitlines()[0]}") \
                from None
        needed = [c for c in (time_col, in_col, out_col, record_col) if c]
        missing = [c for c in needed if c not in df.columns]
        if missing:
            raise HydroqftError(f"{path}: no column(s) {', '.join(missing)}; columns are "
                                f"{', '.join(map(str, df.columns))}")
        groups = df.groupby(record_col, sort=False) if record_col else [(Path(path).stem, df)]
        for key, part in groups:
            try:
                u = part[in_col].to_numpy(dtype=float)
                y = part[out_col].to_numpy(dtype=float)
                t = (part[time_col].to_numpy(dtype=float) if time_col
                     else np.arange(len(part), dtype=float))
            except ValueError:
                raise HydroqftError(f"{path}: non-numeric values in the data columns") \
                    from None
            records.append((f"{Path(path).name}:{key}", t, u, y))
    return records


def cmd_calibrate(args: argparse.Namespace) -> int:
    from hydroqft.ident.calibrate import calibrate
    from hydroqft.ident.calibration_logs import read_log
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
        print(json.dumps(_clean({**res.to_json(), "files": files}), indent=2))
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


def cmd_identify(args: argparse.Namespace) -> int:
    from hydroqft.ident import GolubevEstimator

    if args.min_fit is not None and not (math.isfinite(args.min_fit) and args.min_fit <= 100):
        raise HydroqftError(f"--min-fit {args.min_fit:g}: give a fit threshold in percent, "
                            "at most 100")
    records = _read_records(args.data, args.time, args.input, args.output, args.record)
    est = GolubevEstimator(args.num_order, args.den_order)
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
               "issues": issues, "transfer_function": str(est.tf_), "files": files}
    if args.json:
        print(json.dumps(_clean(payload), indent=2))
    else:
        print(f"P(s) = {est.tf_}")
        print(f"fit {est.fit_percent_:.2f} % over {len(records)} record(s), "
              f"residual {est.residual_:.3g}, condition number {est.condition_number_:.3g}, "
              f"{'stable' if est.stable_ else 'UNSTABLE'}")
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


def _identify_plot(out: str, est: Any, records: list) -> list[str]:
    from hydroqft._io import staged_directory
    from hydroqft.plotting.ident import plot_identification
    from hydroqft.plotting.rig import save_figure

    fig = plot_identification((name, t, y, est.predict(t, u)) for name, t, u, y in records)
    with staged_directory(Path(out)) as tmp:
        save_figure(fig, Path(tmp) / "identify.png")
    return [str(Path(out) / "identify.png")]


def cmd_equivalent(args: argparse.Namespace) -> int:
    from hydroqft._io import atomic_write_json, staged_directory
    from hydroqft.ident.equivalent import KINDS, model_based_family
    from hydroqft.ident.family_file import write_family_file

    kind = args.family
    if kind not in KINDS:
        raise HydroqftError(f"unknown family '{kind}'; use one of {', '.join(KINDS)}")
    if args.samples < 1:
        raise HydroqftError(f"--samples {args.samples} must be >= 1")
    if args.outputs < 1:
        raise HydroqftError(f"--outputs {args.outputs} must be >= 1")
    if (args.config or args.box) and args.method != "model":
        raise HydroqftError("--config and --box go with --method model (the rig the family "
                            "is computed on, the box its parameters vary over)")
    if args.method == "logs":
        from hydroqft.ident.equivalent import family_from_records

        if not args.logs or not args.input or not args.output:
            raise HydroqftError("--method logs needs --logs FILE [FILE ...], --input COL and "
                                "--output COL (and --time COL, --record COL as for identify)")
        fam = family_from_records(kind, _read_records(args.logs, args.time, args.input,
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
        from hydroqft.params.actuator import ActuatorParameters
        from hydroqft.params.uncertainty import load_box

        rig = ActuatorParameters.from_toml(args.config) if args.config else None
        fam = model_based_family(kind, samples=args.samples, outputs_per_sample=args.outputs,
                                 seed=args.seed, params=rig,
                                 box=load_box(args.box) if args.box else None)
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
        print(json.dumps(_clean(payload), indent=2))
    else:
        print(f"{kind} family: {payload['pairs']} pairs, worst fit "
              f"{payload['worst_fit_percent']:.1f} %")
        for row in fam.comparison():
            lo, hi = row["hydroqft"]
            tlo, thi = row["thesis"]
            print(f"  {row['coefficient']}: [{lo:.4g}, {hi:.4g}]   thesis [{tlo:.4g}, {thi:.4g}]")
        for f in files:
            print(f"  wrote {f}")
    return 0


#: a dask scheduler address: [protocol://]host:port (or an in-process address)
_SCHEDULER_ADDRESS = re.compile(r"(?:(?:tcp|tls|ucx|ws|wss)://)?[A-Za-z0-9._\-]+:[0-9]{1,5}"
                                r"|(?:tcp|tls|ucx|ws|wss)://\[[0-9A-Fa-f:.]+\]:[0-9]{1,5}"
                                r"|inproc://\S+")


def cmd_sweep(args: argparse.Namespace) -> int:
    from hydroqft.sweep import sweep_main

    if args.workers < 1:
        raise HydroqftError(f"--workers {args.workers} must be >= 1")
    if args.scheduler is not None and not _SCHEDULER_ADDRESS.fullmatch(args.scheduler):
        raise HydroqftError(f"--scheduler {args.scheduler!r} is not a dask scheduler address; "
                            "give e.g. tcp://host:8786 or host:8786")
    scenario: Any = args.scenario
    if args.config:
        from hydroqft.params.actuator import ActuatorParameters
        from hydroqft.sim.scenario import load_scenario

        scenario = load_scenario(args.scenario, base=ActuatorParameters.from_toml(args.config))
    result = sweep_main(scenario, args.samples, args.method, args.seed, args.workers,
                        args.scheduler, args.out, args.resume, args.json, box=args.box,
                        metric=args.metric, plots=args.out is not None)
    payload = result.to_json()
    if args.json:
        print(json.dumps(_clean(payload), indent=2))
    else:
        worst = payload.get("worst") or {}
        print(f"{payload['samples']} samples, {payload['passed']} passed "
              f"({100 * payload['pass_rate']:.1f} %) in {payload['wall_time_s']:.1f} s")
        if worst:
            print(f"worst: sample {worst.get('sample')} {worst.get('metric')} = "
                  f"{worst.get('value')}  {worst.get('parameters')}")
        for f in payload.get("files", []):
            print(f"wrote {f}")
    return 0


def _read_sweep_table(path: str) -> Any:
    """A sweep table (``results.parquet`` or a sweep CSV) for ``worst-case --start``."""
    import pandas as pd

    p = Path(path)
    if not p.is_file():
        raise HydroqftError(f"--start {p}: no such file; give the results.parquet (or CSV) "
                            "of a sweep of the same scenario and box")
    try:
        table = pd.read_csv(p) if p.suffix.lower() == ".csv" else pd.read_parquet(p)
    except Exception as exc:  # unreadable: one line
        raise HydroqftError(f"--start {p}: cannot read it as a sweep table "
                            f"({type(exc).__name__}); give a results.parquet or CSV") from None
    for c in ("failed", "error"):
        if c in table.columns:
            table[c] = table[c].astype(object).fillna("").astype(str)
    return table


def cmd_worst_case(args: argparse.Namespace) -> int:
    from hydroqft.sweep import worst_case

    if args.workers < 1:
        raise HydroqftError(f"--workers {args.workers} must be >= 1")
    start = None
    if args.start is not None:
        start = _read_sweep_table(args.start)
    wc = worst_case(args.scenario, args.box, args.metric, n_starts=args.starts,
                    maxiter=args.maxiter, seed=args.seed, method=args.method,
                    seed_samples=0 if start is not None else args.seed_samples,
                    generations=args.generations, workers=args.workers, start=start)
    payload = wc.to_json()
    if args.json:
        print(json.dumps(_clean(payload), indent=2))
    else:
        how = (f"{wc.method.replace('_', ' ')}, {wc.evaluations} runs"
               + (f", {wc.generations} generations" if wc.generations else "")
               + f", {wc.starts} starts from the seeding sweep's worst"
               + (f" of {wc.seed_samples} LHS samples (worst {wc.sweep_worst:.6g})"
                  if wc.sweep_worst is not None else ""))
        verdict = "" if wc.passed is None else (
            ": passes the sweep limits" if wc.passed else
            f": FAILS the sweep limits ({', '.join(wc.failed)})")
        print(f"worst {wc.metric} = {wc.value:.6g} ({how}){verdict}; at")
        for k, v in wc.parameters.items():
            print(f"  {k} = {v:.6g}")
        from hydroqft.params.actuator import field_by_key

        def with_unit(key: str, value: float) -> str:
            unit = field_by_key(key).metadata["unit"]
            return f"{value:.6g}" if unit == "1" else f"{value:.6g}{unit}"

        sets = " ".join(f"--set {k}={with_unit(k, v)}" for k, v in wc.parameters.items())
        print(f"replay: hydroqft simulate {args.scenario} {sets}")
    return 0


def cmd_qft(args: argparse.Namespace) -> int:
    from hydroqft import qft as qd

    if args.qft_command == "shape":
        return _qft_shape(args)
    if args.qft_command == "analyze":
        G = F = None
        if args.controller:
            from hydroqft.controllers.library import get

            G = get(args.controller)
            F = get(args.prefilter) if args.prefilter else None
        payload = qd.analyze(args.file, G=G, F=F).to_json()
        files: list[str] = []
        if getattr(args, "out", None):
            from hydroqft._io import atomic_write_json

            path = Path(args.out) / f"{Path(str(args.file)).stem}_{args.qft_command}.json"
            atomic_write_json(path, payload)
            files.append(str(path))
    elif args.rig is not None or args.box is not None or args.config is not None:
        return _qft_design_on_rig(args)
    else:
        from hydroqft.studies import design_report as report

        problem = qd.load_design(args.file)
        if not args.json:
            print(f"designing {problem.name} ({len(problem.family)} plants) ...",
                  file=sys.stderr, flush=True)
        comparison = report.compare(problem, progress=not args.json)
        files = []
        if args.out:
            files = report.write_outputs(comparison, args.out, plots=not args.no_plot)
        result = comparison.to_json()
        payload = {**result["hydroqft"], "thesis": result["thesis"], "table": result["table"]}
        if not args.json:
            print(report.format_table(comparison))
    payload = {**payload, "files": files}
    if args.json:
        print(json.dumps(_clean(payload), indent=2))
    elif args.qft_command == "design":
        for f in files:
            print(f"wrote {f}")
    else:
        ctrl = payload.get("controller") or {}
        pre = payload.get("prefilter") or {}
        print(f"G(s) = {ctrl.get('normalized', ctrl)}")
        print(f"F(s) = {pre.get('normalized', pre)}")
        print(f"nominal closed loop stable: {payload.get('nominal_stable')}")
        sampled = payload.get("sampled") or {}
        sampled_specs = {sp["name"]: sp for sp in sampled.get("specs", [])}
        if sampled.get("loop"):
            lp = sampled["loop"]
            print(f"sampled loop: {lp['sample_rate_hz']:g} Hz, delay {lp['delay_s']:g} s "
                  f"(Tustin G x ZOH plant, up to {lp['nyquist_rad_s']:.4g} rad/s): "
                  f"closed loops stable: {sampled.get('family_stable')}, ok: "
                  f"{sampled.get('ok')}")
        elif sampled.get("error"):
            print(f"sampled loop: not implementable: {sampled['error']}")
        for spec in payload.get("specs", []):
            mark = "ok " if spec["satisfied"] else "VIOLATED"
            margin = spec["worst_margin_db"]
            where = spec.get("worst_frequency")
            req, info = spec.get("required_margin_db"), spec.get("informative_margin_db")
            bind = spec.get("binding_frequency")
            need = ("" if req is None else
                    f"; margin {info if info is None else round(info, 2)} dB"
                    f"{'' if bind is None else f' at {bind:.3g} rad/s'}, required {req:g} dB: "
                    + ("met" if spec.get("required_margin_met") else "NOT met"))
            line = (f"  {mark:8} {spec['name']:<24} worst margin "
                    f"{margin if margin is None else round(margin, 2)} dB"
                    f"{'' if where is None else f' at {where:.3g} rad/s'}{need}")
            sp = sampled_specs.get(spec["name"])
            if sp is not None:
                m, w = sp["worst_margin_db"], sp.get("worst_frequency")
                line += (f"; sampled {'ok' if sp['satisfied'] else 'VIOLATED'} "
                         f"{m if m is None else round(m, 2)} dB"
                         f"{'' if w is None else f' at {w:.3g} rad/s'}")
                if sp.get("required_margin_db") is not None:
                    line += (", margin " + ("met" if sp.get("required_margin_met")
                                            else "NOT met"))
            print(line)
        for f in files:
            print(f"wrote {f}")
    return 0


def _qft_design_on_rig(args: argparse.Namespace) -> int:
    """``qft design FILE --rig SCENARIO --box BOX``: the design loop through the rig."""
    from hydroqft.studies.rig_design import design_on_rig

    if args.rig is None or args.box is None:
        raise HydroqftError("--rig and --box go together (and --config needs them): give the "
                            "rig scenario (e.g. --rig fig5.7) and its uncertainty box (e.g. "
                            "--box 5.1)")
    for what, v in (("--rounds", args.rounds), ("--samples", args.samples),
                    ("--workers", args.workers)):
        if v < 1:
            raise HydroqftError(f"{what} {v} must be >= 1")
    rig: Any = args.rig
    if args.config:
        from hydroqft.params.actuator import ActuatorParameters
        from hydroqft.sim.scenario import load_scenario

        rig = load_scenario(args.rig, base=ActuatorParameters.from_toml(args.config))
    result = design_on_rig(args.file, rig, args.box, rounds=args.rounds,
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
        atomic_write_json(out / f"{stem}.json", {**payload, "files": files})
    payload = {**payload, "files": files}
    if args.json:
        print(json.dumps(_clean(payload), indent=2))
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
    handle = serve(args.file, port=args.port, save_path=args.save)
    try:
        print(f"hydroqft loop shaper of {handle.session.design.name}: {handle.url}", flush=True)
        print("(Ctrl-C stops it)", file=sys.stderr, flush=True)
        if not args.no_browser and not handle.open_browser():
            print("no web browser found: open the URL above", file=sys.stderr, flush=True)
        handle.wait()
    finally:
        handle.stop()
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from hydroqft.reproduce import reproduce

    res = reproduce(args.out, quick=args.quick, config=args.config, progress=True)
    payload = res.to_json()
    if args.json:
        print(json.dumps(_clean(payload), indent=2))
    else:
        for st in res.steps:
            secs = "" if st.seconds is None else f" ({st.seconds:.1f} s)"
            print(f"  {st.index}. {st.title}: {st.status}{secs}")
        for key, val in payload["headline"].items():
            print(f"  {key}: {val}")
        if res.report is not None:
            print(f"report: {res.report}")
    if not res.ok:
        idx = res.run.step(res.failed_step).index
        print(f"hydroqft: error: reproduce step {idx} ({res.failed_step}) failed: "
              f"{res.error}", file=sys.stderr)
        return 1
    return 0


def cmd_contact_certify(args: argparse.Namespace) -> int:
    from hydroqft.contact.certificate.report import certify_contact
    from hydroqft.params.actuator import ActuatorParameters

    base = ActuatorParameters.from_toml(args.config) if args.config else None
    cert = certify_contact(params=base, scenario=args.scenario, bounce=not args.no_bounce)
    j = cert.to_json()
    if args.json:
        print(json.dumps(_clean(j), indent=2))
        return 0
    for name in ("position", "force"):
        m = j["modes"][name]
        common = (f"common P, rho = {m['common']['rho']:.5f}" if m["common"]["feasible"]
                  else "no common P (per-member P only)")
        print(f"{name}: {m['n_members']} members, max |z| = {m['max_spectral_radius']:.5f}, "
              f"{common}, decay {m['decay_rate']:.3g} 1/s")
    for name, d in j["dwell"].items():
        print(f"dwell ({name}): {d['dwell_samples']} samples in force mode (rate/jump "
              f"bound {d['rate_jump_dwell_samples']}; worst pair by LMI "
              f"{d['worst_pair_lmi_dwell_samples']}; periodic switching diverges up to "
              f"{d['brute_force'].get('longest_divergent_force_samples')})")
    c = j["configured"]
    print(f"{c['scenario']} ({c['switch']}): configured {c['configured_samples']} samples -> "
          f"{'covered' if c['covered'] else 'NOT covered'}")
    for label, evs in j["transition"].items():
        for e in evs:
            print(f"  {label} t={e['time']:.3f} s: Filippov {e['filippov_unique']}, "
                  f"nu = {e['nu']:.4g}, hull < 0: {e['hull_negative']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hydroqft", description="Robust control of electro-hydraulic "
                     "actuators: virtual test rig of Niksefat (2002).")
    from hydroqft._version import __version__

    parser.add_argument("--version", action="version", version=f"hydroqft {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_scenarios)
    p = sub.add_parser("parameters", help="list actuator parameters (symbol, default, unit)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_parameters)
    p = sub.add_parser("simulate", help="run a scenario on the virtual rig")
    p.add_argument("scenario", help="built-in scenario name (see `hydroqft scenarios`) or a "
                   ".toml file")
    p.add_argument("--out", help="output folder (default runs/NAME)")
    p.add_argument("--set", action="append", metavar="SYMBOL=VALUE",
                   help="override a parameter: --set p_s=1500psi; a bare number is SI and "
                   "is refused for Pa, m^2, m^3, m^3/s (give the unit)")
    p.add_argument("--config", help="TOML file of actuator parameters (your rig)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--no-plot", action="store_true", help="skip the figure")
    p.add_argument("--max-steps", type=float, metavar="N",
                   help="budget of each run in RK4 steps (default 2e8, see docs/reliability.md)")
    p.add_argument("--max-memory", metavar="SIZE",
                   help="budget of each run's arrays, e.g. 8GiB (default 2GiB)")
    p.set_defaults(func=cmd_simulate)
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
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_identify)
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
                   "box.toml (default 4.2 for force, 5.1 for position families)")
    p.add_argument("--samples", type=int, default=25, help="parameter sets (default 25)")
    p.add_argument("--outputs", type=int, default=4, help="acceptable outputs per set")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="folder for the family file (<kind>_family.toml), the JSON "
                   "summary and the plots")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_equivalent)
    p = sub.add_parser("sweep", help="Monte Carlo / grid sweep of a scenario over an "
                       "uncertainty box")
    p.add_argument("scenario")
    p.add_argument("--samples", type=int, default=1000)
    p.add_argument("--method", default="lhs",
                   choices=["sobol", "lhs", "random", "grid", "vertices"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--box", default="4.2", help="uncertainty box: 4.1, 4.2, 5.1 or a TOML file")
    p.add_argument("--config", help="TOML file of actuator parameters (the rig the box "
                   "varies, e.g. a calibrated rig.toml) or a built-in rig name")
    p.add_argument("--workers", type=int, default=1, help="local processes")
    p.add_argument("--scheduler", help="dask scheduler address, e.g. tcp://host:8786")
    p.add_argument("--metric", help="metric that ranks the worst sample")
    p.add_argument("--out", help="folder for Parquet chunks, results and plots")
    p.add_argument("--resume", action="store_true", help="continue an interrupted sweep")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("worst-case", help="search the box for the worst value of a metric")
    p.add_argument("scenario")
    p.add_argument("--metric", required=True)
    p.add_argument("--box", default="4.2")
    p.add_argument("--method", default="differential_evolution",
                   choices=["differential_evolution", "multistart"],
                   help="global search (default) or Powell from the sweep's worst samples")
    p.add_argument("--seed-samples", type=int, default=200,
                   help="LHS samples of the seeding sweep (default 200; 0: none)")
    p.add_argument("--start", help="seed with a sweep already run over the same scenario "
                   "and box instead (its results.parquet or CSV)")
    p.add_argument("--starts", type=int, default=3,
                   help="worst seeding samples that start the search")
    p.add_argument("--generations", type=int, default=15,
                   help="differential-evolution generations (default 15)")
    p.add_argument("--maxiter", type=int, default=200,
                   help="runs per local search (the polish, or each multistart search)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                   help="local processes (default 2, or 1 on a one-core machine)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_worst_case)
    p = sub.add_parser("qft", help="QFT design files: analyze a given G/F or design them")
    qsub = p.add_subparsers(dest="qft_command", parser_class=_Parser, required=True)
    q = qsub.add_parser("analyze", help="verify G and F (the file's, or --controller) over "
                        "the family")
    q.add_argument("file", help="design file (TOML) or shipped name: force_nonlinear, position")
    q.add_argument("--controller", help="library controller, e.g. G_4.54")
    q.add_argument("--prefilter", help="library prefilter, e.g. F_4.55")
    q.add_argument("--out", help="folder for the JSON report")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_qft)
    q = qsub.add_parser("design", help="design G and F automatically, verify them and the "
                        "thesis's pair side by side")
    q.add_argument("file", help="design file (TOML) or shipped name: force_linear, "
                   "force_nonlinear, position")
    q.add_argument("--out", help="folder for the JSON report, the table and the figures")
    q.add_argument("--no-plot", action="store_true", help="with --out: no figures")
    q.add_argument("--rig", help="close the loop through the nonlinear rig: a force or "
                   "position scenario (e.g. fig4.20, fig5.7); needs --box")
    q.add_argument("--box", help="with --rig: uncertainty box of the rig sweep (4.1, 4.2, "
                   "5.1 or a box TOML)")
    q.add_argument("--config", help="with --rig: TOML file of actuator parameters (the rig "
                   "swept, e.g. a calibrated rig.toml) or a built-in rig name")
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
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_qft)
    q = qsub.add_parser("shape", help="interactive loop shaping in the browser (a local web "
                        "app on 127.0.0.1)")
    q.add_argument("file", help="design file (TOML), family design or shipped name")
    q.add_argument("--port", type=int, default=0, help="TCP port (default: any free one)")
    q.add_argument("--no-browser", action="store_true", help="only print the URL")
    q.add_argument("--save", metavar="PATH", help="where 'save' writes the design file "
                   "(default NAME_shaped.toml here)")
    q.set_defaults(func=cmd_qft)
    p = sub.add_parser("reproduce", help="the thesis end to end: families, QFT designs, "
                       "scenarios, contact task, HTML report")
    p.add_argument("--quick", action="store_true", help="small families, one design per "
                   "mode, a subset of the scenarios (under a minute)")
    p.add_argument("--config", help="TOML file: your actuator parameters, uncertainty boxes, "
                   "family sizes, scenarios (see docs/reproduce.md)")
    p.add_argument("--out", default="reproduce_out", help="output folder (default "
                   "reproduce_out)")
    p.add_argument("--json", action="store_true", help="print a summary JSON on stdout")
    p.set_defaults(func=cmd_reproduce)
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
    p = sub.add_parser("contact", help="contact task: stability certificate (Sec. 6.2.3)")
    csub = p.add_subparsers(dest="contact_command", parser_class=_Parser, required=True)
    q = csub.add_parser("certify", help="Lyapunov certificates per mode, transition checks, "
                        "dwell time for any contact sequence")
    q.add_argument("--config", help="TOML file of actuator parameters (your rig)")
    q.add_argument("--scenario", default="table6.1", help="contact scenario whose switching "
                   "and contact events are checked (default table6.1)")
    q.add_argument("--no-bounce", action="store_true", help="skip the bouncing validation")
    q.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    q.set_defaults(func=cmd_contact_certify)
    return parser


def _check_out_dir(out) -> None:
    """``--out`` must be a folder or creatable as one (checked before the work starts)."""
    import os

    p = Path(out)
    if p.exists():
        if not p.is_dir():
            raise HydroqftError(f"--out {p} exists and is not a folder; pick a folder path")
        if not os.access(p, os.W_OK):
            raise HydroqftError(f"--out {p} is not writable; pick another folder")
        return
    parent = p.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise HydroqftError(f"--out {p}: {parent} is not a folder; pick a folder path")
    if not os.access(parent, os.W_OK):
        raise HydroqftError(f"--out {p}: cannot create it under {parent} (not writable)")


def _interrupted(exc: KeyboardInterrupt) -> int:
    """One line for Ctrl-C / SIGTERM: what was kept (the notes the code added), exit code."""
    from hydroqft._safety import Terminated

    kept = "; ".join(getattr(exc, "__notes__", ()))
    what = "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted"
    print(f"hydroqft: {what}; {kept or 'nothing half-written'}", file=sys.stderr)
    return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED


def main(argv: Sequence[str] | None = None) -> int:
    """The ``hydroqft`` command: parse `argv`, run the subcommand, return its exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 for a failed reproduce step, 2 for bad input or an output folder
        in use, 130 on Ctrl-C, 143 on SIGTERM.
    """
    from hydroqft._safety import interrupt_handlers

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        with interrupt_handlers():
            return _run_command(args)
    except KeyboardInterrupt as exc:     # delivered late, as the command was ending
        return _interrupted(exc)


def _run_command(args: argparse.Namespace) -> int:
    from hydroqft._safety import check_interrupt, interrupt_in

    try:
        out = getattr(args, "out", None)
        if out:
            _check_out_dir(out)      # before any long computation
        try:
            code = int(args.func(args))
            check_interrupt()        # a Ctrl-C that some library code swallowed
            return code
        except KeyboardInterrupt:
            raise
        except Exception as exc:     # Ctrl-C that compiled code wrapped into another error
            interrupt = interrupt_in(exc)
            if interrupt is None:
                raise
            raise interrupt from None
    except HydroqftError as exc:
        print(f"hydroqft: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:          # output piped into e.g. `head`
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:           # disk full, permissions, ...: one line, no traceback
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"hydroqft: error: cannot write or read {where}{exc.strerror or exc}; check "
              "the path and free space", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        return _interrupted(exc)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
