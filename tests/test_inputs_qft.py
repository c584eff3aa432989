"""Issue 13: a design frequency of 1e30 gave an unstable loop reported as "all specs met:
True". Design frequencies are finite, > 0 and <= 1e6 rad/s, and the verdict needs stable
loops."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hydroqft.cli import main
from hydroqft.errors import ConfigError, HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft import RobustStability
from hydroqft.qft.design import load_design
from hydroqft.qft.design_file import MAX_DESIGN_FREQUENCY, check_design_frequencies
from hydroqft.qft.problem import DesignProblem
from hydroqft.studies.design_report import format_table, verdict

DESIGNS = Path(__file__).resolve().parents[1] / "src" / "hydroqft" / "qft" / "data"


def _design(tmp_path: Path, old: str, new: str) -> Path:
    text = (DESIGNS / "force_linear.toml").read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "design.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


@pytest.mark.parametrize("old, new", [
    ("frequencies = [0.01,", "frequencies = [1e30, 0.01,"),
    ("extra_frequencies = [2,", "extra_frequencies = [2e6, 2,"),
    ("M = 1.2", "M = 1.2\nw_hi = 1e30"),
    ("M = 1.2", "M = 1.2\nw_lo = -1"),
])
def test_design_file_frequencies_are_bounded(tmp_path, capsys, old, new):
    path = _design(tmp_path, old, new)
    with pytest.raises(ConfigError, match="1e\\+06"):
        load_design(path)
    assert main(["qft", "design", str(path), "--json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "<= 1e+06" in err


def test_shipped_design_files_are_inside_the_limit():
    for name in ("force_linear", "force_nonlinear", "position"):
        d = load_design(name)
        assert np.all(d.omega <= MAX_DESIGN_FREQUENCY) and np.all(d.omega > 0)


@pytest.mark.parametrize("bad", [1e30, float("nan"), float("inf"), 0.0, -1.0, 1.0000001e6])
def test_from_parts_frequencies(bad):
    plants = [TransferFunction([k], [1.0, 3.0, 0.0]) for k in (1.0, 2.0)]
    spec = RobustStability(M=1.4)
    ok = DesignProblem.from_parts(plants, [spec], [1.0, 1e6], {"integrators": 0})
    assert ok.omega.tolist() == [1.0, 1e6]
    with pytest.raises(HydroqftError, match=r"outside \(0, 1e\+06\] rad/s"):
        DesignProblem.from_parts(plants, [spec], [1.0, bad], {"integrators": 0})
    with pytest.raises(HydroqftError, match="extra_frequencies"):
        DesignProblem.from_parts(plants, [spec], [1.0], {"integrators": 0}, extra_frequencies=[bad])
    with pytest.raises(HydroqftError):
        check_design_frequencies([bad], "frequencies")


def _payload(satisfied: bool, nominal_stable: bool, family_stable: bool | None) -> dict:
    tf = {"num": [1.0], "den": [1.0, 1.0], "normalized": "1/(s+1)"}
    return {"controller": tf, "prefilter": None, "satisfied": satisfied,
            "nominal_stable": nominal_stable, "family_stable": family_stable,
            "ok": satisfied and family_stable is not False, "specs": []}


@pytest.mark.parametrize("satisfied, nominal, family, expected", [
    (True, True, True, True),
    (True, False, False, False),      # the 1e30 rad/s design: margins met, loop unstable
    (True, False, True, False),
    (True, True, False, False),
    (False, True, True, False),
    (True, True, None, True),
])
def test_verdict_needs_stable_loops(satisfied, nominal, family, expected):
    assert verdict(_payload(satisfied, nominal, family)) is expected


class _Comparison:
    """What format_table reads of a :class:`hydroqft.studies.design_report.Comparison`."""

    def __init__(self, payload):
        self.payload = payload

    def to_json(self):
        return self.payload


def test_table_does_not_call_an_unstable_loop_all_specs_met():
    # the payload `qft design` produced for frequencies = [.., 1e30] on the old code
    ours = _payload(True, False, False)
    thesis = _payload(False, True, True)
    text = format_table(_Comparison({"design": "f30", "thesis": thesis, "hydroqft": ours,
                                     "table": []}))
    assert text.splitlines()[-1] == ("  nominal stable: thesis True, hydroqft False; all specs "
                                     "met: thesis False, hydroqft False")
    alone = format_table(_Comparison({"design": "f30", "thesis": None, "hydroqft": ours,
                                      "table": []}))
    assert alone.splitlines()[-1] == "  nominal stable: hydroqft False; all specs met: " \
        "hydroqft False"
