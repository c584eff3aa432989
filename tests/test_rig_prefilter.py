"""The prefilter judged by the rig's limits on the sampled steps (hydroqft.studies.rig_prefilter):
the steps against a sample-by-sample closed loop of the same filters, the figures against
the rig's own metrics, the overshoot rule (held inside the settling band), and the refit."""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

from hydroqft.controllers.library import LIBRARY
from hydroqft.errors import HydroqftError
from hydroqft.lti import implementation, zoh
from hydroqft.lti.transfer import TransferFunction, normalized
from hydroqft.sim import metrics as M
from hydroqft.studies.rig_prefilter import (
    SETTLING_BAND,
    FamilySteps,
    prefilter_for_rig,
    refit_prefilter,
)
from hydroqft.studies.rig_settings import RigDesignSettings
from hydroqft.sweep.spec import PassSpec

FS = 200.0
#: two position plants of the thesis's form a1 / ((s + a2)(s + a3)), m/V
PLANTS = [TransferFunction([2.0], np.polymul([1.0, 0.01], [1.0, 30.0])),
          TransferFunction([4.0], np.polymul([1.0, 0.02], [1.0, 18.0]))]
G = LIBRARY["G_5.20"].tf
#: a prefilter of the structure "1 zero 2 poles" too fast for the loop: it overshoots
F_FAST = normalized(1.0, zeros=(20.0,), poles=(30.0, 40.0))


def _df2t(b, a, z, x):
    """One sample of the direct form II transposed filter (state z updated in place)."""
    y = b[0] * x + z[0]
    n = len(z)
    for i in range(1, n):
        z[i - 1] = b[i] * x - a[i] * y + z[i]
    z[n - 1] = b[n] * x - a[n] * y
    return y


def _closed_loop_step(P, F, n):
    """Unit reference step through F, then the loop G closes around the held P, sample by
    sample (the plant's output at sample k from its state before u[k])."""
    Fd, Gd, Pd = implementation(F, FS), implementation(G, FS), zoh(P, 1.0 / FS)
    zf, zg, zp = (np.zeros(len(d.a) - 1) for d in (Fd, Gd, Pd))
    y = np.empty(n)
    for k in range(n):
        r = _df2t(Fd.b, Fd.a, zf, 1.0)
        y[k] = zp[0]                      # strictly proper ZOH plant: b[0] = 0
        u = _df2t(Gd.b, Gd.a, zg, r - y[k])
        _df2t(Pd.b, Pd.a, zp, u)
    return y


@pytest.fixture(scope="module")
def steps():
    return FamilySteps.of(PLANTS, G, FS, PassSpec(), duration=3.0)


def test_steps_are_the_sampled_closed_loop(steps):
    y = steps.responses(F_FAST)
    assert y.shape == (2, 601)
    for k, P in enumerate(PLANTS):
        ref = _closed_loop_step(P, F_FAST, y.shape[1])
        assert np.max(np.abs(y[k] - ref)) < 1e-9
        assert abs(ref[-1] - 1.0) < 1e-3          # the integrator: no steady-state error


def test_ratios_are_the_rigs_metrics_over_their_limits(steps):
    y = steps.responses(F_FAST)
    r = steps.ratios(F_FAST)
    lower, upper = M.tracking_envelope(*[LIBRARY[n].tf for n in ("Tu_4.22a", "Tl_4.22b")],
                                       steps.t, 1.0)
    for k in range(2):
        m = M.step_metrics(steps.t, y[k], 1.0, y0=0.0)
        # the rig's settling time interpolates the band crossing; the steps take the sample
        # after it (at most one period later)
        assert 0 <= r["settling_time"][k] * 1.5 - m["settling_time"] <= 1.0 / FS + 1e-12
        # the overshoot's limit is the 2 % settling band, not the spec's 5 %
        assert r["overshoot_percent"][k] == pytest.approx(m["overshoot_percent"] / 2.0)
        env = M.envelope_violation(steps.t, y[k], lower, upper)
        assert r["envelope_above"][k] == pytest.approx(env["max_above"] / 0.02)
        assert r["envelope_below"][k] == pytest.approx(env["max_below"] / 0.02)
    assert max(r["overshoot_percent"]) > 1.0            # this F overshoots past the band


def test_settling_band_is_the_rigs():
    default = inspect.signature(M.step_metrics).parameters["settle_band"].default
    assert SETTLING_BAND == default


def test_checks_the_spec_disables_are_left_out():
    s = FamilySteps.of(PLANTS[:1], G, FS, PassSpec(overshoot_percent=None,
                                                   envelope_tolerance_fraction=None),
                       duration=3.0)
    assert set(s.ratios(F_FAST)) == {"settling_time", "steady_state_error"}


def test_refit_meets_the_limits_on_the_closed_loop(steps):
    before, _ = steps.worst(F_FAST)
    F2, after = refit_prefilter(steps, F_FAST, "1 zero 2 poles", top=300.0)
    assert before > 1.0 > after
    assert steps.worst(F2)[0] == pytest.approx(after)
    assert len(F2.zeros()) == 1 and len(F2.poles()) == 2
    assert F2.dcgain() == pytest.approx(1.0)
    for P in PLANTS:                    # judged again on the sample-by-sample loop
        y = _closed_loop_step(P, F2, 601)
        m = M.step_metrics(steps.t, y, 1.0, y0=0.0)
        assert m["overshoot_percent"] < 100 * SETTLING_BAND
        assert m["settling_time"] < 1.5


@dataclasses.dataclass(frozen=True)
class _Design:
    """What prefilter_for_rig reads of a DesignResult."""

    problem: object
    controller: object
    prefilter: object
    ok: bool = True
    verification: object = None
    infeasibility: object = None


def test_a_prefilter_that_meets_the_limits_is_kept():
    from hydroqft.sim.scenario import load_scenario

    sc = load_scenario("fig5.7")                  # 200 Hz rig, 3 s, envelope on
    d = type("P", (), {"delay": 0.0, "prefilter_structure": "1 zero 2 poles"})()
    res = _Design(d, G, LIBRARY["F_5.21"].tf)
    out, rec = prefilter_for_rig(res, PLANTS, sc, PassSpec())
    assert out is res and rec["refit"] is False
    assert rec["step_limit_ratio"] == rec["step_limit_ratio_designed"] <= 1.0
    assert prefilter_for_rig(dataclasses.replace(res, prefilter=None), PLANTS, sc,
                             PassSpec()) == (dataclasses.replace(res, prefilter=None), None)


def test_setting_must_be_a_bool():
    assert RigDesignSettings().refit_prefilter is False      # the thesis's F by default
    with pytest.raises(HydroqftError, match="refit_prefilter must be True or False"):
        RigDesignSettings(refit_prefilter="yes")
