"""The config-schema layer (hydroqft.schema) and every TOML reader built on it."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from hydroqft.errors import ConfigError, ParameterError, ScenarioError
from hydroqft.ident.equivalent import FamilyResult
from hydroqft.ident.family_file import read_family_file, write_family_file
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.params.uncertainty import load_box
from hydroqft.qft.design import DATA_DIR, available_designs, load_design
from hydroqft.reproduce.config import load_config
from hydroqft.schema import (
    Bool,
    Choice,
    Either,
    Field,
    Float,
    Int,
    ListOf,
    MapOf,
    Quantity,
    Schema,
    Str,
    Table,
    Tagged,
    Where,
    read_toml,
)
from hydroqft.sim.scenario import builtin_dir, builtin_names, load_scenario
from hydroqft.units import PSI

HERE = Where("f.toml", ("a", "b"))


def _fails(field_type, value, *needles: str) -> str:
    with pytest.raises(ConfigError) as info:
        field_type.read(value, HERE)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("f.toml: a.b: "), msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    return msg


# ------------------------------------------------------------------------ field types
@pytest.mark.parametrize("value, got", [
    ("false", "the string 'false'"), ("no", "the string 'no'"), (0, "the whole number 0"),
    (1.0, "the float 1.0"),
])
def test_bool_takes_no_strings_or_numbers(value, got):
    _fails(Bool(), value, "expected true or false", got)
    assert Bool().read(False, HERE) is False


@pytest.mark.parametrize("value, got", [
    (1.9, "the float 1.9"), (2.0, "the float 2.0"), ("3", "the string '3'"),
    (True, "the boolean true"),
])
def test_int_takes_only_toml_integers(value, got):
    _fails(Int(0), value, "expected a whole number >= 0", got)
    _fails(Int(1), 0, "expected a whole number >= 1, got 0")
    assert Int().read(-3, HERE) == -3


def test_float_refuses_bools_strings_nan_and_inf():
    _fails(Float(), True, "expected a finite number, got the boolean true")
    _fails(Float(), "1.5", "got the string '1.5'")
    _fails(Float(), math.nan, "got nan", "replace NaN / inf")
    _fails(Float(), -math.inf, "got -inf")
    _fails(Float(0.0, low_open=True), 0.0, "expected a finite number > 0, got 0")
    value = Float().read(3, HERE)
    assert value == 3.0 and type(value) is float


def test_a_string_is_never_read_as_a_list():
    _fails(ListOf(Float()), "1, 2", "expected a list (each item a finite number), got the "
           "string '1, 2'")
    _fails(ListOf(Float(), min_len=1), [], "got an empty list")
    with pytest.raises(ConfigError, match=r"^f\.toml: a\.b\[1\]: expected a finite number, "
                                          "got the string 'x'$"):
        ListOf(Float()).read([1.0, "x"], HERE)


def test_choice_suggests_the_nearest_value():
    _fails(Choice(("lumped", "full", "none")), "lumpd", "'lumpd' is unknown (did you mean "
           "'lumped'?); use one of 'lumped', 'full', 'none'")
    _fails(Choice((1, 3)), 2, "expected one of 1, 3, got the whole number 2")
    _fails(Choice((1, 3)), True, "got the boolean true")
    assert Choice((1, 3)).read(3, HERE) == 3


def test_quantity_units_and_bare_si_numbers():
    q = Quantity("Pa")
    assert q.read("1000 psi", HERE) == pytest.approx(1000 * PSI, rel=1e-15)
    assert q.read(2.5e6, HERE) == 2.5e6                 # a bare number is SI
    _fails(q, "12 kg", "'kg' is mass", "1500 psi")      # wrong dimension
    _fails(q, "12 furlongs", "unknown unit")
    _fails(q, True, "got the boolean true")
    _fails(q, math.inf, "replace NaN / inf")
    _fails(q, "nan Pa", "not finite")
    _fails(Quantity("s", 0.0, low_open=True), "-1 s", "> 0")


def test_unknown_key_names_its_path_and_the_nearest_valid_name():
    schema = Schema({"inner": Field(Table(Schema({
        "threshold": Field(Float()), "bumpless": Field(Bool(), default=False)})))})
    with pytest.raises(ConfigError) as info:
        schema.read({"inner": {"bumples": True}}, Where("x.toml"))
    assert str(info.value) == ("x.toml: inner.bumples: unknown key (did you mean "
                               "'bumpless'?); valid keys: threshold, bumpless")
    # defaults fill in, absent optional keys stay absent
    assert schema.read({"inner": {}}, Where("x.toml")) == {"inner": {"bumpless": False}}
    with pytest.raises(ConfigError, match="missing key 'name'"):
        Schema({"name": Field(Str(), required=True)}).read({}, Where("x.toml"))
    with pytest.raises(ConfigError, match=r"x\.toml: m\.zz: unknown key \(did you mean 'z'"):
        Schema({"m": Field(MapOf(Int(), keys=("y", "z")))}).read({"m": {"zz": 1}},
                                                                 Where("x.toml"))


# ------------------------------------------------------------------------------ files
def test_binary_non_utf8_malformed_and_missing_files(tmp_path):
    cases = {
        "bin.toml": (b"\x89PNG\r\n\x1a\n\x00\x00", "bin.toml: binary data, not a TOML text "
                                                   "file"),
        "latin.toml": ('name = "caf\xe9"\n'.encode("latin-1"), "latin.toml: not UTF-8 text "
                                                                "(invalid byte at offset 11)"),
        "bad.toml": (b"duration = [\n", "bad.toml: malformed TOML ("),
    }
    for name, (data, start) in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ConfigError) as info:
            read_toml(tmp_path / name)
        assert str(info.value).startswith(start) and "\n" not in str(info.value)
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbfx = 1\n")
    assert read_toml(tmp_path / "bom.toml") == {"x": 1}
    with pytest.raises(ConfigError, match="scenario file not found"):
        read_toml(tmp_path / "nope.toml", what="scenario file")
    with pytest.raises(ConfigError, match="is a folder"):
        read_toml(tmp_path)


def test_every_reader_refuses_a_binary_file(tmp_path):
    f = tmp_path / "x.toml"
    f.write_bytes(b"\x00\x01\x02")
    for reader, error in ((load_scenario, ScenarioError), (load_design, ConfigError),
                          (read_family_file, ConfigError), (load_config, ConfigError),
                          (ActuatorParameters.from_toml, ParameterError),
                          (load_box, ConfigError)):
        with pytest.raises(error, match=r"^x\.toml: binary data"):
            reader(f)


def test_every_shipped_data_file_loads():
    assert len(builtin_names()) == len(list(builtin_dir().glob("*.toml"))) >= 16
    for name in builtin_names():
        assert load_scenario(name).runs
    for name in ("4.1", "4.2", "5.1"):
        assert len(load_box(name)) > 0
    assert set(available_designs()) == {p.stem for p in DATA_DIR.glob("*.toml")}
    for name in available_designs():
        assert load_design(name).specs
    assert ActuatorParameters.default().supply_pressure == pytest.approx(1000 * PSI)


# --------------------------------------------------------------------------- scenarios
_SCENARIO = """duration = "1 s"
control = "contact"
controller = "force-nonlinear"
[controllers]
position = "G_5.20"
[switching]
bumpless = false
[[schedule]]
position = "20 mm"
force = "100 N"
"""


def _scenario(tmp_path, text: str) -> str:
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(f)
    msg = str(info.value)
    assert msg.startswith("s.toml: ") and "\n" not in msg, msg
    return msg


def test_scenario_misreads_are_refused(tmp_path):
    f = tmp_path / "ok.toml"
    f.write_text(_SCENARIO)
    sc = load_scenario(f)
    setup = sc.runs[0][1]
    assert setup.switching.bumpless is False and setup.schedule[0].position == pytest.approx(
        0.02) and setup.schedule[0].start == 0.0
    assert _scenario(tmp_path, _SCENARIO.replace("bumpless = false", 'bumpless = "false"')) \
        == ("s.toml: switching.bumpless: expected true or false, got the string 'false'")
    assert "seed: expected a whole number >= 0, got the float 1.9" in _scenario(
        tmp_path, "seed = 1.9\n" + _SCENARIO)
    assert "runs[1].seed: expected a whole number >= 0, got the float 2.0" in _scenario(
        tmp_path, _SCENARIO + "[[runs]]\nseed = 1\n[[runs]]\nseed = 2.0\n")
    assert "voltages: expected a list" in _scenario(tmp_path, 'duration = "1 s"\n'
                                                              'voltages = "0.5"\n')
    assert "switching.bumplss: unknown key (did you mean 'bumpless'?)" in _scenario(
        tmp_path, _SCENARIO.replace("bumpless = false", "bumplss = false"))
    assert "envelope: expected true or false, got the string 'no'" in _scenario(
        tmp_path, 'envelope = "no"\n' + _SCENARIO)


def test_scenario_values_units_and_profiles(tmp_path):
    msg = _scenario(tmp_path, _SCENARIO + "[[runs]]\nparameters = { k_x = 1 }\n")
    assert "runs[0].parameters.k_x: unknown parameter 'k_x'; did you mean" in msg
    msg = _scenario(tmp_path, _SCENARIO.replace('"20 mm"', '"20 kg"'))
    assert "schedule[0].position: cannot read '20 kg' as m (length)" in msg
    msg = _scenario(tmp_path, _SCENARIO + '[external_force]\nkind = "sin"\n')
    assert "external_force.kind: 'sin' is unknown (did you mean 'sine'?)" in msg
    msg = _scenario(tmp_path, _SCENARIO + '[external_force]\nkind = "sine"\namplitude = 1\n'
                    'frequency = "1 Hz"\nperiod = 2\n')
    assert "external_force.period: unknown key for kind = 'sine'" in msg
    msg = _scenario(tmp_path, _SCENARIO + "[model]\nvalve_order = 2\n")
    assert "model.valve_order: expected one of 1, 3, got the whole number 2" in msg
    f = tmp_path / "ok.toml"
    f.write_text(_SCENARIO + '[external_force]\nkind = "steps"\ninitial = "1 kN"\n'
                 'steps = [["0.5 s", 200]]\n')
    prof = load_scenario(f).runs[0][1].external_force
    assert prof(0.0) == 1000.0 and prof(0.9) == 200.0


# ----------------------------------------------------------------------- design files
def _two_member_family() -> FamilyResult:
    return FamilyResult("force", np.array([[2e4, 0.01, 20.0], [1e5, 0.02, 30.0]]),
                        np.full(2, 99.0), [{}, {}])


def _design_text() -> str:
    return (DATA_DIR / "position.toml").read_text()


def _design(tmp_path, old: str, new: str) -> str:
    text = _design_text()
    assert old in text
    f = tmp_path / "d.toml"
    f.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_design(f)
    msg = str(info.value)
    assert msg.startswith("d.toml: ") and "\n" not in msg, msg
    return msg


@pytest.mark.parametrize("old, new, message", [
    ("n = 3", "n = 2.9", "plant.n: expected a whole number >= 1"),
    ("seed = 0", "seed = 1.9", "design.seed: expected a whole number >= 0, got the float 1.9"),
    ("maxiter = 120", "maxiter = true", "design.maxiter: expected a whole number >= 1, got "
     "the boolean true"),
    ("frequencies = [", "frequences = [", "design.frequences: unknown key (did you mean "
     "'frequencies'?)"),
    ('kind = "stability"', 'kind = "stabilty"', "specs[0].kind: 'stabilty' is unknown (did "
     "you mean 'stability'?)"),
    ('Tu = "Tu_4.22a"', 'Tu = "Tu_4.22"', "specs[1].Tu: unknown controller 'Tu_4.22'"),
    ("M = 1.2", "M = 1.2\nTu = 1.0", "specs[3].Tu: unknown key for kind = 'sensitivity'"),
    ("M = 1.4", "M = nan", "specs[0].M: expected a finite number"),
    ("a1 = [0.77, 4.1]", 'a1 = "0.77, 4.1"', "plant.a1: expected a finite number or [low, "
     "high]"),
    ("w_hi = 10.0", "w_hi = 10.0\ndisturbance = false",
     "specs[3].disturbance: unknown key for kind = 'sensitivity'"),
    ('structure = "1 zero 2 poles"', 'structure = "1 zero 2 pole"', "prefilter.structure: "
     "'1 zero 2 pole' is unknown (did you mean '1 zero 2 poles'?)"),
    ("integrators = 1", "integrators = 1.0", "controller.integrators: expected a whole "
     "number >= 0, got the float 1.0"),
])
def test_design_file_values_are_typed(tmp_path, old, new, message):
    assert message in _design(tmp_path, old, new)


@pytest.mark.parametrize("old, new, message", [
    ('uncertain = ["k_e", "d", "K_s", "K_p", "C", "k_sp", "tau"]', 'uncertain = "k_e"',
     "plant.uncertain: expected a non-empty list (each item a non-empty string), got the "
     "string 'k_e'"),
    ("n = { k_e = 3,", "n = { k_e = 2.5,", "plant.n.k_e: expected a whole number >= 1, got "
     "the float 2.5"),
    ('uncertain = ["k_e",', 'uncertain = ["k_x",', "plant.uncertain[0]: 'k_x' is not in the "
     "box"),
    ('model = "force_linear"', 'model = "force_linera"', "plant.model: 'force_linera' is "
     "unknown (did you mean 'force_linear'?)"),
])
def test_design_model_route_is_typed(tmp_path, old, new, message):
    text = (DATA_DIR / "force_linear.toml").read_text()
    assert old in text
    f = tmp_path / "m.toml"
    f.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_design(f)
    assert str(info.value).startswith(f"m.toml: {message}"), str(info.value)


def test_design_disturbance_flag_and_family_file_route(tmp_path):
    msg = _design(tmp_path, 'W = { num = [8.75e-3, 0.0], den = [1.0, 3.4, 1.0] }',
                  'W = { num = [8.75e-3, 0.0], den = [1.0, 3.4, 1.0] }\ndisturbance = "no"')
    assert "specs[2].disturbance: expected true or false, got the string 'no'" in msg
    write_family_file(tmp_path / "fam.toml", _two_member_family())
    text = (tmp_path / "fam.toml").read_text()
    (tmp_path / "fam.toml").write_text(text.replace("pairs = 2", "pairs = 2\nsamples = 3"))
    f = tmp_path / "d2.toml"
    f.write_text('[plant]\nfile = "fam.toml"\n[[specs]]\nkind = "stability"\nM = 1.4\n'
                 '[design]\nfrequencies = [1.0]\n')
    with pytest.raises(ConfigError, match=r"^fam\.toml: samples: unknown key"):
        load_design(f)


# ----------------------------------------------------------------------- family files
def test_family_file_bad_key_and_types(tmp_path):
    path = write_family_file(tmp_path / "f.toml", _two_member_family())
    text = path.read_text()
    for old, new, message in [
        ("[ranges]", "[range]", "f.toml: range: unknown key (did you mean 'ranges'?)"),
        ("pairs = 2", "pairs = 2.0", "f.toml: pairs: expected a whole number >= 0, got the "
         "float 2.0"),
        ("nominal = ", "nominal = true #", "f.toml: nominal: expected a whole number, got "
         "the boolean true"),
        ("num = [", 'num = "1e4" #[', "f.toml: tfs[0].num: expected a non-empty list"),
    ]:
        path.write_text(text.replace(old, new, 1))
        with pytest.raises(ConfigError) as info:
            read_family_file(path)
        assert str(info.value).startswith(message), str(info.value)


# ---------------------------------------------------------------------- reproduce config
@pytest.mark.parametrize("text, message", [
    ("[qft]\nmaxiters = 3\n", "cfg.toml: qft.maxiters: unknown key (did you mean "
     "'maxiter'?)"),
    ("[families]\nseed = 1.9\n", "cfg.toml: families.seed: expected a whole number >= 0, got "
     "the float 1.9"),
    ('[scenarios]\nnames = "fig4.20"\n', "cfg.toml: scenarios.names: expected a non-empty "
     "list"),
    ('[uncertainty.force.k_e]\nnominal = 70\nrange = [30, 100]\nunit = "kPa"\n',
     "cfg.toml: uncertainty.force.k_e.unit: cannot read '70.0 kPa' as N/m"),
    ('[parameters]\np_s = "1000 kg"\n', "cfg.toml: parameters.p_s: cannot read '1000 kg' "
     "as Pa"),
])
def test_reproduce_config_is_typed(tmp_path, text, message):
    f = tmp_path / "cfg.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(f)
    assert str(info.value).startswith(message), str(info.value)


# --------------------------------------------------------------------------- rig files
def test_rig_file_table_form_applies_its_unit(tmp_path):
    f = tmp_path / "rig.toml"
    f.write_text('[parameters.p_s]\nvalue = 1000\nunit = "psi"\nsource = "gauge"\n'
                 '[parameters]\nk_e = { value = 35, unit = "kN/m" }\nm_a = 12\n')
    p = ActuatorParameters.from_toml(f)
    assert p.supply_pressure == 1000 * PSI      # not 1000 Pa
    assert p.environment_stiffness == 35e3 and p.mass == 12.0


@pytest.mark.parametrize("text, message", [
    ('[parameters]\np_s = { value = "1000 psi", unit = "psi" }\n',
     "rig.toml: parameters.p_s.value: '1000 psi' carries its own unit"),
    ('[parameters]\np_s = { value = 1000, units = "psi" }\n',
     "rig.toml: parameters.p_s.units: unknown key (did you mean 'unit'?)"),
    ('[parameters]\np_s = { value = 1000, unit = "kg" }\n',
     "rig.toml: parameters.p_s.unit: cannot read '1000.0 kg' as Pa"),
    ("[parameters]\np_s = true\n", "rig.toml: parameters.p_s: expected a quantity in Pa"),
    ("[parameters]\np_s = nan\n", "rig.toml: parameters.p_s: expected a quantity in Pa"),
    ('[parameters]\np_s = "1 MPa"\nsupply_pressure = "2 MPa"\n',
     "rig.toml: parameters.supply_pressure: names the same parameter as 'p_s'"),
    ("[parameters]\nk_x = 1\n", "rig.toml: parameters.k_x: unknown parameter 'k_x'; did you "
     "mean"),
    ("[parameters]\nk_e = 1\n[actuator]\nm_a = 1\n", "rig.toml: give only one of parameters, "
     "actuator"),
    ("[parameters]\nk_e = 1\n[paramters]\nm_a = 1\n", "rig.toml: paramters: unknown key "
     "(did you mean 'parameters'?)"),
])
def test_rig_file_errors(tmp_path, text, message):
    f = tmp_path / "rig.toml"
    f.write_text(text)
    with pytest.raises(ParameterError) as info:
        ActuatorParameters.from_toml(f)
    assert isinstance(info.value, ConfigError)
    assert str(info.value).startswith(message), str(info.value)


# --------------------------------------------------------------------------- box files
@pytest.mark.parametrize("entry, message", [
    ('nominal = 70\nrange = "30, 100"\n', "box.toml: parameters.k_e.range: expected [low, "
     "high]"),
    ("nominal = inf\nrange = [30, 100]\n", "box.toml: parameters.k_e.nominal: expected a "
     "finite number, got inf"),
    ('nominal = 70\nrange = [30, 100]\nunits = "kN/m"\n', "box.toml: parameters.k_e.units: "
     "unknown key (did you mean 'unit'?)"),
    ('nominal = 70\nrange = [30, 100]\nunit = "kPa"\n', "box.toml: parameters.k_e.unit: "
     "cannot read '70.0 kPa' as N/m"),
    ('nominal = 70\nrange = [80, 100]\nunit = "kN/m"\n', "box.toml: uncertainty box 'box', "
     "parameter k_e: nominal 70000 lies outside its range"),
])
def test_box_file_errors(tmp_path, entry, message):
    f = tmp_path / "box.toml"
    f.write_text("[parameters.k_e]\n" + entry)
    with pytest.raises(ConfigError) as info:
        load_box(f)
    assert str(info.value).startswith(message), str(info.value)
    assert re.fullmatch(r"[^\n]+", str(info.value))


def _keys(t, out: set[str]) -> set[str]:
    """Every key a schema (or field type) declares, at any depth."""
    if isinstance(t, Schema):
        for key, f in t.fields.items():
            out.add(key)
            _keys(f.type, out)
    elif isinstance(t, Table):
        _keys(t.schema, out)
    elif isinstance(t, ListOf):
        _keys(t.item, out)
    elif isinstance(t, MapOf):
        _keys(t.value, out)
    elif isinstance(t, Either):
        for option in t.options:
            _keys(option, out)
    elif isinstance(t, Tagged):
        out.add(t.tag)
        for variant in t.variants.values():
            _keys(variant, out)
    return out


def test_docs_describe_every_reader_and_key():
    from hydroqft.ident.family_file import FAMILY_FILE
    from hydroqft.qft.design_file import DESIGN_FILE
    from hydroqft.reproduce.config import CONFIG
    from hydroqft.sim.scenario import SCENARIO

    doc = (Path(__file__).resolve().parents[1] / "docs" / "configuration.md").read_text()
    for heading in ("Scenario files", "Design files", "Family files", "Rig files",
                    "Uncertainty boxes", "Reproduce config"):
        assert f"## {heading}" in doc, heading
    for schema in (SCENARIO, DESIGN_FILE, FAMILY_FILE, CONFIG):
        keys = _keys(schema, set())
        assert len(keys) > 5
        for key in keys:
            assert re.search(r"[`\[.]" + re.escape(key) + r"[`\]\s=]", doc), key
