"""Issue 13: `identify` reports unstable, ill-conditioned and poor fits (warning, exit 3,
flags in the JSON) and checks a joint fit of several records against each alone."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import signal
from scipy.integrate import cumulative_trapezoid

from hydroqft.cli import main
from hydroqft.errors import HydroqftError
from hydroqft.ident.golubev import MAX_CONDITION, GolubevEstimator

ARGS = ["--time", "t", "--input", "volt", "--output", "force"]


def _record(gain=1.6e5, p1=0.03, p2=33.0, n=2001):
    t = np.linspace(0.0, 2.0, n)
    u = np.minimum(t / 0.2, 1.0)
    _, y, _ = signal.lsim(([gain], np.polymul([1, p1], [1, p2])), u, t)
    return t, u, y


def _csv(path, *records):
    frames = [pd.DataFrame({"t": t, "volt": u, "force": y, "run": i})
              for i, (t, u, y) in enumerate(records)]
    pd.concat(frames).to_csv(path, index=False)
    return str(path)


def _twins():
    """Two near-identical noisy records of one plant (the second 0.1 % stronger)."""
    rng = np.random.default_rng(0)
    t, u, y = _record()
    return [(t, u, y + rng.normal(0, 1, y.size)),
            (t, u, 1.001 * y + rng.normal(0, 1, y.size))]


def test_good_fit_is_acceptable_and_its_checks_are_independent():
    t, u, y = _record()
    est = GolubevEstimator(0, 2).fit(t, u, y)
    assert est.acceptable_ and est.quality_issues_ == [] and est.stable_
    np.testing.assert_allclose(np.sort(est.poles_.real), [-33.0, -0.03], rtol=1e-3)
    # the regression of (4.32)-(4.35) for P = p0, Q = s^2 + q1 s + q0, built here:
    # y = -q1 Iy - q0 IIy + p0 IIu with I the running integral from 0
    iy = cumulative_trapezoid(y, t, initial=0.0)
    iiy = cumulative_trapezoid(iy, t, initial=0.0)
    iiu = cumulative_trapezoid(cumulative_trapezoid(u, t, initial=0.0), t, initial=0.0)
    a = np.column_stack([-iy, -iiy, iiu])
    assert est.condition_number_ == pytest.approx(np.linalg.cond(a / np.linalg.norm(a, axis=0)),
                                                  rel=1e-6)
    assert est.condition_number_ < 1e3
    np.testing.assert_array_equal(est.separate_fit_percents_, est.fit_percents_)


def test_unstable_fit_of_two_near_identical_records(tmp_path, capsys):
    """The thesis's fit (``window=None``, ``--window off``) of an over-parameterized model to
    two near-twins is unstable, and says so (the default then tries windowed fits)."""
    est = GolubevEstimator(1, 3, window=None).fit_many(_twins())
    assert not est.stable_ and not est.acceptable_
    assert np.max(est.poles_.real) > 1.0                     # a right-half-plane pole
    assert any("unstable" in s for s in est.quality_issues_)
    path = _csv(tmp_path / "twins.csv", *_twins())
    argv = ["identify", path, *ARGS, "--record", "run", "--num-order", "1", "--den-order", "3",
            "--window", "off", "--json"]
    assert main(argv) == 3
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["stable"] is False and out["acceptable"] is False
    assert cap.err.startswith("hydroqft: warning: poor fit: the model is unstable")
    assert cap.err.count("\n") == 1 and "--allow-poor-fit" in cap.err
    assert main([*argv, "--allow-poor-fit"]) == 0
    assert json.loads(capsys.readouterr().out)["acceptable"] is False


def test_den_order_50_is_ill_conditioned(tmp_path, capsys):
    t, u, y = _record()
    est = GolubevEstimator(0, 50).fit(t, u, y)
    assert est.condition_number_ > 1e6 * MAX_CONDITION
    assert est.fit_percent_ < 0 and not est.acceptable_
    issues = " ".join(est.quality_issues_)
    assert "ill-conditioned" in issues and "below the threshold 80 %" in issues
    path = _csv(tmp_path / "one.csv", (t, u, y))
    assert main(["identify", path, *ARGS, "--num-order", "0", "--den-order", "50",
                 "--json"]) == 3
    out = json.loads(capsys.readouterr().out)
    assert out["condition_number"] > MAX_CONDITION and out["acceptable"] is False
    assert out["fit_percent"] < 0


def test_a_1e308_cell_is_refused(tmp_path, capsys):
    t, u, y = _record()
    y = y.copy()
    y[100] = 1e308
    with pytest.raises(HydroqftError, match="overflow"):
        GolubevEstimator(0, 2).fit(t, u, y)
    path = _csv(tmp_path / "big.csv", (t, u, y))
    assert main(["identify", path, *ARGS, "--num-order", "0", "--den-order", "2"]) == 2
    err = capsys.readouterr().err
    assert "overflow" in err and "1e+308" in err and err.count("\n") == 1


def test_joint_fit_checked_against_each_record_alone(tmp_path, capsys):
    a, b = _record(), _record(gain=0.8e5)           # two plants, not one
    est = GolubevEstimator(0, 2, min_fit_percent=-1e9).fit_many([a, b])
    separate = est.separate_fit_percents_
    for rec, fit in zip((a, b), separate, strict=True):
        assert fit == pytest.approx(GolubevEstimator(0, 2).fit(*rec).fit_percent_, abs=1e-9)
    assert np.all(separate > 99.9) and est.fit_percent_ < np.median(separate) - 10
    assert not est.joint_consistent_
    assert any("do not share one model" in s for s in est.quality_issues_)
    # the same plant in two records of different length: consistent
    same = GolubevEstimator(0, 2).fit_many([a, _record(n=1501)])
    assert same.joint_consistent_ and same.acceptable_
    path = _csv(tmp_path / "two.csv", a, b)
    assert main(["identify", path, *ARGS, "--record", "run", "--num-order", "0",
                 "--den-order", "2", "--json"]) == 3
    out = json.loads(capsys.readouterr().out)
    assert out["joint_consistent"] is False
    assert out["separate_fit_percent_per_record"] == pytest.approx(list(separate))
    assert len(out["fit_percent_per_record"]) == 2


def test_fit_threshold_is_adjustable(tmp_path, capsys):
    t = np.linspace(0.0, 2.0, 2001)
    u = np.minimum(t / 0.2, 1.0)
    _, y, _ = signal.lsim(([50.0], [1.0, 5.0]), u, t)
    y = y + np.random.default_rng(1).normal(0.0, 0.05 * np.std(y), y.size)
    est = GolubevEstimator(0, 1).fit(t, u, y)        # measurement noise: ~95 %
    assert 90 < est.fit_percent_ < 99 and est.acceptable_
    path = _csv(tmp_path / "one.csv", (t, u, y))
    argv = ["identify", path, *ARGS, "--num-order", "0", "--den-order", "1"]
    assert main(argv) == 0
    capsys.readouterr()
    assert main([*argv, "--min-fit", "99"]) == 3
    assert "below the threshold 99 %" in capsys.readouterr().err


@pytest.mark.parametrize("seed", range(6))
def test_a_fitted_integrator_counts_as_stable(seed):
    t = np.linspace(0.0, 2.0, 2001)
    u = np.minimum(t / 0.2, 1.0)
    _, y, _ = signal.lsim(([500.0], [1.0, 33.0, 0.0]), u, t)      # position: 500/(s(s+33))
    y = y + np.random.default_rng(seed).normal(0.0, 0.01 * np.std(y), y.size)
    est = GolubevEstimator(0, 2).fit(t, u, y)
    slow = est.poles_[np.argmin(np.abs(est.poles_))]
    assert abs(slow) < 5e-3                                       # the integrator, near 0
    assert est.stable_ and est.acceptable_, est.quality_issues_
