"""Physical units for hydroqft.

Everything inside hydroqft is SI (Pa, m^3/s, N/m, s, ...).  This module turns
human-written quantities such as ``"1500 psi"``, ``"19 L/min"`` or
``"400 N/(m/s)"`` into SI floats and checks that they are dimensionally
compatible with the field they are meant for.

A small dimensional system is used: every unit is a scale factor to SI plus a
vector of exponents of the base units (kg, m, s, A).  Unit expressions support
SI prefixes (``n u µ m c k M G``), products (``*``, ``.``, ``·`` or a space),
division (``/``), parentheses and integer powers (``m^2``, ``m2``, ``m**2``).
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass
from functools import lru_cache

from hydroqft.errors import HydroqftError

__all__ = [
    "BAR",
    "G0",
    "GPM",
    "KPA",
    "L_PER_MIN",
    "MM",
    "MM2",
    "MPA",
    "PSI",
    "UnitError",
    "format_quantity",
    "parse_quantity",
]

PSI = 6894.757293168361  #: Pa per psi (lbf/in^2)
BAR = 1e5  #: Pa per bar
MPA = 1e6  #: Pa per MPa
KPA = 1e3  #: Pa per kPa
L_PER_MIN = 1e-3 / 60.0  #: m^3/s per L/min
GPM = 3.785411784e-3 / 60.0  #: m^3/s per US gallon per minute
MM = 1e-3  #: m per mm
MM2 = 1e-6  #: m^2 per mm^2
G0 = 9.80665  #: standard gravity, m/s^2


class UnitError(HydroqftError):
    """A quantity could not be read, or its unit does not fit the expected one.

    A :class:`ValueError` (through :class:`~hydroqft.errors.HydroqftError`).
    """


class _BadUnit(Exception):
    """Internal: a unit expression is malformed; the message says why."""


Dim = tuple[int, int, int, int]  # exponents of (kg, m, s, A)
_BASE_SYMBOLS = ("kg", "m", "s", "A")


@dataclass(frozen=True, slots=True)
class _Unit:
    factor: float  # multiply a value in this unit by `factor` to get SI
    dim: Dim

    def __mul__(self, other: _Unit) -> _Unit:
        dim = tuple(a + b for a, b in zip(self.dim, other.dim, strict=True))
        return _Unit(self.factor * other.factor, dim)  # type: ignore[arg-type]

    def __truediv__(self, other: _Unit) -> _Unit:
        dim = tuple(a - b for a, b in zip(self.dim, other.dim, strict=True))
        return _Unit(self.factor / other.factor, dim)  # type: ignore[arg-type]

    def __pow__(self, n: int) -> _Unit:
        return _Unit(self.factor**n, tuple(a * n for a in self.dim))  # type: ignore[arg-type]


def _u(factor: float, kg: int = 0, m: int = 0, s: int = 0, a: int = 0) -> _Unit:
    return _Unit(float(factor), (kg, m, s, a))


_ONE = _u(1.0)

# Units that accept SI prefixes ("kN", "MPa", "ms", "mm", "kg", "mL", ...).
_PREFIXABLE: dict[str, _Unit] = {
    "m": _u(1, m=1),
    "g": _u(1e-3, kg=1),
    "s": _u(1, s=1),
    "A": _u(1, a=1),
    "N": _u(1, kg=1, m=1, s=-2),
    "Pa": _u(1, kg=1, m=-1, s=-2),
    "J": _u(1, kg=1, m=2, s=-2),
    "W": _u(1, kg=1, m=2, s=-3),
    "V": _u(1, kg=1, m=2, s=-3, a=-1),
    "Hz": _u(1, s=-1),
    "L": _u(1e-3, m=3),
    "l": _u(1e-3, m=3),
    "bar": _u(BAR, kg=1, m=-1, s=-2),
}
_PREFIXES = {"n": 1e-9, "u": 1e-6, "m": 1e-3, "c": 1e-2, "k": 1e3, "M": 1e6, "G": 1e9}

# Units used as written (looked up before trying prefixes, so "min" is not milli-"in").
_PLAIN: dict[str, _Unit] = {
    "min": _u(60, s=1),
    "h": _u(3600, s=1),
    "rad": _ONE,
    "deg": _u(math.pi / 180),
    "rpm": _u(2 * math.pi / 60, s=-1),
    "psi": _u(PSI, kg=1, m=-1, s=-2),
    "PSI": _u(PSI, kg=1, m=-1, s=-2),
    "ksi": _u(1e3 * PSI, kg=1, m=-1, s=-2),
    "gal": _u(3.785411784e-3, m=3),
    "gpm": _u(GPM, m=3, s=-1),
    "GPM": _u(GPM, m=3, s=-1),
    "lpm": _u(L_PER_MIN, m=3, s=-1),
    "in": _u(0.0254, m=1),
    "ft": _u(0.3048, m=1),
    "lb": _u(0.45359237, kg=1),
    "lbf": _u(0.45359237 * G0, kg=1, m=1, s=-2),
    "hz": _u(1, s=-1),
}

_NUMBER = re.compile(
    r"\s*(?P<num>[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf(?:inity)?))"
    r"\s*(?P<unit>.*?)\s*",
    re.IGNORECASE | re.DOTALL,
)
_TOKEN = re.compile(r"\s*(?:(?P<sym>[A-Za-z]+)|(?P<int>[+-]?\d+)|(?P<op>\*\*|[*./^()]))")
_MUL_OPS = {"*", "."}
_NORMALIZE = str.maketrans({"µ": "u", "μ": "u", "·": "*", "×": "*", "²": "^2", "³": "^3"})


class _Parser:
    """Recursive-descent parser for unit expressions such as ``N/(m/s)``."""

    def __init__(self, text: str) -> None:
        self.tokens: list[tuple[str, str]] = []
        pos, text = 0, text.strip()
        while pos < len(text):
            match = _TOKEN.match(text, pos)
            if match is None or match.end() == pos:
                raise _BadUnit(f"unexpected character {text[pos]!r}")
            kind = match.lastgroup
            assert kind is not None
            self.tokens.append((kind, match[kind]))
            pos = match.end()
        self.pos = 0

    def _peek(self) -> tuple[str, str] | None:
        return self.tokens[self.pos] if self.pos < len(self.tokens) else None

    def _take(self) -> tuple[str, str] | None:
        tok = self._peek()
        self.pos += tok is not None
        return tok

    def parse(self) -> _Unit:
        unit = self._expr()
        if (tok := self._peek()) is not None:
            raise _BadUnit(f"unexpected {tok[1]!r}")
        return unit

    def _expr(self) -> _Unit:
        unit = self._power()
        divided = False
        while (tok := self._peek()) is not None and tok != ("op", ")"):
            if tok == ("op", "/"):
                self._take()
                unit = unit / self._power()
                divided = True
                continue
            if tok[0] == "op" and tok[1] in _MUL_OPS:
                self._take()
            if divided:  # "W/m*K": W/(m*K) or (W/m)*K?  Refuse to guess.
                raise _BadUnit("ambiguous product after '/'; use parentheses, e.g. 'N/(m*s)'")
            unit = unit * self._power()
        return unit

    def _power(self) -> _Unit:
        base = self._atom()
        tok = self._peek()
        if tok in (("op", "^"), ("op", "**")):
            self._take()
            tok = self._peek()
            if tok is None or tok[0] != "int":
                raise _BadUnit("expected an integer exponent after '^'")
        if tok is not None and tok[0] == "int":
            self._take()
            return base ** int(tok[1])
        return base

    def _atom(self) -> _Unit:
        tok = self._take()
        if tok is None:
            raise _BadUnit("unit expression ends unexpectedly")
        kind, value = tok
        if tok == ("op", "("):
            inner = self._expr()
            if self._take() != ("op", ")"):
                raise _BadUnit("missing ')'")
            return inner
        if kind == "int" and value == "1":  # as in "1/s"
            return _ONE
        if kind == "sym":
            return _lookup(value)
        raise _BadUnit(f"unexpected {value!r}")


def _lookup(symbol: str) -> _Unit:
    if symbol in _PLAIN:
        return _PLAIN[symbol]
    if symbol in _PREFIXABLE:
        return _PREFIXABLE[symbol]
    for prefix, scale in _PREFIXES.items():
        rest = symbol[len(prefix) :]
        if symbol.startswith(prefix) and rest in _PREFIXABLE:
            return _Unit(scale, _ONE.dim) * _PREFIXABLE[rest]
    raise _BadUnit(f"unknown unit {symbol!r} (unit symbols are case-sensitive)")


@lru_cache(maxsize=256)
def _parse_unit(expr: str) -> _Unit:
    return _Parser(expr.translate(_NORMALIZE)).parse()


def _dim_str(dim: Dim) -> str:
    parts = [s if e == 1 else f"{s}^{e}" for s, e in zip(_BASE_SYMBOLS, dim, strict=True) if e]
    return "*".join(parts) or "1"


# Human names and accepted-input examples for the dimensions of common fields.
_DIM_INFO: dict[Dim, tuple[str, tuple[str, ...]]] = {
    _parse_unit(u).dim: (name, examples)
    for u, name, examples in [
        ("Pa", "pressure", ("1500 psi", "10 MPa", "100 bar")),
        ("m^3/s", "volumetric flow", ("19 L/min", "5 gpm", "3.2e-4 m^3/s")),
        ("m^3", "volume", ("0.5 L", "5e-4 m^3")),
        ("N/m", "stiffness", ("35 kN/m", "35000 N/m")),
        ("N*s/m", "damping", ("400 N*s/m", "400 N/(m/s)")),
        ("s/m", "inverse velocity", ("60 s/m",)),
        ("m/s", "velocity", ("0.1 m/s", "100 mm/s")),
        ("m/s^2", "acceleration", ("9.81 m/s^2",)),
        ("s", "time", ("30 ms", "0.03 s")),
        ("Hz", "frequency", ("200 Hz", "1257 rad/s")),
        ("m", "length", ("12 mm", "0.012 m")),
        ("m^2", "area", ("1140 mm^2", "1.14e-3 m^2")),
        ("kg", "mass", ("10 kg", "500 g")),
        ("kg/m^3", "density", ("850 kg/m^3",)),
        ("N", "force", ("1000 N", "5 kN")),
        ("V", "voltage", ("0.05 V", "50 mV")),
        ("A", "current", ("10 mA", "0.01 A")),
        ("m/V", "gain", ("2 mm/V", "0.002 m/V")),
        ("m^3/(s*Pa)", "flow-pressure coefficient", ("1e-12 m^3/(s*Pa)",)),
        ("1", "dimensionless", ()),
    ]
}


def _message(text: object, unit: str | None, reason: str) -> str:
    if unit is None:
        return (
            f"cannot read {text!r} as a quantity: {reason}; expected a number "
            "optionally followed by a unit, e.g. '1500 psi' or '12 mm'"
        )
    name, examples = _DIM_INFO.get(_parse_unit(unit).dim, ("", ()))
    what = f"{unit} ({name})" if name else unit
    if unit == "1":
        hint = "expected a plain number, e.g. '0.5'"
    elif examples:
        hint = f"expected e.g. {', '.join(repr(e) for e in examples)} or a number in {unit}"
    else:
        hint = f"expected a number in {unit} or a quantity with compatible units"
    return f"cannot read {text!r} as {what}: {reason + '; ' if reason else ''}{hint}"


#: SI units in which a bare number typed on the command line (``--set k_e=35000``) means
#: what users expect: the unit they would type for such a quantity anyway.  For every other
#: unit (Pa, m^2, m^3, m^3/s, ...) people type psi, bar, mm^2, L or L/min, so a bare
#: number there is ambiguous and ``hydroqft simulate --set`` refuses it
#: (:func:`require_unit`); files and the Python API still read bare numbers as SI.
BARE_NUMBER_UNITS = frozenset({"1", "V", "N", "kg", "s", "Hz", "rad/s", "m", "m/s^2", "N/m",
                               "N*s/m", "kg/m^3", "m/V", "s/m"})

#: a unit users type, for the hint of :func:`require_unit`
_TYPED_UNITS = {"Pa": "psi", "m^2": "mm^2", "m^3": "cm^3", "m^3/s": "L/min"}


def require_unit(text: str, unit: str, name: str) -> None:
    """Refuse a bare number for a quantity whose SI unit is not what users type.

    Parameters
    ----------
    text : str
        The value as typed, e.g. ``"1500"`` or ``"1500psi"``.
    unit : str
        The SI unit of the quantity, e.g. ``"Pa"``.
    name : str
        The quantity as the user named it, e.g. ``"p_s"`` (used in the message).

    Raises
    ------
    UnitError
        ``text`` is a bare number and ``unit`` is not in :data:`BARE_NUMBER_UNITS`; the
        message gives the fix (``--set p_s=1500psi`` or ``--set p_s=1500Pa``).
    """
    match = _NUMBER.fullmatch(text.strip())
    if unit in BARE_NUMBER_UNITS or match is None or match["unit"] \
            or not math.isfinite(float(match["num"])):
        return
    num = match["num"]
    typed = _TYPED_UNITS.get(unit)
    fix = f"--set {name}={num}{typed} or --set {name}={num}{unit}" if typed else \
        f"--set {name}={num}{unit}"
    raise UnitError(f"--set {name}={text}: a bare number is ambiguous for {name}, whose SI "
                    f"unit is {unit}; give the unit, e.g. {fix}")


def parse_quantity(text: str | float | int, unit: str | None = None) -> float:
    """Read a quantity and return its value as a float in SI (or in `unit`).

    Parameters
    ----------
    text : str or float or int
        A number followed by an optional unit, e.g. ``"1500 psi"``,
        ``"10.3MPa"``, ``"19 L/min"``, ``"400 N/(m/s)"`` or ``"1140 mm^2"``.
        A bare number (string or numeric) is taken to be already in `unit`
        (i.e. in SI) and is returned unchanged.
    unit : str, optional
        The unit the target field expects, e.g. ``"Pa"``, ``"m^3/s"`` or
        ``"N*s/m"``.  When given, the unit in `text` must be dimensionally
        compatible with it and the result is expressed in it.  Use coherent SI
        units here so that the result is SI.

    Returns
    -------
    float, SI unit of the quantity (or `unit`)
        The finite value, in SI units (or in `unit`).

    Raises
    ------
    UnitError
        If `text` is not a finite number with a known unit, or its unit is
        incompatible with `unit`.  The message names the text, the expected
        unit and examples of accepted input.
    TypeError
        If `text` is neither a string nor a real number.
    ValueError
        If `unit` itself is not a valid unit expression (a programming error).

    Examples
    --------
    >>> parse_quantity("1000 psi", "Pa")
    6894757.29316836
    >>> parse_quantity("35 kN/m")
    35000.0
    """
    target = None
    if unit is not None:
        try:
            target = _parse_unit(unit)
        except _BadUnit as exc:
            raise ValueError(f"invalid expected unit {unit!r}: {exc}") from None
    if isinstance(text, bool) or not isinstance(text, str | numbers.Real):
        raise TypeError(f"expected a string or a number, got {type(text).__name__}")
    if isinstance(text, numbers.Real):
        value = float(text)
        if not math.isfinite(value):
            raise UnitError(_message(text, unit, "value is not finite"))
        return value

    match = _NUMBER.fullmatch(text)
    if match is None:
        raise UnitError(_message(text, unit, "no leading number"))
    value = float(match["num"])
    if not math.isfinite(value):
        raise UnitError(_message(text, unit, "value is not finite"))
    if not match["unit"]:
        return value
    try:
        parsed = _parse_unit(match["unit"])
    except _BadUnit as exc:
        raise UnitError(_message(text, unit, str(exc))) from None
    if target is None:
        return value * parsed.factor
    if parsed.dim != target.dim:
        got = _DIM_INFO.get(parsed.dim, (_dim_str(parsed.dim), ()))[0]
        raise UnitError(_message(text, unit, f"{match['unit']!r} is {got}"))
    return value * (parsed.factor / target.factor)


def format_quantity(value: float, unit: str, precision: int = 4) -> str:
    """Format a value with its unit for messages and reports.

    Parameters
    ----------
    value : float, `unit`
        The value, already expressed in `unit`.
    unit : str
        Unit label appended after a space; ``""`` or ``"1"`` appends nothing.
    precision : int, default 4
        Significant digits (``%g`` style).

    Returns
    -------
    str
        E.g. ``format_quantity(6894757.29, "Pa") == "6.895e+06 Pa"``.
    """
    number = f"{float(value):.{precision}g}"
    return number if unit in ("", "1") else f"{number} {unit}"
