"""Logs for :func:`hydroqft.ident.calibration.calibrate`: records, their CSV format and checks.

A log is a CSV file whose leading ``#`` lines are a TOML header naming the experiment
(validated by :data:`LOG_HEADER`), followed by one column per signal, each headed
``name [unit]``::

    # experiment = "force_step"        # open_loop | position_step | force_step | ...
    # controller = "force-nonlinear"   # a pair of control/library.py, or e.g. "G_4.54"
    # set_point = "500 N"
    # contact = "lumped"               # none | lumped | full (default: lumped for force)
    t [s],u [V],f [N]
    0.000,0.0,0.0
    0.005,0.21,0.0
    ...

Columns: ``t`` (time, required), ``u`` (valve input: the input of an open-loop record,
an output of a closed-loop one), ``x`` (position), ``f`` (force), ``p_i``, ``p_o``
(chamber pressures); units are converted to SI with :func:`hydroqft.units.parse_quantity`
(``x [mm]``, ``p_i [bar]`` ...).  The time column restarts at 0 (it is shifted); samples
need not be on the controller grid (the simulation is interpolated to them).

Facts of the record's environment: any rig parameter by its thesis symbol or field name,
with a unit (``k_e = "150 kN/m"``, ``p_s = "17.2 MPa"``, ``f_samp = "500 Hz"``), is
applied on top of the rig for this record only (:attr:`CalibrationRecord.rig`), so
records of different environments calibrate together; ``controllers = "ctl.json"`` (a
controllers file, :func:`hydroqft.controllers.file.read_controllers`, path relative to
the log) gives a closed-loop record the user's own controller.  A UTF-8 byte-order mark
is accepted.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.schema import Choice, Field, Int, ListOf, Quantity, Schema, Str, Where, parse_toml
from hydroqft.units import UnitError, parse_quantity

__all__ = ["CHANNELS", "EXPERIMENTS", "LOG_HEADER", "CalibrationRecord", "LogError",
           "check_record", "header_fields", "read_log", "write_log"]

#: experiments a record can name
EXPERIMENTS = ("open_loop", "position_step", "force_step", "position_control",
               "force_control")
#: closed-loop runs of any reference (PRBS, chirp, sine sweep): the model replays u
REPLAYED = ("position_control", "force_control")
#: experiments of the force loop (a set-point in N)
FORCE_EXPERIMENTS = ("force_step", "force_control")
#: supply models a record can state (``CalibrationRecord.supply``)
SUPPLIES = ("constant", "pump")
#: how the model of a closed-loop record is driven (``CalibrationRecord.drive``)
DRIVES = ("controller", "logged_u")

#: log column -> (SI unit, channel of :class:`hydroqft.sim.result.SimulationResult`)
CHANNELS: dict[str, tuple[str, str]] = {
    "u": ("V", "u"),
    "x": ("m", "x_meas"),
    "f": ("N", "f_meas"),
    "p_i": ("Pa", "p_i_meas"),
    "p_o": ("Pa", "p_o_meas"),
}

_DEFAULT_CONTACT = {"open_loop": "none", "position_step": "none", "force_step": "lumped",
                    "position_control": "none", "force_control": "lumped"}

#: the ``#`` header of a log (TOML)
LOG_HEADER = Schema({
    "experiment": Field(Choice(EXPERIMENTS), required=True, doc="what was run"),
    "controller": Field(Str(nonempty=True), doc="closed loop: a controller pair of "
                        "control/library.py (force-nonlinear, position, ...) or a controller "
                        "name (G_4.54)"),
    "prefilter": Field(Str(nonempty=True), doc="prefilter name (default: the pair's)"),
    "set_point": Field(Str(nonempty=True), doc="step set-point with its unit, '500 N', "
                       "'20 mm'"),
    "contact": Field(Choice(("none", "lumped", "full")), doc="contact model"),
    "initial_position": Field(Quantity("m"), default=0.0, doc="piston position at t = 0"),
    "valve_order": Field(Int(), default=1, doc="1 (2.11) or 3 (2.9)"),
    "name": Field(Str(nonempty=True), doc="record name (default: the file name)"),
    "weight": Field(Quantity("1", low=0.0, low_open=True), default=1.0,
                    doc="relative weight of the record in the fit"),
    "outputs": Field(ListOf(Choice(tuple(CHANNELS))), doc="channels to fit (default: "
                     "all measured but u)"),
    "controllers": Field(Str(nonempty=True), doc="closed loop: a controllers file (JSON "
                         "of 'qft design --out'), path relative to the log; instead of "
                         "'controller'"),
    "supply": Field(Choice(SUPPLIES), default="constant", doc="supply model of the run: "
                    "'constant' (p_s) or 'pump' (the pump + relief line: Q_p, V_s and the "
                    "relief setting p_s)"),
    "drive": Field(Choice(DRIVES), doc="closed loop: 'controller' (the steps' default) "
                   "simulates the loop with the record's controller; 'logged_u' (the only "
                   "one of position_control and force_control) drives the model open loop "
                   "with the logged valve input u (no controller or sensor-noise model "
                   "needed)"),
})

#: what the header may also hold: any rig parameter by symbol or field name, with a unit
RIG_FACTS_DOC = ("any rig parameter by its symbol or field name with a unit (k_e = "
                 "'150 kN/m', p_s = '17.2 MPa', f_samp = '500 Hz'): this record's "
                 "environment, on top of the rig")


class LogError(HydroqftError):
    """A log is unreadable or unusable; the message names the record and the column."""


@dataclass(frozen=True, eq=False)
class CalibrationRecord:
    """One measured experiment, SI units.

    Parameters
    ----------
    name : str
        Record name used in messages and results.
    experiment : {"open_loop", "position_step", "force_step", "position_control", \
"force_control"}
        What was run: the valve driven by the logged ``u``; a step of the position or
        force loop at t = 0; or a closed-loop run of any reference (PRBS, chirp, sine
        sweep of the set-point), which the model replays from its logged ``u``.
    t : ndarray, s
        Sample times from 0, increasing.
    signals : mapping of str to ndarray, SI unit of each channel
        Measured channels keyed by :data:`CHANNELS` name (``u`` in V, ``x`` in m,
        ``f`` in N, ``p_i``/``p_o`` in Pa).
    set_point : float, optional, N or m
        Step set-point of a closed-loop record.
    controller : str, optional
        Controller pair or name (:mod:`hydroqft.controllers.library`).
    prefilter : str, optional
        Prefilter name; the pair's by default.
    contact : {"none", "lumped", "full"}, optional
        Contact model (default by experiment: lumped for force steps, else none).
    initial_position : float, optional, m
        Piston position at t = 0.
    valve_order : {1, 3}, optional
        Servovalve model.
    weight : float, optional, -
        Relative weight of the record (default 1).
    units : mapping of str to str, optional
        Units of the columns as logged (for messages).
    fit_channels : tuple of str, optional
        Channels to compare with the model (default: see :attr:`outputs`).
    rig : mapping of str to float, optional, SI unit of each parameter
        Facts of this record's environment by thesis symbol (``{"k_e": 150e3}``),
        applied on top of the rig for this record only.
    controllers_file : str, optional
        A controllers file for a closed-loop record (instead of ``controller``).
    supply : {"constant", "pump"}, optional
        Supply model of the run (:class:`hydroqft.sim.closed_loop.RigSetup`'s): the
        constant supply pressure (default) or the pump + relief line model.
    drive : {"controller", "logged_u"}, optional
        How the model of a closed-loop record is driven: ``"controller"`` (the default of
        a step) simulates the loop with the record's controller (its sensor noise and
        quantization as the rig's); ``"logged_u"`` replays the logged valve input ``u``
        open loop, the direct approach of closed-loop identification: the model sees the
        input the valve saw, so neither the controller nor the sensor noise it fed back
        is modelled (``u`` must be logged; ``controller`` is then optional; the only
        drive of ``position_control`` and ``force_control``, and their default).
    """

    name: str
    experiment: str
    t: np.ndarray
    signals: Mapping[str, np.ndarray]
    set_point: float | None = None
    controller: str | None = None
    prefilter: str | None = None
    contact: str | None = None
    initial_position: float = 0.0
    valve_order: int = 1
    weight: float = 1.0
    units: Mapping[str, str] = field(default_factory=dict)
    fit_channels: tuple[str, ...] = ()
    rig: Mapping[str, float] = field(default_factory=dict)
    controllers_file: str | None = None
    drive: str | None = None
    supply: str = "constant"

    def __post_init__(self) -> None:
        if self.experiment not in EXPERIMENTS:
            raise LogError(f"record {self.name}: unknown experiment '{self.experiment}'; use "
                           f"one of {', '.join(EXPERIMENTS)}")
        unknown = sorted(set(self.signals) - set(CHANNELS))
        if unknown:
            raise LogError(f"record {self.name}: unknown column(s) {', '.join(unknown)}; "
                           f"columns are t and {', '.join(CHANNELS)}")
        if self.supply not in SUPPLIES:
            raise LogError(f"record {self.name}: supply = '{self.supply}'; use one of "
                           f"{', '.join(SUPPLIES)}")
        if self.drive is None:
            object.__setattr__(self, "drive", "logged_u" if self.experiment in REPLAYED
                               else "controller")
        if self.drive not in DRIVES:
            raise LogError(f"record {self.name}: drive = '{self.drive}'; use one of "
                           f"{', '.join(DRIVES)}")
        if self.experiment == "open_loop":
            if "u" not in self.signals:
                raise LogError(f"record {self.name}: column u: an open-loop record needs the "
                               "valve input u [V]")
        elif self.experiment in REPLAYED and self.drive != "logged_u":
            raise LogError(f"record {self.name}: a {self.experiment} record has no step "
                           "set-point to run its loop on; it replays its logged u (drive = "
                           "'logged_u', the default)")
        elif self.drive == "logged_u" and "u" not in self.signals:
            raise LogError(f"record {self.name}: drive = 'logged_u' replays the logged valve "
                           "input, and the record has no column u [V]; log it or use "
                           "drive = 'controller'")
        if self.closes_loop:
            if (self.drive == "controller" and self.controller is None
                    and self.controllers_file is None):
                raise LogError(f"record {self.name}: a {self.experiment} record needs "
                               "'controller' (e.g. force-nonlinear) or 'controllers' (a "
                               "controllers file) in its header")
            if self.set_point is None:
                raise LogError(f"record {self.name}: a {self.experiment} record needs "
                               "'set_point' in its header (e.g. '500 N')")
        for c in self.fit_channels:
            if c not in self.signals or (c == "u" and not self.closes_loop):
                raise LogError(f"record {self.name}: outputs: '{c}' is not a measured "
                               "output column of this record")
        if not self.outputs:
            raise LogError(f"record {self.name}: no measured output column (x, f, p_i, p_o"
                           + (")" if not self.closes_loop else " or u)"))
        if self.valve_order not in (1, 3):
            raise LogError(f"record {self.name}: valve_order = {self.valve_order}; use 1 or 3")

    @property
    def outputs(self) -> tuple[str, ...]:
        """Channels compared with the model: ``fit_channels`` when given; else, open
        loop, every measured channel but the input ``u``; closed loop, the controlled
        output (``f`` of a force step, ``x`` of a position step) when measured.

        Closed-loop pressures and valve input are left out by default: with the
        critically lapped valve nearly closed the split of the load between p_i and p_o
        drifts with the history of stick-slip (only their force is controlled), and u
        carries sensor quantization amplified by the controller, which the noise-free
        model does not have; name them in ``outputs`` to fit them anyway."""
        if self.fit_channels:
            return tuple(c for c in CHANNELS if c in self.fit_channels)
        if not self.closes_loop:
            return tuple(c for c in CHANNELS if c in self.signals and c != "u")
        main = "f" if self.controls_force else "x"
        if main in self.signals:
            return (main,)
        return tuple(c for c in CHANNELS if c in self.signals and c != "u")

    @property
    def controls_force(self) -> bool:
        """Whether the record ran the force loop (a force step or force control)."""
        return self.experiment in FORCE_EXPERIMENTS

    @property
    def closes_loop(self) -> bool:
        """Whether the model of this record runs the feedback loop (a closed-loop record
        driven by its controller); False for open loop and ``drive = "logged_u"``."""
        return self.experiment != "open_loop" and self.drive == "controller"

    @property
    def contact_model(self) -> str:
        """The contact model of the run (the header's, or the experiment's default)."""
        return self.contact or _DEFAULT_CONTACT[self.experiment]

    @property
    def duration(self) -> float:
        """Length of the record, s."""
        return float(self.t[-1])


_COLUMN = re.compile(r"^\s*([A-Za-z_]+)\s*\[([^\]]*)\]\s*$")


def read_log(path: str | Path) -> CalibrationRecord:
    """Read one log (header + CSV, see the module doc) into a :class:`CalibrationRecord`.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.

    Returns
    -------
    CalibrationRecord
        The record, SI units, time from 0.

    Raises
    ------
    LogError
        The file is missing or malformed, a column has no unit or an unknown name,
        a value is not numeric or not finite, or time is not increasing (one line
        naming the record and the column).
    """
    import pandas as pd

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise LogError(f"log file not found: {path}") from None
    except UnicodeDecodeError:
        raise LogError(f"{path.name}: not a UTF-8 text file; give a CSV log") from None
    header = "\n".join(line.lstrip()[1:] for line in text.splitlines()
                       if line.lstrip().startswith("#"))
    doc = parse_toml(header, f"{path.name} (header)", error=LogError)
    facts = _rig_facts(doc, path.name)
    meta = LOG_HEADER.read(doc, Where(f"{path.name} (header)", error=LogError))
    name = meta.get("name", path.name)
    try:
        df = pd.read_csv(path, comment="#", skip_blank_lines=True, encoding="utf-8-sig")
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise LogError(f"record {name}: cannot read it as CSV: {str(exc).splitlines()[0]}") \
            from None
    columns: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for col in df.columns:
        m = _COLUMN.match(str(col))
        if m is None:
            raise LogError(f"record {name}: column '{col}' has no unit; head it 'name [unit]', "
                           "e.g. 'f [N]', 't [s]'")
        key, unit = m.group(1), m.group(2).strip()
        if key != "t" and key not in CHANNELS:
            raise LogError(f"record {name}: column '{col}': unknown signal '{key}'; use t, "
                           f"{', '.join(CHANNELS)}")
        si = "s" if key == "t" else CHANNELS[key][0]
        if not unit:
            raise LogError(f"record {name}: column '{col}' has an empty unit; give e.g. "
                           f"'{key} [{si}]'")
        try:
            factor = parse_quantity(f"1 {unit}", si)
        except UnitError as exc:
            raise LogError(f"record {name}: column '{col}': {exc}") from None
        try:
            values = df[col].to_numpy(dtype=float)
        except ValueError:
            raise LogError(f"record {name}: column '{col}' has non-numeric values") from None
        columns[key] = values * factor
        units[key] = unit
    if "t" not in columns:
        raise LogError(f"record {name}: no time column; add 't [s]'")
    t = columns.pop("t")
    set_point = None
    if "set_point" in meta:
        si = "N" if meta["experiment"] in FORCE_EXPERIMENTS else "m"
        set_point = Quantity(si).read(meta["set_point"], Where(f"{path.name} (header)",
                                                               ("set_point",), LogError))
    rec_t = t - t[0] if t.size and math.isfinite(t[0]) else t
    _check_samples(name, rec_t, columns, units)
    return CalibrationRecord(name=name, experiment=meta["experiment"], t=rec_t,
                             signals=columns, set_point=set_point,
                             controller=meta.get("controller"), prefilter=meta.get("prefilter"),
                             contact=meta.get("contact"),
                             initial_position=meta["initial_position"],
                             valve_order=meta["valve_order"], weight=meta["weight"],
                             units=units, fit_channels=tuple(meta.get("outputs", ())),
                             rig=facts, controllers_file=_controllers_path(meta, path),
                             drive=meta.get("drive"), supply=meta["supply"])


def _controllers_path(meta: Mapping[str, object], path: Path) -> str | None:
    """The header's controllers file, relative to the log, checked to exist."""
    if "controllers" not in meta:
        return None
    where = Path(str(meta["controllers"]))
    where = where if where.is_absolute() else path.parent / where
    if not where.is_file():
        raise LogError(f"{path.name} (header): controllers = '{meta['controllers']}': no such "
                       "file next to the log; give the path of a controllers JSON relative "
                       "to the log")
    return str(where)


def _rig_facts(doc: dict, source: str) -> dict[str, float]:
    """Pop the rig parameters out of a header (symbol -> SI value), validated."""
    from hydroqft.params.actuator import field_by_key

    facts: dict[str, object] = {}
    for key in [k for k in doc if k not in LOG_HEADER.fields]:
        try:
            f = field_by_key(key)
        except HydroqftError:
            continue                     # an unknown key: LOG_HEADER names it
        sym = f.metadata["symbol"]
        if sym in facts:
            raise LogError(f"{source} (header): {key} repeats {sym}; state it once")
        facts[sym] = doc.pop(key)
    if not facts:
        return {}
    try:
        rig = ActuatorParameters.default().with_overrides(**facts)
    except HydroqftError as exc:
        raise LogError(f"{source} (header): {exc}") from None
    return {s: float(getattr(rig, field_by_key(s).name)) for s in facts}


def _check_samples(name: str, t: np.ndarray, columns: Mapping[str, np.ndarray],
                   units: Mapping[str, str]) -> None:
    def col(key: str) -> str:
        return f"'{key} [{units[key]}]'" if key in units else f"'{key}'"

    if t.size < 3:
        raise LogError(f"record {name}: column 't': only {t.size} samples; a record needs many")
    for key, values in (("t", t), *columns.items()):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise LogError(f"record {name}: column {col(key)}: NaN or inf at row {bad[0] + 1} "
                           f"({bad.size} row(s)); drop or repair those rows")
    back = np.flatnonzero(np.diff(t) <= 0.0)
    if back.size:
        raise LogError(f"record {name}: column {col('t')}: time does not increase at row "
                       f"{back[0] + 2} ({t[back[0] + 1]:.6g} s after {t[back[0]]:.6g} s)")


def check_record(record: CalibrationRecord, params: ActuatorParameters,
                 settling_time: float | None = None) -> None:
    """Checks of a record against the rig: clipped or saturated channels, short records.

    Parameters
    ----------
    record : CalibrationRecord
        The record.
    params : ActuatorParameters
        The rig (sensor ranges, valve saturation, stroke).
    settling_time : float, optional, s
        The model's settling time for this experiment; a shorter record is refused.

    Raises
    ------
    LogError
        A channel sits at its sensor's limit (clipped) for 3 or more samples in a row,
        an open-loop input exceeds the valve saturation, a position leaves the stroke,
        or the record is shorter than ``settling_time`` (one line naming record and
        column).
    """
    _check_samples(record.name, record.t, record.signals, record.units)
    units = record.units

    def col(key: str) -> str:
        return f"'{key} [{units[key]}]'" if key in units else f"'{key}'"

    limits: dict[str, tuple[float, float]] = {
        "f": (-0.5 * params.force_range, 0.5 * params.force_range),
        "p_i": (-math.inf, params.pressure_range),
        "p_o": (-math.inf, params.pressure_range),
        "x": (params.x_min, params.x_max),
    }
    _check_set_point(record, params)
    for key, values in record.signals.items():
        if key == "u":
            over = np.abs(values) > params.u_max * (1 + 1e-9)
            if not record.closes_loop and over.any():
                i = int(np.flatnonzero(over)[0])
                raise LogError(f"record {record.name}: column {col(key)}: saturated: "
                               f"{values[i]:.4g} V at row {i + 1} exceeds u_max = "
                               f"{params.u_max:.4g} V; the valve never saw it")
            continue
        lo, hi = limits[key]
        span = max(float(np.ptp(values)), 1e-300)
        at_limit = (values >= hi - 1e-6 * span) | (values <= lo + 1e-6 * span)
        run = _longest_run(at_limit)
        if run[1] >= 3:
            raise LogError(f"record {record.name}: column {col(key)}: clipped at the sensor "
                           f"limit for {run[1]} samples from row {run[0] + 1}; cut the "
                           "segment or use a larger range")
    if settling_time is not None and record.duration < settling_time:
        out = record.outputs[0]
        raise LogError(f"record {record.name}: column {col('t')}: {record.duration:.3g} s "
                       f"long, shorter than the model's settling time {settling_time:.3g} s "
                       f"of this experiment (output {out}); record at least that long")


def _check_set_point(record: CalibrationRecord, params: ActuatorParameters) -> None:
    """A step's set-point must lie where the rig can go and its sensor can see it: a force
    within the load cell's range, a position within the stroke."""
    sp = record.set_point
    if sp is None or record.experiment == "open_loop":
        return
    if record.controls_force:
        lo, hi, what = -0.5 * params.force_range, 0.5 * params.force_range, "N"
        where = "the load cell's range (force_range)"
    else:
        lo, hi, what = params.x_min, params.x_max, "m"
        where = "the stroke"
    if not (math.isfinite(sp) and lo <= sp <= hi):
        raise LogError(f"record {record.name}: set_point = {sp:.4g} {what} is outside "
                       f"{where}, [{lo:.4g}, {hi:.4g}] {what}; check the value and its unit")


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """(start, length) of the longest run of True in ``mask``."""
    best = (0, 0)
    start = -1
    for i, flag in enumerate(np.append(mask, False)):
        if flag and start < 0:
            start = i
        elif not flag and start >= 0:
            if i - start > best[1]:
                best = (start, i - start)
            start = -1
    return best


def write_log(path: str | Path, record: CalibrationRecord) -> Path:
    """Write a record in the log format (SI columns) that :func:`read_log` reads.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file to write.
    record : CalibrationRecord
        The record.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    import json

    from hydroqft._io import atomic_write_text
    from hydroqft.params.actuator import field_by_key

    lines = [f'# experiment = "{record.experiment}"', f'# name = "{record.name}"']
    if record.controller:
        lines.append(f'# controller = "{record.controller}"')
    if record.prefilter:
        lines.append(f'# prefilter = "{record.prefilter}"')
    if record.set_point is not None:
        unit = "N" if record.controls_force else "m"
        lines.append(f'# set_point = "{record.set_point!r} {unit}"')
    if record.contact:
        lines.append(f'# contact = "{record.contact}"')
    if record.initial_position:
        lines.append(f"# initial_position = {record.initial_position!r}")
    if record.valve_order != 1:
        lines.append(f"# valve_order = {record.valve_order}")
    if record.fit_channels:
        lines.append("# outputs = [" + ", ".join(f'"{c}"' for c in record.fit_channels) + "]")
    if record.controllers_file:
        lines.append(f"# controllers = {json.dumps(str(record.controllers_file))}")
    if record.supply != "constant":
        lines.append(f'# supply = "{record.supply}"')
    if record.drive != ("logged_u" if record.experiment in REPLAYED else "controller"):
        lines.append(f'# drive = "{record.drive}"')
    for sym, value in record.rig.items():
        unit = field_by_key(sym).metadata["unit"]
        lines.append(f"# {sym} = {value!r}" if unit == "1" else f'# {sym} = "{value!r} {unit}"')
    keys = [k for k in CHANNELS if k in record.signals]
    lines.append(",".join(["t [s]"] + [f"{k} [{CHANNELS[k][0]}]" for k in keys]))
    data = np.column_stack([record.t] + [record.signals[k] for k in keys])
    lines += [",".join(repr(float(v)) for v in row) for row in data]
    path = Path(path)
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def header_fields() -> list[tuple[str, str, str, str]]:
    """The header keys of a log, for docs: (key, type, default, description).

    Returns
    -------
    list of tuple of str
        One row per key of :data:`LOG_HEADER`.
    """
    return LOG_HEADER.describe()
