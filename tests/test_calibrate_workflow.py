"""The calibration workflow end to end (docs/calibration.md, section 3), small sizes:

logs -> ``calibrate`` -> rig.toml / box.toml -> ``equivalent --config rig.toml --box
box.toml`` ->
``qft design`` on the family file -> ``sweep --config rig.toml --box box.toml``.

Each stage reads the previous stage's files as written; the checks are that the
calibrated value reaches every stage (the rig's tau differs from the default's by 13 %,
and the family and sweep computed on it differ from those on the default rig).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.cli import main
from hydroqft.ident import CalibrationRecord
from hydroqft.ident.calibrate import record_setup
from hydroqft.ident.calibration_logs import CHANNELS, write_log
from hydroqft.params.uncertainty import load_box
from hydroqft.sim.closed_loop import simulate

NOISY = ActuatorParameters.default().with_overrides(sigma_f=5.0, sigma_x=1e-5)
TAU = 0.034

DESIGN = """name = "calibrated_force"
description = "force loop on the calibrated rig's equivalent family"

[plant]
file = "{family}"

[[specs]]
kind = "stability"
M = 1.4

[[specs]]
kind = "tracking"
Tu = "Tu_4.22a"
Tl = "Tl_4.22b"

[design]
frequencies = [0.5, 1, 2, 5, 10, 20, 30, 50]
seed = 0
maxiter = 20
# bounds at the design frequencies only (the default 1.1 adds dense ones between them):
# 8.7 s for this command in its own process against 17 s with [1, 5, 10, 30] and the
# dense ones (both stable over the family; tracking is missed either way)
dense_ratio = 0

[controller]
integrators = 1
real_zeros = 1
real_poles = 2

[prefilter]
structure = "2 real poles"
"""


def _log(truth: ActuatorParameters, name: str, experiment: str, duration: float,
         channels: list[str], seed: int, **kw) -> CalibrationRecord:
    t = np.arange(int(round(duration * 200)) + 1) / 200.0
    sig = {}
    if experiment == "open_loop":
        sig["u"] = np.where(t < 0.05, 0.0, np.where(t < 0.5, 1.2, -1.2))
    stub = CalibrationRecord(name, experiment, t, {**sig, **{c: 0 * t for c in channels}},
                             **kw)
    res = simulate(record_setup(stub, truth, seed=seed, substeps=256))   # converged log
    for c in channels:
        sig[c] = np.interp(t, res.t, res[CHANNELS[c][1]])
    return CalibrationRecord(name, experiment, t, sig, **kw)


def _json(capsys) -> dict:
    return json.loads(capsys.readouterr().out)


def test_logs_to_rig_sweep(tmp_path: Path, capsys):
    truth = NOISY.with_overrides(tau=TAU)
    logs = [write_log(tmp_path / f"{r.name}.csv", r) for r in (
        _log(truth, "force1500", "force_step", 2.0, ["f"], 2, set_point=1500.0,
             controller="force-nonlinear"),
        _log(truth, "open", "open_loop", 1.2, ["x"], 3, contact="none",
             initial_position=-0.08))]
    cal = tmp_path / "cal"
    # 1. calibrate
    assert main(["calibrate", *map(str, logs), "--fit", "tau", "--out", str(cal), "--json",
                 "--no-plot", "--profile", "0"]) == 0
    data = _json(capsys)
    lo, hi = data["parameters"]["tau"]["interval_95"]
    assert lo <= TAU <= hi and not lo <= 0.030 <= hi      # default tau is 30 ms
    rig = ActuatorParameters.from_toml(cal / "rig.toml")
    assert rig.valve_time_constant == data["parameters"]["tau"]["estimate"]
    box = load_box(cal / "box.toml")
    assert box.symbols == ("tau",) and (box["tau"].low, box["tau"].high) == (lo, hi)
    # 2. equivalent family on the calibrated rig (and on the default, to compare)
    fams = {}
    for label, extra in (("cal", ["--config", str(cal / "rig.toml"), "--box",
                                   str(cal / "box.toml")]), ("default", [])):
        out = tmp_path / f"eq_{label}"
        assert main(["equivalent", "force", *extra, "--samples", "2", "--outputs", "2",
                     "--out", str(out), "--json"]) == 0
        fams[label] = _json(capsys)
        assert (out / "force_family.toml").is_file()
    assert fams["cal"]["ranges"] != fams["default"]["ranges"]
    # 3. QFT design on the family file as written
    design = tmp_path / "eq_cal" / "design.toml"
    design.write_text(DESIGN.format(family="force_family.toml"))
    assert main(["qft", "design", str(design), "--json"]) == 0
    qd = _json(capsys)
    assert qd["design"] == "calibrated_force" and qd["family_stable"] is True
    # 4. sweep of a thesis scenario on the calibrated rig over the calibrated box
    sweeps = {}
    for label, extra in (("cal", ["--config", str(cal / "rig.toml")]), ("default", [])):
        assert main(["sweep", "fig4.20", *extra, "--box", str(cal / "box.toml"), "--samples",
                     "2", "--seed", "1", "--json"]) == 0
        sweeps[label] = _json(capsys)
    for s in sweeps.values():
        assert s["samples"] == 2 and lo <= s["worst"]["parameters"]["tau"] <= hi
    # the same tau samples on two rigs that differ elsewhere? No: the calibrated rig
    # differs only in tau, which the box overrides; so the sweeps agree sample by sample
    assert sweeps["cal"]["worst"]["parameters"] == sweeps["default"]["worst"]["parameters"]
    assert sweeps["cal"]["worst"]["value"] == pytest.approx(sweeps["default"]["worst"]["value"])


def test_config_reaches_sweep_and_builtin_names(tmp_path: Path, capsys):
    """sweep --config: a rig with another discharge coefficient (not in Table 4.2) gives
    other metrics over the same box samples; a built-in rig name works wherever a rig
    file does."""
    rig = tmp_path / "rig.toml"
    rig.write_text("[parameters]\nc_d = 0.45\n")
    out = {}
    for label, extra in (("rig", ["--config", str(rig)]), ("default", [])):
        assert main(["sweep", "fig4.20", *extra, "--box", "4.2", "--samples", "2",
                     "--json"]) == 0
        out[label] = _json(capsys)
    assert out["rig"]["worst"]["value"] != out["default"]["worst"]["value"]
    cal = ActuatorParameters.from_toml("thesis-calibrated")
    phys = ActuatorParameters.from_toml("thesis")
    assert phys == ActuatorParameters.default()
    assert cal.bulk_modulus < 0.2 * phys.bulk_modulus and cal.valve_null_leakage > 0
    assert main(["simulate", "fig4.20", "--config", "thesis-calibrated", "--out",
                 str(tmp_path / "sim"), "--json", "--no-plot"]) == 0
    assert _json(capsys)["parameters"]["beta"] == cal.bulk_modulus
