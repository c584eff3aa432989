"""A design file names the actuator it is for (``[loop] rig``); its f_samp is the rate.

``--config`` (or ``load_design(rig=...)``) still wins, and a stated ``sample_rate`` is
checked against whichever rig is used: one source of the rate."""

from __future__ import annotations

import pytest

from hydroqft.cli import main
from hydroqft.errors import ConfigError
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.qft import load_design
from hydroqft.qft.design_file import design_rig

_FILE = """name = "mine"
[plant]
form = "alpha"
sampling = "grid"
n = 2
a1 = [1.7e4, 2.59e5]
a2 = [0.01, 0.048]
a3 = [17.3, 45.6]
[[specs]]
kind = "stability"
M = 1.4
[design]
frequencies = [1, 10, 100]
[loop]
rig = "{rig}"
{rate}
[controller]
integrators = 1
real_zeros = 1
real_poles = 1
"""


def _design(tmp_path, rig: str, rate: str = ""):
    (tmp_path / "my_rig.toml").write_text('[parameters]\nf_samp = "1000 Hz"\n')
    f = tmp_path / "mine.toml"
    f.write_text(_FILE.format(rig=rig, rate=rate))
    return f


def test_the_file_rig_sets_the_rate_and_a_given_rig_wins(tmp_path):
    f = _design(tmp_path, "my_rig.toml")                     # relative to the design file
    assert load_design(f).sample_rate == 1000.0
    assert design_rig(f) == str(tmp_path / "my_rig.toml")
    assert load_design(f, rig=ActuatorParameters.default()).sample_rate == 200.0
    assert load_design(_design(tmp_path, "thesis-calibrated")).sample_rate == 200.0
    assert design_rig("force_nonlinear") is None
    assert load_design("force_nonlinear").sample_rate == 200.0


def test_a_stated_rate_is_checked_against_the_file_rig_and_a_given_one(tmp_path):
    f = _design(tmp_path, "my_rig.toml", 'sample_rate = "1000 Hz"')
    assert load_design(f).sample_rate == 1000.0
    with pytest.raises(ConfigError, match=r"^mine\.toml: loop\.sample_rate: 1000 Hz "
                       r"differs from the rig's f_samp 200 Hz"):
        load_design(f, rig=ActuatorParameters.default())
    f = _design(tmp_path, "thesis", 'sample_rate = "1000 Hz"')
    with pytest.raises(ConfigError, match=r"differs from the rig's f_samp 200 Hz"):
        load_design(f)


def test_a_missing_rig_file_is_one_line(tmp_path, capsys):
    f = _design(tmp_path, "nowhere.toml")
    with pytest.raises(ConfigError, match=r"^mine\.toml: loop\.rig: no rig file "
                       r"'nowhere\.toml' \(give a built-in rig: thesis, "):
        load_design(f)
    with pytest.raises(ConfigError, match=r"no rig file 'nowhere\.toml'"):
        design_rig(f)
    assert main(["qft", "analyze", str(f)]) != 0
    err = capsys.readouterr().err
    assert "no rig file 'nowhere.toml'" in err and "Traceback" not in err


def test_qft_design_rig_sweeps_the_file_rig(tmp_path, capsys):
    """``--rig`` without ``--config`` builds the swept scenario on the file's rig (a
    stated 1000 Hz is refused against the default 200 Hz rig, and with --config thesis)."""
    f = _design(tmp_path, "my_rig.toml", 'sample_rate = "1000 Hz"')
    args = ["qft", "design", str(f), "--rig", "fig4.20", "--box", "4.2", "--samples", "2",
            "--rounds", "1", "--json"]
    assert main(args) == 0
    out, err = capsys.readouterr()
    assert '"round": 1' in out and "differs" not in err
    assert main([*args, "--config", "thesis"]) != 0
    err = capsys.readouterr().err
    assert "1000 Hz differs from the rig's f_samp 200 Hz" in err and "Traceback" not in err
