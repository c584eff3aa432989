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
    # runs the default); the logs themselves are made at the rig's automatic count
    capped_substeps(monkeypatch, 32)     # at the start values and at the estimate
    # on these logs the leave-out of a misfitted record (pos30, chi-square 2.6 per sample)
    # is tried and rejected (the refit without it does not lower the other records' by
    # MISFIT_GAIN), so the result is the full fit's, bit for bit; the rejected
    # refit is a second global stage (35 of the 70 s here), skipped. The leave-out itself
    # is tests/test_calibrate_leave_out.py's.
    from hydroqft.ident.calibration import estimator

    monkeypatch.setattr(estimator, "_leave_out_misfits",
                        lambda problem, z, n, stage, s: (problem, z, n, stage, None))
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
