"""`hydroqft identify`: Golubev fit of user CSV logs from the command line."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import signal

from hydroqft.cli import main


def _record(path, gain=1.6e5, p1=0.03, p2=33.0, n=2001, rec=None):
    t = np.linspace(0.0, 2.0, n)
    u = np.minimum(t / 0.2, 1.0)
    _, y, _ = signal.lsim(([gain], np.polymul([1, p1], [1, p2])), u, t)
    df = pd.DataFrame({"t": t, "volt": u, "force": y})
    if rec is not None:
        df["run"] = rec
    return df


def test_identify_recovers_the_thesis_force_plant_shape(tmp_path, capsys):
    path = tmp_path / "rec.csv"
    _record(path).to_csv(path, index=False)
    assert main(["identify", str(path), "--time", "t", "--input", "volt", "--output", "force",
                 "--num-order", "0", "--den-order", "2", "--json",
                 "--out", str(tmp_path / "o")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["den"][0] == 1.0
    assert out["num"] == pytest.approx([1.6e5], rel=1e-4)
    assert out["den"] == pytest.approx([1.0, 33.03, 0.99], rel=1e-4)
    assert out["fit_percent"] > 99.9 and out["residual"] < 1e-5
    assert (tmp_path / "o" / "identify.png").exists()


def test_identify_joint_fit_over_a_record_column(tmp_path, capsys):
    df = pd.concat([_record(None, rec="a"), _record(None, rec="b", n=1501)])
    path = tmp_path / "logs.csv"
    df.to_csv(path, index=False)
    assert main(["identify", str(path), "--time", "t", "--input", "volt", "--output", "force",
                 "--record", "run", "--num-order", "0", "--den-order", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["records"] == 2
    assert out["num"] == pytest.approx([1.6e5], rel=1e-3)


@pytest.mark.parametrize("mutate, message", [
    (lambda df: df.assign(force=df["force"].where(df.index != 10, np.nan)), "NaN"),
    (lambda df: df.assign(volt=1.0), "input"),
    (lambda df: df.iloc[::-1], "increasing"),
    (lambda df: df.iloc[:5], "samples"),
])
def test_identify_bad_data_exit_2(tmp_path, capsys, mutate, message):
    path = tmp_path / "bad.csv"
    mutate(_record(None)).to_csv(path, index=False)
    code = main(["identify", str(path), "--time", "t", "--input", "volt", "--output", "force",
                 "--num-order", "0", "--den-order", "2"])
    err = capsys.readouterr().err
    assert code == 2 and message.lower() in err.lower() and len(err.strip().splitlines()) == 1


def test_identify_missing_column_and_file(tmp_path, capsys):
    path = tmp_path / "rec.csv"
    _record(None).to_csv(path, index=False)
    assert main(["identify", str(path), "--input", "volt", "--output", "nope",
                 "--num-order", "0", "--den-order", "2"]) == 2
    assert "no column(s) nope" in capsys.readouterr().err
    assert main(["identify", str(tmp_path / "none.csv"), "--input", "a", "--output", "b",
                 "--num-order", "0", "--den-order", "1"]) == 2
    assert "not found" in capsys.readouterr().err


def test_identification_plot_draws_the_predicted_arrays():
    """plotting computes nothing: it draws (name, t, y, y_fit) as given, and reads only the
    records it draws from a lazy iterable."""
    from hydroqft.ident import GolubevEstimator
    from hydroqft.plotting.ident import plot_identification

    df = _record(None)
    t, u, y = (df[c].to_numpy() for c in ("t", "volt", "force"))
    est = GolubevEstimator(0, 2).fit(t, u, y)
    calls = []

    def records():
        for k in range(10):
            calls.append(k)
            yield f"r{k}", t, y, est.predict(t, u)

    fig = plot_identification(records(), max_records=2)
    assert calls == [0, 1] and len(fig.axes) == 2
    measured, fitted = fig.axes[0].get_lines()
    np.testing.assert_array_equal(measured.get_ydata(), y)
    np.testing.assert_array_equal(fitted.get_ydata(), est.predict(t, u))
    assert np.max(np.abs(fitted.get_ydata() - y)) < 1e-4 * np.max(np.abs(y))
