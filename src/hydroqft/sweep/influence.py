"""Which parameters of a sweep drive a metric: rank correlation over the samples."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import pandas as pd

from hydroqft.errors import HydroqftError

__all__ = ["influence"]


def influence(table: pd.DataFrame, metric: str, names: Sequence[str]) -> pd.Series:
    """``|Spearman correlation|`` of each parameter with ``metric``, largest first.

    Parameters
    ----------
    table : pandas.DataFrame
        A sweep table (:func:`hydroqft.sweep.run_sweep`): one row per sample.
    metric : str
        The metric column.
    names : sequence of str
        The parameter columns to rank.

    Returns
    -------
    pandas.Series
        Parameter name -> |rank correlation| in [0, 1], sorted in decreasing order
        (stable for ties); a NaN correlation (e.g. of a constant parameter) counts as 0.
    """
    missing = [c for c in (metric, *names) if c not in table.columns]
    if missing:
        raise HydroqftError(f"sweep table has no column {', '.join(map(repr, missing))}")
    y = table[metric]
    with warnings.catch_warnings():   # a constant column: NaN, counted as 0 below
        warnings.simplefilter("ignore")
        corr = {n: table[n].corr(y, method="spearman") for n in names}
    s = pd.Series(corr, dtype=float).abs().fillna(0.0)
    return s.sort_values(ascending=False, kind="stable")
