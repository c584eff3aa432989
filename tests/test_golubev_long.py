"""Golubev's fit on long records (issue 28): the n-fold integrals from the record's start
accumulate the noise and the trapezoid rule's error like T^n, so on 1000 s the thesis's fit
is useless; the windowed fit (each window's initial conditions eliminated) is not."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import signal

from hydroqft.cli import main
from hydroqft.errors import HydroqftError
from hydroqft.ident.golubev import GolubevEstimator, _regression, _windowed_regression

PLANT = ([3e4], [1.0, 305.0, 1500.0])      # poles at -5 and -300 rad/s


def _prbs(duration, rate=200.0, hold=40, seed=1):
    t = np.arange(0.0, duration, 1.0 / rate)
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([-1.0, 1.0], size=t.size // hold + 1), hold)[:t.size]
    return t, u


def _record(duration, noise=0.002, seed=1):
    t, u = _prbs(duration, seed=seed)
    _, y, _ = signal.lsim(PLANT, u, t)
    rng = np.random.default_rng(seed + 100)
    return t, u, y + noise * np.std(y) * rng.standard_normal(y.size)


@pytest.fixture(scope="module")
def long_record():
    return _record(1000.0)


def test_the_thesis_fit_fails_on_a_long_record_and_the_default_does_not(long_record):
    t, u, y = long_record
    plain = GolubevEstimator(0, 2, window=None).fit(t, u, y)
    assert plain.fit_percent_ < 0 and not plain.acceptable_      # -90 % measured
    est = GolubevEstimator(0, 2).fit(t, u, y)
    assert est.acceptable_ and est.window_s_ is not None
    assert est.fit_percent_ > 99.5                  # the noise is 0.2 % of y's spread
    np.testing.assert_allclose(np.sort(-est.poles_.real), [5.0, 300.0], rtol=0.03)
    np.testing.assert_allclose(est.num_[-1] / est.den_[-1], 3e4 / 1500.0, rtol=0.01)


def test_a_record_the_thesis_fit_fits_well_is_fitted_exactly_as_before():
    t, u, y = _record(10.0)
    plain = GolubevEstimator(0, 2, window=None).fit(t, u, y)
    est = GolubevEstimator(0, 2).fit(t, u, y)
    assert plain.acceptable_ and est.window_s_ is None
    np.testing.assert_array_equal(est.den_, plain.den_)
    np.testing.assert_array_equal(est.num_, plain.num_)


def test_projection_equals_nuisance_parameters_per_window():
    """Frisch-Waugh-Lovell: eliminating each window's polynomial by projection gives the
    coefficients of the regression with n explicit initial-condition columns per window."""
    t, u, y = _record(6.0, seed=3)
    m, n, pieces = 0, 2, 3
    a, b = _windowed_regression((t, u, y), m, n, pieces)
    theta_proj = np.linalg.lstsq(a, b, rcond=None)[0]
    edges = np.linspace(0, t.size, pieces + 1).astype(int)
    blocks, rhs = [], []
    for k, (i0, i1) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        aw, bw = _regression(t[i0:i1], u[i0:i1], y[i0:i1], m, n)
        tau = t[i0:i1] - t[i0]
        nuisance = np.zeros((i1 - i0, n * pieces))
        nuisance[:, k * n:(k + 1) * n] = np.vander(tau, n, increasing=True)
        blocks.append(np.hstack([aw, nuisance]))
        rhs.append(bw)
    theta_full = np.linalg.lstsq(np.vstack(blocks), np.concatenate(rhs), rcond=None)[0]
    np.testing.assert_allclose(theta_proj, theta_full[:m + n + 1], rtol=1e-7)


def test_a_window_need_not_start_at_rest():
    """A record cut out of a running experiment (not at rest at its start): the thesis's fit
    assumes rest and is biased; a given window length eliminates the initial conditions."""
    t, u, y = _record(40.0, noise=0.0, seed=5)
    keep = t >= 20.0 + 1e-9
    tc, uc, yc = t[keep] - t[keep][0], u[keep], y[keep]
    est = GolubevEstimator(0, 2, window=5.0).fit(tc, uc, yc)
    np.testing.assert_allclose(np.sort(-est.poles_.real), [5.0, 300.0], rtol=0.02)
    plain = GolubevEstimator(0, 2, window=None).fit(tc, uc, yc)
    err_plain = np.max(np.abs(np.sort(-plain.poles_.real) / [5.0, 300.0] - 1))
    assert err_plain > 0.05


@pytest.mark.parametrize("window", [-1.0, 0.0, float("nan"), "long", True])
def test_bad_window_is_refused(window):
    t, u, y = _record(5.0)
    with pytest.raises(HydroqftError, match="window must be"):
        GolubevEstimator(0, 2, window=window).fit(t, u, y)


def test_a_window_too_short_for_its_columns_is_refused():
    t, u, y = _record(5.0)
    with pytest.raises(HydroqftError, match="give a longer window"):
        GolubevEstimator(0, 2, window=0.05).fit(t, u, y)


def test_cli_identify_of_a_long_record_exits_0(tmp_path, capsys, long_record):
    t, u, y = long_record
    path = tmp_path / "long.csv"
    pd.DataFrame({"t": t, "volt": u, "force": y}).to_csv(path, index=False)
    args = ["identify", str(path), "--time", "t", "--input", "volt", "--output", "force",
            "--num-order", "0", "--den-order", "2", "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["acceptable"] and out["fit_percent"] > 99.5 and out["window_s"] > 0
    assert main([*args, "--window", "off"]) == 3
    assert json.loads(capsys.readouterr().out)["window_s"] is None
    assert main([*args, "--window", "-2 s"]) == 2
    assert "--window -2 s" in capsys.readouterr().err


def test_identify_refuses_records_over_its_sample_limit(tmp_path, capsys, monkeypatch):
    from hydroqft import budget

    monkeypatch.setitem(budget.LIMITS, "identify samples",
                        budget.Limit("identify samples", 1, 1000, "", None, "test"))
    t, u, y = _record(10.0)                   # 2000 samples
    path = tmp_path / "r.csv"
    pd.DataFrame({"t": t, "volt": u, "force": y}).to_csv(path, index=False)
    assert main(["identify", str(path), "--time", "t", "--input", "volt", "--output",
                 "force", "--num-order", "0", "--den-order", "2"]) == 2
    err = capsys.readouterr().err
    assert "2,000 samples, over the limit of 1,000 for identify" in err
