"""Loop shaping and TOML design files (hydroqft.qft.loopshaping / hydroqft.qft.design)."""

import dataclasses
import json

import numpy as np
import pytest

from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction
from hydroqft.qft import PlantFamily, RobustStability, Sensitivity, compute_bounds, verify
from hydroqft.qft.design import DATA_DIR, analyze, available_designs, design, load_design
from hydroqft.qft.loopshaping import ControllerStructure, shape_loop
from hydroqft.qft.sampled import dewarp, verify_sampled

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
                                         "worst_frequency", "required_margin_db",
                                         "informative_margin_db", "binding_frequency",
                                         "required_margin_met"} for s in r["specs"])
    assert r["satisfied"] == all(s["satisfied"] for s in r["specs"])


def test_analyze_force_thesis():
    res = analyze("force_nonlinear")
    r = res.to_json()
    _check_payload(r)
    assert res.source == "thesis" and res.nominal_stable and res.prefilter is not None
    assert [c.to_json() for c in res.checks] == r["specs"]
    assert r["source"] == "thesis" and r["nominal_stable"]
    assert all(isinstance(s["worst_margin_db"], float) for s in r["specs"])


@pytest.fixture(scope="module")
def position_design():
    """The shipped position design, made once for the tests that read it (its own file's
    settings: the shipped design is what they check)."""
    return design(load_design("position"))


def test_design_position_is_verified(position_design):
    d = load_design("position")
    result = position_design
    r = result.to_json()
    _check_payload(r)
    # the report is the dense-grid verification of the returned G, F
    G = TransferFunction(r["controller"]["num"], r["controller"]["den"])
    F = TransferFunction(r["prefilter"]["num"], r["prefilter"]["den"])
    np.testing.assert_array_equal(result.controller.num_coeffs, G.num_coeffs)
    np.testing.assert_array_equal(result.prefilter.den_coeffs, F.den_coeffs)
    # a sampled design (the file's default loop: 200 Hz, no delay): the report is the
    # verification of the implemented sampled loop
    assert d.sample_rate == 200.0
    res = verify_sampled(d, G, F)
    assert res.satisfied == r["satisfied"] == result.satisfied
    assert [c["worst_margin_db"] for c in res.to_json()["specs"]] == pytest.approx(
        [s["worst_margin_db"] for s in r["specs"]])
    assert r["nominal_stable"]
    # the automatic design meets every spec of (5.16)-(5.19) over the whole family
    assert r["satisfied"] and r["ok"], r["specs"]
    assert res.ok
    # and an independent, denser check (4000 points up to Nyquist) agrees
    dense = verify_sampled(d, G, F, omega=np.geomspace(1e-3, 0.999 * np.pi * 200.0, 4000))
    assert all(c.worst_margin_db > -1e-6 for c in dense.checks), str(dense)
    assert r["optimizer"]["rounds"][-1]["violated"] == []
    assert result.optimizer.rounds[-1].violated == ()
    # every corner of G inside the realizable band (0.5 x Nyquist)
    assert max(abs(x) for x in [*G.poles(), *G.zeros()]) <= 0.5 * np.pi * 200.0 * (1 + 1e-9)
    # the result carries the (w-plane) bounds it was shaped against: L0 lies inside them
    d = result.w_problem
    assert set(d.omega) <= set(result.bounds.omega)
    m = result.bounds.at(d.omega).margin_db(0, (d.nominal * result.controller)
                                            .freqresp(d.omega[:1])[0])
    assert m >= 0.0
    # figures draw what the result carries: its bounds at the design frequencies and L0
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    fig = result.nichols()
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert isinstance(ax, Axes)
    gids = {ln.get_gid() for ln in ax.lines}
    # drawn at the w-plane frequencies, labelled with the true design frequencies
    true_omega = load_design("position").omega
    np.testing.assert_allclose(dewarp(d.omega, 200.0), true_omega, rtol=1e-12)
    assert ({f"bound:{w:g}" for w in dewarp(d.omega, 200.0)}
            == {g for g in gids if g.startswith("bound:")})
    assert {f"bound:{w:g}" for w in true_omega} == {g for g in gids if g.startswith("bound:")}
    assert sum(g.startswith("L0_marker:") for g in gids) == d.omega.size
    sub = result.bounds.at(d.omega).composite
    drawn = np.concatenate([ln.get_ydata() for ln in ax.lines
                            if ln.get_gid() == f"bound:{true_omega[0]:g}"])
    drawn = drawn[np.isfinite(drawn)]
    edges = np.concatenate([sub.lo[0].ravel(), sub.hi[0].ravel()])
    assert np.all(np.isin(drawn, edges[np.isfinite(edges)]))
    fig = result.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    margin_lines = [ln for ln in fig.axes[1].lines if ln.get_gid().startswith("margin:")]
    assert [ln.get_gid() for ln in margin_lines] == [f"margin:{n}" for n in res.names]
    np.testing.assert_array_equal(margin_lines[0].get_ydata(),
                                  result.verification.checks[0].worst_plant_margin_db)


def test_shipped_position_design_keeps_the_default_margin(position_design):
    """The default 0.5 dB still lets the shipped position design be found: bounds
    tightened by it, and every spec keeps it on the dense verification grid (moved here
    from tests/test_qft_margins.py to read the same design as the test above)."""
    r = position_design
    assert r.ok and r.verification.margins_met and r.margin_shortfall == []
    for c in r.verification.checks:
        assert c.required_margin_db == 0.5 and c.informative_margin_db >= 0.5, c.name
    # every corner of the designed controller and prefilter inside the realizable band
    band = 0.5 * np.pi * 200.0
    for tf in (r.controller, r.prefilter):
        for root in np.concatenate([tf.poles(), tf.zeros()]):
            assert abs(root) <= band * (1 + 1e-9), (tf, root)
    d = r.w_problem             # a sampled design's bounds are the w-plane problem's
    tight = compute_bounds(d.family, [s.tightened() for s in d.specs], r.bounds.omega)
    np.testing.assert_array_equal(tight.specs["stability"].lo, r.bounds.specs["stability"].lo)
    # the design is not refinable (a list of loops), and says so
    assert r.adequacy["refinable"] is False and r.adequacy["refinements"] == 0
    assert r.to_json()["template"]["adequacy"] == r.adequacy


def test_design_force_nonlinear_continuous_meets_all_specs():
    # the continuous problem (no sample rate) with (4.54)'s structure: as before the
    # sampled-data design, it meets every spec (its poles lie beyond the 200 Hz Nyquist
    # frequency, so the rig would refuse it).  Bounds at the file's 11 frequencies only
    # (dense_ratio 0): half the design time, and the verdict is still the verification
    # grid's, checked again below on 4000 points (the same worst margin, +6.7e-8 dB, as
    # with the file's denser bound grid)
    d = dataclasses.replace(load_design("force_nonlinear"), sample_rate=None,
                            structure=ControllerStructure(integrators=1, real_zeros=2,
                                                          complex_poles=1,
                                                          corner_range=(0.1, 1e4)))
    r = design(dataclasses.replace(d, dense_ratio=0.0)).to_json()
    assert r["satisfied"] and r["ok"] and r["nominal_stable"], r["specs"]
    G = TransferFunction(r["controller"]["num"], r["controller"]["den"])
    F = TransferFunction(r["prefilter"]["num"], r["prefilter"]["den"])
    dense = verify(d.family, G, F, d.specs, omega=np.geomspace(1e-3, 1e3, 4000))
    assert all(c.worst_margin_db > -1e-6 for c in dense.checks), str(dense)
    # the thesis's own pair over the same family is reported, not bent: it violates
    t = analyze(d)
    assert not t.satisfied and not t.to_json()["satisfied"]


def test_design_force_nonlinear_sampled_is_reported_infeasible_but_stable():
    # at 200 Hz no controller of the structure meets the force specs (the (4.23) bound at
    # the disturbance resonance, ~94 rad/s, with a 24 dB spread of a1): design() says so,
    # and its best candidate keeps every member stable in z, inside the realizable band,
    # and beats the thesis's (4.54)/(4.55) on the sampled loop where both fail.  A cheaper
    # search than the file's (bounds at the file's 25 frequencies only, the quick
    # reproduce's 30 iterations, no refinement rounds, the file's prefilter structure
    # only): the verdict, its reason and the candidate's stability and band do not need
    # the full search, and this candidate still beats the thesis pair by more than 1 dB
    # (about 4.5, 5 and 3 dB)
    from hydroqft.qft.refine import RefinementSettings

    d = dataclasses.replace(load_design("force_nonlinear"), dense_ratio=0.0)
    res = design(d, settings=RefinementSettings(maxiter=30, refine_rounds=0,
                                                prefilter_fallback=(),
                                                prefilter_band_points=200))
    v = res.verification
    assert not v.ok and res.infeasibility is not None
    assert res.infeasibility.reason == "loop_not_found"
    assert v.stability.stable and v.nominal.stable
    G = res.controller
    assert max(abs(x) for x in [*G.poles(), *G.zeros()]) <= 0.5 * np.pi * 200.0 * (1 + 1e-9)
    ours = {c.name: c.worst_margin_db for c in v.checks}
    thesis = {c.name: c.worst_margin_db for c in analyze(d).sampled.checks}
    for name in ("stability", "sensitivity", "input_disturbance"):
        assert ours[name] > thesis[name] + 1.0, (name, ours, thesis)


def test_shipped_relaxed_force_file_keeps_every_margin_at_200_hz():
    """force_nonlinear_relaxed is force_nonlinear with the input-disturbance and
    sensitivity bounds raised by 6 dB and the band 1 dB wider (frontier.relaxed, to the
    file's four digits), the rest the same; at 200 Hz design() keeps every required
    margin of it on the sampled loop (force_nonlinear's cannot be kept by any controller
    there, test_frontier_green), and analyze() of the pair agrees."""
    from hydroqft.qft.frontier import relaxed

    base, rel = load_design("force_nonlinear"), load_design("force_nonlinear_relaxed")
    assert rel.sample_rate == base.sample_rate == 200.0
    assert np.array_equal(rel.omega, base.omega) and rel.structure != base.structure
    for a, b in zip(rel.family.transfer_functions, base.family.transfer_functions,
                    strict=True):
        assert np.array_equal(a.num, b.num) and np.array_equal(a.den, b.den)
    want = relaxed(relaxed(base, "input_disturbance,sensitivity", 20 * np.log10(2.0)),
                   "tracking", 1.0)
    w = np.geomspace(0.01, 600.0, 50)
    for a, b in zip(rel.specs, want.specs, strict=True):
        assert a.kind == b.kind and a.required_margin_db == b.required_margin_db == 0.5
        for fld in ("M", "W", "Tu", "Tl"):
            x, y = getattr(a, fld, None), getattr(b, fld, None)
            if hasattr(x, "freqresp"):
                # the file's four digits of 10^(1/40)
                assert np.allclose(np.abs(x.freqresp(w)), np.abs(y.freqresp(w)), rtol=5e-5)
            elif x is not None:
                assert x == pytest.approx(y, rel=1e-12)
    res = design(rel)
    assert res.verification.margins_met
    again = analyze(rel, res.controller, res.prefilter)
    assert again.margins_met and again.sampled is not None


def test_direct_checks_match_verification():
    from hydroqft.qft.loopshaping import DirectChecks

    d = load_design("force_nonlinear")
    G = ControllerStructure(integrators=1, real_zeros=2, complex_poles=1).build(
        np.array([-1.1, 0.29, 1.5, 3.1, 0.5]))              # (4.54)'s structure
    w = np.array([0.5, 7.0, 91.7, 300.0])
    specs = [s for s in d.specs if s.kind != "tracking"]
    dc = DirectChecks(d.family, specs, w)
    res = verify(d.family, G, None, specs, omega=w, check_stability=False)
    ref = np.min([np.min(c.margin_db, axis=1) for c in res.checks], axis=0)
    np.testing.assert_allclose(dc.margins(G.freqresp(w)), ref, rtol=1e-10, atol=1e-10)
    # tracking: spread margin = allowed spread - actual spread (brute force)
    tr = next(s for s in d.specs if s.kind == "tracking")
    dct = DirectChecks(d.family, [tr], w)
    T = d.family.templates(w) * G.freqresp(w)[:, None]
    tdb = 20 * np.log10(np.abs(T / (1 + T)))
    allowed = 20 * np.log10(np.abs(tr.Tu.freqresp(w)) / np.abs(tr.Tl.freqresp(w)))
    np.testing.assert_allclose(dct.margins(G.freqresp(w)),
                               np.maximum(allowed, 0) - (tdb.max(1) - tdb.min(1)), atol=1e-9)


def test_tracking_slack_narrows_only_the_bounds():
    from hydroqft.qft.specs import Tracking

    d = load_design("position")
    tr = next(s for s in d.specs if s.kind == "tracking")
    w = np.array([1e-3, 1.0, 10.0])
    base = 20 * np.log10(tr.delta(w))
    tight = 20 * np.log10(dataclasses.replace(tr, slack_db=0.5).delta(w))
    np.testing.assert_allclose(tight, base - np.minimum(0.5, base / 2), atol=1e-12)
    with pytest.raises(HydroqftError, match="slack_db"):
        Tracking(Tu=tr.Tu, Tl=tr.Tl, slack_db=-1.0)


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


def test_force_linear_family_is_table_4_1_with_its_own_disturbance_path():
    from hydroqft.params.uncertainty import load_box
    from hydroqft.plant.linearized import force_disturbance_plant, force_plant

    d = load_design("force_linear")
    assert d.thesis_G == "G_4.24" and d.thesis_F == "F_4.25" and d.omega.size == 11
    assert len(d.family) == 3 * 2 * 3 * 2 * 3 * 2 * 3
    box = load_box("4.1")
    nom = {k: e.nominal for k, e in box.entries.items()}
    w = np.array([1.0, 30.0, 135.0])
    np.testing.assert_allclose(d.nominal.freqresp(w), force_plant(**nom).freqresp(w),
                               rtol=1e-12)
    # member 0 is the all-low corner of the uncertain parameters; P2 is (4.20) there
    low = {**nom, **{k: box.entries[k].low for k in
                     ("k_e", "d", "K_s", "K_p", "C", "k_sp", "tau")}}
    np.testing.assert_allclose(d.family.templates(w)[:, 0], force_plant(**low).freqresp(w),
                               rtol=1e-12)
    p2 = next(s for s in d.specs if s.kind == "input_disturbance").disturbance_plant
    np.testing.assert_allclose(p2.templates(w)[:, 0],
                               force_disturbance_plant(**low).freqresp(w), rtol=1e-12)
    # DC gain of (4.18): k_sp K_s k_e (A_i + A_o) / (K_p k_e) with K_p > 0
    hi_kp = {**nom, "K_p": 4e-12}
    dc = abs(force_plant(**hi_kp).freqresp(np.array([1e-9]))[0])
    ref = nom["k_sp"] * nom["K_s"] * (nom["A_i"] + nom["A_o"]) / 4e-12
    assert dc == pytest.approx(ref, rel=1e-6)


def test_thesis_linear_force_design_is_reported_against_its_specs():
    r = analyze("force_linear").to_json()
    assert r["source"] == "thesis" and r["controller"]["normalized"].startswith("0.052")
    margins = {s["name"]: s["worst_margin_db"] for s in r["specs"]}
    # our analysis of (4.24)/(4.25) over Table 4.1: the lightly damped hydraulic resonance
    # (about 135 rad/s, zeta 0.15 at the nominal point) breaks the stability spec
    assert margins["stability"] < -10.0


def test_design_frequency_outside_every_spec_is_refused(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[plant]\nform = "alpha"\na1 = 1.0\na2 = 1.0\na3 = 2.0\n'
                 '[[specs]]\nkind = "sensitivity"\nM = 1.2\nw_hi = 10.0\n'
                 '[design]\nfrequencies = [1.0, 50.0]\n')
    with pytest.raises(HydroqftError, match="50 rad/s is outside"):
        load_design(f)


def test_design_file_can_use_an_equivalent_family_file(tmp_path):
    from hydroqft.ident.equivalent import FamilyResult
    from hydroqft.ident.family_file import write_family_file

    alphas = np.array([[2.0e4, 0.01, 20.0], [1.0e5, 0.02, 30.0], [2.0e5, 0.03, 40.0]])
    fam = FamilyResult("force", alphas, np.full(3, 99.0), [{}, {}, {}])
    write_family_file(tmp_path / "force_family.toml", fam)
    text = (DATA_DIR / "force_nonlinear.toml").read_text()
    start = text.index("[plant]")
    end = text.index("[disturbance]")
    (tmp_path / "d.toml").write_text(text[:start] + '[plant]\nfile = "force_family.toml"\n\n'
                                     + text[end:])
    d = load_design(tmp_path / "d.toml")
    assert len(d.family) == 3 * 8                       # each plant with each P2 corner
    w = np.array([1.0, 10.0])
    ref = [TransferFunction([a1], np.polymul([1, a2], [1, a3])).freqresp(w) for a1, a2, a3
           in alphas]
    np.testing.assert_allclose(d.family.templates(w)[:, ::8].T, ref, rtol=1e-12)
    np.testing.assert_allclose(d.nominal.freqresp(w), ref[1], rtol=1e-12)   # median member
    r = analyze(d)
    assert len(r.to_json()["specs"]) == 4 == len(r.checks)


def test_design_from_python_objects():
    import control

    from hydroqft.qft import Tracking, tracking_models
    from hydroqft.qft.problem import DesignProblem

    fam = PlantFamily.from_box(lambda a1, a3: control.tf([a1], [1, a3 + 0.02, 0.02 * a3]),
                               {"a1": (2e4, 2e5), "a3": (20, 45)}, sampling="grid", n=2)
    assert fam.transfer_functions is not None and len(fam.transfer_functions) == 4
    Tu, Tl = tracking_models(5.0, 1.0)
    # tracking over the band of the design frequencies (the verification grid reaches far
    # past the loop's corners, where Tl of lower relative degree than F L is not a spec)
    specs = [RobustStability(M=1.4), Sensitivity(M=1.2), Tracking(Tu=Tu, Tl=Tl, w_hi=50.0)]
    d = DesignProblem.from_parts(fam, specs, [0.1, 1, 10, 50],
                                 {"integrators": 1, "real_zeros": 2, "complex_poles": 1,
                                  "corner_range": (0.1, 1e4)}, maxiter=40)
    assert d.nominal is fam.nominal_plant and d.tracking is specs[2]
    r = design(d).to_json()
    G = TransferFunction(r["controller"]["num"], r["controller"]["den"])
    F = TransferFunction(r["prefilter"]["num"], r["prefilter"]["den"])
    res = verify(fam, G, F, specs)
    assert [c["worst_margin_db"] for c in res.to_json()["specs"]] == pytest.approx(
        [s["worst_margin_db"] for s in r["specs"]])
    assert r["satisfied"], r["specs"]
    with pytest.raises(HydroqftError, match="outside the frequency range"):
        DesignProblem.from_parts(fam, [Sensitivity(M=1.2, w_hi=10.0)], [100.0],
                                 {"integrators": 1})
    with pytest.raises(HydroqftError, match="prefilter structure"):
        DesignProblem.from_parts(fam, specs, [1.0], {"integrators": 1},
                                 prefilter_structure="nope")
