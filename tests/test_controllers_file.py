"""Controllers files (hydroqft.controllers.file): read, write, refuse."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hydroqft.controllers.file import ControllerPair, ControllerSet, read_controllers
from hydroqft.controllers.library import get
from hydroqft.errors import HydroqftError

REFERENCE = Path(__file__).resolve().parents[1] / "benchmarks" / "reference" / "quick" / \
    "controllers.json"


def test_reads_reproduces_controllers_json_coefficient_for_coefficient():
    ctl = read_controllers(REFERENCE)
    raw = json.loads(REFERENCE.read_text())
    assert ctl.sample_rate is None and set(ctl.pairs) == {"position", "force"}
    for mode in ("position", "force"):
        for key in ("G", "F"):
            tf = getattr(ctl.pair(mode), key)
            num = np.atleast_1d(np.squeeze(tf.num[0][0]))
            den = np.atleast_1d(np.squeeze(tf.den[0][0]))
            # TransferFunction normalizes nothing: the file's numbers come back exactly
            np.testing.assert_array_equal(num, raw[mode][key]["num"])
            np.testing.assert_array_equal(den, raw[mode][key]["den"])


def test_round_trip_keeps_rate_source_and_coefficients(tmp_path):
    ctl = ControllerSet({"force": ControllerPair(get("G_4.54"), get("F_4.55"))},
                        sample_rate=500.0, source="test")
    path = ctl.write(tmp_path / "c.json")
    back = read_controllers(path)
    assert back.sample_rate == 500.0 and back.source == "test"
    w = np.array([0.3, 3.0, 30.0])
    for key in ("G", "F"):
        a, b = getattr(ctl.pair("force"), key), getattr(back.pair("force"), key)
        np.testing.assert_allclose(b(1j * w), a(1j * w), rtol=1e-15)
    assert back.pairs["force"].F is not None and "position" not in back


def test_check_rate_refuses_another_rate_in_one_line():
    ctl = ControllerSet({"force": ControllerPair(get("G_4.54"))}, sample_rate=500.0,
                        source="mine.json")
    ctl.check_rate(500.0)
    with pytest.raises(HydroqftError, match=r"designed for 500 Hz but the rig runs at 200 Hz"):
        ctl.check_rate(200.0)
    ControllerSet({"force": ControllerPair(get("G_4.54"))}).check_rate(200.0)   # not stated


@pytest.mark.parametrize("content, message", [
    ("[1, 2]", "must hold a JSON object"),
    ("{}", "no mode"),
    ('{"speed": {}}', "unknown key 'speed'"),
    ('{"force": {"G": {"num": [1]}}}', "missing 'den'"),
    ('{"force": {"G": {"num": [1, 2, 3], "den": [1, 1]}}}', "improper"),
    ('{"force": {"G": {"num": [1], "den": [0, 0]}}}', "denominator is zero"),
    ('{"force": {"G": {"num": ["a"], "den": [1]}}}', "not a finite number"),
    ('{"force": {"G": {"num": [1], "den": [1]}, "H": 1}}', "unknown key 'H'"),
    ('{"sample_rate_hz": -5, "force": {"G": {"num": [1], "den": [1]}}}', "positive"),
    ('{"force": {"G"', "not JSON"),
])
def test_bad_files_get_one_line_errors(tmp_path, content, message):
    path = tmp_path / "c.json"
    path.write_text(content)
    with pytest.raises(HydroqftError, match=message) as info:
        read_controllers(path)
    assert "\n" not in str(info.value)


def test_missing_file_and_missing_mode(tmp_path):
    with pytest.raises(HydroqftError, match="not found"):
        read_controllers(tmp_path / "none.json")
    ctl = ControllerSet({"force": ControllerPair(get("G_4.54"))}, source="f.json")
    with pytest.raises(HydroqftError, match="no position controller"):
        ctl.pair("position")


def test_a_read_file_is_named_by_its_path_and_its_source(tmp_path):
    path = ControllerSet({"position": ControllerPair(get("G_5.20"))}, sample_rate=200.0,
                         source="qft design position").write(tmp_path / "c.json")
    ctl = read_controllers(path)
    assert ctl.path == str(path) and ctl.label == f"{path} (qft design position)"
    assert "path" not in json.loads(path.read_text())
    with pytest.raises(HydroqftError, match=r"c\.json \(qft design position\): no force"):
        ctl.pair("force")
