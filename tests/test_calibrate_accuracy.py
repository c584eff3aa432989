"""The fit's record simulations meet their stated accuracy (issue 24, item 1).

:func:`converged_substeps` picks the RK4 step count by step doubling to
``SUBSTEP_TOLERANCE`` of the noise scale; checked here against scipy's Radau at tight
tolerance (sim/reference.py, the same model with event location for stick-slip) on short
open-loop runs in stick-slip (0.3 V) and out of it (1.5 V).  The kernel locates stick-slip
events inside the step, so the doubling converges in stick-slip too, far below its cap
(``MAX_SUBSTEPS``; before the events were located it reached the cap short of the
tolerance); the difference it reports must bound the true error.  The rig's automatic
count is not converged in stick-slip (tens of micrometres in x): the test also shows that.
"""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.ident import CalibrationRecord
from hydroqft.ident.calibration.runs import (
    MAX_SUBSTEPS,
    SUBSTEP_TOLERANCE,
    converged_substeps,
    ideal_sensors,
    record_setup,
    simulate_record,
)
from hydroqft.sim.closed_loop import simulate
from hydroqft.sim.reference import simulate_reference

RIG = ActuatorParameters.default()
#: noise scales of the fitted channels (encoder and 12-bit pressure quantization level)
SIGMA = {"x": 1e-5, "p_i": 2e4}


def _record(volts: float, duration: float) -> CalibrationRecord:
    t = np.arange(int(round(duration * 200)) + 1) / 200.0
    u = np.where(t < 0.05, 0.0, volts)
    return CalibrationRecord("open", "open_loop", t, {"u": u, "x": 0 * t, "p_i": 0 * t},
                             contact="none", initial_position=-0.05)


@pytest.mark.parametrize("volts", [0.3, 1.5])
def test_chosen_step_count_meets_its_accuracy_against_radau(volts):
    rec = _record(volts, 0.3)
    n, err = converged_substeps(rec, RIG, SIGMA)
    assert err <= SUBSTEP_TOLERANCE and n < MAX_SUBSTEPS // 4
    ref = simulate_reference(record_setup(rec, ideal_sensors(RIG)), rtol=1e-10)
    ref_y = {"x": np.interp(rec.t, ref.t, ref["x"]), "p_i": np.interp(rec.t, ref.t, ref["p_i"])}
    fit = simulate_record(rec, RIG, substeps=n)
    for c in ("x", "p_i"):
        # the error of y_n is at most about twice |y_n - y_2n| (at first order; less at
        # higher): the estimate the fit reports per record is honest
        assert np.max(np.abs(fit[c] - ref_y[c])) <= 2.0 * err * SIGMA[c], c
    if volts == 0.3:
        # the rig's automatic step count misses by far more in stick-slip
        auto = simulate(record_setup(rec, ideal_sensors(RIG)))
        assert np.max(np.abs(np.interp(rec.t, auto.t, auto["x"]) - ref_y["x"])) > 2 * SIGMA["x"]


def test_a_count_chosen_at_the_start_values_is_rechecked_where_the_fit_ends():
    """substeps_at: a +-1.6 V square wave on a rig with a steep Stribeck curve and soft
    oil (the coverage study's draw 44) needs more RK4 steps than the thesis rig's values
    chose; the count it returns meets the tolerance there, one that does stands."""
    from hydroqft.ident.calibration.runs import substeps_at

    t = np.arange(401) / 200.0
    u = 1.6 * np.sign(np.sin(2 * np.pi * 1.3 * t + 1e-9))
    rec = CalibrationRecord("square", "open_loop", t, {"u": u, "x": 0 * t, "p_i": 0 * t},
                            contact="none", initial_position=-0.05)
    steep = RIG.with_overrides(beta=4.9e8, f_c=9.0, d=168.0, tau=0.0165, f_s=702.0,
                               C_l=184.0)
    start, _ = converged_substeps(rec, RIG, SIGMA)
    more = substeps_at(rec, steep, start, SIGMA)
    assert more is not None and more[0] > start
    n, err = more
    assert err <= SUBSTEP_TOLERANCE
    half = simulate_record(rec, steep, substeps=n // 2)
    full = simulate_record(rec, steep, substeps=n)
    assert max(np.max(np.abs(full[c] - half[c])) / SIGMA[c] for c in SIGMA) == \
        pytest.approx(err, rel=1e-12)
    assert substeps_at(rec, steep, n, SIGMA) is None          # converged: it stands
    assert substeps_at(rec, RIG, start, SIGMA) is None        # where it was chosen
