"""What the subcommands share: exit codes, the one-line-error parser, ``--set`` and
``--max-memory`` parsing, the user's rig (``--config``) and controllers
(``--controllers``), the override lines on stderr, JSON cleaning and CSV records."""

from __future__ import annotations

import argparse
import contextlib
import math
import re
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from hydroqft.errors import HydroqftError

EXIT_USAGE = 2
#: ``identify``: the model is unstable, ill-conditioned or below the fit threshold
EXIT_POOR_FIT = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        print(f"hydroqft: error: {message} (see hydroqft --help)", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def parse_sets(items: Sequence[str]) -> dict[str, str]:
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


def parse_bytes(text: str) -> float:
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


def max_memory(text: str | None) -> float:
    """``--max-memory`` in bytes (default :data:`hydroqft.budget.DEFAULT_MEMORY_BUDGET`);
    a budget over what this process can get (:func:`hydroqft.budget.available_memory`)
    is refused at once, not after the run has started allocating."""
    from hydroqft import budget

    if text is None:
        return float(budget.DEFAULT_MEMORY_BUDGET)
    value = parse_bytes(text)
    free = budget.available_memory()
    if value > free:
        raise budget.LimitError(f"--max-memory {text}: this process can get at most "
                                f"{budget.format_bytes(free)} now; give at most that")
    return value


def max_time(text: str | None, default: float) -> float:
    """``--max-time`` (``"24 h"``, ``"30 min"``, ``"3600"`` s) in seconds, within its
    documented limit (:data:`hydroqft.budget.LIMITS` ``"sweep --max-time"``)."""
    from hydroqft import budget
    from hydroqft.units import parse_quantity

    if text is None:
        return default
    try:
        value = parse_quantity(text, "s")
    except (HydroqftError, ValueError):
        raise budget.LimitError(f"--max-time {text!r}: give a duration such as 24h, 30 min "
                                "or 3600 (s)") from None
    return budget.check_number("--max-time", value, 1.0,
                               budget.limit("sweep --max-time").high, "s", low_open=False)


def check_counts(args: argparse.Namespace, command: str, names: Sequence[str], *,
                 upper_only: bool = False) -> None:
    """Check each flag of `names` (``"samples"``, ``"workers"``, ``"seed"``...) of
    `args` against its documented limit (:data:`hydroqft.budget.LIMITS`
    ``"<command> --<flag>"``), before any work; with `upper_only`, a value below the
    limit's range is left to the engine's own message."""
    from hydroqft import budget

    for name in names:
        value = getattr(args, name.replace("-", "_"), None)
        if value is None:
            continue
        key = "seed" if name == "seed" else f"{command} --{name}"
        if upper_only and isinstance(value, int | float) and value < budget.limit(key).low:
            continue
        if name == "seed":
            budget.check_seed(value)
        else:
            budget.check_count(f"{command} --{name}", value)


@contextlib.contextmanager
def heartbeat(desc: str, *, enabled: bool = True, interval: float | None = None,
              stream: Any = None) -> Iterator[None]:
    """Lines on stderr while a long step without its own progress runs: one every
    `interval` seconds (default :data:`hydroqft.progress.LINE_INTERVAL_S`) with the
    elapsed time, and one at the end when any was printed (a step that fails or ends
    within the first interval prints nothing, so a refusal stays one line).

    Parameters
    ----------
    desc : str
        What runs (the start of every line).
    enabled : bool
        False: nothing (``--json``).
    interval : float, optional, s
        Seconds between two lines.
    stream : file-like, optional
        Default ``sys.stderr``.

    Yields
    ------
    None
    """
    from hydroqft.progress import LINE_INTERVAL_S

    if not enabled:
        yield
        return
    out = stream if stream is not None else sys.stderr
    period = LINE_INTERVAL_S if interval is None else interval
    done = threading.Event()
    t0 = time.monotonic()
    beats = [0]

    def beat() -> None:
        while not done.wait(period):
            beats[0] += 1
            print(f"{desc}: {time.monotonic() - t0:.0f} s elapsed", file=out, flush=True)

    thread = threading.Thread(target=beat, name="hydroqft-heartbeat", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join(timeout=1.0)
    if beats[0]:
        print(f"{desc}: done in {time.monotonic() - t0:.1f} s", file=out, flush=True)


def rig(config: str | None) -> Any:
    """The user's rig of ``--config`` (an :class:`~hydroqft.params.actuator.ActuatorParameters`),
    or None without one (the command's default rig)."""
    if not config:
        return None
    from hydroqft.params.actuator import ActuatorParameters

    params = ActuatorParameters.from_toml(config)
    check_reproduce_tables(config)
    return params


def check_reproduce_tables(config: str) -> None:
    """Validate the ``hydroqft reproduce`` tables (``[contact]``, ``[qft]``, ...) a rig
    file may hold, so that an unknown key there is refused by every command that reads
    the file, not only by ``reproduce``."""
    from hydroqft.params.actuator import rig_path
    from hydroqft.reproduce.config import load_config

    path = rig_path(config)
    text = path.read_text(encoding="utf-8-sig", errors="replace") if path.is_file() else ""
    if any(line.lstrip().startswith(f"[{t}") for line in text.splitlines()
           for t in ("uncertainty", "families", "qft", "scenarios", "contact")):
        load_config(path)


def controllers(path: str | None) -> Any:
    """The :class:`~hydroqft.controllers.file.ControllerSet` of ``--controllers``, or None."""
    if not path:
        return None
    from hydroqft.controllers.file import read_controllers

    return read_controllers(path)


def user_scenario(name: str, *, config: str | None = None, controllers_file: str | None = None,
                  overrides: dict[str, Any] | None = None) -> Any:
    """The scenario ``name`` on the user's rig (``--config``) with the user's controllers
    (``--controllers``): :func:`~hydroqft.sim.scenario.load_scenario` with ``base`` and
    ``controllers``.  A controllers file for another rate than a run's ``f_samp``, or
    without the mode a run needs, is a one-line error."""
    from hydroqft.sim.scenario import load_scenario

    return load_scenario(name, overrides=overrides, base=rig(config),
                         controllers=controllers(controllers_file))


def warn_overrides(lines: Sequence[str]) -> None:
    """Print each line of what replaces the user's rig once on stderr (``note: ...``)."""
    seen: set[str] = set()
    for line in lines:
        if line not in seen:
            seen.add(line)
            print(f"hydroqft: note: {line}", file=sys.stderr)


def add_rig_arguments(p: argparse.ArgumentParser) -> None:
    """``--config``, ``--controllers`` and ``--box-about-rig`` of ``sweep`` and ``worst-case``."""
    p.add_argument("--config", help="TOML file of actuator parameters (the rig the box "
                   "varies, e.g. a calibrated rig.toml) or a built-in rig name")
    p.add_argument("--controllers", metavar="FILE", help="controllers file (JSON of `qft "
                   "design --out`, the shaper or reproduce) the runs use instead of the "
                   "scenario's; its sample_rate_hz must be the rig's f_samp")
    p.add_argument("--box-about-rig", action="store_true", help="sweep the box's relative "
                   "ranges centred on the rig's own values (UncertaintyBox.centred_on) instead "
                   "of its absolute ranges")


def rig_scenario(args: argparse.Namespace) -> tuple[Any, Any]:
    """(scenario, box) of ``sweep`` / ``worst-case``: the scenario on the user's rig with
    the user's controllers, and the box (centred on the rig with ``--box-about-rig``).

    With ``--config``, every rig parameter that the scenario or the box replaces is one
    ``note:`` line on stderr (:attr:`Scenario.overrides`, :meth:`UncertaintyBox.overrides`).
    """
    from hydroqft.sweep import sweep_box

    scenario: Any = args.scenario
    if args.config or args.controllers or args.box_about_rig:
        scenario = user_scenario(args.scenario, config=args.config,
                                 controllers_file=args.controllers)
    box: Any = args.box
    if args.box_about_rig:
        box = sweep_box(args.box).centred_on(scenario.runs[0][1].params)
    if args.config:
        warn_overrides(scenario.overrides)
        lines = sweep_box(box).overrides(scenario.runs[0][1].params)
        warn_overrides(lines)
        if lines:
            print("hydroqft: note: --box-about-rig sweeps the box's relative ranges about "
                  "the rig's own values instead", file=sys.stderr)
    return scenario, box


def clean(obj: Any) -> Any:
    """JSON-safe copy (:func:`hydroqft._io.json_ready`, imported on use)."""
    from hydroqft._io import json_ready

    return json_ready(obj)


def read_records(paths: Sequence[str], time_col: str | None, in_col: str, out_col: str,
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
