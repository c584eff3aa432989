"""Parametric uncertainty boxes: the thesis's Tables 4.1, 4.2 and 5.1.

A box maps thesis symbols to ``(nominal, low, high)`` in SI units.  The tables
live in ``params/data/table_4_1.toml`` (linear transfer function (4.18)),
``table_4_2.toml`` (nonlinear model, force control) and ``table_5_1.toml``
(nonlinear model, position control); each entry has ``nominal``,
``range = [low, high]``, ``unit`` (as printed, converted with
:func:`hydroqft.units.parse_quantity`) and ``source``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ..errors import HydroqftError, ParameterError
from ..schema import Custom, Field, Float, Schema, Str, Table, Tuple, Where, parse_toml, read_toml
from ..units import UnitError, parse_quantity
from .actuator import ActuatorParameters, field_by_key

__all__ = ["BOXES", "Interval", "UncertaintyBox", "box_from_document", "load_box"]

#: Built-in boxes: name -> data file.
BOXES = {"table_4_1": "table_4_1.toml", "table_4_2": "table_4_2.toml",
         "table_5_1": "table_5_1.toml"}

_ALIASES = {"4.1": "table_4_1", "4.2": "table_4_2", "5.1": "table_5_1"}


@dataclass(frozen=True)
class Interval:
    """One uncertain parameter: nominal value and range in SI, and its printed unit."""

    nominal: float
    low: float
    high: float
    unit: str = "1"
    source: str = ""
    note: str = ""

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.nominal, self.low, self.high)


def _is_physical(symbol: str) -> bool:
    try:
        field_by_key(symbol)
    except ParameterError:
        return False
    return True


@dataclass(frozen=True)
class UncertaintyBox:
    """Frozen mapping ``symbol -> Interval`` (SI) with vertex and grid enumeration.

    Validation: each value finite, ``low <= nominal <= high``.  Symbols of
    :class:`ActuatorParameters` (``k_e``, ``p_s``, ...) can be applied to a
    parameter set with :meth:`apply`; others (``K_s``, ``K_p``, ``C`` of Table 4.1)
    are lumped coefficients of the linear model.
    """

    entries: Mapping[str, Interval]
    name: str = ""
    source: str = ""
    _order: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.entries:
            raise HydroqftError(f"uncertainty box {self.name!r}: no parameters")
        clean: dict[str, Interval] = {}
        for sym, iv in self.entries.items():
            if not isinstance(iv, Interval):
                try:
                    nom, lo, hi = iv
                except (TypeError, ValueError):
                    raise HydroqftError(f"uncertainty box {self.name!r}: {sym} needs "
                                        f"(nominal, low, high), got {iv!r}") from None
                iv = Interval(float(nom), float(lo), float(hi))
            _validate(self.name, sym, iv)
            clean[sym] = iv
        object.__setattr__(self, "entries", MappingProxyType(clean))
        object.__setattr__(self, "_order", tuple(clean))

    # ------------------------------------------------------------- mapping access
    @property
    def symbols(self) -> tuple[str, ...]:
        return self._order

    def __getitem__(self, symbol: str) -> Interval:
        try:
            return self.entries[symbol]
        except KeyError:
            raise HydroqftError(f"uncertainty box {self.name!r} has no parameter {symbol!r}; "
                                f"it has {', '.join(self._order)}") from None

    def __contains__(self, symbol: object) -> bool:
        return symbol in self.entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._order)

    def __len__(self) -> int:
        return len(self._order)

    # -------------------------------------------------------------- enumeration
    def nominal(self) -> dict[str, float]:
        """Nominal values (SI) of every parameter."""
        return {s: self.entries[s].nominal for s in self._order}

    def vertices(self) -> list[dict[str, float]]:
        """All 2^n corners of the box (SI), in lexicographic low/high order."""
        axes = [(self.entries[s].low, self.entries[s].high) for s in self._order]
        return [dict(zip(self._order, combo, strict=True)) for combo in itertools.product(*axes)]

    def grid(self, n_per_axis: int) -> list[dict[str, float]]:
        """Uniform grid with ``n_per_axis`` points per parameter (``n_per_axis ** n`` points);
        ``n_per_axis = 1`` gives the nominal point, 2 the vertices."""
        if isinstance(n_per_axis, bool) or not isinstance(n_per_axis, int) or n_per_axis < 1:
            raise HydroqftError(f"grid: n_per_axis must be a positive integer, got {n_per_axis!r}")
        axes = []
        for s in self._order:
            iv = self.entries[s]
            if n_per_axis == 1:
                axes.append((iv.nominal,))
            else:
                step = (iv.high - iv.low) / (n_per_axis - 1)
                axes.append(tuple(iv.low + k * step for k in range(n_per_axis - 1)) + (iv.high,))
        return [dict(zip(self._order, combo, strict=True)) for combo in itertools.product(*axes)]

    def contains(self, values: Mapping[str, float], rtol: float = 1e-12) -> bool:
        """Whether every given value lies in its range (unknown symbols raise)."""
        for sym, val in values.items():
            iv = self[sym]
            tol = rtol * max(abs(iv.low), abs(iv.high))
            if not iv.low - tol <= val <= iv.high + tol:
                return False
        return True

    # ----------------------------------------------------------------- applying
    def physical_symbols(self) -> tuple[str, ...]:
        """Symbols that are fields of :class:`ActuatorParameters`."""
        return tuple(s for s in self._order if _is_physical(s))

    def apply(self, params: ActuatorParameters, values: Mapping[str, float] | None = None
              ) -> ActuatorParameters:
        """``params`` with the physical symbols of ``values`` (SI; default: the nominal
        point) overridden.  Lumped coefficients of the box (K_s, K_p, C) are skipped;
        a symbol neither in the box nor a parameter raises."""
        values = self.nominal() if values is None else values
        overrides: dict[str, float] = {}
        for sym, val in values.items():
            if _is_physical(sym):
                overrides[sym] = float(val)
            elif sym not in self.entries:
                raise HydroqftError(f"cannot apply {sym!r}: not a parameter of box "
                                    f"{self.name!r} nor an actuator parameter")
        return params.with_overrides(**overrides)


def _validate(name: str, sym: str, iv: Interval) -> None:
    where = f"uncertainty box {name!r}, parameter {sym}"
    for label, v in (("nominal", iv.nominal), ("low", iv.low), ("high", iv.high)):
        if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
            raise HydroqftError(f"{where}: {label} value {v!r} is not a finite number")
    if iv.low > iv.high:
        raise HydroqftError(f"{where}: range [{iv.low:.6g}, {iv.high:.6g}] is reversed "
                            "(low > high)")
    if not iv.low <= iv.nominal <= iv.high:
        raise HydroqftError(f"{where}: nominal {iv.nominal:.6g} lies outside its range "
                            f"[{iv.low:.6g}, {iv.high:.6g}]")


def _entry_si(values: Mapping[str, Any], sym: str, where: Where) -> Interval:
    """The :class:`Interval` (SI) of one validated ``[parameters.SYMBOL]`` table."""
    unit = values["unit"]
    target = None
    if _is_physical(sym):
        fu = field_by_key(sym).metadata["unit"]
        target = None if fu == "1" else fu
    si = []
    for key, value in (("nominal", values["nominal"]), ("range", values["range"][0]),
                       ("range", values["range"][1])):
        if unit in ("", "1"):
            si.append(value)
            continue
        try:
            si.append(float(parse_quantity(f"{value!r} {unit}", target)))
        except UnitError as exc:
            raise (where / ("unit" if target else key)).fail(str(exc)) from None
    return Interval(si[0], si[1], si[2], unit, values["source"], values["note"])


_BOX_ENTRY = Schema({
    "nominal": Field(Float(), required=True, doc="nominal value, in 'unit'"),
    "range": Field(Tuple(Float(), Float(), names=("low", "high")), required=True,
                   doc="[low, high], in 'unit'"),
    "unit": Field(Str(nonempty=True), default="1", doc="unit of nominal and range"),
    "source": Field(Str(), default="", doc="where the values come from"),
    "note": Field(Str(), default="", doc="remarks"),
})
_BOX_META = Schema({
    "title": Field(Str(), doc="what the box is"),
    "source": Field(Str(), doc="where it comes from"),
})


def _read_entries(table: Any, where: Where) -> dict[str, Interval]:
    if not isinstance(table, dict) or not table:
        raise where.fail("expected [parameters.SYMBOL] tables with nominal, range, unit")
    return {sym: _entry_si(_BOX_ENTRY.read(ent, where / sym), sym, where / sym)
            for sym, ent in table.items()}


#: the ``[parameters.SYMBOL]`` tables of a box: ``nominal``, ``range = [low, high]``,
#: ``unit`` (of both; default "1"), ``source``, ``note``; read as :class:`Interval` (SI)
BOX_ENTRIES = Custom(_read_entries, "[parameters.SYMBOL] tables with nominal, range, unit",
                     accepts=lambda v: isinstance(v, dict))

_BOX_FILE = Schema({
    "meta": Field(Table(_BOX_META), default={}, doc="title and source"),
    "parameters": Field(BOX_ENTRIES, required=True, doc="one table per uncertain parameter"),
})


def box_from_document(doc: Mapping[str, Any], name: str, where: Where | None = None
                      ) -> UncertaintyBox:
    """An :class:`UncertaintyBox` from a parsed TOML document with ``[parameters.SYMBOL]``
    tables (the format of the shipped ``table_4_*.toml``).

    Parameters
    ----------
    doc : mapping
        The parsed document.
    name : str
        Name of the box.
    where : Where, optional
        Location of ``doc`` for messages (default: the box name).

    Returns
    -------
    UncertaintyBox
        The box (SI).

    Raises
    ------
    ConfigError
        Unknown key, bad value or unit, or a range that does not hold its nominal.
    """
    where = Where(f"uncertainty box {name!r}") if where is None else where
    values = _BOX_FILE.read(doc, where)
    try:
        return UncertaintyBox(values["parameters"], name=name,
                              source=values["meta"].get("source", ""))
    except HydroqftError as exc:
        raise where.fail(str(exc)) from None


def load_box(name_or_path: str | Path) -> UncertaintyBox:
    """Load a built-in box (``"table_4_1"``, ``"table_4_2"``, ``"table_5_1"``, or ``"4.1"``
    etc.) or a TOML file of the same layout.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        Built-in name or path of a box file.

    Returns
    -------
    UncertaintyBox
        The box (SI).

    Raises
    ------
    HydroqftError
        Unknown name; missing, malformed or invalid file (one line naming the file).
    """
    key = str(name_or_path)
    key = _ALIASES.get(key, key)
    if key in BOXES:
        data = resources.files("hydroqft.params").joinpath(f"data/{BOXES[key]}").read_bytes()
        doc = parse_toml(data, BOXES[key])
        return box_from_document(doc, key, Where(BOXES[key]))
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists():
        raise HydroqftError(f"unknown uncertainty box {key!r}; built-in: "
                            f"{', '.join(BOXES)}, or give a .toml path")
    doc = read_toml(path, what="uncertainty box file")
    return box_from_document(doc, path.stem, Where(path.name))
