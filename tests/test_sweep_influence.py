"""Parameter influence on a sweep metric (hydroqft.sweep.influence) and the sweep plots
drawing into the caller's axes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure
from scipy.stats import spearmanr

from hydroqft.errors import HydroqftError
from hydroqft.plotting.sweep import (
    plot_histograms,
    plot_metric_vs_parameters,
    plot_pass_fail_map,
)
from hydroqft.sweep.influence import influence


@pytest.fixture()
def table() -> pd.DataFrame:
    rng = np.random.default_rng(3)
    n = 50
    a, b, c = rng.uniform(size=n), rng.uniform(size=n), np.full(n, 0.5)
    metric = a**3 - 0.2 * b + 0.05 * rng.normal(size=n)
    return pd.DataFrame({"sample": np.arange(n), "a": a, "b": b, "c": c, "m": metric,
                         "passed": metric < 0.3})


def test_influence_is_the_absolute_spearman_correlation(table):
    inf = influence(table, "m", ["b", "c", "a"])
    assert list(inf.index) == ["a", "b", "c"]
    for name in ("a", "b"):
        rho = spearmanr(table[name], table["m"]).statistic
        assert inf[name] == pytest.approx(abs(rho), rel=1e-12)
    assert inf["c"] == 0.0          # constant parameter: NaN correlation counts as 0
    with pytest.raises(HydroqftError, match="'nope'"):
        influence(table, "nope", ["a"])


def test_sweep_plots_into_caller_axes(table):
    fig = Figure()
    axes = fig.subplots(1, 2)
    assert plot_metric_vs_parameters(table, "m", ["a", "b"], ax=axes) is fig
    assert [ax.get_xlabel() for ax in axes] == ["a", "b"]
    fig2 = Figure()
    ax = fig2.add_subplot()
    assert plot_pass_fail_map(table, ("a", "b"), metric="m", ax=ax) is fig2
    ok = table["passed"].to_numpy()
    assert len(ax.collections[0].get_offsets()) == int(ok.sum())
    assert "m" in ax.get_title()
    fig3 = Figure()
    (h,) = np.atleast_1d(fig3.subplots(1, 1))
    assert plot_histograms(table, ["m"], ax=[h]) is fig3
    with pytest.raises(HydroqftError, match="two parameters"):
        plot_pass_fail_map(table, ("a",))
