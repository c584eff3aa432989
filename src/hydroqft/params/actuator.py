"""Typed, validated physical parameters of the servovalve-cylinder rig (Ch. 2).

Every field is SI and carries the thesis symbol, its unit, a description and
its valid range as metadata; docs, ``--set`` overrides and error messages are
generated from that metadata.  The numbers themselves live in the data file
``params/data/thesis_rig.toml`` next to the reasoning for each value the
thesis does not give.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from hydroqft.errors import ParameterError, ParameterFileError
from hydroqft.schema import (
    Custom,
    Either,
    Field,
    Float,
    Quantity,
    Schema,
    Str,
    Where,
    described,
    parse_toml,
    read_toml,
)

#: one standard atmosphere, Pa: a gauge pressure cannot lie below -_ATMOSPHERE (vacuum)
_ATMOSPHERE = 101325.0


def _param(symbol: str, unit: str, description: str, *, lower: float | None = None,
           upper: float | None = None, lower_open: bool = True, integer: bool = False) -> Any:
    """Declare a dataclass field with physical metadata (no default: values come from data)."""
    return field(metadata={
        "symbol": symbol, "unit": unit, "description": description, "lower": lower,
        "upper": upper, "lower_open": lower_open, "integer": integer,
    })


#: built-in rigs: name -> file in ``params/data`` (the physical default, and the default
#: fitted to the thesis's published numbers by ``benchmarks/fit_thesis_rig.py``)
BUILTIN_RIGS = {"thesis": "thesis_rig.toml", "thesis-calibrated": "thesis_calibrated_rig.toml"}


def rig_path(name_or_path: str | Path) -> Path:
    """The file of a rig: ``name_or_path`` itself, or the shipped file of a built-in name.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A TOML path, or a key of :data:`BUILTIN_RIGS` (when no such file exists).

    Returns
    -------
    pathlib.Path
        The file to read.
    """
    path = Path(name_or_path)
    name = str(name_or_path)
    if name in BUILTIN_RIGS and not path.exists():
        return Path(str(resources.files("hydroqft.params").joinpath("data", BUILTIN_RIGS[name])))
    return path


@dataclass(frozen=True)
class ActuatorParameters:
    """Physical parameters of the actuator, valve, supply, environment and sensors.

    Positions are measured from mid-stroke (``x = 0``), positive in extension.
    Pressures are gauge pressures.  Construct with :meth:`default`,
    :meth:`from_toml` or :meth:`with_overrides`; the constructor validates.

    Parameters
    ----------
    **fields : float, SI unit of each field
        One keyword per field, every one required except the leakage
        coefficients ``internal_leakage`` and ``valve_null_leakage`` (default
        0, the thesis's model), each in the SI unit its
        metadata names (``area_blind`` in m^2, ``supply_pressure`` in Pa,
        ``sample_rate`` in Hz, ...).  The table of fields with the thesis
        symbol, unit, description and allowed range is
        :func:`parameter_table` (``hydroqft parameters`` prints it).

    Raises
    ------
    hydroqft.errors.ParameterError
        A value is outside its allowed range, or the set is inconsistent
        (``p_s <= p_e``, ``deadband >= u_max``, the stroke empties a chamber, ...).
    """

    # --- cylinder and load (2.1), (2.5), (2.14)-(2.15)
    area_blind: float = _param("A_i", "m^2", "effective piston area, blind (input) side",
                               lower=0, upper=1.0)
    area_rod: float = _param("A_o", "m^2", "effective piston area, rod (output) side",
                             lower=0, upper=1.0)
    mass: float = _param("m_a", "kg", "total mass of piston, rod and sensor", lower=0, upper=1e5)
    viscous_damping: float = _param("d", "N*s/m", "equivalent viscous damping of the actuator",
                                    lower=0, upper=1e7, lower_open=False)
    coulomb_friction: float = _param("f_c", "N", "Coulomb friction of the Tustin model (2.5)",
                                     lower=0, upper=1e7, lower_open=False)
    stiction: float = _param("f_s", "N", "stiction force of the Tustin model (2.5)",
                             lower=0, upper=1e7, lower_open=False)
    lubrication_coefficient: float = _param("C_l", "s/m", "lubrication coefficient of (2.5)",
                                            lower=0, upper=1e4, lower_open=False)
    gravity: float = _param("g", "m/s^2", "gravity component along the extension direction",
                            lower=-100.0, upper=100.0, lower_open=False)
    x_min: float = _param("x_min", "m", "retracted end stop, measured from mid-stroke",
                          lower=-10.0, upper=10.0, lower_open=False)
    x_max: float = _param("x_max", "m", "extended end stop, measured from mid-stroke",
                          lower=-10.0, upper=10.0, lower_open=False)
    volume_blind: float = _param("V_i0", "m^3", "blind-side fluid volume at x = 0 incl. line",
                                 lower=0, upper=1.0)
    volume_rod: float = _param("V_o0", "m^3", "rod-side fluid volume at x = 0 incl. line",
                               lower=0, upper=1.0)
    end_stop_stiffness: float = _param("k_stop", "N/m", "stiffness of the cushioned end stops",
                                       lower=0, upper=1e12)
    end_stop_damping: float = _param("d_stop", "N*s/m", "damping of the end stops",
                                     lower=0, upper=1e9, lower_open=False)
    # --- servovalve (2.6)-(2.13)
    spool_gain: float = _param("k_sp", "m/V", "servovalve spool gain k_sp = k_a k_2 / k_w",
                               lower=0, upper=1.0)
    valve_time_constant: float = _param("tau", "s", "time constant of the first-order valve (2.11)",
                                        lower=1e-5, upper=10.0, lower_open=False)
    valve_natural_frequency: float = _param("omega_v", "rad/s",
                                            "flapper natural frequency of the third-order valve "
                                            "(2.9)", lower=1.0, upper=1e5, lower_open=False)
    valve_damping_ratio: float = _param("xi_v", "1", "flapper damping ratio of (2.9)",
                                        lower=0, upper=10.0)
    area_gradient: float = _param("w", "m", "orifice area gradient (2.13)", lower=0, upper=1.0)
    discharge_coefficient: float = _param("c_d", "1", "orifice discharge coefficient (2.12)",
                                          lower=0, upper=1)
    density: float = _param("rho", "kg/m^3", "hydraulic fluid density",
                            lower=500.0, upper=2000.0, lower_open=False)
    deadband: float = _param("deadband", "V", "valve dead-band (spool overlap) in input volts",
                             lower=0, upper=100.0, lower_open=False)
    u_max: float = _param("u_max", "V", "valve input saturation, symmetric", lower=0, upper=100.0)
    transition_pressure: float = _param("dp_tr", "Pa",
                                        "laminar/turbulent transition pressure drop of the "
                                        "regularized orifice law",
                                        lower=1.0, upper=1e7, lower_open=False)
    # --- supply and fluid
    supply_pressure: float = _param("p_s", "Pa", "supply (pump) pressure", lower=0, upper=1e8)
    return_pressure: float = _param("p_e", "Pa", "return (tank) pressure",
                                    lower=-_ATMOSPHERE, upper=1e7, lower_open=False)
    bulk_modulus: float = _param("beta", "Pa", "effective bulk modulus of the fluid",
                                 lower=1e6, upper=1e10, lower_open=False)
    cavitation_pressure: float = _param("p_cav", "Pa", "lowest chamber pressure (gauge) before "
                                        "the fluid cavitates",
                                        lower=-_ATMOSPHERE, upper=1e7, lower_open=False)
    pump_flow: float = _param("Q_p", "m^3/s", "pump delivery of the pump + relief supply model",
                              lower=0, upper=1.0)
    relief_override: float = _param("dp_rv", "Pa", "relief valve pressure override: rise from "
                                    "cracking to passing the whole pump flow", lower=0, upper=1e8)
    supply_volume: float = _param("V_s", "m^3", "fluid volume between pump and valve",
                                  lower=0, upper=10.0)
    # --- environment and force sensor (2.2)-(2.3)
    environment_stiffness: float = _param("k_e", "N/m", "environment stiffness",
                                          lower=0, upper=1e12)
    environment_damping: float = _param("d_e", "N*s/m", "environment damping",
                                        lower=0, upper=1e9, lower_open=False)
    environment_mass: float = _param("m_e", "kg", "environment mass (full contact model)",
                                     lower=0, upper=1e5)
    environment_position: float = _param("x_star", "m", "initial location x* of the environment",
                                         lower=-10.0, upper=10.0, lower_open=False)
    sensor_stiffness: float = _param("k_s", "N/m", "force sensor stiffness (full contact model)",
                                     lower=0, upper=1e12)
    sensor_damping: float = _param("d_s", "N*s/m", "force sensor damping (full contact model)",
                                   lower=0, upper=1e9, lower_open=False)
    # --- instrumentation
    encoder_resolution: float = _param("enc_res", "m", "encoder quantization step",
                                       lower=0, upper=0.1, lower_open=False)
    force_range: float = _param("f_range", "N", "force channel span (full scale)",
                                lower=0, upper=1e8)
    force_bits: float = _param("f_bits", "1", "force ADC resolution in bits (0: ideal)",
                               lower=0, lower_open=False, upper=32, integer=True)
    pressure_range: float = _param("p_range", "Pa", "pressure transducer full scale",
                                   lower=0, upper=1e9)
    pressure_bits: float = _param("p_bits", "1", "pressure ADC resolution in bits (0: ideal)",
                                  lower=0, lower_open=False, upper=32, integer=True)
    position_noise: float = _param("sigma_x", "m", "std. dev. of position noise",
                                   lower=0, upper=1.0, lower_open=False)
    force_noise: float = _param("sigma_f", "N", "std. dev. of force noise",
                                lower=0, upper=1e6, lower_open=False)
    pressure_noise: float = _param("sigma_p", "Pa", "std. dev. of pressure noise",
                                   lower=0, upper=1e8, lower_open=False)
    sample_rate: float = _param("f_samp", "Hz", "controller sample rate",
                                lower=1.0, upper=1e5, lower_open=False)
    # --- leakage (beyond the thesis's model; 0, the default, is the thesis's model)
    internal_leakage: float = field(default=0.0, metadata={
        "symbol": "C_ip", "unit": "m^3/(Pa*s)", "lower": 0.0, "upper": 1e-9,
        "lower_open": False, "integer": False, "plausible": (0.0, 1e-11),
        "description": "internal (cross-piston) leakage coefficient: laminar flow "
                       "C_ip (p_i - p_o) from the blind to the rod chamber"})
    valve_null_leakage: float = field(default=0.0, metadata={
        "symbol": "K_p0", "unit": "m^3/(Pa*s)", "lower": 0.0, "upper": 1e-9,
        "lower_open": False, "integer": False, "plausible": (0.0, 4e-12),
        "description": "servovalve null leakage as a flow-pressure coefficient per control "
                       "port: laminar land leakage that adds K_p0 to K_p^i and K_p^o of (4.1)"})

    def __post_init__(self) -> None:
        for f in fields(self):
            _check_field(f, getattr(self, f.name))
        self._check_consistency()

    # ------------------------------------------------------------------ checks
    def _check_consistency(self) -> None:
        def fail(symbol: str, value: float, rule: str) -> None:
            raise ParameterError(f"parameter {symbol} = {value:.6g} is invalid: {rule}")

        if self.supply_pressure <= self.return_pressure:
            fail("p_s", self.supply_pressure,
                 f"it must exceed the return pressure p_e = {self.return_pressure:.6g} Pa")
        if self.deadband >= self.u_max:
            fail("deadband", self.deadband, f"it must be below u_max = {self.u_max:.6g} V")
        if self.x_min >= self.x_max:
            fail("x_min", self.x_min, f"it must be below x_max = {self.x_max:.6g} m")
        if not self.x_min <= 0.0 <= self.x_max:
            fail("x_min", self.x_min, "x = 0 (mid-stroke reference) must lie between the stops")
        v_blind_min = self.volume_blind + self.area_blind * self.x_min
        if v_blind_min <= 0:
            fail("V_i0", self.volume_blind,
                 f"the stroke empties the blind chamber at x_min: need V_i0 > "
                 f"{-self.area_blind * self.x_min:.6g} m^3")
        v_rod_min = self.volume_rod - self.area_rod * self.x_max
        if v_rod_min <= 0:
            fail("V_o0", self.volume_rod,
                 f"the stroke empties the rod chamber at x_max: need V_o0 > "
                 f"{self.area_rod * self.x_max:.6g} m^3")
        if self.cavitation_pressure >= self.return_pressure:
            fail("p_cav", self.cavitation_pressure,
                 f"it must be below the return pressure p_e = {self.return_pressure:.6g} Pa")

    # ------------------------------------------------------------ construction
    @classmethod
    def default(cls) -> ActuatorParameters:
        """The thesis's rig (Ch. 2, Table 4.2 nominal values) with documented choices.

        Read from ``params/data/thesis_rig.toml``, which gives the reasoning for
        each value the thesis does not give.

        Returns
        -------
        ActuatorParameters
            The default parameter set.
        """
        data = resources.files("hydroqft.params").joinpath("data/thesis_rig.toml").read_bytes()
        doc = parse_toml(data, "thesis_rig.toml", error=ParameterFileError)
        return cls.from_mapping(_values_from_document(doc, "thesis_rig.toml"))

    @classmethod
    def from_mapping(cls, values: dict[str, Any]) -> ActuatorParameters:
        """A complete parameter set from ``key = value`` pairs.

        Parameters
        ----------
        values : dict of str to float or str or dict
            One entry per field, keyed by field name or thesis symbol (``"p_s"`` or
            ``"supply_pressure"``).  A value is a number in the field's SI unit, a
            string with a unit (``"1500 psi"``), or a table ``{"value": ...}``.

        Returns
        -------
        ActuatorParameters
            The validated set.

        Raises
        ------
        hydroqft.errors.ParameterError
            A key is unknown, a value has the wrong unit or is out of range, or a
            field is missing.
        """
        resolved: dict[str, float] = {}
        for key, value in values.items():
            f = field_by_key(key)
            resolved[f.name] = _to_si(f, value)
        missing = [f.metadata["symbol"] for f in fields(cls)
                   if f.name not in resolved and f.default is MISSING]
        if missing:
            raise ParameterError(f"missing parameters: {', '.join(missing)}; give a value for "
                                 "each or start from ActuatorParameters.default()")
        return cls(**resolved)

    @classmethod
    def from_toml(cls, path: str | Path, base: ActuatorParameters | None = None
                  ) -> ActuatorParameters:
        """Load parameters from a TOML file, on top of ``base``.

        The file holds a ``[parameters]`` (or ``[actuator]``) table of ``symbol = value``
        pairs, validated by :data:`PARAMETERS` (see ``docs/configuration.md``).  A
        built-in rig name (:data:`BUILTIN_RIGS`: ``thesis``, ``thesis-calibrated``) that
        is not an existing file reads the shipped file.

        Parameters
        ----------
        path : str or os.PathLike
            The TOML file, or a built-in rig name.
        base : ActuatorParameters, optional
            Parameters the file's values apply to.

        Returns
        -------
        ActuatorParameters
            ``base`` with the file's values.

        Raises
        ------
        ParameterFileError
            The file is missing, malformed or holds an unknown key or a bad value
            (one line naming the file and the key).
        """
        path = rig_path(path)
        doc = read_toml(path, what="parameter file", error=ParameterFileError)
        values = _values_from_document(doc, path.name)
        return (base or cls.default()).with_overrides(**values)

    @property
    def sampling_rate(self) -> float:
        """Deprecated name of :attr:`sample_rate` (Hz); removed in 0.4."""
        import warnings

        warnings.warn("ActuatorParameters.sampling_rate is now sample_rate; the old name "
                      "goes in hydroqft 0.4", DeprecationWarning, stacklevel=2)
        return self.sample_rate

    def with_overrides(self, **overrides: Any) -> ActuatorParameters:
        """A copy with some parameters changed (validated again).

        Parameters
        ----------
        **overrides : float or str or dict
            ``symbol_or_name=value`` pairs; a value is a number in the field's SI unit,
            a string with a unit (``p_s="1500 psi"``) or a table ``{"value": ...}``.

        Returns
        -------
        ActuatorParameters
            The new parameter set; ``self`` is unchanged.

        Raises
        ------
        hydroqft.errors.ParameterError
            A key is unknown, or a value has the wrong unit or is out of range.
        """
        changes: dict[str, float] = {}
        for key, value in overrides.items():
            f = field_by_key(key)
            changes[f.name] = _to_si(f, value)
        return replace(self, **changes)

    # -------------------------------------------------------------- reporting
    def to_symbol_dict(self) -> dict[str, float]:
        """Every parameter keyed by its thesis symbol.

        Returns
        -------
        dict of str to float
            ``{symbol: value}``, each value in the field's SI unit.
        """
        return {f.metadata["symbol"]: float(getattr(self, f.name)) for f in fields(self)}

    def volume_blind_at(self, x: float) -> float:
        """Blind-side fluid volume V_i(x) = V_i0 + A_i x (2.15a) at piston position ``x``.

        Parameters
        ----------
        x : float, m
            Piston position from mid-stroke, positive in extension.

        Returns
        -------
        float, m^3
            The blind-chamber volume including its line.
        """
        return self.volume_blind + self.area_blind * x

    def volume_rod_at(self, x: float) -> float:
        """Rod-side fluid volume V_o(x) = V_o0 - A_o x (2.15b) at piston position ``x``.

        Parameters
        ----------
        x : float, m
            Piston position from mid-stroke, positive in extension.

        Returns
        -------
        float, m^3
            The rod-chamber volume including its line.
        """
        return self.volume_rod - self.area_rod * x

    @property
    def breakaway_force(self) -> float:
        """Largest friction force at rest, f_c + f_s, N."""
        return self.coulomb_friction + self.stiction


def parameter_table() -> list[dict[str, Any]]:
    """Metadata of every parameter: name, symbol, unit, description, range.

    Returns
    -------
    list of dict
        One row per field, in declaration order, with keys ``name``, ``symbol``,
        ``unit`` (SI; ``"1"`` for dimensionless), ``description``, ``lower`` and
        ``upper`` (bounds in that unit, ``None`` where unbounded).
    """
    rows = []
    for f in fields(ActuatorParameters):
        rows.append({"name": f.name, **{k: f.metadata[k] for k in
                                         ("symbol", "unit", "description", "lower", "upper")}})
    return rows


_BY_KEY: dict[str, Any] = {}


#: field names renamed in 0.3 (old -> new); the old names are still read until 0.4
RENAMED = {"sampling_rate": "sample_rate"}


def field_by_key(key: str) -> Any:
    """The dataclass field for a field name or thesis symbol; clear error if unknown.

    Parameters
    ----------
    key : str
        A field name (``"supply_pressure"``) or thesis symbol (``"p_s"``).

    Returns
    -------
    dataclasses.Field
        The field, whose metadata holds symbol, unit, description and range.

    Raises
    ------
    hydroqft.errors.ParameterError
        The key is unknown; the message names the closest valid keys.
    """
    if not _BY_KEY:
        for f in fields(ActuatorParameters):
            _BY_KEY[f.name] = f
            _BY_KEY[f.metadata["symbol"]] = f
        _BY_KEY.update({old: _BY_KEY[new] for old, new in RENAMED.items()})
    try:
        return _BY_KEY[key]
    except KeyError:
        import difflib

        close = difflib.get_close_matches(key, list(_BY_KEY), n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else \
            "; run `hydroqft parameters` for the list"
        raise ParameterError(f"unknown parameter '{key}'{hint}") from None


def _to_si(f: Any, value: Any) -> float:
    """A Python-API value (``with_overrides``, ``from_mapping``) in SI, read as in files."""
    return _parameter_value(f, value, Where(f"parameter {f.metadata['symbol']}",
                                            error=ParameterError))


def range_text(f: Any) -> str:
    """The allowed range of a parameter field as text, with its unit.

    Parameters
    ----------
    f : dataclasses.Field
        A field of :class:`ActuatorParameters` (see :func:`field_by_key`).

    Returns
    -------
    str
        For example ``"(0, 1e+08] Pa"``, ``">= 0 N"`` or ``"any finite value in m"``.
    """
    m = f.metadata
    lo, hi, unit = m["lower"], m["upper"], m["unit"]
    suffix = "" if unit == "1" else f" {unit}"
    if lo is not None and hi is not None:
        return f"{'(' if m['lower_open'] else '['}{lo:g}, {hi:g}]{suffix}"
    if lo is not None:
        return f"{'>' if m['lower_open'] else '>='} {lo:g}{suffix}"
    if hi is not None:
        return f"<= {hi:g}{suffix}"
    return f"any finite value in {unit}"


def _check_field(f: Any, value: float) -> None:
    m = f.metadata
    sym, unit = m["symbol"], m["unit"]
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise ParameterError(f"parameter {sym} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(f"parameter {sym} = {value} is not finite; give a finite value "
                             f"in {unit}")
    lo, hi = m["lower"], m["upper"]
    below = lo is not None and (value < lo or (m["lower_open"] and value == lo))
    if below or (hi is not None and value > hi):
        raise ParameterError(f"parameter {sym} = {value:.6g} {unit} is out of range: "
                             f"{m['description']} must be in {range_text(f)}")
    if m["integer"] and value != int(value):
        raise ParameterError(f"parameter {sym} = {value} must be a whole number")


def _parameter_value(f: Any, value: Any, where: Where) -> float:
    """One ``symbol = value`` of a parameter table, in SI (see :data:`PARAMETERS`)."""
    unit = f.metadata["unit"]
    if isinstance(value, dict):
        entry = _ENTRY.read(value, where)
        value = entry["value"]
        if "unit" in entry:
            if isinstance(value, str):
                raise (where / "value").fail(f"{value!r} carries its own unit; give a plain "
                                             "number with 'unit', or drop 'unit'")
            value = f"{value!r} {entry['unit']}"
            where = where / "unit"
    return Quantity(unit).read(value, where)


def _read_parameters(table: Any, where: Where) -> dict[str, float]:
    if not isinstance(table, dict):
        raise where.fail(f"expected a table of symbol = value, got {described(table)}")
    out: dict[str, float] = {}
    seen: dict[str, str] = {}
    for key, value in table.items():
        try:
            f = field_by_key(key)
        except ParameterError as exc:
            raise (where / key).fail(str(exc)) from None
        if f.name in seen:
            raise (where / key).fail(f"names the same parameter as '{seen[f.name]}'; give it "
                                     "once")
        seen[f.name] = key
        out[key] = _parameter_value(f, value, where / key)
    return out


#: a table of value, optional unit, source and note (the layout of thesis_rig.toml)
_ENTRY = Schema({
    "value": Field(Either(Float(), Str()), required=True,
                   doc="a number (SI, or in 'unit') or a string with a unit"),
    "unit": Field(Str(nonempty=True), doc="unit of a plain-number value, e.g. 'psi'"),
    "source": Field(Str(), doc="where the value comes from"),
    "note": Field(Str(), doc="reasoning behind the value"),
})

#: ``symbol = value`` pairs (field names or thesis symbols): a number in the parameter's
#: SI unit, a string with a unit (``"1500 psi"``), or a table ``{value, unit, source, note}``;
#: values are returned in SI
PARAMETERS = Custom(_read_parameters, "a table of symbol = value (number in SI or "
                    "'value unit')", accepts=lambda v: isinstance(v, dict))

#: tables of a ``hydroqft reproduce --config`` file, which may double as the rig file of
#: ``hydroqft simulate --config``: allowed here, validated by the reproduce reader
_REPRODUCE_TABLES = ("uncertainty", "families", "qft", "scenarios", "contact")
_ANY_TABLE = Custom(lambda value, where: value, "a table (read by hydroqft reproduce)",
                    accepts=lambda v: isinstance(v, dict))

_RIG_FILE = Schema({
    "parameters": Field(PARAMETERS, doc="symbol = value pairs"),
    "actuator": Field(PARAMETERS, doc="the same as [parameters]"),
    **{name: Field(_ANY_TABLE, doc="see hydroqft reproduce") for name in _REPRODUCE_TABLES},
    "calibration": Field(_ANY_TABLE, doc="[calibration.bounds]: fit ranges, read by "
                         "hydroqft calibrate"),
}, exclusive=[("parameters", "actuator")])


def _values_from_document(doc: dict[str, Any], source: str) -> dict[str, float]:
    if "parameters" not in doc and "actuator" not in doc:
        raise ParameterFileError(f"{source}: no [parameters] or [actuator] table found; give "
                                 "[parameters] with symbol = value pairs")
    values = _RIG_FILE.read(doc, Where(source, error=ParameterFileError))
    return values["parameters"] if "parameters" in values else values["actuator"]
