"""Fixtures shared by several test modules."""

from __future__ import annotations

import json

import pytest


@pytest.fixture(scope="session")
def quick_reproduce(tmp_path_factory):
    """One ``hydroqft reproduce --quick`` for the whole session (about 1.5 minutes on 2
    cores): ``(exit code, output folder, summary.json)``. Tests read it; none writes
    into the folder."""
    import hydroqft.reproduce as rp
    from hydroqft.cli import main

    out = tmp_path_factory.mktemp("reproduce") / "out"
    run = rp.reproduce
    with pytest.MonkeyPatch.context() as mp:     # keep the run's result objects too
        mp.setattr(rp, "reproduce", lambda *a, **k: _RESULTS.append(run(*a, **k)) or
                   _RESULTS[-1])
        code = main(["reproduce", "--quick", "--out", str(out)])
    return code, out, json.loads((out / "summary.json").read_text())


_RESULTS: list = []


@pytest.fixture(scope="session")
def quick_reproduce_result(quick_reproduce):
    """The :class:`~hydroqft.reproduce.ReproduceResult` of :func:`quick_reproduce`'s run
    (its typed step results, ``.run``), for tests that check the report against them."""
    return _RESULTS[-1]


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``-n 2 --dist loadgroup``, pyproject's addopts) a test module
    runs on one worker, so its module fixtures (designs, sweeps) are computed once; the
    modules that read :func:`quick_reproduce` share one group, so that session run is
    made once too."""
    for item in items:
        group = ("quick_reproduce" if "quick_reproduce" in getattr(item, "fixturenames", ())
                 else item.module.__name__ if item.module is not None else item.nodeid)
        item.add_marker(pytest.mark.xdist_group(group))
