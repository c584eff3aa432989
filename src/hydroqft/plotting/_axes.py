"""The ``ax=`` argument of the plotting functions: axes supplied by the caller.

Every plotting function draws into a new figure by default; given ``ax`` (one
:class:`~matplotlib.axes.Axes` for a one-panel plot, or a sequence with one Axes
per panel) it draws there instead and returns the figure those axes belong to,
leaving the figure's size, layout and title to the caller.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes

from hydroqft.errors import HydroqftError

__all__ = ["caller_axes"]


def caller_axes(ax: Any, n_panels: int, figure: Any = None) -> list[Axes]:
    """The caller's axes as a list of ``n_panels`` Axes, checked.

    Parameters
    ----------
    ax : Axes or sequence of Axes
        One Axes (only when ``n_panels == 1``) or ``n_panels`` of them, in panel order
        (any array shape, e.g. from ``Figure.subplots``, is read row by row).
    n_panels : int
        How many panels the plot draws.
    figure : object, optional
        The function's ``figure`` argument; giving both is refused.

    Returns
    -------
    list of Axes
    """
    if figure is not None:
        raise HydroqftError("give either figure= or ax=, not both")
    axes = [ax] if isinstance(ax, Axes) else list(np.asarray(ax, dtype=object).ravel())
    if not all(isinstance(a, Axes) for a in axes):
        raise HydroqftError("ax must be a matplotlib Axes or a sequence of them")
    if len(axes) != n_panels:
        raise HydroqftError(f"this plot draws {n_panels} panel(s); ax has {len(axes)} Axes")
    return axes
