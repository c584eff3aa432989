"""Per-record facts in a log's header (issue 24, item 4): rig parameters by symbol with a
unit, a controllers file for closed-loop records, records of different environments in
one calibration, the sample-rate refusal and a UTF-8 byte-order mark."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.controllers.file import ControllerPair, ControllerSet
from hydroqft.controllers.library import PAIRS, get
from hydroqft.errors import HydroqftError
from hydroqft.ident import CalibrationRecord, read_log
from hydroqft.ident.calibration import Calibrator
from hydroqft.ident.calibration.logs import LogError, write_log
from hydroqft.ident.calibration.runs import record_setup, simulate_record
from hydroqft.ident.calibration.settings import prepare_records

RIG = ActuatorParameters.default()
CSV = "t [s],f [N]\n" + "\n".join(f"{i / 200:.3f},{0.0}" for i in range(101)) + "\n"


def _log(tmp_path, header: str, name: str = "f.csv", bom: bool = False):
    path = tmp_path / name
    text = header + CSV
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return path


FORCE = '# experiment = "force_step"\n# controller = "force-nonlinear"\n' \
        '# set_point = "500 N"\n'


def test_rig_facts_by_symbol_with_units_and_bom(tmp_path):
    rec = read_log(_log(tmp_path, FORCE + '# k_e = "150 kN/m"\n# supply_pressure = '
                        '"17.2 MPa"\n# f_samp = "200 Hz"\n', bom=True))
    assert rec.rig == {"k_e": pytest.approx(150e3), "p_s": pytest.approx(17.2e6),
                       "f_samp": pytest.approx(200.0)}
    setup = record_setup(rec, RIG)
    assert setup.params.environment_stiffness == pytest.approx(150e3)
    assert setup.params.supply_pressure == pytest.approx(17.2e6)
    back = read_log(write_log(tmp_path / "back.csv", rec))
    assert back.rig == pytest.approx(rec.rig)


def test_bad_facts_are_one_line_errors(tmp_path):
    with pytest.raises(LogError, match=r"k_e.*N/m") as exc:
        read_log(_log(tmp_path, FORCE + '# k_e = "150 MPa"\n'))
    assert "\n" not in str(exc.value)
    with pytest.raises(LogError, match="repeats k_e"):
        read_log(_log(tmp_path, FORCE + '# k_e = "150 kN/m"\n# environment_stiffness = 1e5\n'))
    with pytest.raises(LogError, match="no such file"):
        read_log(_log(tmp_path, FORCE + '# controllers = "nope.json"\n'))


def test_sample_rate_other_than_the_rigs_is_refused(tmp_path):
    rec = read_log(_log(tmp_path, FORCE + '# f_samp = "500 Hz"\n'))
    with pytest.raises(HydroqftError, match=r"f_samp = 500 Hz differs from the rig's 200 Hz")\
            as exc:
        prepare_records([rec], RIG, check=False)
    assert "\n" not in str(exc.value)


def test_a_stated_fact_is_not_fitted(tmp_path):
    rec = read_log(_log(tmp_path, FORCE + '# k_e = "150 kN/m"\n'))
    with pytest.raises(HydroqftError, match="states k_e in its header"):
        Calibrator(["k_e"], check=False).fit([rec])


def test_records_of_different_environments_run_each_on_its_own_rig(tmp_path):
    t = np.arange(201) / 200.0
    recs = [CalibrationRecord(f"k{k}", "force_step", t, {"f": 0 * t}, set_point=500.0,
                              controller="force-nonlinear", rig={"k_e": k})
            for k in (35e3, 100e3)]
    for rec, k in zip(recs, (35e3, 100e3), strict=True):
        direct = CalibrationRecord("d", "force_step", t, {"f": 0 * t}, set_point=500.0,
                                   controller="force-nonlinear")
        a = simulate_record(rec, RIG, substeps=16)["f"]
        b = simulate_record(direct, RIG.with_overrides(k_e=k), substeps=16)["f"]
        np.testing.assert_array_equal(a, b)
    # the two environments really differ (the test can fail)
    fa, fb = (simulate_record(r, RIG, substeps=16)["f"] for r in recs)
    assert np.max(np.abs(fa - fb)) > 20.0


def test_controllers_file_runs_the_users_controller(tmp_path):
    g, f = PAIRS["force-nonlinear"]
    path = ControllerSet({"force": ControllerPair(get(g), get(f))}, 200.0, "test").write(
        tmp_path / "ctl.json")
    rec = read_log(_log(tmp_path, '# experiment = "force_step"\n# controllers = "ctl.json"\n'
                        '# set_point = "500 N"\n'))
    assert rec.controllers_file == str(path)
    named = read_log(_log(tmp_path, FORCE, name="named.csv"))
    a = simulate_record(rec, RIG, substeps=16)["f"]
    b = simulate_record(named, RIG, substeps=16)["f"]
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    assert np.ptp(a) > 400.0
    pos = ControllerSet({"position": ControllerPair(get("G_5.20"))}, 200.0, "x").write(
        tmp_path / "pos.json")
    rec2 = read_log(_log(tmp_path, '# experiment = "force_step"\n# controllers = "pos.json"\n'
                         '# set_point = "500 N"\n', name="p.csv"))
    assert rec2.controllers_file == str(pos)
    with pytest.raises(LogError, match="has no force controller"):
        simulate_record(rec2, RIG, substeps=4)


@pytest.mark.parametrize("exp, set_point, ch, controller", [
    ("force_step", 800.0, "f", "force-nonlinear"), ("position_step", 0.02, "x", "position")])
def test_a_closed_loop_record_replays_its_logged_input(tmp_path, exp, set_point, ch,
                                                       controller):
    """drive = "logged_u": the model driven open loop by the logged valve input reproduces
    the closed loop's true output (the log's noise and the dither it fed back included)."""
    from hydroqft.sim.closed_loop import simulate

    truth = RIG.with_overrides(sigma_f=5.0, sigma_x=1e-5, tau=0.03, f_s=400.0)
    t = np.arange(401) / 200.0
    stub = CalibrationRecord("r", exp, t, {ch: 0 * t}, set_point=set_point,
                             controller=controller)
    res = simulate(record_setup(stub, truth, seed=3, substeps=64))
    logged = {ch: np.interp(t, res.t, res[f"{ch}_meas"]), "u": np.interp(t, res.t, res["u"])}
    rec = CalibrationRecord("r", exp, t, logged, set_point=set_point, drive="logged_u")
    assert rec.outputs == (ch,) and not rec.closes_loop
    true = np.interp(t, res.t, res[ch])
    replay = simulate_record(rec, truth, substeps=64)[ch]
    np.testing.assert_allclose(replay, true, rtol=0, atol=1e-10 * np.max(np.abs(true)))
    assert np.max(np.abs(logged[ch] - true)) > 3 * (5.0 if ch == "f" else 1e-5)   # noisy log
    # the loop simulated with its own noise does not reproduce it sample by sample
    loop = simulate_record(CalibrationRecord("r", exp, t, logged, set_point=set_point,
                                             controller=controller), truth, substeps=64,
                           loop_sensors=True)[ch]
    assert np.max(np.abs(loop - true)) > 1e3 * np.max(np.abs(replay - true))
    # the header round trip, and the refusals
    back = read_log(write_log(tmp_path / "r.csv", rec))
    assert back.drive == "logged_u" and back.controller is None
    with pytest.raises(LogError, match="has no column u"):
        CalibrationRecord("r", exp, t, {ch: logged[ch]}, set_point=set_point,
                          drive="logged_u")
    with pytest.raises(LogError, match="drive = 'sometimes'; use one of controller, logged_u"):
        CalibrationRecord("r", exp, t, logged, set_point=set_point, drive="sometimes")


def test_a_closed_loop_run_of_any_reference_is_replayed_from_its_logged_input(tmp_path):
    """position_control: a PRBS of position set-points (no single step) under the thesis's
    position controller, logged with u, read back and replayed."""
    from hydroqft.controllers.library import PAIRS
    from hydroqft.signals import Profile
    from hydroqft.sim.closed_loop import Controllers, RigSetup, simulate
    from hydroqft.sim.profiles import Segment

    truth = RIG.with_overrides(sigma_x=1e-5, tau=0.03)
    prbs = Profile.prbs(-0.01, 0.01, 0.1, 2.0, seed=7)
    starts = np.concatenate([[0.0], prbs.times[1::2]])
    schedule = tuple(Segment(float(t0), position=float(prbs(t0 + 1e-9))) for t0 in starts)
    g, f = PAIRS["position"]
    res = simulate(RigSetup(truth, 2.0, control="position", schedule=schedule,
                            controllers=Controllers(position=get(g), position_prefilter=get(f)),
                            contact_model="none", substeps=64, seed=4))
    t = np.arange(401) / 200.0
    logged = {"x": np.interp(t, res.t, res["x_meas"]), "u": np.interp(t, res.t, res["u"])}
    rec = read_log(write_log(tmp_path / "prbs.csv",
                             CalibrationRecord("prbs", "position_control", t, logged)))
    assert rec.experiment == "position_control" and rec.drive == "logged_u"
    assert rec.outputs == ("x",) and rec.set_point is None and rec.controller is None
    assert "drive" not in (tmp_path / "prbs.csv").read_text()      # its default
    true = np.interp(t, res.t, res["x"])
    assert np.ptp(true) > 0.01                  # it followed the PRBS (13 mm of its 20)
    replay = simulate_record(rec, truth, substeps=64)["x"]
    np.testing.assert_allclose(replay, true, rtol=0, atol=1e-12)
    with pytest.raises(LogError, match="has no step set-point to run its loop on"):
        CalibrationRecord("prbs", "position_control", t, logged, drive="controller")
    force = CalibrationRecord("fc", "force_control", t, {"f": 0 * t, "u": 0 * t})
    assert force.outputs == ("f",) and force.contact_model == "lumped"


def test_a_run_on_the_pump_supply_is_stated_and_simulated_on_it(tmp_path):
    """supply = "pump": the record runs on the pump + relief line model (its Q_p, V_s as
    header facts), as RigSetup(supply="pump") does; the constant supply differs."""
    from hydroqft.sim.closed_loop import RigSetup, simulate

    t = np.arange(201) / 200.0
    u = 3.0 * np.sign(np.sin(2 * np.pi * 2.0 * t + 1e-9))
    rec = CalibrationRecord("pump", "open_loop", t, {"u": u, "p_i": 0 * t}, contact="none",
                            supply="pump", rig={"Q_p": 2e-4})
    back = read_log(write_log(tmp_path / "pump.csv", rec))
    assert back.supply == "pump" and back.rig == {"Q_p": pytest.approx(2e-4)}
    setup = record_setup(back, RIG, substeps=16, ideal=True)
    assert setup.supply == "pump" and setup.params.pump_flow == pytest.approx(2e-4)
    res = simulate(setup)
    direct = simulate(RigSetup(setup.params, setup.duration, control="open_loop",
                               voltage=setup.voltage, contact_model="none", supply="pump",
                               substeps=16))
    assert np.array_equal(res["p_i"], direct["p_i"])
    const = simulate_record(CalibrationRecord("c", "open_loop", t, {"u": u, "p_i": 0 * t},
                                              contact="none"), RIG, substeps=16)["p_i"]
    pumped = simulate_record(back, RIG, substeps=16)["p_i"]
    assert np.max(np.abs(pumped - const)) > 1e5          # the line pressure sags: 0.1 MPa+
    with pytest.raises(LogError, match="supply = 'tank'; use one of constant, pump"):
        CalibrationRecord("x", "open_loop", t, {"u": u, "x": 0 * t}, supply="tank")
