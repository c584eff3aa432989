"""Fixtures shared by several test modules."""

from __future__ import annotations

import json
import os

import pytest

# One OpenBLAS thread per test process, set before numpy loads in the xdist workers (they
# inherit this environment, as do the CLI subprocesses the tests start): the suite runs
# two workers on two cores, and the BLAS calls of the tests are on small matrices (expm
# and solve of 5 x 5 blocks in the sampled verification), where a second BLAS thread
# only contends with the other worker. Two test modules run side by side as the two
# workers do, twice each way: 35.8 / 27.5 s and 53.1 / 42.6 s wall with the default
# against 27.9 / 14.8 s and 42.5 / 34.5 s with one thread (shared machine).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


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


def pytest_sessionstart(session):
    """In an xdist worker: compile the numba kernels into their cache first, one part per
    worker in parallel (``tests/numba_prewarm.py``), instead of every worker and every CLI
    subprocess compiling all of them itself on a fresh clone."""
    workerinput = getattr(session.config, "workerinput", None)
    if workerinput is None:
        return
    from numba_prewarm import prewarm_in_worker

    # the run's shared temporary folder: the workers' base folders are popen-gwK in it
    run_folder = session.config._tmp_path_factory.getbasetemp().parent
    prewarm_in_worker(workerinput["workerid"], workerinput["workercount"],
                      run_folder / "numba-prewarm")


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``-n 2 --dist loadgroup``, pyproject's addopts) a test module
    runs on one worker, so its module fixtures (designs, sweeps) are computed once; the
    modules that read :func:`quick_reproduce` share one group, so that session run is
    made once too; in a worker the longest groups (:data:`LONGEST_GROUPS_FIRST`) are put
    first, each group's tests in their order."""
    groups = {}
    for item in items:
        group = ("quick_reproduce" if "quick_reproduce" in getattr(item, "fixturenames", ())
                 else item.module.__name__ if item.module is not None else item.nodeid)
        item.add_marker(pytest.mark.xdist_group(group))
        groups[item.nodeid] = group
    if hasattr(config, "workerinput"):      # the workers' order is the scheduler's
        rank = {g: i for i, g in enumerate(LONGEST_GROUPS_FIRST)}
        items.sort(key=lambda it: rank.get(groups[it.nodeid].rsplit(".", 1)[-1],
                                           len(rank)))


#: the test groups that take longest, longest first (seconds on 2 cores, 2026-12-25): under
#: ``--no-loadscope-reorder`` (pyproject's addopts) xdist hands the groups to the workers in
#: the collection's order, so these start first and the many short groups fill in at the
#: end. xdist's default order (most tests first) started the 16 s single-test group of
#: test_commission_actuators last, and one worker idled 20 s at the end. A stale list only
#: costs balance, never a result. test_safety_processes and test_interrupt_gc (21-30 s) are
#: left out on purpose: they time a Ctrl-C's stop against 2 s, and first in the run they
#: share the machine with the reproduce's second process and the Sphinx build (one CI run
#: stopped in 2.35 s there); in collection order they run in the run's middle.
LONGEST_GROUPS_FIRST = (
    "quick_reproduce",            # the session's quick reproduce (30 s) and its readers
    "test_docs",                  # the API reference build (34 s)
    "test_commission", "test_qft_textbook", "test_shaper", "test_qft_design",
    "test_reproduce", "test_commission_actuators", "test_rig_design", "test_calibrate",
    "test_shaper_browser", "test_fuzz", "test_qft_bounds",
)


def capped_substeps(mp: pytest.MonkeyPatch, cap: int) -> None:
    """Cap the calibration's step doubling at ``cap`` RK4 steps per sample (the search of
    :func:`hydroqft.ident.calibration.runs.converged_substeps`, default cap 1024).

    For the tests whose property is not the step count's convergence: a stick-slip
    (open-loop) record doubles up to the default cap, and every fit evaluation then runs
    at that count. With ``cap`` at least the count the synthetic logs were made at, the
    fit's model at the true parameters is the log's own model.
    ``tests/test_calibrate_accuracy.py`` keeps the default cap and asserts the convergence
    itself."""
    import functools

    from hydroqft.ident.calibration import problem, runs

    capped = functools.partial(runs.converged_substeps, cap=cap)
    mp.setattr(problem, "converged_substeps", capped)   # the counts at the start values
    mp.setattr(runs, "converged_substeps", capped)      # their recheck at the estimate


@pytest.fixture
def substep_cap(monkeypatch):
    """:func:`capped_substeps` for one test: ``substep_cap(256)``."""
    return lambda cap: capped_substeps(monkeypatch, cap)
