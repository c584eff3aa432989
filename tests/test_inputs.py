"""Issue 13, "accepted input that means something else": every case is refused with one
line and exit 2, or read as it says (a unit in a parameter table is honoured)."""

from __future__ import annotations

import json
import math
import re
from dataclasses import fields
from pathlib import Path

import pytest

from hydroqft.cli import main
from hydroqft.errors import ParameterError
from hydroqft.params.actuator import ActuatorParameters, field_by_key, parameter_table, range_text
from hydroqft.params.uncertainty import load_box
from hydroqft.sim.scenario import builtin_dir
from hydroqft.units import BARE_NUMBER_UNITS, UnitError, require_unit

DESIGNS = Path(__file__).resolve().parents[1] / "src" / "hydroqft" / "qft" / "data"
PSI = 6894.757293168361


def _scenario(tmp_path: Path, old: str, new: str, name: str = "edited.toml") -> Path:
    text = (builtin_dir() / "fig4.20.toml").read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


def _design(tmp_path: Path, old: str, new: str, name: str = "design.toml") -> Path:
    text = (DESIGNS / "force_linear.toml").read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


def _refused(capsys, argv: list[str], *needles: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("hydroqft: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err


# ------------------------------------------------------------------ files read as they say
def test_unit_of_a_parameter_table_is_honoured(tmp_path, capsys):
    rig = tmp_path / "rig.toml"
    rig.write_text('[parameters.p_s]\nvalue = 1000\nunit = "psi"\n', encoding="utf-8")
    assert main(["simulate", "fig4.20", "--config", str(rig), "--json", "--no-plot",
                 "--out", str(tmp_path / "o")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["parameters"]["p_s"] == pytest.approx(1000 * PSI, rel=1e-12)


@pytest.mark.parametrize("kind, make, needles", [
    ("rig", lambda p: p.write_text('[parameters]\np_ss = "1500 psi"\n'),
     ("p_ss", "did you mean p_s")),
    ("rig", lambda p: p.write_text('[parameters]\np_s = "1500 psi"\n[bogus]\nx = 1\n'),
     ("bogus", "unknown key")),
    ("rig", lambda p: p.write_bytes(b"\xff\xfe\x00\x01binary"), ("binary",)),
])
def test_rig_file_cases(tmp_path, capsys, kind, make, needles):
    rig = tmp_path / "rig.toml"
    make(rig)
    _refused(capsys, ["simulate", "fig4.20", "--config", str(rig), "--no-plot",
                      "--out", str(tmp_path / "o")], *needles)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("old, new, needles", [
    ("envelope = true", 'envelope = "no"', ("envelope", "true or false")),
    ("envelope = true", "envelope = true\nseed = 1.7", ("seed", "1.7")),
    ('duration = "5 s"', 'duration = "0.001 s s"', ("duration",)),
    ('duration = "5 s"', "duration = [5]", ("duration",)),
    ('contact = "lumped"', 'contact = "lumped"\nfrictoin = true', ("did you mean 'friction'",)),
    ('force = "1000 N"', 'force = "1000 psi"', ("force",)),
    ('[[runs]]', 'runs = "x"\n[[runsx]]', ("runs",)),
    ('x_star = "0 m"', 'x_star = "0 m"\nk_e = [1, 2]', ("k_e",)),
])
def test_scenario_file_cases(tmp_path, capsys, old, new, needles):
    path = _scenario(tmp_path, old, new)
    _refused(capsys, ["simulate", str(path), "--no-plot", "--out", str(tmp_path / "o")],
             *needles)


@pytest.mark.parametrize("text, needles", [
    ('duration = "1 s"\ncontrol = "open_loop"\n'
     'voltage = {kind = "sine", amplitude = "1 V", frequency = "1e9 Hz"}\n',
     ("sine profile", "table points")),
    ('duration = "1e5 s"\ncontrol = "open_loop"\n'
     'voltage = {kind = "square", low = "0 V", high = "1 V", period = "1e-6 s"}\n',
     ("square wave", "table points")),
    ('duration = "1 s"\ncontrol = "position"\ncontroller = "position"\n'
     '[[schedule]]\nposition = "5 m"\n', ("position set-point 5 m", "stroke")),
])
def test_scenario_that_would_mean_something_else(tmp_path, capsys, text, needles):
    path = tmp_path / "sc.toml"
    path.write_text(text, encoding="utf-8")
    _refused(capsys, ["simulate", str(path), "--no-plot", "--out", str(tmp_path / "o")],
             *needles)


@pytest.mark.parametrize("old, new, needles", [
    ("maxiter = 120", "maxiter = 120\nmaxiterr = 3", ("did you mean 'maxiter'",)),
    ("den = [1.0, 200.0, 10000.0]", "den = [0]", ("W", "zero")),
    ('uncertain = ["k_e"', 'uncertain = "k_e"\nxuncertain = ["k_e"', ("uncertain",)),
    ("seed = 0", "seed = 1.7", ("seed", "1.7")),
    ("frequencies = [0.01,", 'frequencies = "0.01"\nxfrequencies = [0.01,',
     ("frequencies",)),
])
def test_design_file_cases(tmp_path, capsys, old, new, needles):
    path = _design(tmp_path, old, new)
    _refused(capsys, ["qft", "analyze", str(path)], *needles)


def test_binary_design_and_scenario_files(tmp_path, capsys):
    path = tmp_path / "bin.toml"
    path.write_bytes(b"\xff\xfe\x00\x01binary")
    _refused(capsys, ["qft", "analyze", str(path)], "binary")
    _refused(capsys, ["simulate", str(path), "--out", str(tmp_path / "o")], "binary")


# ------------------------------------------------------------------------- --set units
@pytest.mark.parametrize("item, fix", [
    ("p_s=1500", "--set p_s=1500psi or --set p_s=1500Pa"),
    ("V_i0=1e-4", "--set V_i0=1e-4cm^3 or --set V_i0=1e-4m^3"),
    ("A_i=0.001", "--set A_i=0.001mm^2 or --set A_i=0.001m^2"),
    ("Q_p=3e-4", "--set Q_p=3e-4L/min or --set Q_p=3e-4m^3/s"),
])
def test_set_refuses_a_bare_number_where_users_type_other_units(tmp_path, capsys, item, fix):
    _refused(capsys, ["simulate", "fig4.20", "--set", item, "--no-plot",
                      "--out", str(tmp_path / "o")], "bare number is ambiguous", fix)


def test_set_accepts_a_bare_number_in_a_unit_users_type(tmp_path, capsys):
    assert main(["simulate", "fig4.20", "--set", "k_e=60000", "--set", "p_s=1.03e7Pa",
                 "--json", "--no-plot", "--out", str(tmp_path / "o")]) == 0
    par = json.loads(capsys.readouterr().out)["runs"][0]["parameters"]
    assert par["k_e"] == 60000.0
    assert par["p_s"] == 1.03e7


def test_bare_number_rule_per_unit():
    units = {f.metadata["unit"] for f in fields(ActuatorParameters)}
    for unit in units:
        if unit in BARE_NUMBER_UNITS:
            require_unit("12", unit, "x")
        else:
            assert unit in {"Pa", "m^2", "m^3", "m^3/s", "m^3/(Pa*s)"}
            with pytest.raises(UnitError, match=re.escape(f"--set x=12{unit}")):
                require_unit("12", unit, "x")
        require_unit(f"12 {unit}" if unit != "1" else "12", unit, "x")


def test_worst_case_replay_line_carries_units(monkeypatch, capsys):
    import hydroqft.sweep as sweep_pkg
    from hydroqft.sweep.worst import WorstCase

    fake = WorstCase({"p_s": 1.03e7, "k_e": 5e4}, "overshoot_percent", 1.0, 1, "fig4.20")
    monkeypatch.setattr(sweep_pkg, "worst_case", lambda *a, **k: fake)
    assert main(["worst-case", "fig4.20", "--metric", "overshoot_percent"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line == "replay: hydroqft simulate fig4.20 --set p_s=1.03e+07Pa --set k_e=50000N/m"


# --------------------------------------------------------------------- other CLI inputs
@pytest.mark.parametrize("argv, needles", [
    (["sweep", "fig4.20", "--samples", "2", "--scheduler", "not a url"],
     ("not a dask scheduler address", "tcp://host:8786")),
    (["export-c", "--u-max", "-3 V"], ("--u-max", "> 0 V")),
    (["export-c", "--threshold", "0 N"], ("--threshold",)),
    (["export-c", "--hysteresis", "60 N"], ("--hysteresis",)),
    (["simulate", "fig4.20", "--set", "p_s=nan"], ("not finite",)),
    (["simulate", "fig4.20", "--max-memory", "lots"], ("--max-memory",)),
    (["simulate", "fig4.20", "--max-steps", "-1"], ("--max-steps",)),
    (["identify", "x.csv", "--input", "u", "--output", "y", "--num-order", "0",
      "--den-order", "2", "--min-fit", "150"], ("--min-fit",)),
])
def test_cli_inputs(tmp_path, capsys, monkeypatch, argv, needles):
    monkeypatch.chdir(tmp_path)
    _refused(capsys, argv, *needles)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------- physical ranges
@pytest.mark.parametrize("item, needles", [
    ("tau=1e30s", ("tau = 1e+30 s", "[1e-05, 10] s")),
    ("p_s=1e12Pa", ("p_s = 1e+12 Pa", "(0, 1e+08] Pa")),
    ("beta=1e16Pa", ("beta = 1e+16 Pa", "[1e+06, 1e+10] Pa")),
    ("f_samp=1e7", ("f_samp = 1e+07 Hz", "[1, 100000] Hz")),
])
def test_out_of_range_on_the_cli(tmp_path, capsys, item, needles):
    _refused(capsys, ["simulate", "fig4.20", "--set", item, "--no-plot",
                      "--out", str(tmp_path / "o")], "out of range", *needles)


def test_ranges_come_from_the_field_metadata():
    default = ActuatorParameters.default()
    rows = {r["symbol"]: r for r in parameter_table()}
    for f in fields(ActuatorParameters):
        m = f.metadata
        row = rows[m["symbol"]]
        assert (row["lower"], row["upper"]) == (m["lower"], m["upper"])
        if m["integer"]:
            continue
        # every physical parameter is bounded on both sides
        assert m["lower"] is not None and m["upper"] is not None, m["symbol"]
        lo, hi = m["lower"], m["upper"]
        assert lo <= getattr(default, f.name) <= hi
        # just outside each bound: one line naming the symbol, value, range and unit
        for bad in (hi * 1.5 if hi > 0 else hi + 1.0, lo - (abs(lo) or 1.0)):
            with pytest.raises(ParameterError) as info:
                _with(default, f.name, bad)
            msg = str(info.value)
            assert m["symbol"] in msg and range_text(f) in msg and "\n" not in msg
            assert f"{bad:.6g}" in msg
        if m["lower_open"]:
            with pytest.raises(ParameterError):
                _with(default, f.name, lo)


def _with(params: ActuatorParameters, name: str, value: float) -> ActuatorParameters:
    """A copy with one raw SI value, bypassing the consistency of the other values."""
    kw = {g.name: getattr(params, g.name) for g in fields(params)}
    kw[name] = value
    return ActuatorParameters(**kw)


@pytest.mark.parametrize("box", ["table_4_1", "table_4_2", "table_5_1"])
def test_thesis_boxes_lie_inside_the_ranges(box):
    b = load_box(box)
    for sym, iv in b.items():
        try:
            f = field_by_key(sym)
        except ParameterError:
            continue                                  # a model coefficient (K_s, C, ...)
        lo, hi = f.metadata["lower"], f.metadata["upper"]
        assert lo <= iv.low and iv.high <= hi, (sym, iv, range_text(f))
        assert not (f.metadata["lower_open"] and iv.low == lo)


def test_range_text():
    assert range_text(field_by_key("p_s")) == "(0, 1e+08] Pa"
    assert range_text(field_by_key("c_d")) == "(0, 1]"
    assert range_text(field_by_key("p_e")) == f"[{-101325.0:g}, 1e+07] Pa"
    assert math.isfinite(field_by_key("beta").metadata["upper"])


def test_parameters_command_prints_the_ranges(capsys):
    assert main(["parameters"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("p_s "))
    assert "(0, 1e+08] Pa" in line
    assert main(["parameters", "--json"]) == 0
    rows = {r["symbol"]: r for r in json.loads(capsys.readouterr().out)}
    assert (rows["beta"]["lower"], rows["beta"]["upper"]) == (1e6, 1e10)


def test_box_outside_the_ranges_is_refused_before_a_sweep(tmp_path, capsys, monkeypatch):
    box = tmp_path / "box.toml"
    box.write_text('[parameters.beta]\nnominal = 1e9\nrange = [1e9, 1e16]\nunit = "Pa"\n',
                   encoding="utf-8")
    with pytest.raises(Exception, match=r"leaves the parameter's allowed range \[1e\+06, "
                                        r"1e\+10\] Pa"):
        load_box(str(box))
    monkeypatch.chdir(tmp_path)
    _refused(capsys, ["sweep", "fig4.20", "--samples", "4", "--box", str(box)],
             "beta", "allowed range")
