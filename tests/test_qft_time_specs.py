"""Tu/Tl from step-response figures of merit, and python-control interop of the QFT API."""

import control
import numpy as np
import pytest
from scipy import signal

from hydroqft.errors import HydroqftError
from hydroqft.qft import PlantFamily, RobustStability, verify
from hydroqft.qft.time_specs import settling_time, step_figures, tracking_models


def _brute(tf, t_end=10.0):
    """Overshoot and 2 % settling time by plain sampling (no interpolation)."""
    t = np.linspace(0, t_end, 200001)
    _, y = signal.step((tf.num_coeffs, tf.den_coeffs), T=t)
    out = np.flatnonzero(np.abs(y - 1) > 0.02)
    return (y.max() - 1) * 100, t[out[-1] + 1]


@pytest.mark.parametrize("os_pct, ts, tl", [(5.0, 1.0, None), (10.0, 0.5, 1.2), (2.0, 2.0, 5.0)])
def test_tracking_models_hit_the_figures(os_pct, ts, tl):
    Tu, Tl = tracking_models(os_pct, ts, lower_settling_time=tl)
    ov, st = _brute(Tu, 12 * ts)
    assert ov == pytest.approx(os_pct, abs=1e-3)
    assert st == pytest.approx(ts, rel=1e-3)
    ov_l, st_l = _brute(Tl, 12 * ts)
    assert ov_l < 1e-9
    assert st_l == pytest.approx(1.5 * ts if tl is None else tl, rel=1e-3)
    w = np.geomspace(1e-3, 1e4, 2000)
    assert np.all(np.abs(Tl.freqresp(w)) <= np.abs(Tu.freqresp(w)) * (1 + 1e-9))
    # second-order Tu: damping from the overshoot formula
    zeta = -np.log(os_pct / 100) / np.sqrt(np.pi ** 2 + np.log(os_pct / 100) ** 2)
    a2, a1, a0 = Tu.den_coeffs / Tu.den_coeffs[0]
    assert a1 / (2 * np.sqrt(a0)) == pytest.approx(zeta, rel=1e-9)


def test_step_figures_of_the_thesis_bounds():
    from hydroqft.controllers.library import get

    f = step_figures(get("Tu_4.22a"), 10.0)
    # (4.22a): "a 5 % peak overshoot and ~1 s settling time"
    assert f["overshoot_percent"] == pytest.approx(5.13, abs=0.01)
    assert f["settling_time"] == pytest.approx(1.089, abs=0.002)
    assert step_figures(get("Tl_4.22b"), 10.0)["overshoot_percent"] < 1e-6


def test_settling_time_interpolates_the_band_edge():
    t = np.array([0.0, 1.0, 2.0])
    y = np.array([0.0, 0.96, 1.0])
    assert settling_time(t, y) == pytest.approx(1.5)


def test_tracking_models_bad_input():
    with pytest.raises(HydroqftError, match="overshoot"):
        tracking_models(0.0, 1.0)
    with pytest.raises(HydroqftError, match="settling_time"):
        tracking_models(5.0, -1.0)
    with pytest.raises(HydroqftError, match="Tl"):
        tracking_models(1.0, 1.0, lower_settling_time=0.2)


def test_python_control_objects_are_accepted():
    fam = PlantFamily.from_transfer_functions([control.tf([1], [1, 1, 0]),
                                               control.tf([2], [1, 1, 0])])
    wp = np.sqrt(2.0) * np.sqrt(1 - 2 / 8)          # resonance of 2/(s^2 + s + 2)
    res = verify(fam, control.tf([1], [1]), None, [RobustStability(M=control.tf([1.4], [1]))],
                 omega=np.array([0.5, wp, 3.0]))
    # |T| = |L/(1+L)| for L = 2/(s(s+1)): peak 1/(2 zeta sqrt(1-zeta^2)), zeta = 1/(2 sqrt 2)
    z = 1 / (2 * np.sqrt(2))
    peak = 1 / (2 * z * np.sqrt(1 - z * z))
    assert res.checks[0].worst_margin_db == pytest.approx(20 * np.log10(1.4 / peak), abs=1e-9)
    with pytest.raises(HydroqftError, match="discrete"):
        PlantFamily.from_transfer_functions([control.tf([1], [1, -0.5], 0.01)])
    with pytest.raises(HydroqftError, match="plant 0"):
        PlantFamily.from_transfer_functions(["nope"])
