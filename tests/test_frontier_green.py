"""The frontier's gain-spread integral (hydroqft.qft.frontier_green): the Green's function
against closed forms, the mean-value identity the limit rests on checked on concrete loops,
and the limit on the force problem at 200 Hz."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydroqft.qft import load_design
from hydroqft.qft.frontier import at_rate
from hydroqft.qft.frontier_green import equilibrium, polar_boundary
from hydroqft.qft.frontier_limit import CellSettings, margin_limit


def _polygon(points):
    p = np.asarray(points, dtype=complex)
    return p[:-1], p[1:]


def test_green_function_of_a_disc_is_its_closed_form():
    c, R = -1.0 + 0.3j, 0.5
    eq = equilibrium(*_polygon(c + R * np.exp(1j * np.linspace(0, 2 * np.pi, 401))))
    z = np.array([0.0, 2.0, -1 + 1j, 5j, c + 0.51])
    assert eq.green(z) == pytest.approx(np.log(np.abs(z - c) / R), abs=1e-4)
    assert eq.capacity == pytest.approx(R, rel=1e-4)
    assert eq.green(c + 0.2)[0] == pytest.approx(0.0, abs=1e-4)     # inside the set


def test_capacity_of_a_square_is_its_closed_form():
    # logarithmic capacity of a square of side s: Gamma(1/4)^2 / (4 pi^(3/2)) s
    corners = [1 + 1j, -1 + 1j, -1 - 1j, 1 - 1j, 1 + 1j]
    pts = np.concatenate([corners[k] + (corners[k + 1] - corners[k]) * np.linspace(0, 1, 101)[:-1]
                          for k in range(4)] + [[corners[0]]])
    eq = equilibrium(*_polygon(pts))
    assert eq.capacity == pytest.approx(math.gamma(0.25) ** 2 / (4 * math.pi ** 1.5) * 2,
                                        rel=5e-4)


def _tall_region(phase0: float = 0.0):
    """Polar cells of |L| in [-20, 20] dB and phase in [150, 210] deg (1 dB x 3 deg, the
    phase edges from ``phase0``)."""
    mag_db = np.arange(-30.0, 30.5, 1.0)
    ph_deg = np.arange(phase0, phase0 + 360.5, 3.0)
    mc, pc = 0.5 * (mag_db[1:] + mag_db[:-1]), 0.5 * (ph_deg[1:] + ph_deg[:-1])
    mask = ((mc[:, None] > -20) & (mc[:, None] < 20)
            & (pc[None, :] > 150) & (pc[None, :] < 210))
    eq = equilibrium(*polar_boundary(mask, 10 ** (mag_db / 20), np.deg2rad(ph_deg)))
    return eq, mask, mag_db, ph_deg


def _inside(L, mask, mag_db, ph_deg):
    i = np.searchsorted(mag_db, 20 * np.log10(np.abs(L))) - 1
    j = np.searchsorted(ph_deg, np.degrees(np.angle(L)) % 360) - 1
    ok = (i >= 0) & (i < mask.shape[0])
    return ok & mask[np.clip(i, 0, mask.shape[0] - 1), np.clip(j, 0, mask.shape[1] - 1)]


@pytest.mark.parametrize("gain", [0.15, 0.08])
def test_mean_of_green_over_a_stable_loop_avoiding_the_region_is_its_value_at_zero(gain):
    """The identity the limit rests on, on concrete loops: L0(z) = k / (z - 0.9) is
    stable, 0 at infinity and stays outside the region, so the mean of g_W(L0) over the
    unit circle equals g_W(0) (a dense trapezoid rule against the potential at 0)."""
    eq, mask, mag_db, ph_deg = _tall_region()
    theta = np.linspace(0.0, math.pi, 20001)
    z = np.exp(1j * theta)
    L = gain / (z - 0.9)
    assert not np.any(_inside(L, mask, mag_db, ph_deg))
    mean = np.trapezoid(eq.green(L), theta) / math.pi
    g0 = float(eq.green(0.0)[0])
    assert g0 > 0.05
    assert mean == pytest.approx(g0, rel=2e-3)


def test_the_identity_fails_for_a_loop_through_the_region():
    """The negative control: a gain that takes the loop through the region (|L0(-1)| =
    0.53 at 180 deg) breaks the identity, so the check above can fail."""
    eq, mask, mag_db, ph_deg = _tall_region()
    theta = np.linspace(0.0, math.pi, 20001)
    z = np.exp(1j * theta)
    L = 1.0 / (z - 0.9)
    assert np.any(_inside(L, mask, mag_db, ph_deg))
    mean = np.trapezoid(eq.green(L), theta) / math.pi
    assert abs(mean - float(eq.green(0.0)[0])) > 0.1 * float(eq.green(0.0)[0])


def test_force_loop_at_200_hz_is_out_of_reach_for_any_controller():
    """force_nonlinear at 200 Hz: the per-frequency part and Bode's integral allow about
    +0.6 dB over the required margins (on this coarse cover); the gain-spread integral
    proves the least margin over the required ones <= 0 dB (-0.5 dB on the default
    cover, benchmarks/frontier_numbers.md), and the position problem, whose designs keep
    their margins at 200 Hz, is not touched by it."""
    coarse = CellSettings(cell_db=1.0, cell_deg=3.0, members=6, every=4)
    force = margin_limit(at_rate(load_design("force_nonlinear"), 200.0), cells=coarse)
    assert force.pointwise_db > 0.5 and force.integral_db > 0.5
    assert force.spread_db <= 0.0
    assert force.uniform_db == force.spread_db
    position = margin_limit(at_rate(load_design("position"), 200.0), cells=coarse)
    assert position.spread_db == math.inf
    assert position.uniform_db == position.pointwise_db > 0.01


def test_midpoints_sampled_only_near_the_least_values_give_the_same_numbers(monkeypatch):
    """The cells' edge midpoints are sampled only where the corners come near a
    frequency's least value; sampling them on every cell gives the same bound to the last
    bit (a synthetic family: the tall region forbidden at every frequency, and a
    performance bound |L0| >= 25 dB at the lowest fifth of the band)."""
    import hydroqft.qft.frontier_green as fg

    # phase edges at 1.5 + 3k deg: the allowed cell nearest W at 180 deg has its least
    # g_W at an arc's midpoint, not at a corner
    _, mask, mag_db, ph_deg = _tall_region(1.5)
    mc = 0.5 * (mag_db[1:] + mag_db[:-1])
    theta = np.linspace(0.01, 3.1, 40)
    keys = np.ones((theta.size, mask.size + 2))
    keys[:, :mask.size][:, mask.ravel()] = -1.0
    low = np.repeat(mc < 25.0, ph_deg.size - 1)
    keys[:8, :mask.size][:, low] = -1.0
    keys[:8, mask.size] = -1.0                   # the disc round 0 too
    some = fg.spread_test(keys, theta, 0.0, mag_db, ph_deg)
    monkeypatch.setattr(fg, "REFINE", (np.inf, 0.0))
    every = fg.spread_test(keys, theta, 0.0, mag_db, ph_deg)
    monkeypatch.setattr(fg, "REFINE", (-np.inf, 0.0))
    corners = fg.spread_test(keys, theta, 0.0, mag_db, ph_deg)
    assert some.cells == every.cells == int(mask.sum())
    assert some.mean_lower == every.mean_lower and some.green_at_zero == every.green_at_zero
    assert 0.0 < every.mean_lower < corners.mean_lower      # the midpoints do matter here


def test_cli_names_the_premises_when_the_gain_spread_integral_decides(capsys):
    """`qft frontier`'s verdict line: "IMPOSSIBLE for any controller" carries the
    gain-spread integral's premises when that part decides, and not otherwise."""
    import types

    from hydroqft.cli.qft_frontier import _print

    def line(**m):
        lim = types.SimpleNamespace(sample_rate=200.0, **m)
        _print(types.SimpleNamespace(table=lambda: "", limits=[lim], relaxations=[],
                                     violations=()))
        return capsys.readouterr().out

    spread = line(uniform_db=-0.5, pointwise_db=0.52, integral_db=0.75, spread_db=-0.5)
    assert "IMPOSSIBLE for any controller with its poles in the closed unit disc" in spread
    pointwise = line(uniform_db=-0.3, pointwise_db=-0.3, integral_db=0.75, spread_db=math.inf)
    assert "IMPOSSIBLE for any controller\n" in pointwise
    assert "not ruled out" in line(uniform_db=0.5, pointwise_db=0.52, integral_db=0.75,
                                   spread_db=0.5)
