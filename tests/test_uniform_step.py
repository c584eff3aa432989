"""hydroqft.lti.hold.uniform_step_response: scipy.signal.lsim's zero-order-hold step
response with the time loop compiled, equal to it bit for bit."""

from __future__ import annotations

import numpy as np
from scipy import signal

from hydroqft.lti import TransferFunction
from hydroqft.lti.hold import uniform_step_response


def test_equal_to_lsim_bit_for_bit_on_random_systems():
    rng = np.random.default_rng(27)
    for _ in range(200):
        n = int(rng.integers(1, 6))
        den = np.poly(-10.0 ** rng.uniform(-1, 3, n))
        num = rng.standard_normal(int(rng.integers(1, n + 2)))      # strictly proper or not
        A, B, C, D = signal.tf2ss(num, den)
        t = np.arange(int(rng.integers(3, 1500))) * float(10.0 ** rng.uniform(-4, -2))
        x0 = rng.standard_normal(A.shape[0]) * float(rng.integers(0, 2))
        _, ref, _ = signal.lsim((A, B, C, D), np.ones(t.size), t, X0=x0, interp=False)
        assert np.array_equal(uniform_step_response(A, B, C, D, t, x0), ref)


def test_the_step_of_a_transfer_function_against_its_closed_form():
    # 1/((s+1)(s+10)): y = 1/10 - e^-t/9 + e^-10t/90, an independent reference
    t = np.linspace(0.0, 3.0, 3001)
    y = TransferFunction([1.0], [1.0, 11.0, 10.0]).step(t)
    exact = 0.1 - np.exp(-t) / 9.0 + np.exp(-10.0 * t) / 90.0
    assert np.max(np.abs(y - exact)) < 1e-13          # 3000 steps of rounding: 5e-15
