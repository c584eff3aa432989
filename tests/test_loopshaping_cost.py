"""The loop shaper's and prefilter fit's single-point paths (the Nelder-Mead polishes'
objectives) against the batch / plain-numpy formulas they replace: the same double, bit for
bit, on random points inside and outside the search box (issue 27: the polish's path and
every design stay as they were)."""

import numpy as np
import pytest

from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft import PlantFamily, RobustStability, Sensitivity, Tracking, tracking_models
from hydroqft.qft import _kernels as K
from hydroqft.qft.bounds import compute_bounds
from hydroqft.qft.loopshaping import ControllerStructure, DirectChecks, _LoopCost
from hydroqft.qft.specs import LoopResponse


def _family() -> PlantFamily:
    tfs = [TransferFunction([a1], [1.0, a3 + 0.02, 0.02 * a3])
           for a1 in (2e4, 2e5) for a3 in (20.0, 45.0)]
    return PlantFamily.from_transfer_functions(tfs)


def _specs():
    Tu, Tl = tracking_models(5.0, 1.0)
    # Sensitivity only up to 5 rad/s: at the exact checks' frequencies above it the
    # spec is inactive, which takes the masked branch of DirectChecks
    return [RobustStability(M=1.4), Sensitivity(M=1.2, w_hi=5.0), Tracking(Tu=Tu, Tl=Tl)]


def _same(a: float, b: float) -> bool:
    """The same double (NaN alike, the sign of zero counts)."""
    return np.array(a, dtype=float).tobytes() == np.array(b, dtype=float).tobytes()


@pytest.fixture(scope="module")
def family_and_bounds():
    fam = _family()
    bounds = compute_bounds(fam, _specs(), [0.1, 1.0, 10.0, 50.0],
                            phases=np.arange(-360.0, 0.5, 5.0))
    return fam, bounds


@pytest.mark.parametrize("shape, w_cross_max, direct", [
    (dict(integrators=1, real_zeros=2, complex_poles=1), None, True),
    (dict(integrators=1, real_zeros=1, real_poles=1), 300.0, False),
    (dict(integrators=0, real_zeros=3, real_poles=1, complex_poles=3), 200.0, True)])
def test_single_point_cost_is_the_batch_cost_bit_for_bit(family_and_bounds, shape,
                                                          w_cross_max, direct):
    fam, bounds = family_and_bounds
    st = ControllerStructure(**shape, corner_range=(0.1, 1e4))
    omega = bounds.omega
    dc = DirectChecks(fam, _specs(), [0.7, 3.0, 8.0, 30.0]) if direct else None
    lc = _LoopCost(bounds, fam.nominal_plant, st, np.arange(omega.size),
                   st.corner_limits(omega), st.upper(omega), w_cross_max, dc)
    rng = np.random.default_rng(sum(shape.values()))
    lo, hi = lc.lo_b, lc.hi_b
    pop = lo[:, None] + (hi - lo)[:, None] * rng.random((lo.size, 4000))
    best = pop[:, np.argsort(lc.cost_batch(pop))[:20]].T       # the least penalized
    points = ([lo + (hi - lo) * rng.random(lo.size) for _ in range(100)]      # the box
              + [lo - 1.0 + (hi - lo + 2.0) * rng.random(lo.size) for _ in range(50)]
              + [b + 0.01 * rng.standard_normal(lo.size) for b in best for _ in range(5)]
              + [lo.copy(), hi.copy(), np.full(lo.size, np.nan)])
    costs = set()
    for x in points:
        n0 = lc.n_eval
        one = lc.cost(x)
        assert lc.n_eval == n0 + 1
        ref = float(lc.cost_batch(np.asarray(x)[:, None])[0])
        assert _same(one, ref), (x, one, ref)
        costs.add(one)
    # the points are not all one penalty plateau: the costs differ (the check has teeth)
    assert len(costs) > 100
    assert min(costs) < 1e3 < 1e5 < max(costs)


def _reference_margins(dc: DirectChecks, g: np.ndarray) -> np.ndarray:
    """DirectChecks' margin as first written: every spec's NaN as -inf, the minimum
    where the spec is active, starting from inf."""
    w, P = dc.omega, dc._P
    loop = LoopResponse(w, P, g)
    m = np.full(w.size, np.inf)
    for spec in dc._specs:
        v = spec.shaping_check(w, P, None)(loop)
        v = np.where(np.isnan(v), -np.inf, v)
        m = np.where(spec.active(w), np.minimum(m, v), m)
    return m


def test_direct_checks_margins_equal_the_plain_minimum_bit_for_bit():
    fam = _family()
    w = [0.7, 3.0, 8.0, 30.0, 60.0]
    rng = np.random.default_rng(5)
    for specs in (_specs(), _specs()[::-1], [RobustStability(M=1.4)],
                  [Sensitivity(M=1.2, w_lo=20.0)]):
        dc = DirectChecks(fam, specs, w)
        rows = []
        for k in range(40):
            g = (10.0 ** rng.uniform(-3, 1, len(w))) * np.exp(1j * rng.uniform(-np.pi, 0,
                                                                                len(w)))
            if k % 5 == 0:
                g[rng.integers(len(w))] = np.nan        # a NaN margin: -inf, never a pass
            with np.errstate(invalid="ignore"):
                ref = _reference_margins(dc, g)
                got = dc.margins(g)
            assert got.tobytes() == ref.tobytes()
            rows.append((g, ref))
        assert any(np.isneginf(r).any() for _, r in rows)
        assert any(np.isfinite(r).any() and not np.isneginf(r).any() for _, r in rows)
        with np.errstate(invalid="ignore"):
            stacked = dc.margins(np.array([g for g, _ in rows]))
        assert stacked.tobytes() == np.array([r for _, r in rows]).tobytes()


@pytest.mark.parametrize("nz, npole, nc, held", [(0, 2, 0, False), (1, 2, 1, True),
                                                 (0, 1, 1, False)])
def test_prefilter_polish_score_is_the_clipped_score_bit_for_bit(nz, npole, nc, held):
    from hydroqft.qft.prefilter import CENTERING_WEIGHT, PREFILTER_DAMPING, _fdb, _polish_score

    rng = np.random.default_rng(nz + 3 * npole + 7 * nc)
    w = np.geomspace(0.05, 80.0, 40)
    lo = rng.uniform(-20.0, 0.0, w.size)
    hi = lo + rng.uniform(0.0, 10.0, w.size)
    wide = (hi - lo) > 3.0
    clo, chi = -1.5, 2.5
    dlo, dhi = PREFILTER_DAMPING
    nr, extra = nz + npole, 0 if held else 1
    low = np.array([clo - extra] * (nr + nc) + [dlo] * nc)
    high = np.array([chi + extra] * (nr + nc) + [dhi] * nc)
    score = _polish_score(w, lo, hi, wide, nz, nc, low, high)
    for _ in range(200):
        x = np.concatenate([rng.uniform(-4.0, 5.0, nr + nc), rng.uniform(0.0, 1.5, nc)])
        # the polish's clip as first written: corners and dampings clipped apart
        y = np.array(x, dtype=float)
        y[..., :nr + nc] = np.clip(y[..., :nr + nc], clo - extra, chi + extra)
        y[..., nr + nc:] = np.clip(y[..., nr + nc:], dlo, dhi)
        ref = K.prefilter_score(w, y, nz, nc, lo, hi, wide, CENTERING_WEIGHT)
        assert _same(score(x), ref)
        # and the score is the numpy one of the clipped parameters (not the raw ones)
        f = _fdb(w, y, nz, nc)
        m = np.minimum(f - lo, hi - f)
        expect = m.min() + (CENTERING_WEIGHT * m[wide].min() if wide.any() else 0.0)
        assert score(x) == pytest.approx(expect, abs=1e-9)
