"""The test actuators of ``benchmarks/bench_commission.py`` (unlike the thesis rig, with a
hidden valve time constant, valve gain and environment stiffness): the logs made on the
true rig carry the rig's own rate, and the calibration stage of ``commission`` recovers
the hidden values from them (the full run, designs and the sweeps on the true actuator
are the benchmark's: docs/commissioning.md)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import capped_substeps

from hydroqft.ident.calibration.logs import read_log
from hydroqft.studies.commission import Stage, _calibrate, _check_inputs

_spec = importlib.util.spec_from_file_location(
    "bench_commission", Path(__file__).parents[1] / "benchmarks" / "bench_commission.py")
bench = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("bench_commission", bench)     # its dataclasses look it up there
_spec.loader.exec_module(bench)

WIDE = {"k_e": (1e4, 1e6), "tau": (2e-3, 0.1), "k_sp": (2e-5, 1e-3)}


@pytest.mark.parametrize("name", ["small1k"])
def test_calibration_recovers_the_hidden_values(name, tmp_path, monkeypatch):
    act = bench.ACTUATORS[name]
    (tmp_path / "stated.toml").write_text(bench._rig_toml(act.stated))
    logs = bench.make_logs(act.truth(), tmp_path / "logs", open_loop=act.open_loop)
    assert len(logs) == 10
    rec = read_log(logs[0])
    assert np.allclose(np.diff(rec.t), 1.0 / act.stated["f_samp"])   # the rig's own rate
    # the calibration's step doubling (issue 24) goes up to 1024 RK4 steps per sample on
    # these 1 kHz records and one fit then takes minutes: capped at 32 here (the benchmark
    # runs the default); the logs themselves are made at a converged step (make_logs)
    capped_substeps(monkeypatch, 32)     # at the start values and at the estimate
    # four of the ten logs, one of each kind and two force levels: the same recovery on a
    # smaller fit (13 s against 33 s, -n 0; k_e's interval [26, 58] kN/m against [23, 69]
    # from all ten, where the leave-out of pos30 was tried, rejected and stubbed out
    # here; on these four no record is misfitted, so this is commission's own path)
    logs = [logs[0], logs[2], logs[4], logs[7]]
    assert [p.stem for p in logs] == ["force500", "force1500", "pos20", "open0"]
    inp = _check_inputs(logs, tmp_path / "stated.toml", None, list(act.hidden), {},
                        {"samples": 1, "rounds": 1, "seed": 0, "workers": 1}, 1, WIDE)
    st = Stage("calibrate")
    res, rig = _calibrate(inp, st)
    for sym, truth in act.hidden.items():
        lo, hi = res.intervals[sym]
        stated = act.stated[sym]
        assert lo <= truth <= hi, (sym, truth, lo, hi)
        assert not lo <= stated <= hi            # the rig file's value is excluded
    assert rig.sample_rate == act.stated["f_samp"] == 1000.0
