"""Old import paths kept for one release (the scipy.signal ``ltisys.py`` pattern).

A module that moved leaves a two-line redirect at its old path::

    from hydroqft._deprecated import redirect
    __getattr__, __dir__ = redirect(__name__, "hydroqft.controllers.library")

Reading a name from the old module imports the new one, warns once per name with a
:class:`DeprecationWarning` that names the new path, and returns the new module's
object (the same object: ``isinstance`` and enum identity hold).  The redirects go in
0.4; ``tests/test_layering.py`` checks that nothing in ``src/`` imports one.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable
from typing import Any

__all__ = ["REMOVED_IN", "redirect", "renamed_attribute", "renamed_keywords"]

#: the release that drops the redirect modules
REMOVED_IN = "0.4"


def redirect(old: str, new: str, names: dict[str, str] | None = None
             ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` of a redirect module.

    Parameters
    ----------
    old : str
        Dotted name of the redirect module (its ``__name__``).
    new : str
        Dotted name of the module that now holds its contents.
    names : dict of str to str, optional
        Names that moved elsewhere than ``new``: name -> dotted module that holds it.

    Returns
    -------
    tuple of callable
        The module's ``__getattr__(name)`` and ``__dir__()``.
    """
    names = dict(names or {})

    def __getattr__(name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        target = names.get(name, new)
        module = importlib.import_module(target)
        try:
            value = getattr(module, name)
        except AttributeError:
            raise AttributeError(f"module {old!r} has no attribute {name!r}") from None
        warnings.warn(f"{old}.{name} moved to {target}.{name}; the old path goes in "
                      f"hydroqft {REMOVED_IN}", DeprecationWarning, stacklevel=2)
        return value

    def __dir__() -> list[str]:
        module = importlib.import_module(new)
        return sorted(set(dir(module)) | set(names))

    return __getattr__, __dir__


def renamed_keywords(**renames: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: keyword arguments renamed in 0.3 still work, with a DeprecationWarning.

    ``@renamed_keywords(fs="sample_rate")`` lets ``f(x, fs=200.0)`` call
    ``f(x, sample_rate=200.0)`` (warning once per call site, naming the new keyword);
    giving both names is a ``TypeError``.  Positional calls are untouched.

    Parameters
    ----------
    **renames : str
        ``old_name="new_name"`` pairs.

    Returns
    -------
    callable
        The decorator.
    """
    import functools

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            for old, new in renames.items():
                if old in kwargs:
                    if new in kwargs:
                        raise TypeError(f"{func.__name__}() got both {old!r} and {new!r}; "
                                        f"give {new!r}")
                    warnings.warn(f"{func.__name__}({old}=...) is now {new}=...; the old "
                                  f"keyword goes in hydroqft {REMOVED_IN}",
                                  DeprecationWarning, stacklevel=2)
                    kwargs[new] = kwargs.pop(old)
            return func(*args, **kwargs)

        return wrapper

    return decorate


def renamed_attribute(new: str, old: str) -> property:
    """A read-only property ``old`` that returns attribute ``new`` with a DeprecationWarning.

    ``fs = renamed_attribute("sample_rate", "fs")`` in a class body keeps ``obj.fs``
    working for one release.

    Parameters
    ----------
    new, old : str
        The attribute's new and old names.

    Returns
    -------
    property
        The alias.
    """

    def getter(self: Any) -> Any:
        warnings.warn(f"{type(self).__name__}.{old} is now {new}; the old name goes in "
                      f"hydroqft {REMOVED_IN}", DeprecationWarning, stacklevel=2)
        return getattr(self, new)

    return property(getter, doc=f"Deprecated name of :attr:`{new}`; removed in {REMOVED_IN}.")
