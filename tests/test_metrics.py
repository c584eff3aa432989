import math

import numpy as np
import pytest

from hydroqft.lti import TransferFunction, normalized
from hydroqft.sim.metrics import (
    envelope_violation,
    segment_metrics,
    step_metrics,
    tracking_envelope,
)

TAU = 0.25
DT = 1e-3


def first_order(t, tau=TAU, y0=0.0, r=1.0, t0=0.0):
    tt = np.clip(t - t0, 0, None)
    return y0 + (r - y0) * (1 - np.exp(-tt / tau))


def second_order(t, zeta, wn, y0=0.0, r=1.0):
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    u = 1 - np.exp(-zeta * wn * t) / math.sqrt(1 - zeta**2) * np.sin(wd * t + phi)
    return y0 + (r - y0) * u


def test_first_order_rise_and_settling():
    t = np.arange(0, 3 + DT / 2, DT)
    m = step_metrics(t, first_order(t), 1.0, y0=0.0)
    assert m["rise_time"] == pytest.approx(TAU * math.log(9), abs=1e-6)
    assert m["settling_time"] == pytest.approx(TAU * math.log(50), abs=1e-6)
    assert m["overshoot_percent"] == 0.0
    assert m["peak_value"] == pytest.approx(1.0, abs=1e-5)
    # mean of the last 5 % of samples
    n = len(t)
    tail = first_order(t)[-math.ceil(0.05 * n) :]
    assert m["steady_state_error"] == pytest.approx(1.0 - tail.mean(), rel=1e-12)
    assert m["steady_state_error"] > 0
    m5 = step_metrics(t, first_order(t), 1.0, settle_band=0.05)
    assert m5["settling_time"] == pytest.approx(TAU * math.log(20), abs=1e-6)


def test_first_order_via_transfer_function_step():
    t = np.arange(0, 2, 5e-4)
    y = TransferFunction([1.0], [TAU, 1.0]).step(t)
    m = step_metrics(t, y, 1.0)
    assert m["rise_time"] == pytest.approx(TAU * math.log(9), abs=1e-6)
    assert m["settling_time"] == pytest.approx(TAU * math.log(50), abs=1e-6)


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_overshoot(zeta):
    wn = 10.0
    t = np.arange(0, 5, 1e-4)
    y = second_order(t, zeta, wn)
    m = step_metrics(t, y, 1.0)
    mp = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert m["overshoot_percent"] == pytest.approx(mp, abs=1e-5)
    tp = math.pi / (wn * math.sqrt(1 - zeta**2))
    assert m["peak_time"] == pytest.approx(tp, abs=1e-4)
    assert m["peak_value"] == pytest.approx(1 + mp / 100, abs=1e-7)
    # settling: last crossing of the 2 % band is where |y-1| = 0.02 exactly
    ts = m["settling_time"]
    assert abs(second_order(np.array([ts]), zeta, wn)[0] - 1.0) == pytest.approx(0.02, abs=1e-6)
    assert np.all(np.abs(y[t > ts + 1e-4] - 1) <= 0.02)


def test_negative_step_and_offsets():
    t = np.arange(0, 3, DT)
    y = first_order(t, y0=5.0, r=2.0)
    m = step_metrics(t, y, 2.0)  # y0 defaults to first sample = 5
    assert m["rise_time"] == pytest.approx(TAU * math.log(9), abs=1e-6)
    assert m["settling_time"] == pytest.approx(TAU * math.log(50), abs=1e-6)
    assert m["overshoot_percent"] == 0.0
    assert m["steady_state_error"] < 0  # r - y, y still above 2
    yo = 5.0 + (2.0 - 5.0) * second_order(t, 0.5, 10.0)
    mo = step_metrics(t, yo, 2.0, y0=5.0)
    assert mo["overshoot_percent"] == pytest.approx(
        100 * math.exp(-0.5 * math.pi / math.sqrt(0.75)), abs=1e-3
    )
    assert mo["peak_value"] < 2.0


def test_t0_shift():
    t = np.arange(0, 4, DT)
    t0 = 1.0
    y = first_order(t, t0=t0)
    y[t < t0] += 0.3 * np.sin(20 * t[t < t0])  # pre-step junk must be ignored
    m = step_metrics(t, y, 1.0, y0=0.0, t0=t0)
    assert m["settling_time"] == pytest.approx(TAU * math.log(50), abs=1e-6)
    assert m["rise_time"] == pytest.approx(TAU * math.log(9), abs=1e-6)
    assert m["peak_time"] == pytest.approx(t[-1] - t0, abs=1e-9)


def test_not_reached_and_not_settled():
    t = np.arange(0, 0.2, DT)
    m = step_metrics(t, first_order(t), 1.0)
    assert math.isnan(m["rise_time"])
    assert math.isnan(m["settling_time"])
    t2 = np.linspace(0, 1, 101)
    m2 = step_metrics(t2, np.ones_like(t2), 1.0, y0=0.0)
    assert m2["settling_time"] == 0.0
    assert m2["steady_state_error"] == 0.0


def test_validation():
    t = np.linspace(0, 1, 11)
    y = np.zeros(11)
    with pytest.raises(ValueError, match="same length"):
        step_metrics(t, y[:-1], 1.0)
    with pytest.raises(ValueError, match="increasing"):
        step_metrics(t[::-1], y, 1.0)
    with pytest.raises(ValueError, match="finite"):
        step_metrics(t, np.r_[np.nan, y[1:]], 1.0)
    with pytest.raises(ValueError, match="differ"):
        step_metrics(t, y, 0.0)
    with pytest.raises(ValueError, match="t0"):
        step_metrics(t, y, 1.0, t0=5.0)
    with pytest.raises(ValueError, match="settle_band"):
        step_metrics(t, y, 1.0, settle_band=0.0)


def test_envelope_violation():
    t = np.linspace(0, 1, 1001)
    lower = np.zeros_like(t)
    upper = np.ones_like(t)
    y = 0.5 + 0.7 * np.sin(2 * np.pi * t)  # max 1.2, min -0.2
    v = envelope_violation(t, y, lower, upper)
    assert v["max_above"] == pytest.approx(0.2, abs=1e-6)
    assert v["max_below"] == pytest.approx(0.2, abs=1e-6)
    assert v["max_violation"] == pytest.approx(0.2, abs=1e-6)
    # |sin| > 5/7 for a fraction 1 - 2*asin(5/7)/pi of the period
    frac = 1 - 2 * math.asin(5 / 7) / math.pi
    assert v["fraction_outside"] == pytest.approx(frac, abs=2e-3)
    assert v["time_outside"] == pytest.approx(frac, abs=2e-3)
    inside = envelope_violation(t, 0.5 * np.ones_like(t), 0.0, 1.0)
    assert inside == {
        "max_above": 0.0,
        "max_below": 0.0,
        "max_violation": 0.0,
        "time_outside": 0.0,
        "fraction_outside": 0.0,
    }
    tol = envelope_violation(t, y, 0.0, 1.0, tol=0.25)
    assert tol["max_violation"] == 0.0
    with pytest.raises(ValueError):
        envelope_violation(t, y[:-1], lower, upper)


def test_tracking_envelope_thesis_bounds():
    wn = math.sqrt(50.0)
    tl = normalized(1.0, poles=(4.8, 80.0), complex_poles=[(wn, 9.6 / (2 * wn))])
    tu = normalized(1.0, zeros=(20.0,), complex_poles=[(12.0, 0.7)])
    t = np.linspace(0, 3, 3001)
    lo, up = tracking_envelope(tu, tl, t, 0.05)
    np.testing.assert_allclose(lo, 0.05 * tl.step(t), rtol=1e-14)
    np.testing.assert_allclose(up, 0.05 * tu.step(t), rtol=1e-14)
    assert np.all(lo <= up + 1e-15)
    lo_n, up_n = tracking_envelope(tu, tl, t, -0.05)
    np.testing.assert_allclose(lo_n, -up, rtol=1e-14)
    np.testing.assert_allclose(up_n, -lo, rtol=1e-14)
    # shifted step with offset
    lo_s, up_s = tracking_envelope(tu, tl, t, 0.05, t0=1.0, y0=0.1)
    assert np.all(lo_s[t < 1.0] == 0.1) and np.all(up_s[t < 1.0] == 0.1)
    # a response inside the envelope: midpoint
    v = envelope_violation(t, 0.5 * (lo + up), lo, up)
    assert v["max_violation"] == 0.0


def test_segment_metrics_multi_step():
    dt = 1e-3
    t = np.arange(0, 6, dt)
    # schedule: 0 -> 1 at t=0, 1 -> -0.5 at t=2, -0.5 -> 0.25 at t=4
    sched = [(0.0, 2.0, 0.0, 1.0), (2.0, 4.0, 1.0, -0.5), (4.0, 6.0, -0.5, 0.25)]
    y = np.empty_like(t)
    for ts, te, ys, r in sched:
        m = (t >= ts) & (t < te)
        y[m] = first_order(t[m], y0=ys, r=r, t0=ts)
    res = segment_metrics(t, y, sched)
    assert len(res) == 3
    for m in res:
        assert m["rise_time"] == pytest.approx(TAU * math.log(9), abs=1e-6)
        assert m["settling_time"] == pytest.approx(TAU * math.log(50), abs=1e-6)
        assert m["overshoot_percent"] < 1e-6
    with pytest.raises(ValueError, match="segment 0"):
        segment_metrics(t, y, [(1.0, 0.5, 0.0, 1.0)])
