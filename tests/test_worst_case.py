"""The worst-case search: seeded by a sweep, never better than it, global, parallel."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from hydroqft.cli import main
from hydroqft.errors import HydroqftError
from hydroqft.sim.closed_loop import simulate
from hydroqft.sim.runner import run_metrics_for
from hydroqft.sim.scenario import load_scenario
from hydroqft.sweep import LIMIT_RATIO, PassSpec, limit_ratios, run_sweep, worst_case

#: three parameters of Table 5.1 that move the position loop most (SI)
BOX = {"p_s": (3.447e6, 1.034e7), "tau": (0.02, 0.04), "d": (300.0, 500.0)}
SMALL = dict(generations=2, population=6, maxiter=12)


def _replay(name: str, params: dict[str, float]) -> dict:
    sc = load_scenario(name, overrides=params)
    return run_metrics_for(sc, simulate(sc.runs[0][1]))


@pytest.mark.parametrize("method", ["differential_evolution", "multistart"])
def test_worst_is_never_better_than_the_seeding_sweep(method):
    sweep = run_sweep("fig5.7", BOX, 16, "lhs", seed=3, progress=False).to_pandas()
    wc = worst_case("fig5.7", BOX, "overshoot_percent", start=sweep, method=method,
                    n_starts=2, **SMALL)
    top = float(sweep["overshoot_percent"].max())
    assert wc.value >= top and wc.sweep_worst == top
    assert wc.seed_samples == 16 and wc.starts == 2 and wc.method == method
    assert wc.evaluations > 0 and (wc.generations > 0) == (method == "differential_evolution")
    # the reported worst is what the rig gives at those parameters
    m = _replay("fig5.7", wc.parameters)
    assert m["overshoot_percent"] == wc.value
    assert wc.passed == PassSpec().passes(m)


def test_seed_samples_are_the_sweeps_lhs_points_and_workers_do_not_change_the_result():
    sweep = run_sweep("fig5.7", BOX, 12, "lhs", seed=5, progress=False).to_pandas()
    one = worst_case("fig5.7", BOX, "settling_time", seed_samples=12, seed=5, **SMALL)
    two = worst_case("fig5.7", BOX, "settling_time", seed_samples=12, seed=5, workers=2,
                     **SMALL)
    assert one.sweep_worst == float(sweep["settling_time"].max())
    assert one.value >= one.sweep_worst
    assert one.to_json() | {"wall_time_s": 0} == two.to_json() | {"wall_time_s": 0}
    # 12 seeding runs, a population of 6 per generation (first one included), polish
    assert one.evaluations >= 12 + 6 * (one.generations + 1)


def test_a_seeding_sample_beyond_the_search_stays_the_worst():
    """A table value that no evaluation reaches is kept: the search only replaces the
    worst by a larger value."""
    box = {"a": (0.0, 1.0), "b": (0.0, 1.0)}

    def f(v):
        return v["a"] + v["b"]          # at most 2 in the box

    table = pd.DataFrame({"sample": [7, 8], "a": [0.5, 0.2], "b": [0.5, 0.1],
                          "synthetic": [5.0, 0.3]})
    for method in ("differential_evolution", "multistart"):
        wc = worst_case(None, box, "synthetic", objective=f, start=table, method=method)
        assert wc.value == 5.0 and wc.found_by == "sweep sample 7"
        assert wc.parameters == {"a": 0.5, "b": 0.5}


def test_global_search_finds_a_peak_that_local_starts_miss():
    """A broad bump at the centre and a narrower, higher peak near a corner: Powell from
    the sweep's worst samples (all on the broad bump) stays there; differential
    evolution finds the peak (reference: Nelder-Mead started on it)."""
    from scipy.optimize import minimize

    box = {"a": (0.0, 1.0), "b": (0.0, 1.0), "c": (0.0, 1.0)}
    peak = np.array([0.85, 0.15, 0.8])

    def f(v):
        z = np.array([v["a"], v["b"], v["c"]])
        return float(np.exp(-4 * np.sum((z - 0.5) ** 2))
                     + 2.0 * np.exp(-np.sum((z - peak) ** 2) / 0.05))

    rng = np.random.default_rng(0)
    pts = 0.35 + 0.3 * rng.random((20, 3))          # a sweep that saw only the centre
    table = pd.DataFrame({"a": pts[:, 0], "b": pts[:, 1], "c": pts[:, 2]})
    table["synthetic"] = [f(dict(r)) for r in table.to_dict("records")]
    ref = -minimize(lambda z: -f(dict(zip("abc", z, strict=True))), peak,
                    method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12}).fun
    local = worst_case(None, box, "synthetic", objective=f, start=table, method="multistart")
    glob = worst_case(None, box, "synthetic", objective=f, start=table)
    assert local.value < 1.01 < 2.2 < ref
    assert glob.value == pytest.approx(ref, rel=1e-6)
    assert glob.generations == 15 and glob.found_by == "search"


def test_limit_ratio_is_above_one_exactly_where_a_sample_fails():
    spec = PassSpec(settling_time=0.78)       # tight: part of the samples fail
    table = run_sweep("fig5.7", BOX, 12, "lhs", seed=1, spec=spec, progress=False).to_pandas()
    r = limit_ratios(table, spec)
    assert 0 < int((~table["passed"]).sum()) < len(table)
    np.testing.assert_array_equal(r > 1.0, ~table["passed"].to_numpy())
    np.testing.assert_allclose(r, np.maximum.reduce([
        table["settling_time"] / 0.78, table["overshoot_percent"] / 5.0,
        table["steady_state_error"].abs() / (0.02 * table["target"].abs()),
        table["envelope_above"] / (0.02 * table["target"].abs()),
        table["envelope_below"] / (0.02 * table["target"].abs())]))
    wc = worst_case("fig5.7", BOX, LIMIT_RATIO, start=table, spec=spec, **SMALL)
    assert wc.value >= r.max() and wc.passed is False


def test_bad_input():
    with pytest.raises(HydroqftError, match="unknown method"):
        worst_case(None, {"a": (0, 1)}, "m", objective=lambda v: 0.0, method="annealing")
    with pytest.raises(HydroqftError, match="generations must be a positive integer"):
        worst_case(None, {"a": (0, 1)}, "m", objective=lambda v: 0.0, generations=0)
    with pytest.raises(HydroqftError, match="no metric 'nope'"):
        worst_case("fig5.7", BOX, "nope", **SMALL)


def test_cli_reports_method_evaluations_and_starts(capsys):
    assert main(["worst-case", "fig5.7", "--metric", "overshoot_percent", "--box", "5.1",
                 "--seed-samples", "8", "--generations", "1", "--maxiter", "5",
                 "--workers", "1", "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["method"] == "differential_evolution" and js["seed_samples"] == 8
    assert js["value"] >= js["sweep_worst"] and js["starts"] == 3
    assert js["evaluations"] >= 8 + 2 * 18 and isinstance(js["passed"], bool)


def test_cli_seeds_with_a_sweep_on_disk(tmp_path, capsys, monkeypatch):
    """The sweep's figures are built, not rendered (test_sweep.py renders them): the
    property is the table the search is seeded with."""
    from matplotlib.figure import Figure

    monkeypatch.setattr(Figure, "savefig", lambda fig, buf, **kwargs: buf.write(b"png"))
    out = tmp_path / "sw"
    assert main(["sweep", "fig5.7", "--box", "5.1", "--samples", "8", "--out", str(out),
                 "--json"]) == 0
    capsys.readouterr()
    table = pd.read_parquet(out / "results.parquet")
    assert main(["worst-case", "fig5.7", "--metric", "overshoot_percent", "--box", "5.1",
                 "--start", str(out / "results.parquet"), "--generations", "1",
                 "--maxiter", "5", "--workers", "1", "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    assert js["seed_samples"] == 8 and js["sweep_worst"] == table["overshoot_percent"].max()
    assert js["value"] >= js["sweep_worst"]


@pytest.mark.parametrize("argv, needle", [
    (["--start", "no_such_sweep.parquet"], "--start no_such_sweep.parquet: no such file"),
    (["--workers", "0"], "--workers 0 must be >= 1"),
    (["--generations", "0"], "generations must be a positive integer"),
    (["--seed-samples", "-1"], "seed_samples must be a non-negative integer"),
    (["--method", "annealing"], "invalid choice"),
])
def test_cli_bad_input_is_one_line(argv, needle, capsys):
    try:
        code = main(["worst-case", "fig5.7", "--metric", "overshoot_percent", *argv])
    except SystemExit as exc:       # argparse's own errors (a bad choice)
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hydroqft: error:") and needle in err[0]


def test_a_narrow_peak_between_grid_points_is_found_in_1d():
    """f(a) = exp(-((a - 0.37)/0.03)^2) + a/2 on [0, 1]: a 5-point grid sees only the slope
    (its worst is f(1) = 0.5 + ...); the search finds the peak near a = 0.37, checked
    against a brute-force scan of 10^6 + 1 points."""
    def f(v):
        return float(np.exp(-((v["a"] - 0.37) / 0.03) ** 2) + 0.5 * v["a"])

    grid = np.linspace(0.0, 1.0, 5)
    table = pd.DataFrame({"a": grid, "synthetic": [f({"a": x}) for x in grid]})
    wc = worst_case(None, {"a": (0.0, 1.0)}, "synthetic", objective=f, start=table)
    xs = np.linspace(0.0, 1.0, 1_000_001)
    ys = np.exp(-((xs - 0.37) / 0.03) ** 2) + 0.5 * xs
    assert table["synthetic"].max() < 0.51 and wc.sweep_worst == table["synthetic"].max()
    assert wc.found_by == "search" and wc.value > 2 * wc.sweep_worst
    assert wc.value == pytest.approx(ys.max(), abs=1e-8)
    assert wc.parameters["a"] == pytest.approx(xs[ys.argmax()], abs=1e-4)


def test_the_rig_search_beats_the_grid_and_a_dense_scan_in_1d():
    """Overshoot of fig5.7 (its own controllers) over the area gradient w of box 5.1
    alone: the search seeded with a 5-point grid finds a worse case than the grid and
    than a 101-point brute-force scan, and the rig gives that value when replayed."""
    from hydroqft.sweep import sample_metrics, sweep_box

    lo, hi = sweep_box("5.1")["w"].low, sweep_box("5.1")["w"].high
    sc = load_scenario("fig5.7")

    def overshoot(x):
        return sample_metrics(sc, {"w": float(x)})["overshoot_percent"]

    grid = np.linspace(lo, hi, 5)
    table = pd.DataFrame({"sample": range(5), "w": grid,
                          "overshoot_percent": [overshoot(x) for x in grid]})
    dense = max(overshoot(x) for x in np.linspace(lo, hi, 101))
    wc = worst_case(sc, {"w": (lo, hi)}, "overshoot_percent", start=table, generations=10,
                    maxiter=40)
    assert wc.value > table["overshoot_percent"].max() and wc.found_by == "search"
    assert wc.value >= dense - 1e-3
    assert overshoot(wc.parameters["w"]) == wc.value
