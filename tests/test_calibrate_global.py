"""calibrate's default ranges and global stage (issue 24, items 2-3): plausible ranges of
every Table 4.2 parameter, batched record runs bit-identical to single ones, the batched
Jacobian equal to the point-by-point one, and the global stage finding the lowest basin
of a multi-basin cost where a local fit from the start values does not."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.errors import ParameterError
from hydroqft.ident.calibration import optimize
from hydroqft.ident.calibration.optimize import (
    GLOBAL_POINTS,
    coarse_substeps,
    global_stage,
    levenberg_marquardt,
    search,
)
from hydroqft.ident.calibration.problem import jacobian
from hydroqft.ident.calibration.runs import simulate_record, simulate_record_many, virtual_log
from hydroqft.ident.calibration.space import parameter_bounds
from hydroqft.params.uncertainty import load_box

RIG = ActuatorParameters.default()


def test_default_ranges_hold_the_commissioning_valves_and_no_thesis_box():
    """k_sp held neither test actuator's valve (Table 4.2's 1.3-1.6e-4 m/V); every Table
    4.2 parameter now has a range wider than the thesis's box."""
    lo, hi = parameter_bounds("k_sp", RIG)
    assert lo < 0.9e-4 / 5 and hi > 2.6e-4 * 3
    box = load_box("table_4_2")
    for sym in box.symbols:
        lo, hi = parameter_bounds(sym, RIG)
        assert lo < box[sym].low and box[sym].high < hi, sym
        # at least a factor 1.5 wider than the thesis's range on the log scale
        assert math.log(hi / lo) > 1.5 * math.log(box[sym].high / box[sym].low), sym


def test_an_area_bound_keeps_the_chamber_from_emptying():
    """A_i's upper end stays below V_i0 / |x_min|, where the rig refuses the area."""
    for sym, volume, stroke, field in (("A_i", RIG.volume_blind, -RIG.x_min, "area_blind"),
                                       ("A_o", RIG.volume_rod, RIG.x_max, "area_rod")):
        lo, hi = parameter_bounds(sym, RIG)
        assert lo == pytest.approx(0.5 * getattr(RIG, field))
        assert hi == pytest.approx(0.95 * volume / stroke)
        RIG.with_overrides(**{sym: hi})                      # accepted
        with pytest.raises(ParameterError, match="empties"):
            RIG.with_overrides(**{sym: volume / stroke * 1.001})


def test_batched_record_runs_are_bit_identical_to_single_ones():
    truth = RIG.with_overrides(sigma_x=1e-5, sigma_p=2e4)
    rec = virtual_log(truth, "open", "open_loop", 0.3, ["x", "p_i"], seed=3,
                      volts=lambda t: np.where(t < 0.05, 0.0, 1.2), contact="none",
                      initial_position=-0.05, substeps=8)
    rigs = [truth.with_overrides(tau=tau, beta=beta)
            for tau, beta in ((0.02, 0.8e9), (0.035, 1.2e9), (0.05, 0.5e9))]
    many = simulate_record_many(rec, rigs, substeps=8, threads=2)
    for rig, got in zip(rigs, many, strict=True):
        one = simulate_record(rec, rig, substeps=8)
        assert set(got) == {"x", "p_i"}
        for c in got:
            assert np.array_equal(got[c], one[c])
    # a parameter set the record's own facts make invalid (its smaller blind volume with a
    # larger area) is that set's error; the others run
    small = replace(rec, rig={"V_i0": 1.2e-4})
    bad = simulate_record_many(small, [rigs[0], rigs[0].with_overrides(A_i=1.3e-3)],
                               substeps=8)
    assert isinstance(bad[1], ParameterError) and "empties" in str(bad[1])
    assert np.array_equal(bad[0]["x"], simulate_record(small, rigs[0], substeps=8)["x"])


class Wells:
    """A rough two-basin least-squares cost on [0, 1]^2: a local well at (0.25, 0.3)
    (cost 4) holding the start, the global one at (0.8, 0.7) (cost 1), a plateau (20)
    between them, a small ripple;
    ``residuals_many`` counts its batched calls."""

    substeps = [64, 128]

    def __init__(self):
        self.batches = 0
        self.seen_substeps = []

    def residuals(self, z):
        z = np.asarray(z, dtype=float)
        d1 = float(np.sum((z - (0.25, 0.3)) ** 2))
        d2 = float(np.sum((z - (0.8, 0.7)) ** 2))
        well = min(4.0 + 400.0 * d1, 1.0 + 400.0 * d2, 20.0)
        ripple = 0.01 * math.sin(60.0 * z[0]) ** 2
        return np.array([math.sqrt(well + ripple), 0.0])

    def residuals_many(self, zs, substeps=None):
        self.batches += 1
        self.seen_substeps.append(substeps)
        return [self.residuals(z) for z in zs]


def test_global_stage_finds_the_lowest_basin_where_the_local_fit_does_not():
    prob = Wells()
    z0 = np.array([0.2, 0.25])
    z_local, c_local = levenberg_marquardt(prob, z0, 200)
    assert c_local > 3.9                                   # stuck in the start's basin
    a, b = np.meshgrid(np.linspace(0, 1, 401), np.linspace(0, 1, 401))  # brute force
    grid = np.minimum(np.minimum(4 + 400 * ((a - 0.25) ** 2 + (b - 0.3) ** 2),
                                 1 + 400 * ((a - 0.8) ** 2 + (b - 0.7) ** 2)), 20.0)
    grid += 0.01 * np.sin(60 * a) ** 2
    k = np.unravel_index(np.argmin(grid), grid.shape)
    brute = (float(grid[k]), float(a[k]), float(b[k]))
    prob.seen_substeps.clear()
    z, cost, fits, stage = search(prob, z0, starts=1, seed=0, max_nfev=200,
                                  global_points=16)
    # the lowest basin (cost 1, against the start's 4), to the finite-difference
    # resolution of the local fit (5 % of the range)
    assert brute[0] < 1.05 and cost < brute[0] + 0.15
    assert np.allclose(z, brute[1:], atol=0.03)
    assert fits == 1 and stage.points == 17 and len(stage.starts) == optimize.GLOBAL_REFINE
    assert stage.costs == sorted(stage.costs)
    # the points were costed in one batched call on the coarse model
    assert prob.seen_substeps[0] == coarse_substeps(Wells.substeps) == [8, 8]
    assert coarse_substeps([1024, 96, 4]) == [64, 8, 4]
    # without the global stage: the multi-start from the start values stays local
    _, c_ms, n, none = search(prob, z0, starts=1, seed=0, max_nfev=200, global_points=0)
    assert none is None and n == 1 and c_ms == pytest.approx(c_local)


def test_global_stage_points_are_the_sobol_draw():
    from scipy.stats import qmc

    seen = []

    class Flat(Wells):
        def residuals_many(self, zs, substeps=None):
            seen.extend(np.array(z) for z in zs)
            return super().residuals_many(zs, substeps)

    global_stage(Flat(), np.full(2, 0.5), 5, 1, 7, 1)
    expected = qmc.Sobol(2, scramble=True, seed=7).random_base2(3)[:5]
    assert np.allclose(seen[0], 0.5) and np.allclose(np.array(seen[1:6]), expected)


def test_batched_jacobian_equals_the_point_by_point_one():
    class One:
        def residuals(self, z):
            return np.array([math.sin(3 * z[0]) * z[1], z[0] ** 2 + math.exp(z[1]), z[1]])

    class Many(One):
        def residuals_many(self, zs):
            return [self.residuals(z) for z in zs]

    for z in (np.array([0.3, 0.6]), np.array([0.0, 1.0]), np.array([1.0, 0.02])):
        a = jacobian(One(), z, One().residuals(z), 0.05)
        b = jacobian(Many(), z, One().residuals(z), 0.05)
        assert np.array_equal(a, b)
        # against the analytic derivative (secant over 0.05: within 5 %)
        exact = np.array([[3 * math.cos(3 * z[0]) * z[1], math.sin(3 * z[0])],
                          [2 * z[0], math.exp(z[1])], [0.0, 1.0]])
        assert np.allclose(a, exact, atol=0.1)


def test_cli_default_matches_the_library():
    from hydroqft.cli import calibrate as cli

    assert cli.GLOBAL_POINTS == GLOBAL_POINTS
