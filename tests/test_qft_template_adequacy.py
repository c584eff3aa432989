"""Template adequacy: grid templates refined until the bounds stop moving."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction
from hydroqft.qft import (
    PlantFamily,
    RobustStability,
    Tracking,
    bound_change_db,
    compute_bounds,
    converged_bounds,
)
from hydroqft.qft.bounds import IntervalBound

BOX = {"k": (1.0, 4.0), "z": (0.05, 0.6)}
OMEGA = [1.0, 3.0, 10.0]
PHASES = np.arange(-360.0, 0.5, 5.0)


def mode(k, z):
    """A gain range and a lightly damped mode at 3 rad/s."""
    return TransferFunction([k], [1.0, 6.0 * z, 9.0])


def one(lo, hi):
    lo = np.array(lo, dtype=float)[None, None, :]
    hi = np.array(hi, dtype=float)[None, None, :]
    return IntervalBound("x", lo, hi, np.array([[lo.shape[2]]]), np.array([True]))


def test_bound_change_is_the_hausdorff_distance():
    a = one([-np.inf, 10.0], [5.0, np.inf])
    assert bound_change_db(a, one([-np.inf, 10.5], [5.0, np.inf]))[0, 0] == pytest.approx(0.5)
    # an island [6, 8] in the band (5, 10) that vanishes: its point 7.5 is 2.5 dB from
    # both 5 and 10; an island [6, 7] 2 dB (its point 7 is 2 dB from 5, 3 from 10)
    isl = one([-np.inf, 6.0, 10.0], [5.0, 8.0, np.inf])
    assert bound_change_db(isl, a)[0, 0] == pytest.approx(2.5)
    assert bound_change_db(one([-np.inf, 6.0, 10.0], [5.0, 7.0, np.inf]), a)[0, 0] == \
        pytest.approx(2.0)
    # a forbidden band [6, 9] inside an allowed interval opens: mid-gap point 1.5 dB away
    assert bound_change_db(one([0.0], [np.inf]), one([0.0, 9.0], [6.0, np.inf]))[0, 0] == \
        pytest.approx(1.5)
    assert bound_change_db(a, one([-np.inf], [5.0]))[0, 0] == np.inf  # top end lost
    assert bound_change_db(a, a)[0, 0] == 0.0


def test_refinement_closes_islands_of_the_sample():
    spec = [Tracking(Tu=10 ** (4 / 20), Tl=1.0), RobustStability(M=1.3)]
    coarse = compute_bounds(PlantFamily.from_box(mode, BOX, "grid", 5), spec, OMEGA, PHASES)
    assert (coarse.specs["tracking"].count[0] > 1).any()  # islands at 1 rad/s, 25 plants
    bs = converged_bounds(mode, BOX, spec, OMEGA, PHASES, n=5, tol_db=0.25)
    t = bs.template
    assert t["converged"] and t["change_db"] <= 0.25 and t["tol_db"] == 0.25
    # the island closes only at 1089 plants (the 33 -> 65 refinement moves < 0.01 dB)
    assert t["n_per_axis"] == 65 and t["n_plants"] == 65 ** 2
    assert [r["n_per_axis"] for r in t["rounds"]] == [5, 9, 17, 33, 65]
    ch = [r["change_db"] for r in t["rounds"]]
    assert ch[0] is None and min(ch[1:4]) > 1.0 and ch[4] < 0.01
    assert not (bs.specs["tracking"].count[0] > 1).any()  # closed at 1 rad/s
    # the result is exactly the bound of the densest template
    ref = compute_bounds(PlantFamily.from_box(mode, BOX, "grid", 65), spec, OMEGA, PHASES)
    for name in ref.specs:
        np.testing.assert_array_equal(bs.specs[name].count, ref.specs[name].count)
        np.testing.assert_array_equal(bs.specs[name].lo, ref.specs[name].lo)
    # refinement only removes allowed points (nested grids, fixed nominal)
    x = 20.0
    for p in range(PHASES.size):
        ins = [any(a <= x <= b for a, b in b_.intervals(0, p, "tracking")) for b_ in (coarse, bs)]
        assert ins[0] or not ins[1]
    assert bs.at([3.0]).template is t


def test_refinement_limit_is_reported():
    spec = [Tracking(Tu=10 ** (4 / 20), Tl=1.0)]
    bs = converged_bounds(mode, BOX, spec, OMEGA, PHASES, n=3, tol_db=1e-6, max_per_axis=9)
    assert not bs.template["converged"] and bs.template["n_per_axis"] == 9
    with pytest.raises(HydroqftError, match="tol_db"):
        converged_bounds(mode, BOX, spec, OMEGA, PHASES, tol_db=0.0)
    with pytest.raises(HydroqftError, match="n must be"):
        converged_bounds(mode, BOX, spec, OMEGA, PHASES, n=1)


def test_sampled_design_of_a_grid_family_refines_its_template():
    """A sampled design over a grid family keeps the grid in the w-plane (members
    w_plane(zoh(P))), so design() can refine the template; the sampled verdict is given on
    the template it was verified on, and an independent sampled check of the same G/F on
    the next denser grid of that template (n -> 2n - 1 per axis: 17 x 17 for the 9 x 9
    verdict; a 33 x 33 check found the same worst margins to the last digit at four
    times the plants) agrees with it."""
    from hydroqft.qft.design import design
    from hydroqft.qft.problem import DesignProblem
    from hydroqft.qft.sampled import verify_sampled, w_plane_problem

    def plant(k, a):
        return TransferFunction([k * a], [1.0, a, 0.0])

    box = {"k": (1.0, 10.0), "a": (1.0, 10.0)}
    fam = PlantFamily.from_box(plant, box, n=5, nominal={"k": 1.0, "a": 1.0})
    tu = TransferFunction([0.6584, 0.6584 * 30.0], [1.0, 4.0, 19.752])
    tl = TransferFunction([120.0], [1.0, 17.0, 82.0, 120.0])
    d = DesignProblem.from_parts(fam, [RobustStability(M=1.2, required_margin_db=0.0),
                                Tracking(Tu=tu, Tl=tl, w_hi=15.0, required_margin_db=0.0)],
                          [0.1, 0.5, 1.0, 2.0, 5.0, 15.0, 100.0],
                          {"real_zeros": 2, "real_poles": 1, "complex_poles": 1},
                          prefilter_structure="complex poles", dense_ratio=1.25,
                          sample_rate=1000.0, name="qftex2@1kHz")
    dw, _ = w_plane_problem(d)
    assert dw.family.grid_counts == {"k": 5, "a": 5}          # still a grid in the w-plane
    r = design(d)
    ad = r.adequacy
    assert ad["refinable"] is True
    # refined past the 5 x 5 grid: verified on a denser template than the initial one (with
    # the verification grid past the loop's corners, the 25-plant design fails the 9 x 9
    # check and is redesigned there, so designed_on and verified_on are both 81)
    assert ad["verified_on"]["n_plants"] >= ad["designed_on"]["n_plants"] >= 25
    assert ad["verified_on"]["n_plants"] > 25
    # the verdict's template: the verified-on density, in the s-plane
    n_axis = ad["verified_on"]["n_per_axis"]
    assert set(n_axis) == {"k", "a"} and n_axis["k"] == n_axis["a"]
    dense = DesignProblem.from_parts(PlantFamily.from_box(plant, box, n=2 * n_axis["k"] - 1,
                                                   nominal={"k": 1.0, "a": 1.0}),
                              d.specs, list(d.omega), d.structure,
                              prefilter_structure="complex poles", sample_rate=1000.0)
    v = verify_sampled(dense, r.controller, r.prefilter)
    assert r.ok and v.ok, (n_axis, [(c.name, c.worst_margin_db) for c in v.checks])
    for a, b in zip(r.verification.checks, v.checks, strict=True):
        # the denser check finds at most a few hundredths of a dB less margin
        assert b.worst_margin_db >= a.worst_margin_db - 0.05, a.name


def test_mapped_family_keeps_the_grid_and_maps_its_refinement():
    fam = PlantFamily.from_box(mode, BOX, "grid", 3)
    double = fam.mapped(lambda P: TransferFunction(2.0 * P.num_coeffs, P.den_coeffs))
    assert double.grid_counts == fam.grid_counts == {"k": 3, "z": 3}
    w = np.array([0.5, 3.0, 20.0])
    np.testing.assert_allclose(double.templates(w), 2.0 * fam.templates(w), rtol=1e-14)
    np.testing.assert_allclose(double.nominal_plant.freqresp(w),
                               2.0 * fam.nominal_plant.freqresp(w), rtol=1e-14)
    # refining the mapped family maps the refined members (n -> 2n - 1, same points)
    np.testing.assert_allclose(double.refined().templates(w), 2.0 * fam.refined().templates(w),
                               rtol=1e-14)
    assert double.refined().grid_counts == {"k": 5, "z": 5}
    # a list family maps member by member and stays a list
    lst = PlantFamily.from_transfer_functions(fam.transfer_functions[:4])
    m = lst.mapped(lambda P: TransferFunction(P.num_coeffs, np.polymul(P.den_coeffs, [1.0, 1.0])))
    assert m.grid_counts is None and len(m) == 4
    np.testing.assert_allclose(m.templates(w), lst.templates(w) / (1j * w[:, None] + 1.0),
                               rtol=1e-12)
