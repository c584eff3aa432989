"""Tests for hydroqft._io (atomic output)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hydroqft._io import (
    atomic_write_bytes,
    atomic_write_csv,
    atomic_write_json,
    atomic_write_text,
    json_ready,
    staged_directory,
)


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.startswith("."))


def test_write_text_creates_parents_and_overwrites(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "out.txt"
    atomic_write_text(target, "héllo\n")
    assert target.read_bytes() == "héllo\n".encode()
    atomic_write_text(str(target), "second", encoding="latin-1")
    assert target.read_bytes() == "second".encode("latin-1")
    assert _leftovers(target.parent) == []


def test_write_bytes(tmp_path: Path) -> None:
    target = tmp_path / "blob.bin"
    atomic_write_bytes(target, bytes(range(256)))
    assert target.read_bytes() == bytes(range(256))
    assert _leftovers(tmp_path) == []


def test_write_keeps_existing_permissions(tmp_path: Path) -> None:
    target = tmp_path / "perm.txt"
    target.write_text("old")
    os.chmod(target, 0o640)
    atomic_write_text(target, "new")
    assert target.stat().st_mode & 0o777 == 0o640


def test_new_file_uses_umask_mode(tmp_path: Path) -> None:
    reference = tmp_path / "reference.txt"
    reference.write_text("x")
    target = tmp_path / "new.txt"
    atomic_write_text(target, "x")
    assert target.stat().st_mode & 0o777 == reference.stat().st_mode & 0o777


def test_failed_write_removes_temp_and_keeps_old_content(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "out.txt"
    target.write_text("previous")

    def broken_replace(src: str, dst: str) -> None:
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="disk on fire"):
        atomic_write_text(target, "new content")
    assert target.read_text() == "previous"
    assert _leftovers(tmp_path) == []


def test_json_numpy_and_nan(tmp_path: Path) -> None:
    @dataclass
    class Point:
        x: float
        y: np.float32

    target = tmp_path / "data.json"
    obj = {
        "a": np.float64(1.5),
        "b": np.int64(3),
        "c": np.array([[1.0, np.nan], [np.inf, 2.0]]),
        "d": float("nan"),
        "e": (np.bool_(True), None, "s"),
        "f": tmp_path / "x.csv",
        "g": Point(1.0, np.float32(0.5)),
        np.int64(7): "numpy key",
    }
    atomic_write_json(target, obj)
    text = target.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert text.endswith("\n")
    assert text.startswith('{\n  "a": 1.5')  # indent=2
    loaded = json.loads(text)
    assert loaded == {
        "a": 1.5,
        "b": 3,
        "c": [[1.0, None], [None, 2.0]],
        "d": None,
        "e": [True, None, "s"],
        "f": str(tmp_path / "x.csv"),
        "g": {"x": 1.0, "y": 0.5},
        "7": "numpy key",
    }


def test_json_ready_is_the_one_sanitizer() -> None:
    obj = {
        "nan": np.float32("nan"), "inf": -np.inf, "f32": np.float32(0.1),
        "nested": [(1, np.int8(2)), {"x": np.array([np.nan, 1.0])}],
        "z": np.complex128(1 - 2j), "zs": np.array([1j, np.inf]),
        3: "int key", 2.5: "float key", "scalar": np.array(4.0),
        "wall_time_s": 0.1, "keep": {"wall_time": 2, "v": 1},
    }
    out = json_ready(obj, drop_keys=("wall_time_s", "wall_time"))
    assert out == {
        "nan": None, "inf": None, "f32": float(np.float32(0.1)),
        "nested": [[1, 2], {"x": [None, 1.0]}],
        "z": [1.0, -2.0], "zs": [[0.0, 1.0], [None, 0.0]],
        "3": "int key", "2.5": "float key", "scalar": 4.0,
        "keep": {"v": 1},
    }
    assert type(out["nested"][0][1]) is int and type(out["f32"]) is float
    # strict JSON, and what atomic_write_json writes
    text = json.dumps(out, allow_nan=False)
    assert "NaN" not in text
    assert json_ready(obj)["wall_time_s"] == 0.1     # nothing dropped by default
    assert json_ready("text") == "text" and json_ready(None) is None


def test_json_writer_output_bytes(tmp_path: Path) -> None:
    target = tmp_path / "b.json"
    atomic_write_json(target, {"a": (np.float64(0.5), float("nan")), 1: np.int64(2)})
    assert target.read_bytes() == b'{\n  "a": [\n    0.5,\n    null\n  ],\n  "1": 2\n}\n'


def test_json_unserializable_leaves_previous_content(tmp_path: Path) -> None:
    target = tmp_path / "data.json"
    atomic_write_json(target, {"ok": 1})
    with pytest.raises(TypeError):
        atomic_write_json(target, {"bad": object()})
    assert json.loads(target.read_text()) == {"ok": 1}
    assert _leftovers(tmp_path) == []


def test_json_unserializable_leaves_no_file(tmp_path: Path) -> None:
    target = tmp_path / "new.json"
    with pytest.raises(TypeError):
        atomic_write_json(target, [1, {2, 3}])
    assert not target.exists()
    assert list(tmp_path.iterdir()) == []


def test_csv_round_trip(tmp_path: Path) -> None:
    df = pd.DataFrame({"t": [0.0, 0.001, 0.002], "x": [0.0, 1.5e-3, np.nan]})
    target = tmp_path / "out" / "trace.csv"
    atomic_write_csv(target, df)
    raw = target.read_bytes()
    assert raw.startswith(b"t,x\n") and b"\r" not in raw
    back = pd.read_csv(target)
    pd.testing.assert_frame_equal(back, df)
    atomic_write_csv(target, df, index=True, float_format="%.3e")
    assert target.read_text().splitlines()[1] == "0,0.000e+00,0.000e+00"


def test_staged_directory_success(tmp_path: Path) -> None:
    final = tmp_path / "results"
    final.mkdir()
    (final / "keep.txt").write_text("untouched")
    (final / "summary.json").write_text("old")
    with staged_directory(final) as stage:
        assert stage.parent == final.parent and stage.name.startswith(".")
        assert not final.joinpath("trace.csv").exists()
        atomic_write_text(stage / "summary.json", "new")
        atomic_write_text(stage / "trace.csv", "t\n0\n")
        atomic_write_text(stage / "plots" / "bode.txt", "p")
        # nothing is visible before the block ends
        assert (final / "summary.json").read_text() == "old"
    assert (final / "summary.json").read_text() == "new"
    assert (final / "trace.csv").read_text() == "t\n0\n"
    assert (final / "plots" / "bode.txt").read_text() == "p"
    assert (final / "keep.txt").read_text() == "untouched"
    assert not stage.exists()
    assert _leftovers(tmp_path) == []


def test_staged_directory_creates_final_and_parents(tmp_path: Path) -> None:
    final = tmp_path / "deep" / "er" / "run"
    with staged_directory(str(final)) as stage:
        (stage / "a.txt").write_text("a")
    assert (final / "a.txt").read_text() == "a"


def test_staged_directory_exception_leaves_no_final_dir(tmp_path: Path) -> None:
    final = tmp_path / "missing_parent" / "results"
    with pytest.raises(RuntimeError, match="boom"):
        with staged_directory(final) as stage:
            (stage / "half.csv").write_text("t\n0\n")
            raise RuntimeError("boom")
    assert not final.exists()
    assert not final.parent.exists()
    assert list(tmp_path.iterdir()) == []


def test_staged_directory_exception_keeps_existing_final(tmp_path: Path) -> None:
    final = tmp_path / "results"
    final.mkdir()
    (final / "summary.json").write_text("old")
    with pytest.raises(KeyboardInterrupt):
        with staged_directory(final) as stage:
            (stage / "summary.json").write_text("new")
            raise KeyboardInterrupt
    assert sorted(p.name for p in final.iterdir()) == ["summary.json"]
    assert (final / "summary.json").read_text() == "old"
    assert _leftovers(tmp_path) == []


def test_staged_directory_rejects_file_target(tmp_path: Path) -> None:
    final = tmp_path / "results"
    final.write_text("I am a file")
    with pytest.raises(NotADirectoryError):
        with staged_directory(final):
            pass
    assert final.read_text() == "I am a file"


def test_staged_directory_conflict_detected_before_moving(tmp_path: Path) -> None:
    final = tmp_path / "results"
    (final / "plots").mkdir(parents=True)
    with pytest.raises(IsADirectoryError):
        with staged_directory(final) as stage:
            (stage / "a.txt").write_text("a")
            (stage / "plots").write_text("should be a directory")
    assert sorted(p.name for p in final.iterdir()) == ["plots"]
    assert _leftovers(tmp_path) == []
