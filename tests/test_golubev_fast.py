"""Golubev's fit-quality simulation (hydroqft.ident.golubev._simulate) runs lsim's
first-order-hold recurrence compiled: the same output as scipy.signal.lsim (to rounding)
on evenly spaced grids, and the same families."""

from __future__ import annotations

import numpy as np
from scipy import signal

from hydroqft.ident import golubev
from hydroqft.ident.equivalent import model_based_family


def _lsim(num, den, u, t):
    return np.asarray(signal.lsim((num, den), u, t)[1], dtype=float).reshape(-1)


def test_simulate_is_lsim_on_even_grids():
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 2.0, 1501)
    systems = [([1.6e5], np.polymul([1.0, 0.03], [1.0, 33.0])),      # the thesis's plant
               ([2.0, 3.0], np.poly([-1.0, -40.0, -250.0])),        # third order, a zero
               ([1.0, 0.0], [1.0, 2.0 * 0.3 * 50.0, 2500.0])]       # complex poles
    for num, den in systems:
        u = np.cumsum(rng.standard_normal(t.size)) * 1e-2
        ref = _lsim(num, den, u, t)
        got = golubev._simulate(num, den, u, t)
        assert np.max(np.abs(got - ref)) <= 1e-13 * np.ptp(ref)


def test_family_fits_are_those_of_the_lsim_path(monkeypatch):
    fast = model_based_family("force", samples=2, outputs_per_sample=2, seed=3)
    monkeypatch.setattr(golubev, "_simulate", _lsim)
    ref = model_based_family("force", samples=2, outputs_per_sample=2, seed=3)
    np.testing.assert_allclose(fast.fit_percent, ref.fit_percent, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast.alphas, ref.alphas)
