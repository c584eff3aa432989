"""The tracking bound is exact: a 0.001 dB brute-force scan finds no misclassified point.

Random templates ``p_k = P_k/P0`` (3 to 60 plants, magnitude spreads up to 30 dB,
phase spreads up to 120 deg, some clustered like a lightly damped resonance) at random
``L0`` phases; every ``(template, phase, |L0|)`` point of a 0.001 dB scan is classified by
``max_k |T_k| / min_k |T_k| <= delta`` evaluated directly and compared with the computed
allowed set.  Points within ``TOL_DB`` of a computed boundary are the only ones left out
(floating-point rounding of the boundary itself).
"""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft.qft.specs import BoundGrid, Tracking

TOL_DB = 1e-6
XG = np.arange(-40.0, 60.0, 1e-3)  # 0.001 dB scan


def random_template(rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(3, 61))
    mag_db = rng.uniform(0.5, 30.0) * (rng.random(n) - 0.5)
    ph = np.radians(rng.uniform(2.0, 120.0)) * (rng.random(n) - 0.5)
    if rng.random() < 0.3:  # a resonance-like cluster: phase and magnitude move together
        t = rng.random(n)
        mag_db = rng.uniform(5.0, 25.0) * np.sin(np.pi * t)
        ph = -np.pi * t * rng.uniform(0.3, 1.0)
    p = 10.0 ** (mag_db / 20.0) * np.exp(1j * ph)
    return np.concatenate([[1.0 + 0j], p])


def brute_allowed(p: np.ndarray, phi: float, delta: float, x: np.ndarray) -> np.ndarray:
    """``max_k |T_k| <= delta min_k |T_k|`` at each ``|L0|`` of ``x`` (dB), L0 phase ``phi``
    (rad), evaluated directly in real arithmetic: with ``L = m q``, ``m = 10^(x/20)``,
    ``q = p e^(j phi)``, ``|T|^2 = m^2 |p|^2 / (1 + 2 m Re q + m^2 |p|^2)`` (the same
    classification as complex ``|L/(1 + L)|`` on every point of these tests, at a third
    of the time)."""
    out = np.empty(x.shape, dtype=bool)
    q = p * np.exp(1j * phi)
    a2, re = np.abs(p) ** 2, q.real
    for i in range(0, x.size, 8192):  # chunks keep the arrays in cache
        m = 10.0 ** (x[i:i + 8192] / 20.0)[:, None]
        m2a2 = m * m * a2[None, :]
        t2 = m2a2 / (1.0 + 2.0 * m * re[None, :] + m2a2)
        out[i:i + 8192] = t2.max(axis=1) <= delta * delta * t2.min(axis=1)
    return out


def computed_allowed(lo: np.ndarray, hi: np.ndarray, n: int, x: np.ndarray):
    inside = np.zeros(x.shape, dtype=bool)
    near = np.zeros(x.shape, dtype=bool)
    for a, b in zip(lo[:n], hi[:n], strict=True):
        inside |= (x >= a) & (x <= b)
        for e in (a, b):
            if np.isfinite(e):
                near |= np.abs(x - e) <= TOL_DB
    return inside, near


def test_tracking_bound_has_no_misclassified_point():
    rng = np.random.default_rng(20261215)
    n_templates, n_phases = 14, 3
    checked = wrong_allowed = wrong_forbidden = slivers = 0
    for _ in range(n_templates):
        p = random_template(rng)
        delta = float(10.0 ** (rng.uniform(0.1, 6.0) / 20.0))
        phases = np.radians(np.arange(-360.0, 0.5, 1.0))
        grid = BoundGrid(np.array([1.0]), phases, p[None, :], np.array([1.0 + 0j]))
        spec = Tracking(Tu=delta, Tl=1.0)
        lo, hi, cnt = spec.bound(grid, np.array([True]))
        # check a phase with a multi-valued bound (if any) and random ones
        multi = np.flatnonzero(cnt[0] > 1)
        pick = rng.choice(phases.size, n_phases, replace=False)
        if multi.size:
            pick[0] = multi[rng.integers(multi.size)]
        for j in pick:
            phi = phases[j]
            n = int(cnt[0, j])
            got, near = computed_allowed(lo[0, j], hi[0, j], n, XG)
            ref = brute_allowed(p, float(phi), delta, XG)
            keep = ~near
            checked += int(np.count_nonzero(keep))
            wrong_allowed += int(np.count_nonzero(got & ~ref & keep))
            wrong_forbidden += int(np.count_nonzero(~got & ref & keep))
            # forbidden bands between two allowed intervals narrower than a 2 dB scan step
            gaps = lo[0, j, 1:n] - hi[0, j, : n - 1]
            slivers += int(np.count_nonzero(gaps < 2.0))
    assert checked >= 100_000
    assert wrong_allowed == 0
    assert wrong_forbidden == 0
    assert slivers >= 1  # the set includes bands a 2 dB magnitude scan can step over


def test_tracking_bound_ends_far_out():
    # delta -> 1: allowed only far above the template; below everything the spread is
    # max|p|/min|p| (allowed iff <= delta)
    rng = np.random.default_rng(7)
    p = np.concatenate([[1.0 + 0j], 10.0 ** (rng.uniform(-0.2, 0.2, 12) / 20.0)
                        * np.exp(1j * rng.uniform(-0.3, 0.3, 12))])
    phases = np.radians(np.array([-270.0, -180.0, -90.0]))
    grid = BoundGrid(np.array([1.0]), phases, p[None, :], np.array([1.0 + 0j]))
    for delta in (1.0 + 1e-6, 1.0005, 3.0):
        lo, hi, cnt = Tracking(Tu=delta, Tl=1.0).bound(grid, np.array([True]))
        spread_low = np.abs(p).max() / np.abs(p).min()
        for j, phi in enumerate(phases):
            n = int(cnt[0, j])
            assert hi[0, j, n - 1] == np.inf
            assert (lo[0, j, 0] == -np.inf) == (spread_low <= delta)
            top = lo[0, j, n - 1]
            base = top if np.isfinite(top) else 0.0
            x = np.array([base + 1e-6, base + 1.0, base + 50.0, base + 200.0])
            assert brute_allowed(p, float(phi), delta, x).all()
            if np.isfinite(top):
                assert not brute_allowed(p, float(phi), delta, np.array([top - 1e-3]))[0]


def test_tracking_bound_thousand_plants_vs_brute_force():
    # a 1000-plant two-parameter template: a gain range and a lightly damped mode
    k = np.geomspace(1.0, 4.0, 40)
    z = np.linspace(0.05, 0.6, 25)
    wn = 4.0
    w = 5.0
    P = (k[:, None] / ((1j * w) ** 2 + 2 * z[None, :] * wn * 1j * w + wn**2)).ravel()
    P0 = P[0]
    phases = np.radians(np.arange(-340.0, 0.0, 67.0))
    grid = BoundGrid(np.array([w]), phases, P[None, :], np.array([P0]))
    delta = 10.0 ** (3.0 / 20.0)
    lo, hi, cnt = Tracking(Tu=delta, Tl=1.0).bound(grid, np.array([True]))
    xg = np.arange(-30.0, 30.0, 2e-3)
    for j, phi in enumerate(phases):
        got, near = computed_allowed(lo[0, j], hi[0, j], int(cnt[0, j]), xg)
        ref = brute_allowed(P / P0, float(phi), delta, xg)
        np.testing.assert_array_equal(got[~near], ref[~near])


def test_forbidden_band_the_magnitude_scan_stepped_over():
    # force_nonlinear's own template (216 plants) at 50 rad/s, L0 phase -178 deg: the
    # former 2 dB scan said [3.233, inf) dB; the spread is too large on (17.897, 18.503)
    from hydroqft.qft import compute_bounds
    from hydroqft.qft.design import as_design

    d = as_design("force_nonlinear")
    spec = next(s for s in d.specs if s.is_tracking)
    bs = compute_bounds(d.family, [spec], [50.0], [-178.0])
    iv = bs.intervals(0, 0, "tracking")
    assert len(iv) == 2 and iv[1][1] == np.inf
    assert iv[0][0] == pytest.approx(3.2331, abs=1e-4)
    assert iv[0][1] == pytest.approx(17.8974, abs=1e-4)
    assert iv[1][0] == pytest.approx(18.5032, abs=1e-4)
    p = d.family.templates([50.0])[0] / d.family.nominal_response([50.0])[0]
    delta = float(spec.delta([50.0])[0])
    xg = np.arange(0.0, 40.0, 1e-3)
    got, near = computed_allowed(bs.specs["tracking"].lo[0, 0], bs.specs["tracking"].hi[0, 0],
                                 2, xg)
    ref = brute_allowed(p, np.radians(-178.0), delta, xg)
    np.testing.assert_array_equal(got[~near], ref[~near])
    assert not ref[(xg > 17.91) & (xg < 18.49)].any()
