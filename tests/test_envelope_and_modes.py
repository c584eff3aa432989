"""What a scenario result carries for its figure (the Tu/Tl envelope, computed in sim),
and the Mode enum shared by the simulator, the metrics and the C export."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from scipy import signal

from hydroqft.controllers import get
from hydroqft.controllers.c_export import LoopDesign, export_c
from hydroqft.controllers.library import tracking_bounds
from hydroqft.controllers.modes import Mode
from hydroqft.sim.result import TrackingEnvelope
from hydroqft.sim.runner import run_scenario
from hydroqft.sim.scenario import load_scenario


@pytest.fixture(scope="module")
def fig420():
    return run_scenario(load_scenario("fig4.20"))


def _step(tf, t):
    """Step response by scipy's LTI simulation (an independent reference for hydroqft's
    TransferFunction.step)."""
    lti = signal.lti(np.asarray(tf.num_coeffs, float), np.asarray(tf.den_coeffs, float))
    _, y = signal.step(lti, T=t)
    return y


def test_mode_values_are_the_ints_of_the_kernels_and_the_c_export():
    assert [int(m) for m in (Mode.OPEN_LOOP, Mode.POSITION, Mode.FORCE)] == [-1, 1, 2]


def test_c_header_defines_the_mode_values(tmp_path):
    pos = LoopDesign(get("G_5.20"), get("F_5.21"))
    frc = LoopDesign(get("G_4.54"), get("F_4.55"))
    export_c(tmp_path, position=pos, force=frc)
    header = (tmp_path / "hqft_controllers.h").read_text()
    assert "#define HQFT_MODE_POSITION 1\n#define HQFT_MODE_FORCE 2\n" in header


def test_force_run_records_force_mode_and_contact_run_both(fig420):
    for _, res in fig420.results:
        assert np.all(res["mode"] == Mode.FORCE)
    contact = run_scenario(load_scenario("fig6.2"))
    _, res = contact.results[0]
    modes = set(np.unique(res["mode"]).tolist())
    assert modes == {float(Mode.POSITION), float(Mode.FORCE)}
    switch = contact.metrics["runs"][contact.results[0][0]]["switch_time"]
    assert switch == pytest.approx(float(res.t[np.argmax(res["mode"] == Mode.FORCE)]))


def test_scenario_result_carries_the_envelope(fig420):
    tu, tl = tracking_bounds()
    assert len(fig420.envelopes) == len(fig420.results) == 2
    for env, (label, res) in zip(fig420.envelopes, fig420.results, strict=True):
        assert isinstance(env, TrackingEnvelope)
        np.testing.assert_array_equal(env.t, res.t)
        # 1000 N step at t = 0: the scaled step responses of Tl and Tu (4.22)
        np.testing.assert_allclose(env.upper, 1000.0 * _step(tu, res.t), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(env.lower, 1000.0 * _step(tl, res.t), rtol=1e-6, atol=1e-6)
        assert not env.upper.flags.writeable
        m = fig420.metrics["runs"][label]
        assert m["envelope_above"] == max(0.0, float(np.max(res["f"] - env.upper)))
        assert m["envelope_below"] == max(0.0, float(np.max(env.lower - res["f"])))


def test_no_envelope_when_the_scenario_asks_for_none():
    result = run_scenario(load_scenario("table6.1"))
    assert result.envelopes == (None,) * len(result.results)


def test_scenario_plot_draws_the_carried_envelope(fig420):
    fig = fig420.plot()
    dotted = [ln for ln in fig.axes[0].lines if ln.get_linestyle() == ":"]
    assert len(dotted) == 2
    np.testing.assert_array_equal(dotted[1].get_ydata(), fig420.envelopes[0].upper)
    # into the caller's axes
    own = Figure()
    axes = own.subplots(2, 1)
    assert fig420.plot(ax=axes) is own
    assert axes[0].get_ylabel() == "force [N]" and axes[1].get_ylabel() == "control signal [V]"
    assert axes[0].get_title() == fig420.scenario.title
