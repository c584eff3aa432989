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


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``-n 2 --dist loadgroup``, pyproject's addopts) a test module
    runs on one worker, so its module fixtures (designs, sweeps) are computed once; the
    modules that read :func:`quick_reproduce` share one group, so that session run is
    made once too."""
    for item in items:
        group = ("quick_reproduce" if "quick_reproduce" in getattr(item, "fixturenames", ())
                 else item.module.__name__ if item.module is not None else item.nodeid)
        item.add_marker(pytest.mark.xdist_group(group))
