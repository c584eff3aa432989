"""``virtual_log``: a log recorded on the virtual rig, at the rig's own rate, equal to
simulating the record's setup directly and sampling the channel at the log's times."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.errors import HydroqftError
from hydroqft.ident import CalibrationRecord
from hydroqft.ident.calibration.runs import record_setup, virtual_log
from hydroqft.sim.closed_loop import simulate


def test_virtual_log_is_the_rig_sampled_at_its_rate():
    truth = ActuatorParameters.default().with_overrides(f_samp=500.0, sigma_f=5.0)
    rec = virtual_log(truth, "f", "force_step", 1.5, ["f"], seed=3, set_point=800.0,
                      controller="force-nonlinear")
    assert rec.t.size == 751 and np.allclose(np.diff(rec.t), 1 / 500)
    t = np.arange(751) / 500.0
    stub = CalibrationRecord("f", "force_step", t, {"f": 0 * t}, set_point=800.0,
                             controller="force-nonlinear")
    res = simulate(record_setup(stub, truth, seed=3))
    assert np.array_equal(rec.signals["f"], np.interp(t, res.t, res["f_meas"]))
    assert 700 < rec.signals["f"][-1] < 900          # it does step to about 800 N
    with pytest.raises(HydroqftError, match="needs volts"):
        virtual_log(truth, "o", "open_loop", 0.2, ["x"], contact="none")


def test_a_logged_u_record_is_the_closed_loop_run_with_its_input():
    truth = ActuatorParameters.default().with_overrides(sigma_f=5.0)
    kw = dict(set_point=800.0, controller="force-nonlinear")
    loop = virtual_log(truth, "f", "force_step", 1.0, ["f", "u"], seed=3, **kw)
    rec = virtual_log(truth, "f", "force_step", 1.0, ["f", "u"], seed=3, drive="logged_u",
                      **kw)
    assert rec.drive == "logged_u" and loop.drive == "controller"
    for c in ("f", "u"):               # the same run of the loop logged, not a replay of 0 V
        assert np.array_equal(rec.signals[c], loop.signals[c])
    assert np.ptp(rec.signals["u"]) > 0.1
