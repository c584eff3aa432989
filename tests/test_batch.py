"""The batched rig kernel (hydroqft.sim.batch) against the single-run kernel: every
channel of every run bit-identical (==), whatever the mix of runs in the batch, the
thread count or the errors of other runs; sweeps and the worst-case search through it
give the tables of one-run-at-a-time evaluation."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hydroqft.sim.batch import simulate_batch
from hydroqft.sim.closed_loop import simulate
from hydroqft.sim.cost import BudgetError
from hydroqft.sim.profiles import Profile
from hydroqft.sim.scenario import load_scenario
from hydroqft.sweep.runner import (
    batch_metrics,
    flatten_metrics,
    sample_metrics,
)


def _short(name: str, duration: float, run: int = 0):
    return replace(load_scenario(name).runs[run][1], duration=duration)


@pytest.fixture(scope="module")
def mixed_setups():
    """Runs that exercise every per-run state: force steps at several stiffnesses and
    supply pressures (stick-slip, saturation), one with a supply that drops during the
    run (its own supply table), a position run, contact runs that switch mode (lumped
    and full contact, third-order valve), an open-loop run, a fixed-step run."""
    force = _short("fig4.20", 1.0)
    p = force.params
    runs = [replace(force, params=p.with_overrides(k_e=ke, p_s=ps))
            for ke, ps in ((1e4, 7e6), (6e4, 5e6), (1.2e5, 3e6), (3.5e4, 2e6))]
    runs.append(replace(force, supply="profile", supply_profile=Profile(
        [0.0, 1.0], [p.supply_pressure, 0.5 * p.supply_pressure])))
    runs.append(replace(force, seed=3, params=p.with_overrides(k_e=9e4)))
    runs.append(replace(force, substeps=4))
    runs.append(_short("fig5.7", 0.8))
    runs += [_short("fig6.2", 1.2, i) for i in range(3)]
    runs.append(_short("fig2.4", 0.3, 2))
    return runs


def _assert_identical(a, b) -> None:
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name, strict=True)
    assert a.switches == b.switches


def test_every_run_is_bit_identical_to_the_single_run_kernel(mixed_setups):
    single = [simulate(s) for s in mixed_setups]
    assert any(r.switches > 0 for r in single)             # contact runs switched
    assert any(np.any(r["stuck"] > 0) for r in single)     # and something stuck
    for threads in (None, 1):
        batch = simulate_batch(mixed_setups, threads=threads)
        assert len(batch) == len(single)
        for a, b in zip(single, batch, strict=True):
            _assert_identical(a, b)


def test_a_failing_run_fails_alone(mixed_setups):
    good = mixed_setups[0]
    long = replace(good, duration=50.0)
    res = simulate_batch([good, long, good], max_steps=2e5)
    assert isinstance(res[1], BudgetError)
    with pytest.raises(BudgetError):
        simulate(long, max_steps=2e5)
    _assert_identical(res[0], simulate(good))
    _assert_identical(res[2], res[0])


def test_batch_metrics_equal_sample_metrics():
    rows = [{"k_e": 2e4, "p_s": 6e6}, {"k_e": 1.1e5, "beta": 5e8},
            {"k_e": 5e4, "p_s_drop": 0.3}, {"k_e": -1.0}]
    got = batch_metrics("fig4.20", rows)
    for row, m in zip(rows[:3], got[:3], strict=True):
        ref = flatten_metrics(sample_metrics("fig4.20", row))
        flat = flatten_metrics(m)
        assert flat.keys() == ref.keys()
        for k, v in ref.items():
            assert (math.isnan(v) and math.isnan(flat[k])) or flat[k] == v, k
    assert isinstance(got[3], Exception)       # a negative stiffness is refused alone
    with pytest.raises(type(got[3])):
        sample_metrics("fig4.20", rows[3])


def test_worst_case_batches_give_the_one_by_one_values():
    from hydroqft.sweep.spec import PassSpec
    from hydroqft.sweep.worst import LIMIT_RATIO, _batch_values, _Job, _value

    sc = load_scenario("fig4.20")
    sc = replace(sc, runs=((sc.runs[0][0], replace(sc.runs[0][1], duration=1.0)),))
    for metric in (LIMIT_RATIO, "overshoot_percent"):
        job = _Job(sc, metric, PassSpec(), ("k_e", "p_s"))
        rows = [{"k_e": ke, "p_s": ps} for ke, ps in ((1e4, 7e6), (1.2e5, 3e6), (5e4, 5e6))]
        assert _batch_values(job, rows) == [_value(job, r) for r in rows]


def test_a_batch_larger_than_one_call_is_split_and_unchanged(mixed_setups, monkeypatch):
    import hydroqft.sim.batch as B

    force = mixed_setups[:5]
    n = force[0].n_samples
    assert B.runs_per_call(n) == min(B.MAX_BATCH_RUNS, B.MAX_BATCH_BYTES // (8 * 23 * n))
    monkeypatch.setattr(B, "MAX_BATCH_BYTES", 2 * 8 * 23 * n)     # two runs per call
    assert B.runs_per_call(n) == 2 and B.runs_per_call(10 * n) == 1
    for a, b in zip(force, simulate_batch(force), strict=True):
        _assert_identical(simulate(a), b)
