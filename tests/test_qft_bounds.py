"""QFT bounds vs brute force (dense search over |L0|)."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction
from hydroqft.params.uncertainty import UncertaintyBox
from hydroqft.qft import (
    ControlEffort,
    InputDisturbance,
    PlantFamily,
    RobustStability,
    Sensitivity,
    SensorNoise,
    Tracking,
    compute_bounds,
)

XG = np.linspace(-100.0, 100.0, 20001)  # dB grid, 0.01 dB step
G = 10.0 ** (XG / 20.0)


def random_family(n, seed):
    rng = np.random.default_rng(seed)
    tfs = []
    for _ in range(n):
        k = 10 ** rng.uniform(-1, 2)
        wn = 10 ** rng.uniform(-0.5, 1)
        z = rng.uniform(0.05, 1.5)
        tfs.append(TransferFunction([k * wn**2], [1.0, 2 * z * wn, wn**2]))
    return PlantFamily.from_transfer_functions(tfs, nominal=0)


def brute_allowed(spec, plants, p0, phi_deg):
    """Membership of each g in XG, one frequency, one L0 phase."""
    L0 = G * np.exp(1j * np.radians(phi_deg))
    L = L0[:, None] * (plants / p0)[None, :]
    if isinstance(spec, RobustStability):
        val, w = np.abs(L / (1 + L)), spec.M
    elif isinstance(spec, SensorNoise):
        val, w = np.abs(L / (1 + L)), spec.W
    elif isinstance(spec, Sensitivity):
        val, w = np.abs(1 / (1 + L)), spec.M
    elif isinstance(spec, InputDisturbance):
        val, w = np.abs(plants[None, :] / (1 + L)), spec.W
    elif isinstance(spec, ControlEffort):
        val, w = np.abs((L0 / p0)[:, None] / (1 + L)), spec.W
    return np.all(val <= w, axis=1)


def member(intervals, x):
    return np.any([(x >= a) & (x <= b) for a, b in intervals], axis=0) if intervals else (
        np.zeros_like(x, dtype=bool))


def edges_db(mask):
    i = np.flatnonzero(np.diff(mask.astype(int)) != 0)
    return 0.5 * (XG[i] + XG[i + 1])


def check_match(intervals, mask, tol=0.05):
    got = member(intervals, XG)
    bnd = np.array([e for iv in intervals for e in iv if np.isfinite(e)])
    if bnd.size:
        away = np.min(np.abs(XG[:, None] - bnd[None, :]), axis=1) > tol
    else:
        away = np.ones_like(XG, dtype=bool)
    inside = (bnd >= XG[0] + tol) & (bnd <= XG[-1] - tol) if bnd.size else bnd.astype(bool)
    np.testing.assert_array_equal(got[away], mask[away])
    be = edges_db(mask)
    assert be.size == np.count_nonzero(inside)
    for e in be:
        assert np.min(np.abs(bnd - e)) <= tol


SPECS = [RobustStability(M=1.3), Sensitivity(M=1.5), InputDisturbance(W=0.8),
         ControlEffort(W=2.0), SensorNoise(W=0.7)]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.kind)
def test_closed_form_matches_brute_force(spec, seed):
    rng = np.random.default_rng(100 + seed)
    fam = random_family(int(rng.integers(5, 21)), seed)
    omega = np.array([0.3, 2.0, 15.0])
    phases = np.sort(rng.uniform(-360, 0, 12))
    bs = compute_bounds(fam, [spec], omega, phases)
    P = fam.templates(omega)
    P0 = fam.nominal_response(omega)
    for f in range(omega.size):
        for p, ph in enumerate(phases):
            mask = brute_allowed(spec, P[f], P0[f], ph)
            check_match(bs.intervals(f, p, spec.kind), mask)


def test_composite_is_intersection():
    fam = random_family(8, 5)
    omega = [1.0, 5.0]
    phases = np.arange(-360.0, 1.0, 15.0)
    bs = compute_bounds(fam, SPECS[:3], omega, phases)
    P, P0 = fam.templates(omega), fam.nominal_response(omega)
    for f in range(2):
        for p, ph in enumerate(phases):
            mask = np.all([brute_allowed(s, P[f], P0[f], ph) for s in SPECS[:3]], axis=0)
            check_match(bs.intervals(f, p), mask)


@pytest.mark.parametrize("M", [0.7, 1.0, 1.4, 2.5])
def test_single_plant_stability_is_m_contour(M):
    fam = PlantFamily.from_transfer_functions([TransferFunction([3.0], [1.0, 1.0, 2.0])])
    phases = np.arange(-359.0, 0.0, 7.0)
    bs = compute_bounds(fam, [RobustStability(M=M)], [1.0], phases)
    for p, ph in enumerate(phases):
        for a, b in bs.intervals(0, p):
            for x in (a, b):
                if np.isfinite(x):
                    L = 10 ** (x / 20) * np.exp(1j * np.radians(ph))
                    assert abs(abs(L) / abs(1 + L) - M) < 1e-9 * max(M, 1)


def tracking_brute(plants, p0, phi_deg, delta):
    L = (G * np.exp(1j * np.radians(phi_deg)))[:, None] * (plants / p0)[None, :]
    T = np.abs(L / (1 + L))
    return T.max(axis=1) / T.min(axis=1) <= delta


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_tracking_pair_vs_brute_force(seed):
    fam = random_family(2, 40 + seed)
    omega = np.array([0.5, 3.0])
    spec = Tracking(Tu=np.array([1.3, 2.0]), Tl=np.array([1.0, 1.0]))
    phases = np.sort(np.random.default_rng(seed).uniform(-360, 0, 10))
    bs = compute_bounds(fam, [spec], omega, phases)
    P, P0 = fam.templates(omega), fam.nominal_response(omega)
    d = spec.delta(omega)
    for f in range(2):
        for p, ph in enumerate(phases):
            mask = tracking_brute(P[f], P0[f], ph, d[f])
            check_match(bs.intervals(f, p, "tracking"), mask)


def test_tracking_many_plants_default_grid():
    fam = random_family(12, 9)
    spec = Tracking(Tu=2.0, Tl=1.0)
    phases = np.arange(-350.0, 0.0, 40.0)
    bs = compute_bounds(fam, [spec], [1.0], phases)
    P, P0 = fam.templates([1.0]), fam.nominal_response([1.0])
    for p, ph in enumerate(phases):
        check_match(bs.intervals(0, p, "tracking"), tracking_brute(P[0], P0[0], ph, 2.0))


def check_match_on(xg, intervals, mask, tol=0.05):
    """As :func:`check_match` on the dB grid ``xg``."""
    got = member(intervals, xg)
    bnd = np.array([e for iv in intervals for e in iv if np.isfinite(e)])
    away = (np.min(np.abs(xg[:, None] - bnd[None, :]), axis=1) > tol if bnd.size
            else np.ones_like(xg, dtype=bool))
    np.testing.assert_array_equal(got[away], mask[away])
    i = np.flatnonzero(np.diff(mask.astype(int)) != 0)
    be = 0.5 * (xg[i] + xg[i + 1])
    inside = (bnd >= xg[0] + tol) & (bnd <= xg[-1] - tol)
    assert be.size == np.count_nonzero(inside)
    for e in be:
        assert np.min(np.abs(bnd - e)) <= tol


def tracking_brute_on(xg, plants, p0, phi_deg, delta):
    L = (10.0 ** (xg / 20.0) * np.exp(1j * np.radians(phi_deg)))[:, None] * (plants / p0)[None, :]
    T = np.abs(L / (1 + L))
    return T.max(axis=1) / T.min(axis=1) <= delta


@pytest.mark.parametrize("seed", [0, 1])
def test_tracking_boundary_above_the_initial_grid(seed):
    # delta = 1.0005 (0.004 dB): allowed only for |L0| far above +60 dB - min|p_k|
    fam = random_family(3, 60 + seed)
    spec = Tracking(Tu=1.0005, Tl=1.0)
    phases = np.sort(np.random.default_rng(seed).uniform(-360, 0, 8))
    omega = np.array([0.7])
    bs = compute_bounds(fam, [spec], omega, phases)
    P, P0 = fam.templates(omega), fam.nominal_response(omega)
    rmin = 20 * np.log10(np.abs(P[0] / P0[0])).min()
    highest = []
    for p, ph in enumerate(phases):
        iv = bs.intervals(0, p, "tracking")
        assert iv and iv[-1][1] == np.inf  # never empty: high |L0| always tracks
        highest.append(iv[-1][0])
        # 0.001 dB brute force: the exact bound also finds allowed islands ~0.007 dB wide
        xg = np.arange(-100.0, 100.0, 1e-3)
        check_match_on(xg, iv, tracking_brute_on(xg, P[0], P0[0], ph, 1.0005))
    assert max(highest) > 60.0 - rmin  # the case the old fixed grid missed


def test_tracking_force_family_low_frequencies_vs_brute_force():
    """Thesis force family (4.46) with Tu/Tl of (4.22): boundaries at 80..140 dB."""
    from hydroqft.controllers.library import get

    def mk(a1, a2, a3):
        return TransferFunction([a1], np.polymul([1.0, a2], [1.0, a3]))

    fam = PlantFamily.from_box(mk, {"a1": (1.7e4, 2.59e5), "a2": (-0.0025, 0.048),
                                    "a3": (17.3, 45.6)}, n=3)
    spec = Tracking(Tu=get("Tu_4.22a"), Tl=get("Tl_4.22b"))
    omega = np.array([0.01, 0.05, 0.1])
    phases = np.arange(-355.0, 0.0, 25.0)
    bs = compute_bounds(fam, [spec], omega, phases)
    assert np.all(bs.specs["tracking"].count >= 1)
    P, P0 = fam.templates(omega), fam.nominal_response(omega)
    d = spec.delta(omega)
    xg = np.linspace(40.0, 200.0, 16001)
    for f in range(omega.size):
        for p, ph in enumerate(phases):
            iv = bs.intervals(f, p, "tracking")
            assert iv[-1][0] > 60.0 and iv[-1][1] == np.inf
            check_match_on(xg, iv, tracking_brute_on(xg, P[f], P0[f], ph, d[f]))


def test_margin_db_and_pandas():
    fam = PlantFamily.from_transfer_functions([TransferFunction([1.0], [1.0, 1.0])])
    bs = compute_bounds(fam, [Sensitivity(M=2.0)], [1.0])
    # |1 + L| >= 0.5: at phase -180 deg the forbidden band is (-6.02, +3.52) dB
    m = bs.margin_db(0, 10 ** (10 / 20) * np.exp(-1j * np.pi))
    assert m == pytest.approx(10 - 20 * np.log10(1.5), abs=1e-6)
    m = bs.margin_db(0, 1.0 * np.exp(-1j * np.pi))
    assert m < 0
    df = bs.to_pandas()
    assert set(df.columns) >= {"spec", "omega", "phase_deg", "lo_db", "hi_db"}
    assert set(df["spec"]) == {"sensitivity", "composite"}


def test_box_sampling_and_refine():
    box = UncertaintyBox.from_ranges({"k": (1.0, 4.0), "a": (1.0, 3.0)})
    assert len(box.grid(3)) == 9 and len(box.vertices()) == 4
    assert len(box.edges(4)) == 12 and len(box.random(7, seed=1)) == 7

    def mk(k, a):
        return TransferFunction([k], [1.0, a])

    fam = PlantFamily.from_box(mk, box,
                               n=2, refine_omega=[1.0, 5.0], max_deg=2.0, max_db=0.5)
    assert fam.refinement["converged"]
    assert fam.refinement["max_step_db"] <= 0.5 and fam.refinement["max_step_deg"] <= 2.0
    assert fam.templates([1.0, 5.0]).shape == (2, len(fam))


def test_errors():
    with pytest.raises(HydroqftError):
        Tracking(Tu=1.0, Tl=2.0)
    with pytest.raises(HydroqftError):
        Tracking(Tu=TransferFunction([1.0], [1.0, 1.0]), Tl=TransferFunction([1.0], [0.1, 1.0]))
    with pytest.raises(HydroqftError):
        RobustStability(M=-1.0)
    with pytest.raises(HydroqftError):
        Sensitivity(M=np.array([1.0, 0.0]))
    with pytest.raises(HydroqftError):
        PlantFamily.from_transfer_functions([])
    with pytest.raises(HydroqftError):
        PlantFamily.from_frequency_data([1.0, 2.0], np.empty((0, 2)))
    with pytest.raises(HydroqftError):
        PlantFamily.from_frequency_data([1.0, 2.0], [[1.0, np.nan]])
    with pytest.raises(HydroqftError):
        PlantFamily.from_frequency_data([1.0, np.nan], [[1.0, 1.0]])


def test_frequency_data_family_matches_tf_family():
    fam = random_family(6, 3)
    omega = np.array([0.5, 2.0, 8.0])
    data = PlantFamily.from_frequency_data(omega, fam.templates(omega).T, nominal=0)
    a = compute_bounds(fam, [RobustStability(M=1.2)], omega)
    b = compute_bounds(data, [RobustStability(M=1.2)], omega)
    np.testing.assert_array_equal(a.composite.count, b.composite.count)
    np.testing.assert_allclose(a.composite.lo, b.composite.lo)


def test_overflow_recomputes_only_the_overflowing_frequencies_with_the_same_result():
    """run_with_cap with rows: an interval overflow recomputes only the overflowing rows;
    the bounds are those of recomputing the whole grid (the force_linear stability,
    tracking and disturbance bounds, 648 plants, need up to 53 intervals at every other
    of its bound frequencies on a 2-degree phase grid)."""
    from hydroqft.qft import _kernels as K
    from hydroqft.qft.bounds import BoundGrid
    from hydroqft.qft.design import load_design

    d = load_design("force_linear")
    w = np.unique(np.concatenate([d.omega, d.extra_omega]))[::2]
    grid = BoundGrid(w, np.radians(np.arange(-360.0, 0.5, 2.0)), d.family.templates(w),
                     d.family.nominal_response(w))
    widest = 0
    for spec in d.specs:
        act = spec.active(w)
        if spec.kind == "tracking":
            delta = spec.delta(w)
            args = (grid.ratio, grid.ratio_phase, np.ascontiguousarray(grid.phases),
                    np.ascontiguousarray((delta - 1.0) * (delta + 1.0)), act)
            fn, rows = K.tracking_bounds, (0, 1, 3, 4)
        else:
            a, b, c = (np.ascontiguousarray(v, dtype=float)
                       for v in spec.quadratic_coefficients(grid))
            args = (a, b, c, grid.ratio_phase, np.ascontiguousarray(grid.phases), act)
            fn, rows = K.quadratic_bounds, (0, 1, 2, 3, 5)
        for cap in (1, 8):
            whole = K.run_with_cap(fn, *args, cap=cap)
            part = K.run_with_cap(fn, *args, cap=cap, rows=rows)
            for x, y in zip(whole, part, strict=True):
                np.testing.assert_array_equal(x, y)
        widest = max(widest, whole[0].shape[2])
    assert widest > 8           # the overflow path ran
