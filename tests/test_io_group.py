"""``atomic_write_group``: several files written as one (the shaper's design file and its
controllers file): all new, or all as before."""

from __future__ import annotations

import os

import pytest

from hydroqft._io import atomic_write_group, atomic_write_json, json_text


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_all_new(tmp_path):
    a, b = tmp_path / "d.toml", tmp_path / "sub" / "d_controllers.json"
    a.write_text("old a")
    os.chmod(a, 0o640)
    atomic_write_group({a: b"new a", b: b"new b"})
    assert a.read_bytes() == b"new a" and b.read_bytes() == b"new b"
    assert (a.stat().st_mode & 0o777) == 0o640           # an existing file keeps its mode
    assert _leftovers(tmp_path) == [] and _leftovers(tmp_path / "sub") == []


def test_a_failing_member_leaves_every_file_as_before(tmp_path):
    a, c = tmp_path / "d.toml", tmp_path / "new.json"
    a.write_text("old a")
    blocker = tmp_path / "blocked"            # a non-empty folder: os.replace onto it fails
    blocker.mkdir()
    (blocker / "x").write_text("x")
    with pytest.raises(OSError):
        atomic_write_group({a: b"new a", c: b"new c", blocker: b"never"})
    assert a.read_text() == "old a"           # restored from its backup
    assert not c.exists()                     # did not exist before: removed again
    assert (blocker / "x").read_text() == "x"
    assert _leftovers(tmp_path) == []


def test_json_text_is_what_atomic_write_json_writes(tmp_path):
    obj = {"b": [1.0, float("nan")], "a": {"x": 2}}
    atomic_write_json(tmp_path / "j.json", obj)
    assert (tmp_path / "j.json").read_text() == json_text(obj)
