"""Dwell-time certificate of two-mode switched linear systems
(hydroqft.contact.certificate.dwell) against hand computation and brute force.

The pair: ``A_a = rho T_a^-1 R T_a`` and ``A_b = rho T_b^-1 R T_b`` with ``R`` the
quarter-turn rotation, ``T_a = diag(1, s)``, ``T_b = diag(s, 1)``. Each mode is stable
(eigenvalues ``+-i rho``) with the known Lyapunov matrix ``P_i = T_i^T T_i``
(``A_i^T P_i A_i = rho^2 P_i`` exactly), but ``A_b A_a = -rho^2 diag(1/s^2, s^2)`` has
spectral radius ``rho^2 s^2 = 7.29``: fast switching diverges (the classic example of
two stable matrices with an unstable product).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydroqft.contact.certificate.dwell import (
    jump_ratio,
    pair_dwell,
    periodic_divergence,
    refine_pair_dwell,
    required_dwell,
    switch_matrix,
)
from hydroqft.contact.certificate.modes import contraction_factor, sampled_mode
from hydroqft.lti import TransferFunction

RHO, S = 0.9, 3.0
QUARTER = np.array([[0.0, -1.0], [1.0, 0.0]])
T_A, T_B = np.diag([1.0, S]), np.diag([S, 1.0])
A_A = RHO * np.linalg.inv(T_A) @ QUARTER @ T_A          # [[0, -2.7], [0.3, 0]]
A_B = RHO * np.linalg.inv(T_B) @ QUARTER @ T_B          # [[0, -0.3], [2.7, 0]]
P_A, P_B = T_A.T @ T_A, T_B.T @ T_B                     # diag(1, 9), diag(9, 1)
# the switch keeps the state; the mode left runs its last sample in the jump
M_AB, M_BA = A_A, A_B
# hand: mu_ab = rho^2 ||T_b T_a^-1||^2 = rho^2 s^2 (and the same back)
MU = RHO ** 2 * S ** 2                                   # 7.29
# hand: tau_b - 1 > ln(mu^2) / (-2 ln rho) = 18.85, so tau_b = 20 with one sample in a
DWELL = 20


def _cycle(tau_a: int, tau_b: int) -> np.ndarray:
    """One a -> b -> a cycle, written out sample by sample (no library call)."""
    C = np.eye(2)
    for _ in range(tau_a - 1):
        C = A_A @ C
    C = M_AB @ C
    for _ in range(tau_b - 1):
        C = A_B @ C
    return M_BA @ C


def _radius(X: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(X))))


def test_hand_pair_lyapunov_rates_and_jump_ratios():
    np.testing.assert_allclose(A_A, [[0.0, -2.7], [0.3, 0.0]], atol=1e-15)
    np.testing.assert_allclose(A_B, [[0.0, -0.3], [2.7, 0.0]], atol=1e-15)
    assert _radius(A_A) == pytest.approx(RHO) and _radius(A_B) == pytest.approx(RHO)
    np.testing.assert_allclose(A_B @ A_A, np.diag([-RHO ** 2 / S ** 2, -RHO ** 2 * S ** 2]),
                               atol=1e-14)
    assert _radius(A_B @ A_A) == pytest.approx(7.29, rel=1e-14)
    # the known Lyapunov matrices certify exactly rho per sample
    np.testing.assert_allclose(A_A.T @ P_A @ A_A, RHO ** 2 * P_A, atol=1e-14)
    assert contraction_factor(A_A, P_A) == pytest.approx(RHO, rel=1e-12)
    assert contraction_factor(A_B, P_B) == pytest.approx(RHO, rel=1e-12)
    assert jump_ratio(M_AB, P_A, P_B) == pytest.approx(MU, rel=1e-12)
    assert jump_ratio(M_BA, P_B, P_A) == pytest.approx(MU, rel=1e-12)
    assert required_dwell(RHO, RHO, MU, MU) == DWELL
    # hand: 7.29^2 0.81^19 = 0.969 < 1 <= 7.29^2 0.81^18 = 1.197
    assert MU ** 2 * RHO ** (2 * (DWELL - 1)) < 1.0 <= MU ** 2 * RHO ** (2 * (DWELL - 2))


def test_jump_ratio_of_a_rectangular_switch_by_cauchy_schwarz():
    # max 9 (x1 + x2)^2 / (x1^2 + 4 x2^2) = 9 (1 + 1/4) = 11.25, at x = (4, 1)
    M = np.array([[1.0, 1.0]])
    P_from, P_to = np.diag([1.0, 4.0]), np.array([[9.0]])
    assert jump_ratio(M, P_from, P_to) == pytest.approx(11.25, rel=1e-12)
    x = np.array([4.0, 1.0])
    assert (M @ x) @ P_to @ (M @ x) / (x @ P_from @ x) == pytest.approx(11.25)


def test_switching_at_the_dwell_never_exceeds_the_certified_bound():
    """Random sequences (tau_a >= 1, tau_b >= DWELL), random initial states: at every
    sample V (of the current mode) stays below the product of the certified factors,
    never above mu_ab V_a(xi_0), and every cycle contracts by the certified factor."""
    rng = np.random.default_rng(7)
    mu_ab, mu_ba = jump_ratio(M_AB, P_A, P_B), jump_ratio(M_BA, P_B, P_A)
    rho_a, rho_b = contraction_factor(A_A, P_A), contraction_factor(A_B, P_B)
    cycle_bound = mu_ab * mu_ba * rho_b ** (2 * (DWELL - 1))
    assert cycle_bound < 1.0
    worst_peak = worst_cycle = 0.0
    for _ in range(60):
        x = rng.standard_normal(2)
        v0 = x @ P_A @ x
        for n in range(25):
            va_start = x @ P_A @ x
            factor = 1.0
            tau_a = int(rng.integers(1, 6))
            tau_b = DWELL + int(rng.integers(0, 12))
            for k in range(tau_a):
                if k:
                    x, factor = A_A @ x, factor * rho_a ** 2
                assert x @ P_A @ x <= factor * va_start * (1 + 1e-9)
            x, factor = M_AB @ x, factor * mu_ab
            for k in range(tau_b):
                if k:
                    x, factor = A_B @ x, factor * rho_b ** 2
                vb = x @ P_B @ x
                assert vb <= factor * va_start * (1 + 1e-9)
                worst_peak = max(worst_peak, vb / v0)
            x = M_BA @ x
            ratio = (x @ P_A @ x) / va_start
            assert ratio <= cycle_bound * (1 + 1e-9)
            worst_cycle = max(worst_cycle, ratio)
            if n == 0:
                assert vb / v0 <= mu_ab * (1 + 1e-9)
    assert worst_cycle < 1.0 and worst_peak <= mu_ab * (1 + 1e-9)


def test_fast_switching_diverges_and_the_dwell_is_tight_for_this_pair():
    # one sample per mode: the cycle is A_b A_a, spectral radius 7.29
    C = _cycle(1, 1)
    np.testing.assert_allclose(C, A_B @ A_A, atol=1e-15)
    x = np.array([0.0, 1.0])                    # the growing eigenvector
    for _ in range(10):
        x = C @ x
    assert np.linalg.norm(x) == pytest.approx(7.29 ** 10, rel=1e-12)
    # one sample below the certified dwell a periodic sequence still diverges
    radii = {ta: _radius(_cycle(ta, DWELL - 1)) for ta in range(1, 31)}
    assert max(radii.values()) > 1.0
    # at and above it no periodic sequence does
    assert max(_radius(_cycle(ta, tb)) for ta in range(1, 31)
               for tb in range(DWELL, DWELL + 15)) < 1.0


def test_library_certificates_agree_with_the_hand_pair():
    pd = pair_dwell(A_A, A_B, M_AB, M_BA)
    assert pd.dwell_b == DWELL
    # the balanced jump ratio: only mu_ab mu_ba is coordinate-free
    assert pd.mu_ab == pytest.approx(pd.mu_ba)
    assert refine_pair_dwell(A_A, A_B, M_AB, M_BA, upper=40) == DWELL
    grid = periodic_divergence(A_A, A_B, M_AB, M_BA, max_a=8, max_b=DWELL + 3)
    ref = np.array([[_radius(_cycle(ta, tb)) for tb in range(1, DWELL + 4)]
                    for ta in range(1, 9)])
    np.testing.assert_allclose(grid, ref, rtol=1e-10, atol=1e-14)


# --------------------------------------------------------------------------- switch matrix
FS = 10.0         # T = 0.1 s: the hand numbers below are exact decimals


@pytest.fixture(scope="module")
def double_integrators():
    """Position plant 1/s^2, force plant 2/s^2, PI controllers, prefilter 1/(0.05 s + 1).

    Hand discretization at T = 0.1 s:

    * ZOH of k/s^2 in (y, y'): Phi = [[1, T], [0, 1]], Gamma = k [T^2/2, T];
    * Tustin of kp + ki/s: b = [kp + ki T/2, -kp + ki T/2], a = [1, -1]; DF2T state
      matrix 1, C = 1, D = b0, the bumpless hold state (zero error, unit output) 1;
    * Tustin of 1/(0.05 s + 1): b = [0.5, 0.5], a = [1, 0]; steady state 0.5 at unit
      output.

    K_u = [-D, 0, 1, D] on xi = (y - r, y', controller, prefilter).
    """
    F = TransferFunction([1.0], [0.05, 1.0])
    pos = sampled_mode("position", TransferFunction([1.0, 2.0], [1.0, 0.0]), F,
                       [TransferFunction([1.0], [1.0, 0.0, 0.0])], sample_rate=FS)
    frc = sampled_mode("force", TransferFunction([0.5, 1.0], [1.0, 0.0]), F,
                       [TransferFunction([2.0], [1.0, 0.0, 0.0])], sample_rate=FS)
    return pos, frc


def test_hand_discretization_of_the_double_integrator_modes(double_integrators):
    pos, frc = double_integrators
    np.testing.assert_allclose(pos.members[0].Phi, [[1.0, 0.1], [0.0, 1.0]], atol=1e-14)
    np.testing.assert_allclose(pos.members[0].Gamma, [0.005, 0.1], atol=1e-14)
    np.testing.assert_allclose(frc.members[0].Gamma, [0.01, 0.2], atol=1e-14)
    np.testing.assert_allclose(pos.members[0].K_u, [-1.1, 0.0, 1.0, 1.1], atol=1e-14)
    np.testing.assert_allclose(frc.members[0].K_u, [-0.55, 0.0, 1.0, 0.55], atol=1e-14)
    np.testing.assert_allclose(pos.hold_state, [1.0], atol=1e-14)
    np.testing.assert_allclose(frc.prefilter_state, [0.5], atol=1e-14)


@pytest.mark.parametrize("bumpless", [False, True])
def test_switch_matrices_against_hand_computation(double_integrators, bumpless):
    pos, frc = double_integrators
    ke = 4.0
    # position -> force: plant rows k_e (Phi [I 0] + Gamma K_u) = 4 [[0.9945, 0.1, 0.005,
    # 0.0055], [-0.11, 1, 0.1, 0.11]]; controller rows hold (bumpless) or 0; prefilter
    # rows 0.5 times the first plant row
    plant = [[3.978, 0.4, 0.02, 0.022], [-0.44, 4.0, 0.4, 0.44]]
    ctrl = [[-1.1, 0.0, 1.0, 1.1]] if bumpless else [[0.0] * 4]
    pref = [[1.989, 0.2, 0.01, 0.011]]
    np.testing.assert_allclose(switch_matrix(pos, 0, frc, ke, bumpless=bumpless),
                               plant + ctrl + pref, atol=1e-14)
    # force -> position with 1/k_e: 0.25 [[0.9945, 0.1, 0.01, 0.0055], [-0.11, 1, 0.2,
    # 0.11]]
    plant = [[0.248625, 0.025, 0.0025, 0.001375], [-0.0275, 0.25, 0.05, 0.0275]]
    ctrl = [[-0.55, 0.0, 1.0, 0.55]] if bumpless else [[0.0] * 4]
    pref = [[0.1243125, 0.0125, 0.00125, 0.0006875]]
    np.testing.assert_allclose(switch_matrix(frc, 0, pos, 1.0 / ke, bumpless=bumpless),
                               plant + ctrl + pref, atol=1e-14)


def test_bumpless_switch_continues_the_control(double_integrators):
    """The incoming controller's output right after the switch (zero new error
    contribution from its state) equals the last control of the outgoing mode."""
    pos, frc = double_integrators
    xi = np.array([0.3, -1.2, 0.7, 0.4])
    M = switch_matrix(pos, 0, frc, 4.0, bumpless=True)
    z_in = (M @ xi)[2]
    u_last = pos.members[0].K_u @ xi
    assert z_in == pytest.approx(u_last, rel=1e-14)
    assert math.isclose(float((M @ xi)[0]), 4.0 * float((pos.members[0].A @ xi)[0]),
                        rel_tol=1e-14)
