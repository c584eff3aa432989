"""Rig characterization (Figs. 2.4, 2.5, 2.7): the fits return what the rig was built with."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.errors import HydroqftError
from hydroqft.ident.characterization import (
    SteadyRuns,
    fit_orifice,
    fit_tustin,
    friction_force,
    tustin_force,
)
from hydroqft.sim.runner import run_scenario
from hydroqft.sim.scenario import load_scenario

P = ActuatorParameters.default()


def test_tustin_fit_recovers_the_thesis_values_from_exact_data():
    v = np.concatenate([-np.geomspace(1e-3, 0.2, 25), np.geomspace(1e-3, 0.2, 25)])
    f = tustin_force(v, 23.0, 327.0, 400.0, 60.0)
    fit = fit_tustin(v, f)
    assert fit.coulomb_friction == pytest.approx(23.0, rel=1e-6)
    assert fit.stiction == pytest.approx(327.0, rel=1e-6)
    assert fit.viscous_damping == pytest.approx(400.0, rel=1e-6)
    assert fit.lubrication_coefficient == pytest.approx(60.0, rel=1e-6)


def test_tustin_fit_with_noise_stays_close():
    rng = np.random.default_rng(0)
    v = np.concatenate([-np.geomspace(1e-3, 0.2, 40), np.geomspace(1e-3, 0.2, 40)])
    f = tustin_force(v, 23.0, 327.0, 400.0, 60.0) + rng.normal(0.0, 3.0, v.size)
    fit = fit_tustin(v, f)
    assert fit.stiction == pytest.approx(327.0, rel=0.05)
    assert fit.lubrication_coefficient == pytest.approx(60.0, rel=0.1)
    assert fit.viscous_damping == pytest.approx(400.0, rel=0.1)
    assert fit.rms_residual < 4.0


@pytest.fixture(scope="module")
def steady():
    return SteadyRuns.from_scenario_result(run_scenario(load_scenario("fig2.4")))


def test_virtual_rig_friction_matches_the_built_in_law(steady):
    """On the virtual rig the steady runs (only at >= 1 V: below, it stick-slips) give
    friction forces equal to (2.5) with the rig's own parameters within 3 N."""
    assert steady.u.size >= 4 and np.all(np.abs(steady.u) >= 0.9)
    f = friction_force(steady, P)
    expected = tustin_force(steady.v, P.coulomb_friction, P.stiction, P.viscous_damping,
                            P.lubrication_coefficient)
    assert np.max(np.abs(f - expected)) < 3.0


def test_virtual_rig_orifice_area_gives_w_and_deadband(steady):
    fit = fit_orifice(steady, P)
    # the regularized law differs from (2.12) by < 0.25 %; the fit must return w and the
    # 0.05 V dead-band the rig was built with
    assert fit.area_gradient(P.spool_gain) == pytest.approx(P.area_gradient, rel=0.01)
    assert fit.deadband == pytest.approx(P.deadband, abs=0.01)


def test_bad_data_is_refused():
    with pytest.raises(HydroqftError, match="NaN"):
        fit_tustin([0.1, 0.2, np.nan, 0.3], [1, 2, 3, 4])
    with pytest.raises(HydroqftError, match="at least 4"):
        fit_tustin([0.1, 0.2], [1, 2])
    with pytest.raises(HydroqftError, match="zero velocity"):
        fit_tustin([0.0, 0.1, 0.2, 0.3], [1, 2, 3, 4])
    with pytest.raises(HydroqftError, match="equal lengths"):
        SteadyRuns([1.0], [0.1, 0.2], [1.0], [1.0], [1.0])
