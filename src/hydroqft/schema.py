"""One config-schema layer for every TOML file hydroqft reads.

Scenario files, QFT design files, plant-family files, the ``reproduce --config``
file, rig (parameter) files and uncertainty-box files are all read through this
module: :func:`read_toml` turns a file into a document (one-line errors for a
missing, binary, non-UTF-8 or malformed file) and a :class:`Schema` of typed
:class:`Field` s validates it.  The rules are the same everywhere:

* an unknown key is refused with its full path and the nearest valid name;
* there is no coercion: a string where a boolean belongs (``bumpless = "false"``),
  a float where a whole number belongs (``seed = 1.9``), a boolean where a number
  belongs, a string where a list belongs, NaN and infinities are all refused;
* a :class:`Quantity` takes either a number, read in the field's SI unit, or a
  string with a unit (``"1500 psi"``, ``"35 kN/m"``) converted through
  :mod:`hydroqft.units`; a unit of the wrong dimension is refused;
* every error is one line, ``"<file>: <key.path>: <problem>; <fix>"``, raised as
  :class:`~hydroqft.errors.ConfigError` or the subclass the reader asks for.

Example::

    SWITCHING = Schema({
        "threshold": Field(Quantity("N"), doc="force that switches to force control"),
        "bumpless": Field(Bool(), default=False, doc="hold the last output at a switch"),
    })
    values = SWITCHING.read(doc["switching"], Where("fig6.2.toml", ("switching",)))
"""

from __future__ import annotations

import difflib
import math
import numbers
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydroqft.errors import ConfigError, HydroqftError
from hydroqft.units import UnitError, parse_quantity

__all__ = [
    "ABSENT",
    "Bool",
    "Choice",
    "Custom",
    "Either",
    "Field",
    "FieldType",
    "Float",
    "Int",
    "ListOf",
    "MapOf",
    "Quantity",
    "Schema",
    "Str",
    "Table",
    "Tagged",
    "Tuple",
    "Where",
    "described",
    "parse_toml",
    "read_toml",
    "suggest",
]


class _Absent:
    """Marker of a field without default: absent keys stay absent from the result."""

    def __repr__(self) -> str:
        return "ABSENT"


#: default of an optional field that has no default value
ABSENT: Any = _Absent()


@dataclass(frozen=True)
class Where:
    """Where a value sits: the file it came from and its key path inside it.

    Parameters
    ----------
    source : str
        File name (or another label) that starts every message.
    path : tuple of str or int
        Keys from the document root; integers are list indices.
    error : type of HydroqftError
        Exception class raised by :meth:`fail` (default :class:`ConfigError`; a
        reader may ask for its own subclass).
    """

    source: str
    path: tuple[str | int, ...] = ()
    error: type[HydroqftError] = ConfigError

    def __truediv__(self, key: str | int) -> Where:
        return Where(self.source, (*self.path, key), self.error)

    @property
    def key(self) -> str:
        """The key path as written in messages, e.g. ``runs[1].parameters.k_e``."""
        out = ""
        for k in self.path:
            out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
        return out

    def fail(self, problem: str) -> HydroqftError:
        """The one-line error ``"<source>: <key path>: <problem>"``.

        Parameters
        ----------
        problem : str
            What is wrong and how to fix it.

        Returns
        -------
        HydroqftError
            An instance of :attr:`error`, for the caller to raise.
        """
        parts = [p for p in (self.source, self.key) if p]
        text = ": ".join([*parts, problem])
        return self.error(" ".join(text.splitlines()))


def described(value: Any) -> str:
    """How a TOML value is named in messages.

    Parameters
    ----------
    value : object
        A parsed TOML value.

    Returns
    -------
    str
        E.g. ``"the string 'false'"``, ``"the float 1.9"``, ``"a list of 3 items"``.
    """
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"the string {value if len(value) <= 60 else value[:57] + '...'!r}"
    if isinstance(value, int):
        return f"the whole number {value}"
    if isinstance(value, float):
        return f"the float {value!r}"
    if isinstance(value, dict):
        return "a table" if value else "an empty table"
    if isinstance(value, list):
        n = len(value)
        return f"a list of {n} item{'s' if n != 1 else ''}" if value else "an empty list"
    return f"a {type(value).__name__}"


def suggest(key: str, valid: Sequence[str], given: Sequence[str] = ()) -> str:
    """``" (did you mean 'x'?)"`` for the nearest valid name, or ``""``.

    Parameters
    ----------
    key : str
        The unknown name.
    valid : sequence of str
        The valid names.
    given : sequence of str
        Names already present: a near miss is first matched against the others.

    Returns
    -------
    str
        The hint to append to a message, or ``""`` when no name is close.
    """
    names = [str(v) for v in valid]
    for pool in ([n for n in names if n not in given], names):
        close = difflib.get_close_matches(key, pool, n=1, cutoff=0.6)
        if close:
            return f" (did you mean '{close[0]}'?)"
    return ""


# ------------------------------------------------------------------------ field types
class FieldType:
    """Base of the typed values a :class:`Field` holds.

    Subclasses define :attr:`expected` (a noun phrase for messages), :meth:`accepts`
    (does a TOML value have the right shape, used by :class:`Either`) and
    :meth:`read` (validate and convert, raising ``where.fail(...)``).
    """

    expected = "a value"

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` has the TOML shape of this type (before range checks).

        Parameters
        ----------
        value : object
            A parsed TOML value.

        Returns
        -------
        bool
            True when :meth:`read` would not refuse it for its type (it may still
            refuse it for its range).
        """
        return True

    def read(self, value: Any, where: Where) -> Any:
        """The validated (converted) value; raises ``where.fail(...)`` otherwise.

        Parameters
        ----------
        value : object
            A parsed TOML value.
        where : Where
            Its location (file and key path), for messages.

        Returns
        -------
        object
            The value converted to this type (a :class:`Quantity` in SI).

        Raises
        ------
        HydroqftError
            ``where.error`` (a :class:`~hydroqft.errors.ConfigError` by default) with
            one line naming the file, the key and the expected type.
        """
        raise NotImplementedError

    def wrong(self, value: Any, where: Where) -> HydroqftError:
        """The standard "expected ..., got ..." error.

        Parameters
        ----------
        value : object
            The refused TOML value.
        where : Where
            Its location (file and key path).

        Returns
        -------
        HydroqftError
            The error, for the caller to raise.
        """
        return where.fail(f"expected {self.expected}, got {described(value)}")


def _is_number(value: Any) -> bool:
    """A real number that is not a boolean (TOML gives int and float; numpy scalars pass)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _range_text(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {low:g}")
    if high is not None:
        parts.append(f"{'<' if high_open else '<='} {high:g}")
    return " and ".join(parts)


def _check_range(value: float, where: Where, expected: str, low: float | None,
                 high: float | None, low_open: bool = False, high_open: bool = False) -> None:
    if ((low is not None and (value < low or (low_open and value == low)))
            or (high is not None and (value > high or (high_open and value == high)))):
        raise where.fail(f"expected {expected}, got {value:g}")


class Bool(FieldType):
    """``true`` or ``false``; strings such as ``"false"`` or ``"no"`` and numbers are refused."""

    expected = "true or false"

    def accepts(self, value: Any) -> bool:
        return isinstance(value, bool)

    def read(self, value: Any, where: Where) -> bool:
        if not isinstance(value, bool):
            raise self.wrong(value, where)
        return value


class Int(FieldType):
    """A whole number (a TOML integer; ``1.9``, ``2.0``, ``"3"`` and booleans are refused).

    Parameters
    ----------
    low, high : int, optional
        Inclusive bounds.
    """

    def __init__(self, low: int | None = None, high: int | None = None) -> None:
        self.low, self.high = low, high
        rng = _range_text(low, high, False, False)
        self.expected = "a whole number" + (f" {rng}" if rng else "")

    def accepts(self, value: Any) -> bool:
        return isinstance(value, int) and not isinstance(value, bool)

    def read(self, value: Any, where: Where) -> int:
        if not self.accepts(value):
            raise self.wrong(value, where)
        _check_range(value, where, self.expected, self.low, self.high)
        return value


class Float(FieldType):
    """A finite real number (TOML integer or float), returned as ``float``.

    Parameters
    ----------
    low, high : float, optional
        Bounds; ``low_open`` / ``high_open`` make them strict.
    """

    def __init__(self, low: float | None = None, high: float | None = None, *,
                 low_open: bool = False, high_open: bool = False) -> None:
        self.low, self.high, self.low_open, self.high_open = low, high, low_open, high_open
        rng = _range_text(low, high, low_open, high_open)
        self.expected = "a finite number" + (f" {rng}" if rng else "")

    def accepts(self, value: Any) -> bool:
        return _is_number(value)

    def read(self, value: Any, where: Where) -> float:
        if not _is_number(value):
            raise self.wrong(value, where)
        if not math.isfinite(value):
            raise where.fail(f"expected {self.expected}, got {value}; replace NaN / inf by a "
                             "finite number")
        out = float(value)
        _check_range(out, where, self.expected, self.low, self.high, self.low_open,
                     self.high_open)
        return out


class Str(FieldType):
    """A string.

    Parameters
    ----------
    nonempty : bool, default False
        Refuse ``""``.
    """

    def __init__(self, *, nonempty: bool = False) -> None:
        self.nonempty = nonempty
        self.expected = "a non-empty string" if nonempty else "a string"

    def accepts(self, value: Any) -> bool:
        return isinstance(value, str)

    def read(self, value: Any, where: Where) -> str:
        if not isinstance(value, str) or (self.nonempty and not value):
            raise self.wrong(value, where)
        return value


class Choice(FieldType):
    """One of a fixed set of strings (or whole numbers); a near miss gets a suggestion.

    Parameters
    ----------
    values : sequence of str or int
        The allowed values, in the order messages list them.
    """

    def __init__(self, values: Sequence[str | int]) -> None:
        self.values = tuple(values)
        self.expected = "one of " + ", ".join(repr(v) for v in self.values)

    def accepts(self, value: Any) -> bool:
        return any(type(value) is type(v) for v in self.values)

    def read(self, value: Any, where: Where) -> str | int:
        if not self.accepts(value) or value not in self.values:
            if isinstance(value, str) and self.accepts(value):
                hint = suggest(value, [str(v) for v in self.values])
                raise where.fail(f"{value!r} is unknown{hint}; use {self.expected}")
            raise self.wrong(value, where)
        return value


class Quantity(FieldType):
    """A physical quantity, returned as a float in SI.

    A number is read in ``unit`` (the field's SI unit: bare numbers are SI); a
    string is a number with an optional unit, converted with
    :func:`hydroqft.units.parse_quantity` and refused when its dimension differs.

    Parameters
    ----------
    unit : str
        The SI unit of the field, e.g. ``"Pa"``, ``"N/m"``, ``"s"``.
    low, high : float, optional
        Bounds in SI; ``low_open`` makes the lower one strict.
    """

    def __init__(self, unit: str, low: float | None = None, high: float | None = None, *,
                 low_open: bool = False) -> None:
        self.unit, self.low, self.high, self.low_open = unit, low, high, low_open
        rng = _range_text(low, high, low_open, False)
        self.expected = (f"a quantity in {unit} (a number in {unit} or a string with a unit)"
                         + (f" {rng}" if rng else ""))

    def accepts(self, value: Any) -> bool:
        return _is_number(value) or isinstance(value, str)

    def read(self, value: Any, where: Where) -> float:
        if not self.accepts(value):
            raise self.wrong(value, where)
        if _is_number(value) and not math.isfinite(value):
            raise where.fail(f"expected {self.expected}, got {value}; replace NaN / inf by a "
                             "finite number")
        try:
            out = float(parse_quantity(value, self.unit))
        except UnitError as exc:
            raise where.fail(str(exc)) from None
        _check_range(out, where, self.expected, self.low, self.high, self.low_open)
        return out


class ListOf(FieldType):
    """A TOML array whose items all have type ``item`` (a string is never a list).

    Parameters
    ----------
    item : FieldType
        Type of every item.
    min_len, max_len : int, optional
        Bounds on the length.
    """

    def __init__(self, item: FieldType, *, min_len: int = 0, max_len: int | None = None
                 ) -> None:
        self.item, self.min_len, self.max_len = item, min_len, max_len
        size = "a non-empty list" if min_len == 1 and max_len is None else "a list"
        if max_len is not None and min_len == max_len:
            size = f"a list of {min_len}"
        self.expected = f"{size} (each item {item.expected})"

    def accepts(self, value: Any) -> bool:
        return isinstance(value, list)

    def read(self, value: Any, where: Where) -> list[Any]:
        if not isinstance(value, list):
            raise self.wrong(value, where)
        n = len(value)
        if n < self.min_len or (self.max_len is not None and n > self.max_len):
            raise where.fail(f"expected {self.expected}, got {described(value)}")
        return [self.item.read(v, where / i) for i, v in enumerate(value)]


class Tuple(FieldType):
    """A TOML array of fixed length with one type per position, returned as a tuple.

    Parameters
    ----------
    items : FieldType
        Types of the positions.
    names : sequence of str, optional
        What the positions mean, for messages (``("low", "high")``).
    check : callable, optional
        ``check(values) -> str | None``: a problem with the whole tuple, or None.
    """

    def __init__(self, *items: FieldType, names: Sequence[str] = (),
                 check: Callable[[tuple[Any, ...]], str | None] | None = None) -> None:
        self.items, self.check = items, check
        inner = ", ".join(names) if names else ", ".join(i.expected for i in items)
        self.expected = f"[{inner}]" + (f" (each {items[0].expected})" if names else "")

    def accepts(self, value: Any) -> bool:
        return isinstance(value, list) and len(value) == len(self.items)

    def read(self, value: Any, where: Where) -> tuple[Any, ...]:
        if not self.accepts(value):
            raise self.wrong(value, where)
        out = tuple(t.read(v, where / i) for i, (t, v) in enumerate(zip(self.items, value,
                                                                          strict=True)))
        if self.check is not None and (problem := self.check(out)):
            raise where.fail(problem)
        return out


class Table(FieldType):
    """A TOML table validated by a :class:`Schema` (returns its dict).

    Parameters
    ----------
    schema : Schema
        The keys of the table.
    """

    def __init__(self, schema: Schema) -> None:
        self.schema = schema
        self.expected = "a table"

    def accepts(self, value: Any) -> bool:
        return isinstance(value, dict)

    def read(self, value: Any, where: Where) -> dict[str, Any]:
        return self.schema.read(value, where)


class MapOf(FieldType):
    """A TOML table of free keys whose values all have type ``value``.

    Parameters
    ----------
    value : FieldType
        Type of every value.
    keys : sequence of str, optional
        The allowed keys (an unknown one is refused with the nearest valid name).
    nonempty : bool, default False
        Refuse an empty table.
    """

    def __init__(self, value: FieldType, *, keys: Sequence[str] | None = None,
                 nonempty: bool = False) -> None:
        self.value, self.keys, self.nonempty = value, keys, nonempty
        self.expected = f"a table of {value.expected}"

    def accepts(self, value: Any) -> bool:
        return isinstance(value, dict)

    def read(self, value: Any, where: Where) -> dict[str, Any]:
        if not isinstance(value, dict) or (self.nonempty and not value):
            raise self.wrong(value, where)
        if self.keys is not None:
            for key in value:
                if key not in self.keys:
                    hint = suggest(key, self.keys, list(value))
                    raise (where / key).fail(f"unknown key{hint}; valid "
                                             f"keys: {', '.join(self.keys)}")
        return {k: self.value.read(v, where / k) for k, v in value.items()}


class Either(FieldType):
    """The first of ``options`` whose shape (:meth:`FieldType.accepts`) fits the value.

    Parameters
    ----------
    *options : FieldType
        The alternatives, in the order they are tried.
    """

    def __init__(self, *options: FieldType) -> None:
        self.options = options
        self.expected = " or ".join(o.expected for o in options)

    def accepts(self, value: Any) -> bool:
        return any(o.accepts(value) for o in self.options)

    def read(self, value: Any, where: Where) -> Any:
        for option in self.options:
            if option.accepts(value):
                return option.read(value, where)
        raise self.wrong(value, where)


class Tagged(FieldType):
    """A table whose ``tag`` key (e.g. ``kind``) selects the schema of the other keys.

    Parameters
    ----------
    tag : str
        The selecting key.
    variants : mapping of str to Schema
        Schema of each tag value (without the tag itself).
    default : str, optional
        Tag value when the key is absent (else it is required).
    """

    def __init__(self, tag: str, variants: Mapping[str, Schema], *,
                 default: str | None = None) -> None:
        self.tag, self.variants, self.default = tag, dict(variants), default
        self.choice = Choice(tuple(self.variants))
        self.expected = f"a table with {tag} = {self.choice.expected[len('one of '):]}"

    def accepts(self, value: Any) -> bool:
        return isinstance(value, dict)

    def read(self, value: Any, where: Where) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.wrong(value, where)
        if self.tag not in value and self.default is None:
            raise where.fail(f"missing key '{self.tag}'; use {self.choice.expected}")
        kind = self.choice.read(value.get(self.tag, self.default), where / self.tag)
        rest = {k: v for k, v in value.items() if k != self.tag}
        out = self.variants[kind].read(rest, where, context=f"for {self.tag} = {kind!r}")
        return {self.tag: kind, **out}


class Custom(FieldType):
    """A type defined by a function ``read(value, where)`` (e.g. a library name lookup).

    Parameters
    ----------
    read : callable
        ``read(value, where) -> object``; raises ``where.fail(...)`` on bad input.
    expected : str
        Noun phrase for messages.
    accepts : callable, optional
        Shape test for :class:`Either` (default: everything).
    """

    def __init__(self, read: Callable[[Any, Where], Any], expected: str,
                 accepts: Callable[[Any], bool] | None = None) -> None:
        self._read, self.expected, self._accepts = read, expected, accepts

    def accepts(self, value: Any) -> bool:
        return True if self._accepts is None else self._accepts(value)

    def read(self, value: Any, where: Where) -> Any:
        if not self.accepts(value):
            raise self.wrong(value, where)
        return self._read(value, where)


# ----------------------------------------------------------------------------- schema
@dataclass(frozen=True)
class Field:
    """One key of a :class:`Schema`.

    Parameters
    ----------
    type : FieldType
        What the value must be.
    default : object, optional
        Value used when the key is absent; without one (:data:`ABSENT`) an absent
        key stays absent from the result.
    required : bool, default False
        The key must be given.
    doc : str
        What the key means (for messages and docs).
    """

    type: FieldType
    default: Any = ABSENT
    required: bool = False
    doc: str = ""


class Schema:
    """The keys of one TOML table: each a typed :class:`Field`; other keys are refused.

    Parameters
    ----------
    fields : mapping of str to Field
        The valid keys.
    doc : str
        What the table is.
    exclusive : sequence of tuple of str
        Groups of keys of which at most one may be given.
    """

    def __init__(self, fields: Mapping[str, Field], *, doc: str = "",
                 exclusive: Sequence[tuple[str, ...]] = ()) -> None:
        self.fields = dict(fields)
        self.doc = doc
        self.exclusive = tuple(exclusive)

    def read(self, doc: Any, where: Where, *, context: str = "", also: Sequence[str] = ()
             ) -> dict[str, Any]:
        """Validate the table ``doc`` and return its converted values (defaults filled in).

        Parameters
        ----------
        doc : dict
            The parsed TOML table.
        where : Where
            Its location (file and key path).
        context : str
            Added to unknown-key messages, e.g. ``"for kind = 'sine'"``.
        also : sequence of str
            Further names an unknown key may be a misspelling of (keys of sibling
            layouts), offered after the valid ones.

        Returns
        -------
        dict
            Field name -> validated value, for the given keys and the fields with a
            default.
        """
        if not isinstance(doc, dict):
            raise where.fail(f"expected a table, got {described(doc)}")
        valid = list(self.fields)
        for key in doc:
            if key not in self.fields:
                ctx = f" {context}" if context else ""
                hint = suggest(key, valid, list(doc)) or suggest(key, also)
                raise (where / key).fail(f"unknown key{ctx}{hint}; valid keys: "
                                         f"{', '.join(valid) or 'none'}")
        for group in self.exclusive:
            given = [k for k in group if k in doc]
            if len(given) > 1:
                raise where.fail(f"give only one of {', '.join(group)} (got "
                                 f"{', '.join(given)})")
        out: dict[str, Any] = {}
        for name, f in self.fields.items():
            if name in doc:
                out[name] = f.type.read(doc[name], where / name)
            elif f.required:
                what = f.doc or f.type.expected
                raise where.fail(f"missing key '{name}' ({what})")
            elif f.default is not ABSENT:
                out[name] = f.default
        return out

    def describe(self) -> list[tuple[str, str, str, str]]:
        """The fields as rows for documentation.

        Returns
        -------
        list of tuple of str
            One ``(key, expected type, default, doc)`` per field; the default is
            ``"required"``, ``""`` (none) or its ``repr``.
        """
        rows = []
        for name, f in self.fields.items():
            default = "required" if f.required else ("" if f.default is ABSENT
                                                      else repr(f.default))
            rows.append((name, f.type.expected, default, f.doc))
        return rows


# ------------------------------------------------------------------------------ files
def parse_toml(data: bytes | str, source: str, *,
               error: type[HydroqftError] = ConfigError) -> dict[str, Any]:
    """Parse TOML text or bytes; one-line errors for binary, non-UTF-8 and malformed input.

    Parameters
    ----------
    data : bytes or str
        File content.  A leading UTF-8 byte-order mark is ignored.
    source : str
        File name for messages.
    error : type of ConfigError
        Exception class to raise.

    Returns
    -------
    dict
        The document.
    """
    if isinstance(data, bytes):
        if b"\x00" in data:
            raise error(f"{source}: binary data, not a TOML text file; give a UTF-8 text file")
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise error(f"{source}: not UTF-8 text (invalid byte at offset {exc.start}); save "
                        "the file as UTF-8") from None
    else:
        text = data
    text = text.removeprefix("\ufeff")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        problem = " ".join(str(exc).split())
        raise error(f"{source}: malformed TOML ({problem}); fix the syntax") from None


def read_toml(path: str | Path, *, what: str = "file", hint: str = "check the path",
              error: type[HydroqftError] = ConfigError) -> dict[str, Any]:
    """Read and parse a TOML file (see :func:`parse_toml`); messages name the file.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    what : str
        What the file is, for the not-found message (``"scenario file"``).
    hint : str
        The fix suggested when the file is missing.
    error : type of ConfigError
        Exception class to raise.

    Returns
    -------
    dict
        The document.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise error(f"{what} not found: {p}; {hint}") from None
    except IsADirectoryError:
        raise error(f"{p} is a folder, not a {what}; give the path of a .toml file") from None
    except OSError as exc:
        raise error(f"cannot read {what} {p}: {exc.strerror}") from None
    return parse_toml(data, p.name, error=error)
