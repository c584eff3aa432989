"""Honest per-spec verdicts: unstable loops are never "satisfied", empty bounds say so."""

from __future__ import annotations

import dataclasses

import numpy as np

from hydroqft.lti import TransferFunction
from hydroqft.qft import (
    PlantFamily,
    RobustStability,
    Sensitivity,
    Tracking,
    compute_bounds,
    nominal_stability,
    verify,
)
from hydroqft.qft.loopshaping import ControllerStructure, shape_loop
from hydroqft.studies.design_report import verdict

GRID = np.geomspace(1e-2, 1e2, 300)


def third_order(k: float) -> TransferFunction:
    """``k / (s (s+1) (s+2))``: with ``G = 1``, ``s^3 + 3 s^2 + 2 s + k`` is stable iff
    ``0 < k < 6`` (Routh-Hurwitz)."""
    return TransferFunction([k], [1.0, 3.0, 2.0, 0.0])


def unstable_family():
    gains = np.concatenate([np.linspace(0.5, 4.0, 68), np.linspace(12.0, 40.0, 32)])
    return [third_order(k) for k in gains]


def peak_T(plants, G, w):
    T = []
    for P in plants:
        L = P.freqresp(w) * G.freqresp(w)
        T.append(np.abs(L / (1.0 + L)))
    return float(np.max(T))


def test_no_row_is_satisfied_with_unstable_members():
    plants = unstable_family()
    G = TransferFunction([1.0], [1.0])
    M = 1.1 * peak_T(plants, G, GRID)  # every frequency-domain margin is met
    res = verify(plants, G, None, [RobustStability(M=M), Sensitivity(M=1e3)], omega=GRID)
    assert len(res.stability.unstable) == 32  # k > 6: the last 32 plants
    assert res.stability.unstable == list(range(68, 100))
    for c in res.checks:
        assert c.margin_met and c.worst_margin_db > 0
        assert not c.satisfied
        assert "unstable for 32 of 100 plants" in c.reason
    assert not res.satisfied and not res.ok and res.violated == ["stability", "sensitivity"]
    js = res.to_json()
    assert js["satisfied"] is False and js["family_stable"] is False
    assert all(s["satisfied"] is False and "reason" in s for s in js["specs"])
    assert "unstable for 32 of 100 plants" in str(res)
    assert res.verdict is False and verdict(js) is False


def test_verdict_property_is_the_payload_verdict():
    plants = unstable_family()[:68]
    G = TransferFunction([1.0], [1.0])
    res = verify(plants, G, None, [RobustStability(M=1.1 * peak_T(plants, G, GRID))],
                 omega=GRID)
    assert res.ok and res.nominal_stable is None
    assert res.verdict is False and verdict(res.to_json()) is False   # nominal unknown
    known = dataclasses.replace(res, nominal=nominal_stability(plants[0], G))
    assert known.verdict is True and verdict(known.to_json()) is True


def test_stable_family_rows_unchanged():
    plants = unstable_family()[:68]
    G = TransferFunction([1.0], [1.0])
    M = 1.1 * peak_T(plants, G, GRID)
    res = verify(plants, G, None, [RobustStability(M=M)], omega=GRID)
    c = res.checks[0]
    assert c.satisfied and c.margin_met and c.reason is None and res.satisfied and res.ok
    assert set(res.to_json()["specs"][0]) == {"name", "satisfied", "worst_margin_db",
                                               "worst_frequency", "required_margin_db",
                                               "informative_margin_db", "binding_frequency",
                                               "required_margin_met"}


def test_unstable_nominal_makes_every_verdict_false():
    plants = unstable_family()[:68]
    G = TransferFunction([1.0], [1.0])
    res = verify(plants, G, None, [Sensitivity(M=1e3)], omega=GRID)
    assert res.satisfied
    bad = dataclasses.replace(res, nominal=nominal_stability(third_order(10.0), G))
    assert bad.nominal_stable is False
    assert not bad.satisfied and not bad.ok
    assert not bad.checks[0].satisfied and bad.checks[0].margin_met
    assert "nominal closed loop" in bad.checks[0].reason
    # a violated spec keeps its plain verdict (no stability reason attached)
    res2 = verify(plants, G, None, [Sensitivity(M=1e-3)], omega=GRID)
    assert not res2.checks[0].satisfied and res2.checks[0].reason is None


def test_empty_bound_is_stated_not_sized():
    # Tu = Tl (no spread allowed) on plants of different gain: no |L0| meets it, anywhere
    fam = PlantFamily.from_transfer_functions(
        [TransferFunction([k], [1.0, 1.0]) for k in (1.0, 2.0)])
    bs = compute_bounds(fam, [Tracking(Tu=1.0, Tl=1.0), Sensitivity(M=2.0)], [1.0, 3.0])
    assert bs.specs["tracking"].empty.all() and not bs.specs["sensitivity"].empty.any()
    assert bs.composite.empty.all()
    msg = bs.empty_message(0)
    assert msg == "no |L0| satisfies tracking at omega = 1 rad/s (any phase)"
    assert bs.empty_message(1, -90.0, spec="tracking") == (
        "no |L0| satisfies tracking at omega = 3 rad/s (any phase)")
    assert bs.empty_message(0, spec="sensitivity") is None
    shaped = shape_loop(bs, fam.nominal_plant, ControllerStructure(), x0=np.array([0.0]),
                        polish_only=True)
    assert not shaped.feasible
    assert "no |L0| satisfies the bounds at omega" in shaped.message
    assert "violated by 200" not in shaped.message
