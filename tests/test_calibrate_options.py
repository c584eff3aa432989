"""calibrate's ranges and option checks (issue 24, item 3): --bounds with units, bounds
in the rig file, plausible default ranges, parameters that are not physical unknowns,
one-line refusals of bad counts, and a record the model does not settle in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.cli import main
from hydroqft.cli.calibrate import file_bounds, parse_bounds
from hydroqft.errors import HydroqftError
from hydroqft.ident import CalibrationRecord
from hydroqft.ident.calibration import Calibrator
from hydroqft.ident.calibration.logs import write_log
from hydroqft.ident.calibration.settings import prepare_records
from hydroqft.ident.calibration.space import parameter_bounds

RIG = ActuatorParameters.default()


def test_bounds_with_units_and_in_the_rig_file(tmp_path):
    got = parse_bounds(["beta=0.3 GPa:1.8 GPa", "d=100:2000,k_e=10 kN/m:1 MN/m"])
    assert got == {"beta": pytest.approx((0.3e9, 1.8e9)), "d": (100.0, 2000.0),
                   "k_e": pytest.approx((1e4, 1e6))}
    rig = tmp_path / "rig.toml"
    rig.write_text('[parameters]\ntau = 0.03\n\n[calibration.bounds]\n'
                   'd = ["100 N*s/m", "2000 N*s/m"]\ntau = ["5 ms", "80 ms"]\n')
    assert file_bounds(str(rig)) == {"d": (100.0, 2000.0), "tau": pytest.approx((5e-3, 0.08))}
    assert ActuatorParameters.from_toml(rig).valve_time_constant == 0.03
    for bad, msg in (("d=100", "give NAME=LOW:HIGH"), ("d=2000:100", "low end must be below"),
                     ("beta=1 kg:2 kg", "beta=1 kg:2 kg")):
        with pytest.raises(HydroqftError, match=msg):
            parse_bounds([bad])


def test_default_ranges_are_plausible_not_the_thesis_table():
    assert parameter_bounds("beta", RIG) == (0.2e9, 2.0e9)     # Table 4.2: [0.5, 1.5] GPa
    lo, hi = parameter_bounds("d", RIG)
    assert lo <= 520.0 <= hi and lo < 300.0 and hi > 2000.0    # Table 4.2: [300, 500]
    assert parameter_bounds("tau", RIG) == (1e-3, 0.1)
    assert parameter_bounds("f_s", RIG) == pytest.approx((0.05 * RIG.stiction,
                                                          20 * RIG.stiction))


@pytest.mark.parametrize("argv, msg", [
    (["--fit", "g"], "parameter g is not a physical unknown"),
    (["--fit", "f_samp"], "parameter f_samp is not a physical unknown"),
    (["--fit", "tau,sigma_x"], "parameter sigma_x is not a physical unknown"),
    (["--fit", "tau", "--seed", "-1"], r"--seed -1: give seed from 0"),
    (["--fit", "tau", "--profile", "-1"], r"--profile -1: give profiled parameters from 0"),
    (["--fit", "tau", "--starts", "0"], r"--starts 0: give starting points from 1 to 64"),
    (["--fit", "tau", "--starts", "100000"], r"--starts 100000: give starting points"),
    (["--fit", "tau", "--bootstrap", "1000000000"], r"--bootstrap 1000000000: give boot"),
    (["--fit", "tau", "--bounds", "tau=1:"], r"--bounds 'tau=1:': give NAME=LOW:HIGH"),
    (["--fit", "tau", "--bounds", "d=100:900"], r"bounds: d is not among the fitted"),
])
def test_cli_refusals_are_one_line(tmp_path, capsys, argv, msg):
    t = np.arange(101) / 200.0
    rec = CalibrationRecord("open", "open_loop", t, {"u": 0 * t + 1.0, "x": 0 * t},
                            contact="none")
    log = write_log(tmp_path / "open.csv", rec)
    assert main(["calibrate", str(log), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    import re
    assert re.search(msg, err), err


def test_a_step_the_start_model_does_not_settle_is_not_refused_as_short():
    # a position step the start model cannot settle: a huge friction makes it stall
    stuck = RIG.with_overrides(f_s=2e4, f_c=1e4)
    t = np.arange(401) / 200.0
    rec = CalibrationRecord("x", "position_step", t, {"x": 0.01 * (1 - np.exp(-t / 0.1))},
                            set_point=0.01, controller="position")
    from hydroqft.ident.calibration.runs import settling_time
    assert math.isinf(settling_time(rec, stuck))
    assert prepare_records([rec], stuck, check=True) == [rec]


def test_not_identifiable_keeps_its_start_value_in_rig_toml():
    t = np.arange(121) / 200.0
    u = np.where(t < 0.05, 0.0, 1.2)
    from hydroqft.ident.calibration.runs import simulate_record
    truth = RIG.with_overrides(tau=0.034)
    stub = CalibrationRecord("open", "open_loop", t, {"u": u, "x": 0 * t}, contact="none",
                             initial_position=-0.08)
    x = simulate_record(stub, truth, substeps=64)["x"]
    x = x + np.random.default_rng(1).normal(0, 1e-5, x.size)
    rec = CalibrationRecord("open", "open_loop", t, {"u": u, "x": x}, contact="none",
                            initial_position=-0.08)
    cal = Calibrator(["tau", "k_s"], profile=["k_s"], check=False).fit([rec])
    assert not cal.identifiable_["k_s"]
    text = cal.result_.rig_toml()
    line = next(li for li in text.splitlines() if li.startswith("k_s ="))
    assert f"value = {RIG.sensor_stiffness!r}" in line and "start value is kept" in line


@pytest.mark.parametrize("header, msg", [
    ({"set_point": 1e30, "controller": "force-nonlinear"},
     r"set_point = 1e\+30 N is outside the load cell's range \(force_range\), "
     r"\[-2.25e\+04, 2.25e\+04\] N"),
    ({"set_point": 1500.0, "controller": "position"},
     r"controller = 'position' is a position controller; a force_step record needs a force "
     r"controller \(force-linear, force-nonlinear, or a controllers file\)"),
    ({"set_point": 1500.0, "controller": "G_5.20"}, r"'G_5.20' is a position controller"),
])
def test_a_force_step_header_that_cannot_be_true_is_refused(tmp_path, capsys, header, msg):
    """Issue 28's false results: a set-point of 1e30 N and a position controller named on a
    force step ran to a -1075 % / 65 % fit and exit 0; now one line, exit 2."""
    t = np.arange(401) / 200.0
    rec = CalibrationRecord("f", "force_step", t, {"f": np.minimum(t, 1.0) * 1500.0},
                            **header)
    log = write_log(tmp_path / "f.csv", rec)
    assert main(["calibrate", str(log), "--fit", "tau"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    import re
    assert re.search(msg, err), err


def test_a_position_set_point_outside_the_stroke_is_refused(tmp_path, capsys):
    t = np.arange(401) / 200.0
    rec = CalibrationRecord("x", "position_step", t, {"x": 0 * t}, set_point=0.5,
                            controller="position")
    log = write_log(tmp_path / "x.csv", rec)
    assert main(["calibrate", str(log), "--fit", "tau"]) == 2
    err = capsys.readouterr().err
    assert "0.5 m" in err and "outside the stroke" in err and len(err.splitlines()) == 1


def test_starts_that_are_not_a_power_of_two_draw_the_same_points_without_a_warning():
    """--starts 4 printed scipy's Sobol' balance warning; the draw is now the first points
    of a power-of-two draw, which are the points sobol.random(3) gave."""
    import warnings

    from scipy.stats import qmc

    from hydroqft.ident.calibration.optimize import multistart

    seen = []

    class Problem:       # records the starting points multistart tries
        def residuals(self, z):
            seen.append(np.array(z))
            return np.asarray(z) - 0.5

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        multistart(Problem(), np.full(2, 0.5), 4, 7, 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        expected = qmc.Sobol(2, scramble=True, seed=7).random(3)
    starts = [z for z in seen if any(np.allclose(z, e) for e in expected)]
    assert len({tuple(np.round(z, 12)) for z in starts}) == 3


def test_a_record_over_the_sample_limit_is_refused_before_any_simulation(monkeypatch):
    """A 2 M-row log ran for minutes before; the limit is checked when the records are
    prepared (hydroqft.budget 'calibrate record samples')."""
    from hydroqft import budget
    from hydroqft.ident.calibration import runs

    def no_simulation(*a, **k):
        raise AssertionError("simulated before the limit was checked")

    monkeypatch.setattr(runs, "simulate_record", no_simulation)
    most = int(budget.limit("calibrate record samples").high)
    t = np.arange(most + 1) / 200.0
    rec = CalibrationRecord("long", "open_loop", t, {"u": np.sin(t), "x": 0 * t},
                            contact="none")
    with pytest.raises(budget.LimitError, match=r"record long: 1,000,001 samples, over the "
                       r"limit of 1,000,000 per record"):
        prepare_records([rec], RIG, check=True)


def test_the_step_search_stays_under_the_per_run_budget(monkeypatch):
    """A long record's step doubling stops where one simulation of it would exceed
    MAX_STEPS_PER_RUN RK4 steps (a 200 k-sample record: 64 steps per sample, not 1024)."""
    from hydroqft.ident.calibration import runs

    t = np.arange(801) / 200.0
    rec = CalibrationRecord("open", "open_loop", t, {"u": 0.3 * np.sign(np.sin(3 * t)),
                                                     "x": 0 * t}, contact="none")
    tried = []
    real = runs.simulate_record

    def counting(record, params, *, substeps=None, **kw):
        tried.append(substeps)
        return real(record, params, substeps=substeps, **kw)

    monkeypatch.setattr(runs, "simulate_record", counting)
    monkeypatch.setattr(runs, "MAX_STEPS_PER_RUN", 801 * 16)
    n, _ = runs.converged_substeps(rec, RIG, {"x": 1e-9})    # never converges to 1e-9 m
    assert n <= 16 and max(tried) * 801 <= 801 * 16


def test_calibrate_prints_progress_lines_while_it_runs(tmp_path, capsys, monkeypatch):
    from hydroqft import progress

    monkeypatch.setattr(progress, "LINE_INTERVAL_S", 0.2)
    t = np.arange(161) / 200.0
    rec = CalibrationRecord("open", "open_loop", t, {"u": 0.8 * np.sign(np.sin(4 * t) + 1e-9),
                                                     "x": 0.01 * np.sin(4 * t)},
                            contact="none")
    log = write_log(tmp_path / "open.csv", rec)
    main(["calibrate", str(log), "--fit", "tau", "--no-plot"])
    err = capsys.readouterr().err
    assert "calibrate (1 record(s), fitting tau): " in err and " s elapsed" in err
    assert "calibrate (1 record(s), fitting tau): done in" in err
