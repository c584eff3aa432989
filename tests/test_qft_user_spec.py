"""A specification defined outside hydroqft is one class: bounds, verification and design use it.

The spec below limits the complementary sensitivity by a weight that is a formula in
``omega`` (``|T| <= peak / sqrt(1 + (omega/bandwidth)^2)``: a bandwidth limit), a kind of
weight the shipped specs do not take.  It only states its closed loop, its weight and the
coefficients of its quadratic inequality in ``g = |L0|``; everything else is the package's.
The checks are brute force over the family with plain ``numpy.polyval``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from hydroqft.lti import TransferFunction
from hydroqft.qft import PlantFamily, RobustStability, Sensitivity, compute_bounds, verify
from hydroqft.qft.design import design
from hydroqft.qft.problem import DesignProblem
from hydroqft.qft.specs import QuadraticSpec


@dataclass(frozen=True)
class BandLimitedT(QuadraticSpec):
    """``|L/(1+L)| <= peak / sqrt(1 + (omega/bandwidth)^2)``."""

    peak: float = 1.2
    bandwidth: float = 20.0
    kind = "band_limited_T"

    def weight(self, omega, select=None):
        w = np.asarray(omega, dtype=float)
        w = w if select is None else w[select]
        return self.peak / np.sqrt(1.0 + (w / self.bandwidth) ** 2)

    def closed_loop(self, loop):
        return loop.loop * loop.sensitivity

    def quadratic_coefficients(self, grid):
        # W^2 |1 + g r e^{j(phi+theta)}|^2 - g^2 r^2 >= 0
        W2 = self.weight(grid.omega)[:, None] ** 2
        r = grid.ratio
        return (W2 - 1.0) * r * r, 2.0 * W2 * r, np.broadcast_to(W2, r.shape)


PLANTS = [TransferFunction([k], [1.0, a, 0.0]) for k in (5.0, 10.0, 20.0) for a in (1.0, 3.0)]
USER = BandLimitedT(peak=1.3, bandwidth=8.0)


def _freq(tf: TransferFunction, w: np.ndarray) -> np.ndarray:
    s = 1j * w
    return np.polyval(tf.num_coeffs, s) / np.polyval(tf.den_coeffs, s)


def _worst_user_margin_db(G: TransferFunction, w: np.ndarray) -> float:
    """Brute force: min over plants and frequencies of 20 log10(W / |T_k|)."""
    g = _freq(G, w)
    worst = np.inf
    for P in PLANTS:
        L = _freq(P, w) * g
        worst = min(worst, float(np.min(20.0 * np.log10(USER.weight(w) / np.abs(L / (1 + L))))))
    return worst


def test_user_spec_bound_is_the_brute_force_allowed_set():
    fam = PlantFamily.from_transfer_functions(PLANTS, nominal=PLANTS[2])
    w = np.array([0.5, 4.0, 30.0])
    phases = np.arange(-350.0, -9.0, 20.0)
    b = compute_bounds(fam, [USER], w, phases)
    assert list(b.specs) == ["band_limited_T"]
    gdb = np.linspace(-40.0, 40.0, 801)
    n_forbidden = 0
    p = fam.templates(w) / fam.nominal_response(w)[:, None]
    for f in range(w.size):
        W = USER.weight(w[f:f + 1])[0]
        for j, ph in enumerate(phases):
            L = 10 ** (gdb[:, None] / 20) * np.exp(1j * np.radians(ph)) * p[f][None, :]
            ok = np.all(np.abs(L / (1 + L)) <= W, axis=1)
            n_forbidden += int(np.sum(~ok))
            inside = np.zeros(gdb.size, dtype=bool)
            for lo, hi in b.intervals(f, j, "band_limited_T"):
                inside |= (gdb >= lo) & (gdb <= hi)
            # grid points within 1e-6 dB of a boundary may go either way
            edges = [e for iv in b.intervals(f, j, "band_limited_T") for e in iv
                     if np.isfinite(e)]
            near = np.zeros(gdb.size, dtype=bool)
            for e in edges:
                near |= np.abs(gdb - e) < 1e-6
            assert np.array_equal(ok[~near], inside[~near]), (w[f], ph)
    assert 0 < n_forbidden < w.size * phases.size * gdb.size     # a real, partial bound


def test_design_meets_a_user_defined_spec_over_the_family():
    fam = PlantFamily.from_transfer_functions(PLANTS, nominal=PLANTS[2])
    base = [RobustStability(M=1.3), Sensitivity(M=0.2, w_hi=0.5)]
    freqs = [0.1, 0.5, 1, 2, 5, 10, 20, 50]
    structure = {"integrators": 0, "real_zeros": 1, "real_poles": 2}
    dense = np.geomspace(1e-3, 1e3, 4000)
    # without the user spec the automatic design violates it: the spec is not vacuous
    plain = design(DesignProblem.from_parts(fam, base, freqs, structure, maxiter=60))
    assert plain.satisfied
    assert _worst_user_margin_db(plain.controller, dense) < -1.0
    r = design(DesignProblem.from_parts(fam, [*base, USER], freqs, structure, maxiter=60))
    assert r.satisfied and r.ok and r.nominal_stable
    assert r.verification.names == ["stability", "sensitivity", "band_limited_T"]
    assert "band_limited_T" in r.bounds.specs
    # brute force over every plant, 4000 frequencies from 1e-3 to 1e3 rad/s
    assert _worst_user_margin_db(r.controller, dense) >= 0.0
    # the reported margin is the brute-force one on the verification grid
    grid = np.geomspace(1e-3, 1e3, 400)
    chk = r.verification["band_limited_T"]
    assert chk.worst_margin_db == pytest.approx(_worst_user_margin_db(r.controller, grid),
                                                abs=1e-9)
    again = verify(PLANTS, r.controller, None, [USER])
    assert again["band_limited_T"].worst_margin_db == chk.worst_margin_db
    js = r.to_json()
    assert [s["name"] for s in js["specs"]] == r.verification.names
    assert js["prefilter"] is None and js["optimizer"]["rounds"]
