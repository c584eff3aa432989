"""The pieces both Nichols drawers share: loop coordinates, bound edges, bound curves,
the design frequencies' colours.

:func:`hydroqft.plotting.qft.draw_nichols` (the design chart) and
:func:`hydroqft.plotting.nichols.plot_nichols_comparison` (the report's comparison of
several loops) differ in what they label and how; what they draw from a bound set and a
loop is written once here. Matplotlib object API only; computes only the curves drawn.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import matplotlib
import numpy as np

__all__ = ["bound_edges", "broken", "design_colors", "draw_bounds", "nichols_xy"]


def nichols_xy(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nichols coordinates of loop samples.

    Parameters
    ----------
    values : array_like, complex
        ``L(j omega)`` samples in frequency order.

    Returns
    -------
    phase : numpy.ndarray, deg
        Unwrapped phase, the first sample in ``[-360, 0)``.
    gain : numpy.ndarray, dB
        ``20 log10 |L|``.
    """
    v = np.asarray(values, dtype=complex)
    ph = np.degrees(np.unwrap(np.angle(v)))
    if ph.size:
        ph = ph - 360.0 * np.floor((ph[0] + 360.0) / 360.0)
    return ph, 20.0 * np.log10(np.abs(v))


def bound_edges(bounds: Any, f: int) -> list[np.ndarray]:
    """The composite bound's interval edges at one frequency.

    Parameters
    ----------
    bounds : BoundSet
        The bounds.
    f : int
        Index of the frequency in ``bounds.omega``.

    Returns
    -------
    list of numpy.ndarray, dB
        Each edge (every interval's lower, then upper) over ``bounds.phases``, NaN where
        the interval does not exist; edges with no finite point are left out.
    """
    b = bounds.composite
    cnt = np.asarray(b.count[f])
    edges = []
    for i in range(b.lo.shape[2]):
        for edge in (b.lo[f, :, i], b.hi[f, :, i]):
            y = np.where((cnt > i) & np.isfinite(edge), edge, np.nan)
            if np.any(np.isfinite(y)):
                edges.append(y)
    return edges


def broken(x: np.ndarray, y: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` with a NaN inserted where the number of intervals changes.

    Parameters
    ----------
    x, y : numpy.ndarray
        The curve (phase in deg, gain in dB).
    count : numpy.ndarray of int
        Intervals at each point.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The curve broken so that no line joins two different edges.
    """
    idx = np.flatnonzero(np.concatenate([[False], count[1:] != count[:-1]]))
    return np.insert(x, idx, np.nan), np.insert(y, idx, np.nan)


#: tab10's hues for the bounds, in order, without red (3: the hydroqft loop's colour)
_DISTINCT = (0, 1, 2, 4, 5, 6, 7, 8, 9)
#: beyond 9 frequencies: tab20's dark then light hues, without its reds (6, 7) and greys
_DISTINCT20 = (0, 2, 4, 8, 10, 12, 16, 18, 1, 3, 5, 9, 11, 13, 17, 19)


def design_colors(n: int) -> list[Any]:
    """One colour per design frequency (at least one): tab10's distinct hues up to 9
    frequencies (without its red, hydroqft's loop colour), tab20's (without reds and
    greys) up to 16, viridis beyond.

    Parameters
    ----------
    n : int
        Design frequencies.

    Returns
    -------
    list of RGBA tuples
    """
    if n <= len(_DISTINCT):     # distinct hues: neighbouring frequencies must not look alike
        cmap = matplotlib.colormaps["tab10"]
        return [cmap(k) for k in _DISTINCT[:max(n, 1)]]
    if n <= len(_DISTINCT20):  # neighbours alternate dark/light of different hues
        cmap = matplotlib.colormaps["tab20"]
        dark, light = _DISTINCT20[:8], _DISTINCT20[8:]
        order = [dark[k // 2] if k % 2 == 0 else light[(k // 2 + 4) % 8] for k in range(n)]
        return [cmap(k) for k in order]
    cmap = matplotlib.colormaps["viridis"]
    return [cmap(v) for v in np.linspace(0.0, 0.9, max(n, 1))]


def draw_bounds(ax: Any, bounds: Any, colors: list[Any] | None, *, lw: float,
                label: Callable[[Any], str],
                mark_infeasible: bool = False) -> list[tuple[Any, list[np.ndarray]]]:
    """Every frequency's composite bound, one curve per interval edge.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    bounds : BoundSet
        The bounds; curve ``gid`` is ``"bound:<omega>"``.
    colors : list or None
        Colour per frequency (beyond it, or ``None``: the ``C0``... cycle).
    lw : float, pt
        Line width.
    label : callable
        ``label(omega)``: legend entry of a frequency's first curve.
    mark_infeasible : bool
        A frequency with no finite edge and no allowed interval gets a legend entry
        ``"<label> (infeasible)"``.

    Returns
    -------
    list of (colour, list of numpy.ndarray)
        Per frequency, its colour and its edges (:func:`bound_edges`).
    """
    ph = np.asarray(bounds.phases, dtype=float)
    out = []
    for f, w in enumerate(bounds.omega):
        col = colors[f] if colors is not None and f < len(colors) else f"C{f % 10}"
        edges = bound_edges(bounds, f)
        cnt = np.asarray(bounds.composite.count[f])
        for i, e in enumerate(edges):
            ax.plot(*broken(ph, e, cnt), color=col, lw=lw, gid=f"bound:{float(w):g}",
                    label=label(w) if i == 0 else None)
        if not edges and mark_infeasible and np.all(cnt == 0):
            ax.plot([], [], color=col, label=f"{label(w)} (infeasible)")
        out.append((col, edges))
    return out
