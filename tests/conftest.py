"""Fixtures shared by several test modules."""

from __future__ import annotations

import json

import pytest


@pytest.fixture(scope="session")
def quick_reproduce(tmp_path_factory):
    """One ``hydroqft reproduce --quick`` for the whole session (about 1.5 minutes on 2
    cores): ``(exit code, output folder, summary.json)``. Tests read it; none writes
    into the folder."""
    from hydroqft.cli import main

    out = tmp_path_factory.mktemp("reproduce") / "out"
    code = main(["reproduce", "--quick", "--out", str(out)])
    return code, out, json.loads((out / "summary.json").read_text())
