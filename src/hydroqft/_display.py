"""How result objects show themselves in a notebook: a short ``repr`` and an HTML table.

A result's ``__repr__`` says what it is, its verdict and a few key numbers, and never
runs past :data:`MAX_REPR_CHARS` characters (a result holds arrays of thousands of
samples; printing them floods a notebook).  Its ``_repr_html_`` puts that line above
the first rows of its ``to_pandas()`` table.  Ground floor: imports nothing of hydroqft
but :mod:`hydroqft.errors`, and no plotting library.
"""

from __future__ import annotations

import html
import math
import numbers
from collections.abc import Iterable
from typing import Any

from hydroqft.errors import HydroqftError

__all__ = ["MAX_REPR_CHARS", "MAX_HTML_ROWS", "fmt", "qty", "short_repr", "html_table",
           "panel_axes"]

#: the longest ``repr`` of a result, characters
MAX_REPR_CHARS = 2048
#: rows of a result's table shown by ``_repr_html_`` (first and last halves)
MAX_HTML_ROWS = 20
#: a text value longer than this is cut (characters)
_MAX_TEXT = 160


def fmt(value: Any) -> str:
    """A value as a short string: numbers to 4 significant digits, long text cut.

    Parameters
    ----------
    value : object
        A number, bool, None, string or anything with a ``str``.

    Returns
    -------
    str
    """
    if isinstance(value, (bool, numbers.Integral)) or value is None:
        return str(value)
    if isinstance(value, numbers.Real):
        v = float(value)
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    text = " ".join(str(value).split())
    return text if len(text) <= _MAX_TEXT else text[:_MAX_TEXT - 3] + "..."


def qty(value: Any, unit: str) -> str:
    """``value`` through :func:`fmt` with its unit, e.g. ``"0.03 m"``.

    Parameters
    ----------
    value : float
        The number.
    unit : str
        Its unit.

    Returns
    -------
    str
    """
    return f"{fmt(value)} {unit}"


def short_repr(name: str, head: str, items: Iterable[tuple[str, Any]] = (), *,
               sep: str = "=") -> str:
    """``name(head; key=value, ...)``, at most :data:`MAX_REPR_CHARS` characters.

    Parameters
    ----------
    name : str
        The class name.
    head : str
        What it is and its verdict, in words.
    items : iterable of (str, object)
        Key numbers, shown through :func:`fmt`.
    sep : str
        Between a key and its value.

    Returns
    -------
    str
    """
    parts = [f"{k}{sep}{fmt(v)}" for k, v in items]
    text = f"{name}({head}" + ("; " + ", ".join(parts) if parts else "") + ")"
    if len(text) > MAX_REPR_CHARS:
        text = text[:MAX_REPR_CHARS - 5] + " ...)"
    return text


def html_table(obj: Any, frame: Any = None) -> str:
    """``repr(obj)`` above the first and last rows of its table, as HTML.

    Parameters
    ----------
    obj : object
        The result (its ``repr`` is the caption).
    frame : pandas.DataFrame, optional
        The table (default ``obj.to_pandas()``).

    Returns
    -------
    str
    """
    if frame is None:
        frame = obj.to_pandas()
    table = frame.to_html(max_rows=MAX_HTML_ROWS, max_cols=24, border=0,
                          float_format=lambda v: f"{v:.6g}")
    return f"<div><p><code>{html.escape(repr(obj))}</code></p>{table}</div>"


def panel_axes(ax: Any, n_panels: int, what: str) -> list[Any]:
    """The caller's ``ax`` as a list of ``n_panels`` axes, checked by count.

    Parameters
    ----------
    ax : object or sequence
        One axes (``n_panels == 1``) or one per panel, in panel order.
    n_panels : int
        How many panels the plot draws.
    what : str
        The panels in words, for the error (e.g. ``"Nichols chart, margins"``).

    Returns
    -------
    list
    """
    if hasattr(ax, "ravel"):                    # a numpy array of axes (Figure.subplots)
        axes = list(ax.ravel())
    else:
        axes = list(ax) if isinstance(ax, (list, tuple)) else [ax]
    if len(axes) != n_panels:
        raise HydroqftError(f"this plot draws {n_panels} panel(s) ({what}); pass ax= as "
                            f"{n_panels} axes, got {len(axes)}")
    return axes
