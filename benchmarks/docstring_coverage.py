"""Numpydoc coverage of hydroqft's public API, per subpackage.

Run on demand (not a timed test)::

    PYTHONPATH=src python benchmarks/docstring_coverage.py [--missing]

What is counted, for every public module (no ``_`` in its dotted name):

* the public surface: the names in the module's ``__all__`` where it has one,
  otherwise every function and class defined in that module (not imported into
  it) whose name does not start with ``_``; plus the public methods and
  properties of those classes defined in the class body itself;
* an object *needs* a ``Parameters`` section when it takes at least one argument
  (``self``/``cls`` not counted; for a class, the arguments of its constructor);
  a class may document them as ``Attributes`` (dataclass style) instead;
* an object *needs* a ``Returns`` (or ``Yields``) section when it is a function
  or method, not a property, whose return annotation is not ``None`` (without an
  annotation: whose source has a ``return`` or ``yield`` with a value).

The table gives, per subpackage, how many objects need each section and how
many have it (parsed with :class:`numpydoc.docscrape.NumpyDocString`).
``--missing`` lists the objects that lack a needed section; ``--only PREFIX``
restricts the count to objects whose dotted name starts with ``PREFIX``.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import pkgutil
import sys
import textwrap
import warnings
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass

from numpydoc.docscrape import NumpyDocString

import hydroqft


@dataclass(frozen=True)
class Entry:
    """One public object and which numpydoc sections it needs and has."""

    qualname: str
    subpackage: str
    needs_parameters: bool
    has_parameters: bool
    needs_returns: bool
    has_returns: bool


def public_modules() -> Iterator[str]:
    """Yield the dotted names of hydroqft's public modules."""
    yield hydroqft.__name__
    for info in pkgutil.walk_packages(hydroqft.__path__, hydroqft.__name__ + "."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            yield info.name


def _sections(obj: object) -> NumpyDocString:
    doc = inspect.getdoc(obj) or ""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # unknown section names are not our question here
            return NumpyDocString(doc)
    except Exception:  # an unparsable docstring counts as having no sections
        return NumpyDocString("")


def _n_arguments(func: object) -> int:
    try:
        signature = inspect.signature(func)
    except (TypeError, ValueError):
        return 0
    return sum(1 for name in signature.parameters if name not in ("self", "cls"))


def _returns_something(func: object) -> bool:
    """From the return annotation; without one, whether the body returns a value."""
    try:
        annotation = inspect.signature(func).return_annotation
    except (TypeError, ValueError):
        return True
    if annotation is not inspect.Signature.empty:
        return annotation not in (None, "None", type(None))
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(getattr(func, "py_func", func))))
    except (OSError, TypeError, SyntaxError):
        return True
    return any(isinstance(node, (ast.Return, ast.Yield)) and node.value is not None
               for node in ast.walk(tree))


def _entry(obj: object, qualname: str, subpackage: str, is_class: bool = False,
           is_property: bool = False) -> Entry:
    doc = _sections(obj)
    if is_class:
        needs_parameters = _n_arguments(obj) > 0
        has_parameters = bool(doc["Parameters"] or doc["Attributes"])
        needs_returns = has_returns = False
    elif is_property:
        needs_parameters = has_parameters = False
        needs_returns = has_returns = False
    else:
        needs_parameters = _n_arguments(obj) > 0
        has_parameters = bool(doc["Parameters"])
        needs_returns = _returns_something(obj)
        has_returns = bool(doc["Returns"] or doc["Yields"])
    return Entry(qualname, subpackage, needs_parameters, has_parameters and needs_parameters,
                 needs_returns, has_returns and needs_returns)


def _subpackage(module_name: str) -> str:
    parts = module_name.split(".")
    return parts[1] if len(parts) > 1 else "(top)"


def _is_routine(value: object) -> bool:
    return inspect.isfunction(value) or (callable(value) and hasattr(value, "py_func"))


def module_entries(module_name: str) -> Iterator[Entry]:
    """Yield one :class:`Entry` per public function, class and method of a module.

    Entries are named by where the object is defined (``__module__`` and
    ``__qualname__``), so a re-export gives the same name as the original.
    """
    module = importlib.import_module(module_name)
    names = getattr(module, "__all__", None)
    if names is None:
        names = [name for name, value in vars(module).items()
                 if not name.startswith("_")
                 and (_is_routine(value) or inspect.isclass(value))
                 and getattr(value, "__module__", None) == module_name]
    for name in names:
        value = getattr(module, name)
        home = getattr(value, "__module__", None) or module_name
        qualname = f"{home}.{getattr(value, '__qualname__', name)}"
        subpackage = _subpackage(home)
        if inspect.isclass(value):
            yield _entry(value, qualname, subpackage, is_class=True)
            for attr, member in vars(value).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, property):
                    yield _entry(member, f"{qualname}.{attr}", subpackage, is_property=True)
                elif isinstance(member, (staticmethod, classmethod)):
                    yield _entry(member.__func__, f"{qualname}.{attr}", subpackage)
                elif inspect.isfunction(member):
                    yield _entry(member, f"{qualname}.{attr}", subpackage)
        elif _is_routine(value):
            yield _entry(value, qualname, subpackage)


def collect() -> list[Entry]:
    """Every public entry of hydroqft, each counted once."""
    seen: set[str] = set()
    entries = []
    for module_name in public_modules():
        for entry in module_entries(module_name):
            if entry.qualname not in seen:
                seen.add(entry.qualname)
                entries.append(entry)
    return entries


def _percent(have: int, need: int) -> str:
    return f"{100.0 * have / need:5.1f} %" if need else "    - "


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missing", action="store_true",
                        help="list the objects that lack a needed section")
    parser.add_argument("--only", action="append", default=[], metavar="PREFIX",
                        help="count only objects whose dotted name starts with PREFIX "
                             "(repeatable), e.g. --only hydroqft.plant")
    args = parser.parse_args(argv)
    entries = [entry for entry in collect()
               if not args.only or entry.qualname.startswith(tuple(args.only))]
    rows: dict[str, list[Entry]] = defaultdict(list)
    for entry in entries:
        rows[entry.subpackage].append(entry)
    header = (f"{'subpackage':<12} {'objects':>7} {'need P':>7} {'have P':>7} {'P %':>7}"
              f" {'need R':>7} {'have R':>7} {'R %':>7}")
    print(header)
    print("-" * len(header))
    for name in sorted(rows) + ["total"]:
        group = entries if name == "total" else rows[name]
        need_p = sum(e.needs_parameters for e in group)
        have_p = sum(e.has_parameters for e in group)
        need_r = sum(e.needs_returns for e in group)
        have_r = sum(e.has_returns for e in group)
        if name == "total":
            print("-" * len(header))
        print(f"{name:<12} {len(group):>7} {need_p:>7} {have_p:>7} {_percent(have_p, need_p):>7}"
              f" {need_r:>7} {have_r:>7} {_percent(have_r, need_r):>7}")
    if args.missing:
        print()
        for entry in entries:
            lacks = [section for section, need, have in (
                ("Parameters", entry.needs_parameters, entry.has_parameters),
                ("Returns", entry.needs_returns, entry.has_returns)) if need and not have]
            if lacks:
                print(f"{entry.qualname}: {', '.join(lacks)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
