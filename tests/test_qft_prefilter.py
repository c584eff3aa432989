"""Prefilter band and low-order prefilter fitting."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hydroqft.controllers import library
from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction, normalized
from hydroqft.qft import PlantFamily, PrefilterBand, fit_prefilter, prefilter_band
from hydroqft.qft.prefilter import NO_BAND, STRUCTURE_TOO_SMALL, STRUCTURES


def thesis_family():
    box = itertools.product([1.7e4, 2.59e5], [-0.0025, 0.048], [17.3, 45.6])
    return [TransferFunction([a1], np.polymul([1.0, a2], [1.0, a3])) for a1, a2, a3 in box]


def _db(h, w):
    s = 1j * w
    return 20 * np.log10(np.abs(np.polyval(h.num_coeffs, s) / np.polyval(h.den_coeffs, s)))


def test_band_matches_independent_formula():
    plants = thesis_family()
    G = library.get("G_4.54")
    Tu, Tl = library.tracking_bounds()
    w = np.geomspace(0.01, 100.0, 41)
    lower, upper = prefilter_band(plants, G, Tu, Tl, w)
    tdb = np.array([_db(P * G, w) - 20 * np.log10(np.abs(1 + (P * G).freqresp(w)))
                    for P in plants]).T
    np.testing.assert_allclose(lower, _db(Tl, w) - tdb.min(axis=1), atol=1e-9)
    np.testing.assert_allclose(upper, _db(Tu, w) - tdb.max(axis=1), atol=1e-9)
    band = prefilter_band(PlantFamily.from_transfer_functions(plants), G, Tu, Tl, w)
    np.testing.assert_array_equal(band.infeasible_frequencies, w[lower > upper])


def test_thesis_prefilter_against_band():
    """F (4.55) vs the band of G (4.54): the test pins where it is outside, not a hope."""
    plants = thesis_family()
    G, F = library.get("G_4.54"), library.get("F_4.55")
    Tu, Tl = library.tracking_bounds()
    w = np.geomspace(0.01, 100.0, 41)
    band = prefilter_band(plants, G, Tu, Tl, w)
    fdb = _db(F, w)
    inside_ref = (fdb >= band.lower_db) & (fdb <= band.upper_db)
    np.testing.assert_array_equal(band.contains(F), inside_ref)
    np.testing.assert_allclose(band.margin_db(F),
                               np.minimum(fdb - band.lower_db, band.upper_db - fdb))
    # recorded outcome (vertex family): the band is empty up to 10 rad/s (but ~5) and at
    # ~63 rad/s (the T_k spread exceeds |Tu|/|Tl| there); F (4.55) is inside only at
    # ~5, ~79 and 100 rad/s, and below the lower edge on the feasible 12.6-50 rad/s
    assert np.flatnonzero(~band.feasible).tolist() == [*range(27), 28, 29, 30, 38]
    assert np.flatnonzero(band.contains(F)).tolist() == [27, 39, 40]
    feas = band.feasible & (w > 10.0) & (w < 60.0)
    assert np.all(fdb[feas] < band.lower_db[feas])


def test_fit_prefilter_inside_feasible_synthetic_band():
    w = np.geomspace(0.05, 200.0, 60)
    F_true = normalized(1.0, poles=(3.0, 20.0))
    c = _db(F_true, w)
    band = PrefilterBand(w, c - 1.0 - 0.02 * w ** 0.5, c + 1.0 + 0.02 * w ** 0.5)
    fit = fit_prefilter(band, structure="2 real poles")
    assert fit.feasible and fit.worst_margin_db > 0
    assert np.all(band.contains(fit.F))
    assert fit.F.dcgain() == pytest.approx(1.0)
    assert np.all(fit.F.poles().real < 0)
    assert fit.worst_margin_db == pytest.approx(np.min(band.margin_db(fit.F)), abs=1e-9)
    fit2 = fit_prefilter(band, structure="1 zero 2 poles")
    assert fit2.feasible and np.all(band.contains(fit2.F))
    assert fit2.worst_margin_db >= fit.worst_margin_db - 1e-6  # superset structure
    assert np.all(np.asarray(fit2.zeros) > 0)


def test_fit_prefilter_reports_infeasible_without_raising():
    w = np.geomspace(0.1, 100.0, 30)
    lo = np.full(w.size, -1.0)
    hi = np.full(w.size, 1.0)
    # a resonant peak of +6 dB at ~10 rad/s cannot be made by real poles and one zero
    k = int(np.argmin(np.abs(w - 10.0)))
    lo[k], hi[k] = 6.0, 7.0
    fit = fit_prefilter(PrefilterBand(w, lo, hi), structure="2 real poles")
    assert not fit.feasible and fit.worst_margin_db < 0
    assert fit.binding_frequency in w
    assert isinstance(fit.F, TransferFunction) and "NOT" in str(fit)
    assert fit.reason == STRUCTURE_TOO_SMALL and fit.to_json()["reason"] == STRUCTURE_TOO_SMALL
    # an empty band at one frequency: no F fits, the binding frequency is that one
    lo2, hi2 = np.full(w.size, -3.0), np.full(w.size, 3.0)
    lo2[5], hi2[5] = 1.0, -1.0
    band = PrefilterBand(w, lo2, hi2)
    assert list(band.infeasible_frequencies) == [w[5]]
    fit = fit_prefilter(band)
    assert not fit.feasible and fit.binding_frequency == w[5]
    assert fit.reason == NO_BAND
    assert fit_prefilter(PrefilterBand(w, lo2 * 0 - 3.0, hi2 * 0 + 3.0)).reason is None
    with pytest.raises(HydroqftError):
        fit_prefilter(band, structure="lead-lag")


def test_design_reports_a_typed_reason_when_no_controller_meets_the_bounds():
    from hydroqft.qft import RobustStability, Sensitivity
    from hydroqft.qft.design import LOOP_NOT_FOUND, design
    from hydroqft.qft.problem import DesignProblem

    plants = [TransferFunction([k], [1.0, 3.0, 2.0, 0.0]) for k in (1.0, 2.0)]
    # |S| <= 0.01 up to 50 rad/s needs |L| >= 100 there; a pure gain on k/(s(s+1)(s+2))
    # is unstable above k g = 6: out of reach
    d = DesignProblem.from_parts(plants, [RobustStability(M=1.1),
                                          Sensitivity(M=0.01, w_hi=50.0)],
                                 [1.0, 10.0, 50.0], {"integrators": 0}, maxiter=5)
    r = design(d)
    assert not r.ok
    assert r.infeasibility.reason == LOOP_NOT_FOUND
    out = r.to_json()["infeasibility"]
    assert out["reason"] == LOOP_NOT_FOUND and out["binding_frequency"] in (1.0, 10.0, 50.0)


@pytest.mark.parametrize("structure", sorted(STRUCTURES))
def test_grid_score_tables_give_the_direct_score_bit_for_bit(structure):
    """The grid search's table lookup (_GridScore) against the direct |F| of _fdb on
    every grid point: the same numbers, so the same grid points start the polish."""
    from hydroqft.qft import prefilter as PF

    nz, npole, nc = STRUCTURES[structure]
    rng = np.random.default_rng(3)
    w = np.logspace(-1, 2, 17)
    lo = -rng.uniform(0, 30, w.size)
    hi = lo + rng.uniform(0, 20, w.size)
    wide = (hi - lo) > PF.WIDE_BAND_DB
    assert wide.any() and not wide.all()
    axis, damp = np.linspace(-1, 3, 9), np.linspace(0.3, 1.0, 6)
    axes = [axis] * (nz + npole + nc) + [damp] * nc
    idx = np.stack(np.meshgrid(*[np.arange(a.size) for a in axes], indexing="ij"),
                   -1).reshape(-1, len(axes))
    mesh = np.column_stack([a[idx[:, k]] for k, a in enumerate(axes)])
    f = PF._fdb(w, mesh, nz, nc)
    m = np.minimum(f - lo, hi - f)
    direct = m.min(-1) + PF.CENTERING_WEIGHT * m[..., wide].min(-1)
    np.testing.assert_array_equal(PF._GridScore(w, axis, damp, nz, nc, lo, hi, wide)(idx),
                                  direct)
