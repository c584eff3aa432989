"""Loop shaping and TOML design files (hydroqft.qft.loopshaping / hydroqft.qft.design)."""

import json

import numpy as np
import pytest

from hydroqft.lti import TransferFunction
from hydroqft.qft import PlantFamily, RobustStability, Sensitivity, compute_bounds, verify
from hydroqft.qft.design import analyze, available_designs, design, load_design
from hydroqft.qft.loopshaping import ControllerStructure, shape_loop

P = TransferFunction([1.0], [1.0, 1.0, 0.0])  # 1/(s(s+1))


def test_shape_loop_synthetic_feasible_and_verified():
    fam = PlantFamily.from_transfer_functions([P])
    specs = [RobustStability(M=1.3), Sensitivity(M=0.5, w_hi=0.1)]
    w = [0.05, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0]
    b = compute_bounds(fam, specs, w)
    r = shape_loop(b, P, ControllerStructure(real_zeros=1, real_poles=1), maxiter=60)
    assert r.feasible, r.message
    assert np.all(r.margins_db >= 0) and r.nominal_stable
    res = verify(fam, r.G, None, specs, omega=np.asarray(w))
    assert res.ok, str(res)
    assert "feasible" in str(r)


def test_shape_loop_impossible_reports_binding_frequency():
    fam = PlantFamily.from_transfer_functions([P])
    # |S| <= 0.01 up to 10 rad/s while |T| <= 1.05: no low-order controller can do both
    specs = [RobustStability(M=1.05), Sensitivity(M=0.01, w_hi=10.0)]
    w = [1.0, 10.0, 20.0]
    b = compute_bounds(fam, specs, w)
    st = ControllerStructure(real_zeros=0, real_poles=1)
    r = shape_loop(b, P, st, maxiter=20)
    assert not r.feasible
    assert r.binding_frequency in w
    assert r.worst_margin_db < 0 or not r.nominal_stable
    assert "NO controller" in r.message


def test_structure_rejects_improper():
    with pytest.raises(Exception, match="improper"):
        ControllerStructure(real_zeros=2)


def test_shipped_designs_load():
    assert {"force_nonlinear", "position"} <= set(available_designs())
    d = load_design("force_nonlinear")
    assert d.thesis_G == "G_4.54" and d.omega.size == 11
    assert len(d.specs) == 4


def _check_payload(r):
    json.dumps(r)
    for key in ("controller", "prefilter"):
        assert all(isinstance(v, float) for v in r[key]["num"] + r[key]["den"])
    assert isinstance(r["nominal_stable"], bool)
    assert r["specs"] and all(set(s) == {"name", "satisfied", "worst_margin_db",
                                         "worst_frequency"} for s in r["specs"])
    assert r["satisfied"] == all(s["satisfied"] for s in r["specs"])


def test_analyze_force_thesis():
    r = analyze("force_nonlinear")
    _check_payload(r)
    assert r["source"] == "thesis" and r["nominal_stable"]
    assert all(isinstance(s["worst_margin_db"], float) for s in r["specs"])


def test_design_position_is_verified():
    d = load_design("position")
    r = design(d)
    _check_payload(r)
    # the report is the dense-grid verification of the returned G, F
    G = TransferFunction(r["controller"]["num"], r["controller"]["den"])
    F = TransferFunction(r["prefilter"]["num"], r["prefilter"]["den"])
    res = verify(d.family, G, F, d.specs)
    assert res.satisfied == r["satisfied"]
    assert [c["worst_margin_db"] for c in res.to_json()] == pytest.approx(
        [s["worst_margin_db"] for s in r["specs"]])
    assert r["nominal_stable"]


def test_vectorised_margins_match_margin_db():
    from hydroqft.qft import _kernels as K

    fam = PlantFamily.from_transfer_functions([P, TransferFunction([2.0], [1.0, 3.0, 0.0])])
    w = np.array([0.1, 1.0, 10.0])
    b = compute_bounds(fam, [RobustStability(M=1.3), Sensitivity(M=0.5, w_hi=0.2)], w,
                       np.arange(-350.0, -10.0, 7.0))
    rng = np.random.default_rng(0)
    L = 10 ** rng.uniform(-2, 2, 300) * np.exp(1j * rng.uniform(-4 * np.pi, 4 * np.pi, 300))
    fidx = rng.integers(0, w.size, 300)
    out = np.empty(300)
    c = b.composite
    K.bound_margins(c.lo, c.hi, c.count, b.phases, fidx, 20 * np.log10(np.abs(L)),
                    np.degrees(np.angle(L)), out)
    ref = [b.margin_db(int(f), v) for f, v in zip(fidx, L, strict=True)]
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12)
