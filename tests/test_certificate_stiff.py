"""The common Lyapunov function of a stiff family (the force mode of a 25 kg / 2000 psi
rig at 200 Hz with the thesis's force pair): in the original coordinates the state spans
1e8 and LAPACK's symmetric eigensolver does not converge on ``A^T P A - rho^2 P``;
the certificate is computed in the LMI's well-conditioned coordinates instead and must
hold there, checked by iterating the members themselves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hydroqft.contact.certificate.modes import common_lyapunov, scaling

As = list(np.load(Path(__file__).parent / "data" / "certificate_stiff_force_family.npy"))


def test_stiff_family_gets_a_common_lyapunov_function():
    pytest.importorskip("cvxpy")
    res = common_lyapunov(As)
    radii = [float(np.max(np.abs(np.linalg.eigvals(A)))) for A in As]
    assert res.feasible and res.rho_lower == pytest.approx(max(radii), rel=1e-12)
    assert max(radii) <= res.rho < 1.0
    assert res.residual is not None and res.residual <= 1e-9
    # independent check: V(x) = x^T P x contracts by rho^2 along trajectories of every
    # member, from random states, in the scaled coordinates (where the rounding of a
    # 1e8-wide state does not swamp the decrease)
    T = scaling(As[0])
    Ti = np.linalg.inv(T)
    Ps = Ti.T @ res.P @ Ti
    rng = np.random.default_rng(0)
    for A in As:
        S = T @ A @ Ti
        for _ in range(20):
            z = rng.standard_normal(S.shape[0])
            for _k in range(50):
                z1 = S @ z
                assert z1 @ Ps @ z1 <= res.rho ** 2 * (z @ Ps @ z) * (1 + 1e-6)
                z = z1 / np.linalg.norm(z1)
