"""Uncertainty boxes and their samplers: the one box type of hydroqft.

A box maps parameter symbols to :class:`Interval` ``(nominal, low, high)`` in SI
units, in a fixed order (the columns of every sample).  The thesis's tables
live in ``params/data/table_4_1.toml`` (linear transfer function (4.18)),
``table_4_2.toml`` (nonlinear model, force control) and ``table_5_1.toml``
(nonlinear model, position control); each entry has ``nominal``,
``range = [low, high]``, ``unit`` (as printed, converted with
:func:`hydroqft.units.parse_quantity`) and ``source``.  A box given as bare
``{symbol: (low, high)}`` ranges (:meth:`UncertaintyBox.from_ranges`) has its
nominal at the midpoint of each range.

Samplers (methods of the box; :data:`METHODS` names them for
:meth:`UncertaintyBox.sample`) return :class:`BoxSamples`: an ``(N, d)``
array of SI values that is also a sequence of ``{symbol: value}`` mappings.

Conventions (the same for templates, equivalent families and sweeps):

* **grid(n)**: the tensor product, in :func:`itertools.product` order (first
  symbol slowest, last fastest), of one axis per parameter:
  ``numpy.linspace(low, high, n)`` for ``n >= 2`` (both ends included exactly);
  the **nominal value** for ``n == 1``.  ``n`` is one count for every axis or
  one count per axis.  An axis of zero width (``low == high``) contributes one
  point whatever its count.
* **vertices()**: ``grid(2)``, the ``2^d`` corners (zero-width axes once).
* **edges(n)**: each parameter in turn on its ``grid`` axis of ``n`` points,
  the others at their corners; repeated points dropped, first occurrence kept.
* **random(n, seed)**, **sobol(n, seed)**, **lhs(n, seed)**: ``n`` points
  drawn in the unit cube (``numpy.random.default_rng(seed).random``, scrambled
  Sobol' and Latin hypercube of :mod:`scipy.stats.qmc` with that generator) and
  mapped to the box by :meth:`UncertaintyBox.scale`.  The same seed gives the
  same points, run after run.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from hydroqft.errors import HydroqftError, ParameterError
from hydroqft.params.actuator import ActuatorParameters, field_by_key, range_text
from hydroqft.params.samples import (
    BoxSamples,
    Seed,
    check_point_count,
    count_argument,
    qmc_engine,
    random_generator,
)
from hydroqft.schema import (
    Custom,
    Field,
    Float,
    Schema,
    Str,
    Table,
    Tuple,
    Where,
    parse_toml,
    read_toml,
)
from hydroqft.units import UnitError, parse_quantity

__all__ = ["BOXES", "METHODS", "BoxSamples", "Interval", "UncertaintyBox", "as_box",
           "box_from_document", "load_box"]

#: Built-in boxes: name -> data file.
BOXES = {"table_4_1": "table_4_1.toml", "table_4_2": "table_4_2.toml",
         "table_5_1": "table_5_1.toml"}

_ALIASES = {"4.1": "table_4_1", "4.2": "table_4_2", "5.1": "table_5_1"}

#: Sampling methods of :meth:`UncertaintyBox.sample`.
METHODS = ("vertices", "grid", "edges", "random", "sobol", "lhs")



@dataclass(frozen=True)
class Interval:
    """One uncertain parameter: nominal value and range in SI, and its printed unit.

    Parameters
    ----------
    nominal : float
        Nominal value, SI unit of the parameter.
    low, high : float
        Range, SI unit of the parameter.
    unit : str
        Unit the parameter is printed in (``"1"``: dimensionless).
    source : str
        Where the range comes from (e.g. a thesis table).
    note : str
        Free remark.
    """

    nominal: float
    low: float
    high: float
    unit: str = "1"
    source: str = ""
    note: str = ""

    def as_tuple(self) -> tuple[float, float, float]:
        """The interval as numbers.

        Returns
        -------
        tuple of float
            ``(nominal, low, high)`` in SI.
        """
        return (self.nominal, self.low, self.high)


def _is_physical(symbol: str) -> bool:
    try:
        field_by_key(symbol)
    except ParameterError:
        return False
    return True


@dataclass(frozen=True)
class UncertaintyBox:
    """Frozen, ordered mapping ``symbol -> Interval`` (SI) with its samplers.

    Parameters
    ----------
    entries : mapping of str to Interval or (nominal, low, high)
        The parameters, in sample-column order; tuples are SI values.
    name : str
        Label used in error messages (``"table_4_2"``).
    source : str
        Where the values come from.

    Validation: each value finite, ``low <= nominal <= high``.  Symbols of
    :class:`ActuatorParameters` (``k_e``, ``p_s``, ...) can be applied to a
    parameter set with :meth:`apply`; others (``K_s``, ``K_p``, ``C`` of Table 4.1,
    the coefficients of a template) are plain labels.  Sampling conventions: see
    the module docstring.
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
                    iv = Interval(float(nom), float(lo), float(hi))
                except (TypeError, ValueError):
                    raise HydroqftError(f"uncertainty box {self.name!r}: {sym} needs "
                                        f"(nominal, low, high), got {iv!r}") from None
            _validate(self.name, sym, iv)
            clean[str(sym)] = iv
        object.__setattr__(self, "entries", MappingProxyType(clean))
        object.__setattr__(self, "_order", tuple(clean))

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_ranges(cls, ranges: Mapping[str, Any], *, name: str = "",
                    nominal: Mapping[str, float] | None = None) -> UncertaintyBox:
        """A box from ``{symbol: (low, high)}`` (SI) or ``{symbol: Interval}``.

        Parameters
        ----------
        ranges : mapping of str to (low, high) or Interval, SI units
            The parameters, in sample-column order.
        name : str
            Label for error messages.
        nominal : mapping of str to float, optional, SI units
            Nominal values of some of the ranged symbols; the others (default: all)
            sit at the midpoint ``(low + high) / 2``.

        Returns
        -------
        UncertaintyBox
        """
        if not isinstance(ranges, Mapping):
            raise HydroqftError(f"uncertainty box {name!r}: give a mapping symbol -> "
                                f"(low, high), got {type(ranges).__name__}")
        nominal = dict(nominal or {})
        unknown = [s for s in nominal if s not in ranges]
        if unknown:
            raise HydroqftError(f"uncertainty box {name!r}: nominal for "
                                f"{', '.join(map(repr, unknown))}, which has no range; "
                                f"the box has {', '.join(map(str, ranges))}")
        entries: dict[str, Interval] = {}
        for sym, rng in ranges.items():
            if isinstance(rng, Interval):
                entries[sym] = rng if sym not in nominal else Interval(
                    float(nominal[sym]), rng.low, rng.high, rng.unit, rng.source, rng.note)
                continue
            try:
                lo, hi = rng
            except (TypeError, ValueError):
                raise HydroqftError(f"uncertainty box {name!r}: {sym} needs (low, high), "
                                    f"got {rng!r}") from None
            lo, hi = _number(lo, name, sym, "low"), _number(hi, name, sym, "high")
            if lo > hi:
                raise HydroqftError(f"uncertainty box {name!r}, parameter {sym}: range "
                                    f"[{lo:.6g}, {hi:.6g}] is reversed (low > high); swap them")
            nom = _number(nominal[sym], name, sym, "nominal") if sym in nominal \
                else 0.5 * (lo + hi)
            entries[sym] = Interval(nom, lo, hi)
            _check_physical_range(name, sym, entries[sym])
        return cls(entries, name=name)

    @classmethod
    def unit(cls, symbols: Sequence[str]) -> UncertaintyBox:
        """The normalized box ``[0, 1]^d`` (nominal 0.5) over ``symbols``.

        Parameters
        ----------
        symbols : sequence of str
            Parameter symbols, in column order.

        Returns
        -------
        UncertaintyBox
            Sample it and map the points with another box's :meth:`scale` to sample
            that box in normalized coordinates (what sweeps and the worst-case search do).
        """
        return cls({s: Interval(0.5, 0.0, 1.0) for s in symbols}, name="unit")

    # ------------------------------------------------------------- mapping access
    @property
    def symbols(self) -> tuple[str, ...]:
        """Parameter symbols in column order."""
        return self._order

    @property
    def low(self) -> np.ndarray:
        """Lower bounds (SI) in column order."""
        return np.array([self.entries[s].low for s in self._order])

    @property
    def high(self) -> np.ndarray:
        """Upper bounds (SI) in column order."""
        return np.array([self.entries[s].high for s in self._order])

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

    def items(self) -> Iterator[tuple[str, Interval]]:
        """The parameters and their intervals.

        Returns
        -------
        iterator of (str, Interval)
            ``(symbol, Interval)`` pairs in column order.
        """
        return ((s, self.entries[s]) for s in self._order)

    def subset(self, symbols: Sequence[str]) -> UncertaintyBox:
        """The box restricted to some of its parameters.

        Parameters
        ----------
        symbols : sequence of str
            Symbols of the box, in the order the new box keeps.

        Returns
        -------
        UncertaintyBox
            The same intervals for those symbols only.

        Raises
        ------
        HydroqftError
            When a symbol is not in the box.
        """
        symbols = list(symbols)
        missing = [s for s in symbols if s not in self.entries]
        if missing:
            raise HydroqftError(f"parameter {', '.join(map(repr, missing))} not in the box "
                                f"{self.name!r}; it has {', '.join(self._order)}")
        return UncertaintyBox({s: self.entries[s] for s in symbols}, name=self.name,
                              source=self.source)

    def nominal(self) -> dict[str, float]:
        """The nominal point.

        Returns
        -------
        dict of str to float
            ``{symbol: nominal value}`` in SI, in column order.
        """
        return {s: self.entries[s].nominal for s in self._order}

    def contains(self, values: Mapping[str, float], rtol: float = 1e-12) -> bool:
        """Whether every given value lies in its range (unknown symbols raise).

        Parameters
        ----------
        values : mapping of str to float
            ``{symbol: value}`` in SI.
        rtol : float
            Tolerance relative to the larger magnitude of the range's ends.

        Returns
        -------
        bool
            True when every value is within ``[low, high]`` (to the tolerance).
        """
        for sym, val in values.items():
            iv = self[sym]
            tol = rtol * max(abs(iv.low), abs(iv.high))
            if not iv.low - tol <= val <= iv.high + tol:
                return False
        return True

    # -------------------------------------------------------- normalized coordinates
    def scale(self, unit: np.ndarray) -> np.ndarray:
        """Map points of the unit cube to the box: ``low + z (high - low)``.

        Parameters
        ----------
        unit : array_like, 1
            Points ``z`` of ``[0, 1]^d``, last axis in column order (clipped to the cube).

        Returns
        -------
        numpy.ndarray, SI units
            The points in the box (clipped to it against rounding).
        """
        lo, hi = self.low, self.high
        z = np.clip(np.asarray(unit, dtype=float), 0.0, 1.0)
        return np.clip(lo + z * (hi - lo), lo, hi)

    def unscale(self, values: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`scale`: ``(x - low) / (high - low)``; zero-width axes map to 0.5.

        Parameters
        ----------
        values : array_like, SI units
            Points, last axis in column order.

        Returns
        -------
        numpy.ndarray, 1
        """
        lo, hi = self.low, self.high
        width = hi - lo
        safe = np.where(width > 0, width, 1.0)
        return np.where(width > 0, (np.asarray(values, dtype=float) - lo) / safe, 0.5)

    # ---------------------------------------------------------------- samplers
    def _samples(self, values: Any) -> BoxSamples:
        return BoxSamples(self._order, np.asarray(values, dtype=float).reshape(-1, len(self)))

    def _axis(self, symbol: str, n: int) -> np.ndarray:
        iv = self.entries[symbol]
        if iv.low == iv.high:
            return np.array([iv.low])
        if n == 1:
            return np.array([iv.nominal])
        return np.linspace(iv.low, iv.high, n)

    def _product(self, axes: Sequence[np.ndarray], what: str) -> BoxSamples:
        check_point_count(math.prod(a.size for a in axes), what)
        return self._samples(list(itertools.product(*axes)))

    def grid_axes(self, n: int | Sequence[int]) -> tuple[np.ndarray, ...]:
        """The per-parameter axes of :meth:`grid` (SI), in column order.

        Parameters
        ----------
        n : int or sequence of int
            Points per axis: one count for all or one per parameter.

        Returns
        -------
        tuple of numpy.ndarray, SI units
            ``linspace(low, high, n_i)``; the nominal for ``n_i = 1``; one point for a
            zero-width axis.
        """
        if np.ndim(n) > 0:
            counts = list(n)  # type: ignore[arg-type]
            if len(counts) != len(self):
                raise HydroqftError(f"grid: give one point count per parameter ({len(self)}: "
                                    f"{', '.join(self._order)}), got {len(counts)}")
        else:
            counts = [n] * len(self)
        counts = [count_argument(k, "grid points per axis") for k in counts]
        return tuple(self._axis(s, k) for s, k in zip(self._order, counts, strict=True))

    def grid(self, n: int | Sequence[int]) -> BoxSamples:
        """Tensor grid, ``n`` points per axis (one count, or one per parameter).

        Parameters
        ----------
        n : int or sequence of int
            Points per axis (>= 1).

        Returns
        -------
        BoxSamples
            ``prod(n_i)`` points (zero-width axes count once) in
            :func:`itertools.product` order: ``numpy.linspace(low, high, n_i)`` per axis,
            the nominal value where ``n_i = 1``.
        """
        axes = self.grid_axes(n)
        return self._product(axes, "grid")

    def vertices(self) -> BoxSamples:
        """The ``2^d`` corners (zero-width axes once), low before high, first symbol slowest.

        Returns
        -------
        BoxSamples
        """
        axes = self.grid_axes(2)
        return self._product(axes, "vertices")

    def edges(self, n: int) -> BoxSamples:
        """Points on the edges of the box: one parameter on its ``n``-point grid axis, the
        others at their corners, for each parameter in turn; repeats dropped.

        Parameters
        ----------
        n : int
            Points along each edge (>= 1).

        Returns
        -------
        BoxSamples
        """
        n = count_argument(n, "points per edge")
        corners = self.grid_axes(2)
        count = sum(math.prod(a.size for a in corners) // corners[i].size
                    * self._axis(s, n).size for i, s in enumerate(self._order))
        check_point_count(count, "edges")
        seen: set[tuple[float, ...]] = set()
        out: list[tuple[float, ...]] = []
        for i, s in enumerate(self._order):
            axes = list(corners)
            axes[i] = self._axis(s, n)
            for pt in itertools.product(*axes):
                if pt not in seen:
                    seen.add(pt)
                    out.append(pt)
        return self._samples(out)

    def random(self, n: int, seed: Seed = 0) -> BoxSamples:
        """``n`` points uniform in the box: ``scale(default_rng(seed).random((n, d)))``.

        Parameters
        ----------
        n : int
            Number of points (>= 1).
        seed : int, numpy.random.Generator or None
            Seed of :func:`numpy.random.default_rng` (None: fresh entropy).

        Returns
        -------
        BoxSamples
        """
        n = count_argument(n, "number of samples")
        return self._samples(self.scale(random_generator(seed).random((n, len(self)))))

    def sobol(self, n: int, seed: Seed = 0) -> BoxSamples:
        """The first ``n`` points of a scrambled Sobol' sequence, scaled to the box.

        Parameters
        ----------
        n : int
            Number of points (>= 1; balanced when a power of 2).
        seed : int, numpy.random.Generator or None
            Seed of the scrambling (:class:`scipy.stats.qmc.Sobol`).

        Returns
        -------
        BoxSamples
        """
        return self._qmc_sample("sobol", n, seed)

    def lhs(self, n: int, seed: Seed = 0) -> BoxSamples:
        """A Latin hypercube of ``n`` points (one per stratum of width 1/n on every axis).

        Parameters
        ----------
        n : int
            Number of points (>= 1).
        seed : int, numpy.random.Generator or None
            Seed of :class:`scipy.stats.qmc.LatinHypercube`.

        Returns
        -------
        BoxSamples
        """
        return self._qmc_sample("lhs", n, seed)

    def _qmc_sample(self, method: str, n: int, seed: Seed) -> BoxSamples:
        from scipy.stats import qmc

        n = count_argument(n, "number of samples")
        engine = qmc_engine(qmc.Sobol if method == "sobol" else qmc.LatinHypercube, len(self), seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Sobol' balance warning for n not a power of 2
            unit = engine.random(n)
        return self._samples(self.scale(unit))

    def sample(self, method: str, n: int | Sequence[int] | None = None,
               seed: Seed = 0) -> BoxSamples:
        """Sample by method name (one of :data:`METHODS`).

        Parameters
        ----------
        method : str
            ``vertices`` (``n`` ignored), ``grid`` (``n`` per axis), ``edges`` (``n``
            per edge), ``random``, ``sobol`` or ``lhs`` (``n`` points).
        n : int or sequence of int, optional
            Count, see ``method``.
        seed : int, numpy.random.Generator or None
            Seed of the random methods.

        Returns
        -------
        BoxSamples
        """
        if method == "vertices":
            return self.vertices()
        if method == "grid":
            return self.grid(n)  # type: ignore[arg-type]
        if method == "edges":
            return self.edges(n)  # type: ignore[arg-type]
        if method == "random":
            return self.random(n, seed)  # type: ignore[arg-type]
        if method in ("sobol", "lhs"):
            return self._qmc_sample(method, n, seed)  # type: ignore[arg-type]
        raise HydroqftError(f"unknown sampling method {method!r}; use one of "
                            f"{', '.join(METHODS)}")

    # ----------------------------------------------------------------- applying
    def physical_symbols(self) -> tuple[str, ...]:
        """The symbols that are physical parameters.

        Returns
        -------
        tuple of str
            Symbols that are fields of :class:`ActuatorParameters`, in column order.
        """
        return tuple(s for s in self._order if _is_physical(s))

    def apply(self, params: ActuatorParameters, values: Mapping[str, float] | None = None
              ) -> ActuatorParameters:
        """``params`` with the physical symbols of ``values`` overridden.

        Lumped coefficients of the box (K_s, K_p, C) are skipped; a symbol neither
        in the box nor a parameter raises.

        Parameters
        ----------
        params : ActuatorParameters
            The parameters to start from.
        values : mapping of str to float, optional
            ``{symbol: value}`` in SI (default: the box's nominal point).

        Returns
        -------
        ActuatorParameters
            A copy with the overrides.
        """
        values = self.nominal() if values is None else values
        overrides: dict[str, float] = {}
        for sym, val in values.items():
            if _is_physical(sym):
                overrides[sym] = float(val)
            elif sym not in self.entries:
                raise HydroqftError(f"cannot apply {sym!r}: not a parameter of box "
                                    f"{self.name!r} nor an actuator parameter")
        return params.with_overrides(**overrides)

    def centred_on(self, params: ActuatorParameters, *, name: str | None = None
                   ) -> UncertaintyBox:
        """This box's relative ranges moved onto the rig ``params``.

        For a user's actuator without a box of its own: each physical symbol keeps the
        *relative* range of this box around its nominal (Table 4.2's ``k_e`` in
        ``[30, 100]`` about 70 kN/m, i.e. ``[0.429, 1.43]`` x nominal) but is centred
        on the rig's own value; a symbol whose box nominal is 0 keeps its absolute
        offsets (``[v + low, v + high]``).  Symbols that are not actuator parameters
        (``K_s``, ``K_p``, ``C`` of Table 4.1) are kept as they are.

        Parameters
        ----------
        params : ActuatorParameters
            The rig whose values become the nominals.
        name : str, optional
            Name of the new box (default ``"<name> about the rig"``).

        Returns
        -------
        UncertaintyBox
            Same symbols and order; the source says which box it was built from.
        """
        entries: dict[str, Interval] = {}
        for sym, iv in self.entries.items():
            if not _is_physical(sym):
                entries[sym] = iv
                continue
            value = float(getattr(params, field_by_key(sym).name))
            if iv.nominal != 0.0:
                lo, hi = value * iv.low / iv.nominal, value * iv.high / iv.nominal
                lo, hi = min(lo, hi), max(lo, hi)
            else:
                lo, hi = value + iv.low, value + iv.high
            entries[sym] = Interval(value, lo, hi, iv.unit,
                                    f"{self.name or 'box'}'s relative range about the rig",
                                    iv.note)
        label = name if name is not None else f"{self.name or 'box'} about the rig"
        return UncertaintyBox(entries, name=label,
                              source=f"relative ranges of {self.name or 'a box'}, centred "
                                     "on the rig's parameters")

    def relative_ranges(self) -> dict[str, tuple[float, float]]:
        """Each physical symbol's range relative to its nominal, ``(low, high) / nominal``.

        Returns
        -------
        dict of str to (float, float)
            Symbols whose nominal is 0 are left out (their ranges are absolute).
        """
        return {s: (iv.low / iv.nominal, iv.high / iv.nominal) for s, iv in self.items()
                if _is_physical(s) and iv.nominal != 0.0}

    def overrides(self, params: ActuatorParameters, *, rtol: float = 1e-9) -> list[str]:
        """What this box replaces of the rig ``params``: one line per physical symbol
        whose nominal is not the rig's value.

        A box's samples override the rig's parameters of its symbols; a box that is not
        centred on the rig therefore studies another actuator for those symbols.  The
        lines say so (``"k_e: box table_4_2 sweeps [30, 100] kN/m about 70 kN/m, the
        rig has 1000 kN/m"``), for stderr and the report.

        Parameters
        ----------
        params : ActuatorParameters
            The user's rig.
        rtol : float, optional
            Relative tolerance of "the same value".

        Returns
        -------
        list of str
            Empty when the box is centred on the rig.
        """
        from hydroqft.units import format_quantity

        def q(x: float, unit: str) -> str:
            try:
                return format_quantity(x / parse_quantity(f"1 {unit}"), unit)
            except (UnitError, ValueError, ZeroDivisionError):
                return f"{x:.4g}"

        lines = []
        for sym, iv in self.items():
            if not _is_physical(sym):
                continue
            value = float(getattr(params, field_by_key(sym).name))
            if math.isclose(value, iv.nominal, rel_tol=rtol, abs_tol=0.0):
                continue
            unit = iv.unit if iv.unit not in ("", "1") else field_by_key(sym).metadata["unit"]
            lines.append(f"{sym}: box {self.name or '(unnamed)'} sweeps [{q(iv.low, unit)}, "
                         f"{q(iv.high, unit)}] about {q(iv.nominal, unit)}, the rig has "
                         f"{q(value, unit)}")
        return lines


def _number(value: Any, name: str, sym: str, label: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise HydroqftError(f"uncertainty box {name!r}, parameter {sym}: {label} value "
                            f"{value!r} is not a number")
    value = float(value)
    if not math.isfinite(value):
        raise HydroqftError(f"uncertainty box {name!r}, parameter {sym}: {label} value "
                            f"{value!r} is not a finite number")
    return value


def _validate(name: str, sym: str, iv: Interval) -> None:
    where = f"uncertainty box {name!r}, parameter {sym}"
    for label, v in (("nominal", iv.nominal), ("low", iv.low), ("high", iv.high)):
        if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
            raise HydroqftError(f"{where}: {label} value {v!r} is not a finite number")
    if iv.low > iv.high:
        raise HydroqftError(f"{where}: range [{iv.low:.6g}, {iv.high:.6g}] is reversed "
                            "(low > high); swap them")
    if not iv.low <= iv.nominal <= iv.high:
        raise HydroqftError(f"{where}: nominal {iv.nominal:.6g} lies outside its range "
                            f"[{iv.low:.6g}, {iv.high:.6g}]")


def _check_physical_range(name: str, sym: str, iv: Interval) -> None:
    """A box range of an actuator parameter must lie inside the parameter's allowed range
    (refused when the box is read, not in the middle of a sweep)."""
    if not _is_physical(sym):
        return
    f = field_by_key(sym)
    m = f.metadata
    lo, hi = m["lower"], m["upper"]
    if (lo is not None and (iv.low < lo or (m["lower_open"] and iv.low == lo))) or \
            (hi is not None and iv.high > hi):
        raise HydroqftError(f"uncertainty box {name!r}, parameter {sym}: range "
                            f"[{iv.low:.6g}, {iv.high:.6g}] {m['unit']} leaves the "
                            f"parameter's allowed range {range_text(f)}")


def as_box(box: UncertaintyBox | Mapping[str, Any] | str | Path, *,
           name: str = "") -> UncertaintyBox:
    """An :class:`UncertaintyBox` from a box, a built-in box name or TOML path, or ranges.

    Parameters
    ----------
    box : UncertaintyBox, str, Path or mapping of str to (low, high), SI units
        A box (returned as is), a name or file for :func:`load_box`, or ranges for
        :meth:`UncertaintyBox.from_ranges` (nominal at the midpoints).
    name : str
        Label of a box built from ranges.

    Returns
    -------
    UncertaintyBox
    """
    if isinstance(box, UncertaintyBox):
        return box
    if isinstance(box, str | Path):
        return load_box(box)
    if isinstance(box, Mapping):
        return UncertaintyBox.from_ranges(box, name=name)
    raise HydroqftError(f"an uncertainty box must be an UncertaintyBox, a box name or a "
                        f"mapping symbol -> (low, high), got {type(box).__name__}")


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
        for sym, iv in values["parameters"].items():
            _check_physical_range(name, sym, iv)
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
