"""``hydroqft commission``: logs of an actuator that is not the thesis's (m_a = 15 kg,
p_s = 12 MPa, and a valve time constant tau = 36 ms that only the logs know) through
every stage, with tiny settings; and bad input (exit 2, one line, no folder)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import capped_substeps

import hydroqft.qft
from hydroqft import ActuatorParameters
from hydroqft.cli import main
from hydroqft.controllers.file import read_controllers
from hydroqft.ident import CalibrationRecord
from hydroqft.ident.calibration.logs import write_log
from hydroqft.ident.calibration.runs import virtual_log
from hydroqft.params.uncertainty import UncertaintyBox, load_box
from hydroqft.studies.commission import STAGES, merge_boxes

RIG_TOML = "[parameters]\nm_a = 15.0\np_s = 12e6\nsigma_f = 5.0\nsigma_x = 1e-5\n"
TAU = 0.036          # hidden: the rig file says the default 30 ms
#: the calibration's step doubling capped at 128 RK4 steps per sample (default 1024,
#: tests/conftest.py capped_substeps): the stages, not the step count's convergence, are
#: under test here (test_calibrate_accuracy.py asserts that); tau's interval still holds
#: the truth and excludes the start value
CAP = 128


def _log(truth: ActuatorParameters, name: str, experiment: str, duration: float,
         channels: list[str], seed: int, **kw) -> CalibrationRecord:
    return virtual_log(truth, name, experiment, duration, channels, seed=seed, volts=lambda t:
                       np.where(t < 0.05, 0.0, np.where(t < 0.5, 1.2, -1.2)), **kw)


@pytest.fixture(scope="module")
def rig_and_logs(tmp_path_factory) -> tuple[Path, list[Path]]:
    d = tmp_path_factory.mktemp("commission")
    (d / "my_rig.toml").write_text(RIG_TOML)
    truth = ActuatorParameters.from_toml(d / "my_rig.toml").with_overrides(tau=TAU)
    logs = [write_log(d / f"{r.name}.csv", r) for r in (
        _log(truth, "force1500", "force_step", 2.0, ["f"], 2, set_point=1500.0,
             controller="force-nonlinear"),
        _log(truth, "pos50", "position_step", 1.5, ["x"], 4, set_point=0.05,
             controller="position"),
        _log(truth, "open", "open_loop", 1.2, ["x"], 3, contact="none",
             initial_position=-0.08))]
    return d / "my_rig.toml", logs


def small_designs(folder: Path) -> list[str]:
    """``--position`` / ``--force`` files: the shipped designs with 30 loop-shaping
    iterations and bounds at their design frequencies only (the stages' logic is under
    test, not the designs' quality: the designs stage 17.9 s -> 6.3 s)."""
    data = Path(hydroqft.qft.__file__).parent / "data"
    args = []
    for flag, name in (("--position", "position"), ("--force", "force_nonlinear")):
        text = (data / f"{name}.toml").read_text()
        text = re.sub(r"(?m)^maxiter = \d+", "maxiter = 30", text)
        text = re.sub(r"(?m)^extra_frequencies = \[[^]]*\]", "extra_frequencies = []", text)
        assert "maxiter = 30" in text and "extra_frequencies = []" in text, name
        (folder / f"{name}.toml").write_text(text)
        args += [flag, str(folder / f"{name}.toml")]
    return args


@pytest.fixture(scope="module")
def commissioned(rig_and_logs, tmp_path_factory) -> tuple[int, Path]:
    rig, logs = rig_and_logs
    out = tmp_path_factory.mktemp("out") / "DIR"
    with pytest.MonkeyPatch.context() as mp:
        capped_substeps(mp, CAP)
        code = main(["commission", *map(str, logs), "--config", str(rig), "--out", str(out),
                     "--fit", "tau", "--samples", "2", "--rounds", "1", "--cert-points", "4",
                     "--family-samples", "2", *small_designs(rig.parent)])
    return code, out


def test_every_file_parses_and_the_rig_is_the_users(commissioned):
    code, out = commissioned
    summary = json.loads((out / "summary.json").read_text())
    verdict = summary["verdict"]
    assert code == (0 if verdict["ok"] else 1)
    assert [line.split(":")[0] for line in verdict["stages"]] == list(STAGES)
    assert all(summary["stages"][s]["status"] in ("ok", "not passed") for s in STAGES)
    rig = ActuatorParameters.from_toml(out / "rig.toml")
    # the user's values stay; tau is the calibrated one: the logs come from the same
    # model with seeded sensor noise (no model error), so the 95 % interval (half width
    # 0.3 % here) covers the truth, and 2 % excludes the start value (30 ms, 17 % off)
    assert rig.mass == 15.0 and rig.supply_pressure == 12e6
    cal = summary["stages"]["calibrate"]["parameters"]["tau"]
    lo, hi = cal["interval_95"]
    assert rig.valve_time_constant == cal["estimate"] == pytest.approx(TAU, rel=0.02)
    assert lo <= TAU <= hi and not lo <= 0.030 <= hi
    # box: tau is the calibrated interval; the rest Tables 4.2/5.1's relative ranges
    # about 15 kg / 12 MPa (the tables' hull where both declare a symbol)
    box = load_box(out / "box.toml")
    assert (box["tau"].low, box["tau"].high) == (lo, hi)
    for sym, value in (("m_a", 15.0), ("p_s", 12e6)):
        rel = [(load_box(t)[sym].low / load_box(t)[sym].nominal,
                load_box(t)[sym].high / load_box(t)[sym].nominal) for t in ("4.2", "5.1")]
        assert box[sym].low == pytest.approx(value * min(r[0] for r in rel), rel=1e-12)
        assert box[sym].high == pytest.approx(value * max(r[1] for r in rel), rel=1e-12)
    assert set(box.symbols) == set(summary["stages"]["box"]["box"])
    ctl = read_controllers(out / "controllers.json")
    assert set(ctl.pairs) == {"position", "force"} and ctl.sample_rate == rig.sample_rate
    # the families are the calibrated rig's; the linearized members the designs were
    # checked on include every member the certificate checks (its points are among them)
    fams = summary["stages"]["families"]
    assert {"force", "position", "force-linearized", "position-linearized"} <= set(fams)
    assert all(f["plants"] > 0 for f in fams.values() if isinstance(f, dict))
    cert = json.loads((out / "certificate.json").read_text())
    assert isinstance(cert["certified"], bool)
    designs = summary["stages"]["designs"]
    for mode in ("force", "position"):
        checked = designs[mode]["max_spectral_radius_on_linearized"]
        assert cert["modes"][mode]["max_spectral_radius"] <= checked + 1e-9
        # no redesign means the first design was stable on every linearized member
        if designs[mode]["pinned_redesign"] is None:
            assert checked < 1.0
        else:
            assert designs[mode]["pinned_redesign"]["first_design_spectral_radius"] >= 1.0
        # the kept F was judged by the sweep's limits on its sampled steps: refit only
        # where the designed F missed them, never to a worse ratio, and the F kept is it
        chk = designs[mode]["prefilter_check"]
        assert chk["step_limit_ratio"] <= chk["step_limit_ratio_designed"]
        assert chk["refit"] == (chk["step_limit_ratio"] < chk["step_limit_ratio_designed"])
        if chk["step_limit_ratio_designed"] <= 1.0:
            assert not chk["refit"]
        assert (chk["F"] if chk["refit"] else chk["designed_F"]) == designs[mode]["F"]
    assert (summary["stages"]["certificate"]["status"] == "ok") == cert["certified"]
    for f in ("hqft_controllers.h", "hqft_controllers.c", "example.c"):
        assert (out / "c" / f).is_file()
    page = (out / "report.html").read_text()
    assert page.index("Verdict") < page.index("calibrate:") and "G(s)" in page


def test_box_round_trip_and_hull():
    from hydroqft.studies.commission import box_toml

    a = UncertaintyBox({"tau": (0.03, 0.029, 0.031)}, name="a")
    b = UncertaintyBox({"tau": (0.03, 0.02, 0.030), "m_a": (15.0, 14.0, 16.0)}, name="b")
    m = merge_boxes(a, b)
    assert (m["tau"].low, m["tau"].high, m["tau"].nominal) == (0.02, 0.031, 0.03)
    import tomllib

    from hydroqft.params.uncertainty import box_from_document
    back = box_from_document(tomllib.loads(box_toml(m, "t")), "t")
    assert {s: back[s].as_tuple() for s in back} == {s: m[s].as_tuple() for s in m}


def _bad(argv: list[str], out: Path, capsys) -> str:
    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert code == 2 and not out.exists()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


def test_bad_input_exits_2_and_leaves_no_folder(rig_and_logs, tmp_path, capsys):
    rig, logs = rig_and_logs
    out = tmp_path / "DIR"
    base = ["--config", str(rig), "--out", str(out), "--fit", "tau", "--samples", "2",
            "--rounds", "1"]
    err = _bad(["commission", str(tmp_path / "nope.csv"), *map(str, logs), *base], out,
               capsys)
    assert "nope.csv" in err
    text = logs[1].read_text().splitlines()
    row = next(i for i, line in enumerate(text) if line.startswith("0.5,"))
    text[row] = "0.5,nan"
    (tmp_path / "nan.csv").write_text("\n".join(text) + "\n")
    err = _bad(["commission", str(logs[0]), str(tmp_path / "nan.csv"), *base], out, capsys)
    assert "NaN" in err and "pos50" in err
    (tmp_path / "box.toml").write_text(
        '[parameters.K_s]\nnominal = 1.0\nrange = [0.5, 2.0]\nunit = "1"\n')
    err = _bad(["commission", *map(str, logs), *base, "--box", str(tmp_path / "box.toml")],
               out, capsys)
    assert "K_s" in err and "not an actuator parameter" in err
    err = _bad(["commission", *map(str, logs), *base[:-4], "--fit", "nosuch"], out, capsys)
    assert "nosuch" in err


def test_a_parameter_not_identifiable_keeps_its_start_value(rig_and_logs, substep_cap):
    """k_e (the environment's stiffness) from free-space runs only: no force, no contact,
    so the fit cannot see it (a singular direction); rig.toml keeps the start value
    exactly, whatever value the fit ended at."""
    substep_cap(CAP)
    import tomllib

    from hydroqft.studies.commission import Stage, _calibrate, _check_inputs, _rig_toml

    rig, logs = rig_and_logs
    start = ActuatorParameters.from_toml(rig)
    knobs = {"samples": 1, "rounds": 1, "seed": 0, "workers": 1}
    inp = _check_inputs([logs[1], logs[2]], rig, None, ["k_e"], {}, knobs, 1)
    st = Stage("calibrate")
    res, cal = _calibrate(inp, st)
    assert res.intervals["k_e"] is None and st.data["parameters"]["k_e"]["identifiable"] is False
    assert cal.environment_stiffness == start.environment_stiffness
    assert "not identifiable" in st.line
    # a fit that wandered off (its rig at 123 kN/m): the start value is still written
    import dataclasses

    wandered = dataclasses.replace(res, params=res.params.with_overrides(k_e=1.23e5))
    inp.calibrator.fit = lambda _records: type("Fitted", (), {"result_": wandered})()
    res2, cal2 = _calibrate(inp, Stage("calibrate"))
    assert res2.params.environment_stiffness == 1.23e5
    doc = tomllib.loads(_rig_toml(res2, cal2, inp.sources))
    assert doc["parameters"]["k_e"] == cal2.environment_stiffness == start.environment_stiffness
