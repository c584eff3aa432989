"""Parameter sweeps: samplers, batch runner (in-process, processes, dask), resume,
worst-case search, plots and bad input."""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from hydroqft.errors import HydroqftError
from hydroqft.params.uncertainty import load_box
from hydroqft.sim.closed_loop import simulate
from hydroqft.sim.runner import run_metrics_for
from hydroqft.sim.scenario import load_scenario
from hydroqft.sweep import (
    PassSpec,
    run_sweep,
    sample_box,
    summarize,
    sweep_main,
    worst_case,
)
from hydroqft.sweep.runner import flatten_metrics

BOX = {"k_e": (30e3, 100e3), "tau": (0.02, 0.04), "p_s": (3.5e6, 10.3e6)}


# ------------------------------------------------------------------ samplers
@pytest.mark.parametrize("method", ["random", "sobol", "lhs"])
def test_random_samplers_bounds_counts_reproducible(method):
    box = load_box("4.2")
    x, names = sample_box(box, 37, method, seed=3)
    assert names == box.symbols
    assert x.shape == (37, len(names))
    lo = np.array([box[s].low for s in names])
    hi = np.array([box[s].high for s in names])
    assert np.all(x >= lo) and np.all(x <= hi)
    y, _ = sample_box(box, 37, method, seed=3)
    np.testing.assert_array_equal(x, y)
    z, _ = sample_box(box, 37, method, seed=4)
    assert not np.array_equal(x, z)


def test_lhs_is_stratified():
    x, _ = sample_box(BOX, 10, "lhs", seed=0)
    lo, hi = BOX["k_e"]
    bins = np.floor((x[:, 0] - lo) / (hi - lo) * 10).astype(int).clip(0, 9)
    assert sorted(bins) == list(range(10))


def test_vertices_and_grid():
    x, names = sample_box(BOX, None, "vertices")
    assert x.shape == (2 ** 3, 3)
    assert len({tuple(r) for r in x}) == 8
    for j, n in enumerate(names):
        assert set(x[:, j]) == set(BOX[n])
    g, _ = sample_box(BOX, 4, "grid")
    assert g.shape == (4 ** 3, 3)
    assert g[:, 1].min() == BOX["tau"][0] and g[:, 1].max() == BOX["tau"][1]


def test_sweep_samples_the_normalized_box():
    """Sweeps sample [0, 1]^d and scale: lo + z (hi - lo), z on linspace(0, 1, n) (0.5 for
    one point) or the qmc/uniform draws; the same numbers as an independent construction."""
    from scipy.stats import qmc

    lo = np.array([b[0] for b in BOX.values()])
    hi = np.array([b[1] for b in BOX.values()])

    def scaled(z):
        return np.clip(lo + np.asarray(z) * (hi - lo), lo, hi)

    for n in (1, 2, 4):
        axis = [0.5] if n == 1 else np.linspace(0.0, 1.0, n)
        g, _ = sample_box(BOX, n, "grid")
        np.testing.assert_array_equal(g, scaled(list(itertools.product(axis, repeat=3))))
    v, _ = sample_box(BOX, None, "vertices")
    np.testing.assert_array_equal(v, scaled(list(itertools.product((0.0, 1.0), repeat=3))))
    x, _ = sample_box(BOX, 9, "random", seed=2)
    np.testing.assert_array_equal(x, scaled(np.random.default_rng(2).random((9, 3))))
    x, _ = sample_box(BOX, 6, "lhs", seed=5)
    np.testing.assert_array_equal(
        x, scaled(qmc.LatinHypercube(3, rng=np.random.default_rng(5)).random(6)))
    e, _ = sample_box(BOX, 3, "edges")
    assert e.shape == (8 + 3 * 4, 3)


@pytest.mark.parametrize("box,n,method,match", [
    ({"k_e": (2.0, 1.0)}, 5, "lhs", "reversed"),
    (BOX, 0, "lhs", "positive integer"),
    (BOX, -3, "random", "positive integer"),
    ({"no_such": (0.0, 1.0)}, 5, "lhs", "unknown parameter"),
    (BOX, 5, "halton", "unknown sampling method"),
    ({"k_e": (math.nan, 1.0)}, 5, "lhs", "not a finite"),
])
def test_sampler_bad_input(box, n, method, match):
    with pytest.raises(HydroqftError, match=match):
        sample_box(box, n, method)


def test_bad_input_of_the_runner(tmp_path):
    with pytest.raises(HydroqftError, match="reversed"):
        run_sweep("fig4.20", {"k_e": (2e5, 1e5)}, 4)
    with pytest.raises(HydroqftError, match="positive integer"):
        run_sweep("fig4.20", BOX, 0)
    with pytest.raises(HydroqftError, match="not in the box"):
        from hydroqft.sweep import sweep_box
        sweep_box(BOX, names=["k_e", "beta"])
    with pytest.raises(HydroqftError, match="resume"):
        run_sweep("fig4.20", BOX, 2, resume=True)


# --------------------------------------------------------------- batch runner
@pytest.fixture(scope="module")
def scenario():
    return load_scenario("fig4.20")


@pytest.fixture(scope="module")
def reference(scenario):
    """The in-process table of a 6-sample sweep (chunks of 2)."""
    return run_sweep(scenario, BOX, 6, "lhs", seed=5, chunk_size=2).to_pandas()


def test_batch_equals_single_runs(scenario, reference):
    _, setup = scenario.runs[0]
    values, names = sample_box(BOX, 6, "lhs", seed=5)
    assert list(reference["sample"]) == list(range(6))
    spec = PassSpec()
    for i, row in enumerate(values):
        overrides = dict(zip(names, row, strict=True))
        res = simulate(replace(setup, params=setup.params.with_overrides(**overrides)))
        m = run_metrics_for(scenario, res)
        m.pop("wall_time_s")
        flat = flatten_metrics(m)
        got = reference.iloc[i]
        for k, v in overrides.items():
            assert got[k] == v
        for k, v in flat.items():
            assert (math.isnan(v) and math.isnan(got[k])) or got[k] == v, k
        assert bool(got["passed"]) == spec.passes(m)
    # the same run replayed through load_scenario overrides
    replay = load_scenario("fig4.20", overrides=dict(zip(names, values[0], strict=True)))
    m0 = run_metrics_for(replay, simulate(replay.runs[0][1]))
    assert m0["settling_time"] == reference.loc[0, "settling_time"]


def test_spec_is_configurable(reference):
    strict = PassSpec(settling_time=0.1)
    m = {"settling_time": 0.5, "overshoot_percent": 1.0, "target": 1000.0,
         "steady_state_error": 1.0}
    assert PassSpec().passes(m) and not strict.passes(m)
    assert strict.failures(m) == ["settling_time"]
    assert not PassSpec().passes({**m, "steady_state_error": 30.0})
    assert not PassSpec().passes({**m, "envelope_above": 25.0})
    assert not PassSpec().passes({**m, "rebounds": 1})
    assert not PassSpec().passes({**m, "settling_time": None})
    s = summarize(reference, names=list(BOX))
    assert s["samples"] == 6 and 0 <= s["passed"] <= 6
    worst = reference["settling_time"].max()
    assert s["worst"]["value"] == worst
    assert set(s["worst"]["parameters"]) == set(BOX)


def test_process_pool_and_resume(scenario, reference, tmp_path):
    out = tmp_path / "sweep"
    full = run_sweep(scenario, BOX, 6, "lhs", seed=5, chunk_size=2, workers=2,
                     out_dir=out).to_pandas()
    pd.testing.assert_frame_equal(full, reference)
    chunks = sorted(out.glob("chunk-*.parquet"))
    assert [c.name for c in chunks] == ["chunk-00000.parquet", "chunk-00001.parquet",
                                        "chunk-00002.parquet"]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), reference)
    # already a sweep there: refuse to mix without resume
    with pytest.raises(HydroqftError, match="resume"):
        run_sweep(scenario, BOX, 6, "lhs", seed=5, chunk_size=2, out_dir=out)
    # a different sweep cannot be resumed into it
    with pytest.raises(HydroqftError, match="different sweep"):
        run_sweep(scenario, BOX, 6, "lhs", seed=6, chunk_size=2, out_dir=out, resume=True)
    # "interrupt": the last chunk never made it to disk
    chunks[-1].unlink()
    kept = {c.name: c.stat().st_mtime_ns for c in chunks[:-1]}
    payload = sweep_main(scenario, 6, "lhs", 5, 1, None, out, True, True, box=BOX,
                         chunk_size=2).to_json()
    assert payload["computed_chunks"] == 1 and payload["resumed_chunks"] == 2
    assert {c.name: c.stat().st_mtime_ns for c in chunks[:-1]} == kept
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), reference)
    assert payload["samples"] == 6
    assert payload["pass_rate"] == payload["passed"] / 6
    assert str(out / "summary.json") in payload["files"]


def test_sweep_result_carries_the_table_summary_and_plots(scenario, reference, tmp_path):
    import dataclasses
    import json

    from hydroqft.sweep import SweepResult

    out = tmp_path / "sr"
    res = sweep_main(scenario, 6, "lhs", 5, 1, None, out, False, True, box=BOX, chunk_size=2,
                     metric="overshoot_percent", plots=True)
    assert isinstance(res, SweepResult) and res.names == tuple(BOX)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.metric = "settling_time"
    # to_pandas: the table on disk (results.parquet), and a copy
    pd.testing.assert_frame_equal(res.to_pandas(), pd.read_parquet(out / "results.parquet"))
    pd.testing.assert_frame_equal(res.to_pandas(), reference)
    copy = res.to_pandas()
    copy.loc[0, "k_e"] = -1.0
    assert res.table.loc[0, "k_e"] == reference.loc[0, "k_e"]
    # to_json: summary.json less the wall time; the worst sample by the chosen metric
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(res.to_json()))
    worst = reference["overshoot_percent"].idxmax()
    assert res.summary()["worst"]["sample"] == int(reference.loc[worst, "sample"])
    assert res.summary()["worst"]["value"] == reference.loc[worst, "overshoot_percent"]
    assert res.summary()["passed"] == int(reference["passed"].sum())
    assert {str(out / n) for n in ("histograms.png", "pass_fail.png", "summary.json")} \
        <= set(res.files)
    # and the CSV table that reproduce writes of it reads back as the same numbers
    from hydroqft._io import atomic_write_csv

    atomic_write_csv(tmp_path / "sweep.csv", res.to_pandas())
    back = pd.read_csv(tmp_path / "sweep.csv", keep_default_na=False, na_values=[""])
    numeric = [c for c in reference.columns if c not in ("failed", "error")]
    pd.testing.assert_frame_equal(back[numeric], reference[numeric], check_dtype=False)
    fig = res.plot("metric_vs_parameters")
    ax = fig.axes[0]
    xs = np.concatenate([c.get_offsets()[:, 0] for c in ax.collections])
    assert sorted(xs) == sorted(reference[list(BOX)[0]])
    with pytest.raises(HydroqftError, match="unknown sweep plot"):
        res.plot("bogus")


def test_process_pool_resubmits_a_chunk_whose_worker_died(scenario, reference, tmp_path,
                                                          monkeypatch, capsys):
    import os
    import sys
    import threading

    import hydroqft.sweep.runner as R

    if sys.platform != "linux" or threading.active_count() != 1:
        pytest.skip("needs fork workers (which inherit the patched sample function)")
    marker = tmp_path / "died-once"
    real = R.batch_metrics

    def dies_once(scen, rows, **kw):
        if any(r["k_e"] == reference.loc[3, "k_e"] for r in rows) and not marker.exists():
            marker.write_text("x")
            os._exit(3)  # the worker process dies mid-chunk
        return real(scen, rows, **kw)

    monkeypatch.setattr(R, "batch_metrics", dies_once)
    table = run_sweep(scenario, BOX, 6, "lhs", seed=5, chunk_size=2, workers=2,
                      progress=True).to_pandas()
    assert marker.exists()
    pd.testing.assert_frame_equal(table, reference)
    assert "run" in capsys.readouterr().err  # the tqdm bar


#: a sweep whose first worker dies holding numba's thread-pool start lock; the checks run
#: in a fresh interpreter (fork workers need a process without other threads)
_DIES_HOLDING_NUMBA_LOCK = r"""
import os, sys
from pathlib import Path
import hydroqft.sweep.runner as R
from numba.np.ufunc import parallel
from hydroqft.sweep import run_sweep

BOX = {"k_e": (30e3, 100e3), "tau": (0.02, 0.04), "p_s": (3.5e6, 10.3e6)}
reference = run_sweep("fig4.20", BOX, 6, "lhs", seed=5, chunk_size=2).to_pandas()
marker = Path(sys.argv[1])
real = R.batch_metrics

def dies_holding_the_lock(scen, rows, **kw):
    if not marker.exists():
        marker.write_text("x")
        if parallel._backend_init_process_lock is None:
            parallel._set_init_process_lock()
        parallel._backend_init_process_lock.acquire()   # as inside get_num_threads
        os._exit(3)                                      # killed there
    return real(scen, rows, **kw)

R.batch_metrics = dies_holding_the_lock
table = run_sweep("fig4.20", BOX, 6, "lhs", seed=5, chunk_size=2, workers=2,
                  progress=False).to_pandas()
print("died", marker.exists(), "same", table.equals(reference))
"""


def test_a_worker_killed_inside_numbas_pool_start_does_not_hang_the_sweep(tmp_path):
    """numba guards the start of its thread pool with one multiprocessing lock for the
    whole process tree; a worker killed while holding it (a pool breaking while a
    sibling starts numba, a worker out of memory) used to leave every later worker
    blocked in it for good: a CI run hung in the test above, the resubmitted chunk's
    workers waiting there.  Each forked worker now has its own lock
    (hydroqft._safety.own_numba_init_lock): the chunk is resubmitted and the table is
    the in-process one."""
    import subprocess
    import sys

    try:
        out = subprocess.run([sys.executable, "-c", _DIES_HOLDING_NUMBA_LOCK,
                              str(tmp_path / "died")], capture_output=True, text=True,
                             timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail("the sweep hung after its worker died holding numba's lock")
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.splitlines()[-1] == "died True same True"


def test_dask_local_cluster_matches(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        table = run_sweep("fig4.20", BOX, 6, "lhs", seed=5, chunk_size=2,
                          scheduler=cluster.scheduler_address,
                          out_dir=tmp_path / "d").to_pandas()
    pd.testing.assert_frame_equal(table, reference)


def test_unreachable_scheduler_fails_fast(tmp_path, monkeypatch):
    """The connection gives up after the runner's timeout (5 s; 0.5 s here: the property
    is that the timeout is the one used and nothing is written)."""
    import hydroqft.sweep.runner as runner

    monkeypatch.setattr(runner, "SCHEDULER_TIMEOUT_S", 0.5)
    out = tmp_path / "never"
    t0 = time.perf_counter()
    with pytest.raises(HydroqftError, match=r"cannot reach dask scheduler .* 0\.5 s"):
        run_sweep("fig4.20", BOX, 4, scheduler="tcp://127.0.0.1:1", out_dir=out)
    assert time.perf_counter() - t0 < 5
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- worst case
def test_worst_case_finds_planted_corner():
    box = {"a": (0.0, 2.0), "b": (-1.0, 1.0), "c": (10.0, 20.0)}
    corner = {"a": 2.0, "b": -1.0, "c": 20.0}

    def f(v):  # largest at the corner (a high, b low, c high), with a decoy interior bump
        z = [(v["a"] - 0) / 2, (1 - v["b"]) / 2, (v["c"] - 10) / 10]
        return sum(zi ** 2 for zi in z) + 0.3 * math.exp(-50 * sum((zi - 0.3) ** 2 for zi in z))

    wc = worst_case(None, box, "synthetic", objective=f, n_starts=3, maxiter=300)
    for k, v in corner.items():
        assert wc.parameters[k] == pytest.approx(v, abs=1e-3 * (box[k][1] - box[k][0]))
    assert wc.value == pytest.approx(3.0, abs=1e-3)
    assert wc.as_overrides() == wc.parameters
    # start from a "sweep" table: its worst rows seed the search
    table = pd.DataFrame({"sample": [0, 1], "a": [0.1, 1.9], "b": [0.0, -0.9],
                          "c": [11.0, 19.0], "synthetic": [0.0, 2.5]})
    wc2 = worst_case(None, box, "synthetic", objective=f, start=table, n_starts=1)
    assert wc2.value == pytest.approx(3.0, abs=1e-3)


def test_worst_case_on_the_rig_replays(reference):
    box = {"tau": BOX["tau"]}
    wc = worst_case("fig4.20", box, "settling_time", n_starts=1, maxiter=8)
    assert BOX["tau"][0] <= wc.parameters["tau"] <= BOX["tau"][1]
    replay = load_scenario("fig4.20", overrides=wc.as_overrides())
    m = run_metrics_for(replay, simulate(replay.runs[0][1]))
    assert m["settling_time"] == wc.value
    with pytest.raises(HydroqftError, match="not in the box|unknown parameter"):
        worst_case("fig4.20", {"nope": (0, 1)}, "settling_time")


# --------------------------------------------------------------------- plots
def test_plots(reference):
    from hydroqft.plotting.sweep import (
        plot_histograms,
        plot_metric_vs_parameters,
        plot_pass_fail_map,
    )
    from hydroqft.sweep.influence import influence

    names = list(BOX)
    inf = influence(reference, "settling_time", names)
    assert list(inf.index) != [] and inf.is_monotonic_decreasing
    top = inf.index[:2]
    for fig in (plot_histograms(reference, ["settling_time", "overshoot_percent"]),
                plot_metric_vs_parameters(reference, "settling_time", names),
                plot_pass_fail_map(reference, top, metric="settling_time")):
        fig.canvas.draw()


def test_grid_of_one_is_the_midpoint():
    g, _ = sample_box(BOX, 1, "grid")
    assert g.tolist() == [[(lo + hi) / 2 for lo, hi in BOX.values()]]


def test_supply_pressure_time_variation_in_a_sweep():
    """The pseudo-parameter p_s_drop ramps the supply down during each run."""
    from hydroqft.sweep import run_sweep, sample_metrics

    box = {"p_s_drop": (0.0, 0.5), "k_e": (3e4, 1e5)}
    df = run_sweep("fig4.20", box, 4, "lhs", seed=5).to_pandas()
    assert list(df["p_s_drop"].between(0.0, 0.5)) == [True] * 4
    one = sample_metrics("fig4.20", {"p_s_drop": 0.5, "k_e": 7e4})
    none = sample_metrics("fig4.20", {"p_s_drop": 0.0, "k_e": 7e4})
    assert one["settling_time"] is not None and none["settling_time"] is not None
    import pytest as _pytest

    from hydroqft.errors import HydroqftError

    with _pytest.raises(HydroqftError, match="p_s_drop"):
        run_sweep("fig4.20", {"p_s_drop": (0.0, 1.5)}, 2, "random")
