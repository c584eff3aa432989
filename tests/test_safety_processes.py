"""Data safety with real processes: two commands into one folder at once, workers that die
with their parent (SIGKILL, SIGTERM, Ctrl-C), a reproduce killed mid-run, Ctrl-C during the
QFT maths.  Every command is ``python -m hydroqft.cli ...`` in its own process."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from hydroqft._safety import LOCK_NAME, pid_alive

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="reads /proc for the process tree")

SHORT = """name = "short"
title = "short force step"
duration = "{duration} s"
control = "force"
controller = "force-nonlinear"

[model]
contact = "lumped"

[parameters]
x_star = "0 m"

[[schedule]]
start = "0 s"
force = "1000 N"
"""

#: a progress line of :mod:`hydroqft.progress` (printed when stderr is not a terminal)
PROGRESS_LINE = re.compile(r"^.+: \d+(/\d+)? \w+( \([0-9.]+ %\))?, [0-9.]+ \w+ elapsed")


def messages(err: str) -> list[str]:
    """The lines of ``err`` other than progress lines."""
    return [line for line in err.strip().splitlines() if not PROGRESS_LINE.match(line)]



def short_scenario(tmp_path: Path, duration: float) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT.format(duration=duration))
    return path


_STARTED: list[subprocess.Popen] = []
_ORPHANS: list[int] = []          # descendants known by pid (they outlive a killed parent)


def cli(*args: str, **kwargs) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "hydroqft.cli", *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kwargs)
    _STARTED.append(proc)
    return proc


@pytest.fixture(autouse=True)
def _no_process_left():
    """Whatever a test started (and their descendants) is killed when it ends."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        for pid in [*children(proc.pid), proc.pid]:
            if pid_alive(pid):
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
        with contextlib.suppress(Exception):
            proc.communicate(timeout=10)
    while _ORPHANS:
        pid = _ORPHANS.pop()
        if pid_alive(pid):
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def wait_for(condition, timeout: float = 60.0, what: str = "condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def children(pid: int) -> list[int]:
    """Every descendant of `pid` (from /proc)."""
    parent_of = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parent_of[int(entry.name)] = int(stat.rpartition(")")[2].split()[1])
    out, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent_of.items() if pp == p]
        out += kids
        frontier += kids
    return out


def finish(proc: subprocess.Popen, timeout: float = 60.0) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        for pid in [proc.pid, *_ORPHANS]:    # orphans keep the pipes open
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        proc.communicate()
        raise
    return proc.returncode, out, err


# ------------------------------------------------------------- one folder, two runs
def test_two_sweeps_into_one_folder_the_second_is_refused(tmp_path):
    sc = short_scenario(tmp_path, 1.5)
    out = tmp_path / "sw"
    lock = out / LOCK_NAME
    # the first sweep is stopped (SIGSTOP) once its lock names it, so it is alive and
    # holding the folder however fast it would run or however slowly the second starts;
    # a few hundred runs are enough (before: 4000, to outlast the second's start)
    n = 200

    def lock_names_its_holder() -> bool:
        with contextlib.suppress(OSError, ValueError):
            return json.loads(lock.read_text()).get("pid") == first.pid
        return False

    first = cli("sweep", sc, "--samples", str(n), "--seed", "0", "--out", out, "--json",
                "--no-plot")     # the lock is under test, not the figures (test_sweep.py)
    try:
        wait_for(lock_names_its_holder, what="the first sweep's lock")
        first.send_signal(signal.SIGSTOP)
        assert first.poll() is None, "the first sweep ended before the second one tried"
        second = cli("sweep", sc, "--samples", "60", "--seed", "1", "--out", out, "--json")
        code, stdout, err = finish(second)
        assert code == 2 and stdout == ""
        lines = messages(err)
        assert len(lines) == 1 and f"pid {first.pid} (sweep, started" in lines[0]
        assert first.poll() is None
    finally:
        with contextlib.suppress(OSError):
            first.send_signal(signal.SIGCONT)
        code, stdout, err = finish(first, 120)
    assert code == 0, err
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["seed"] == 0 and manifest["samples"] == n
    table = pd.read_parquet(out / "results.parquet")
    assert list(table["sample"]) == list(range(n))
    assert json.loads(stdout)["samples"] == n
    assert not (out / LOCK_NAME).exists()


def test_concurrent_simulates_of_two_scenarios_do_not_mix(tmp_path):
    out = tmp_path / "d"
    procs = [cli("simulate", name, "--no-plot", "--out", out) for name in ("fig2.4", "fig5.7")]
    results = [finish(p) for p in procs]
    codes = sorted(r[0] for r in results)
    assert codes == [0, 2], [r[2] for r in results]
    winner = ("fig2.4", "fig5.7")[[r[0] for r in results].index(0)]
    loser_err = messages(next(r[2] for r in results if r[0] == 2))
    assert len(loser_err) == 1 and loser_err[0].startswith("hydroqft: error:")
    names = {p.name for p in out.iterdir()}
    assert all(n == "metrics.json" or n.startswith(winner) for n in names), names
    assert json.loads((out / "metrics.json").read_text())["scenario"] == winner


# ------------------------------------------------------------------ worker lifetime
def _start_pool_sweep(tmp_path: Path) -> tuple[subprocess.Popen, list[int], Path]:
    # minutes of work (2000 runs of 2 s), so the signal always lands mid-sweep
    sc = short_scenario(tmp_path, 2.0)
    out = tmp_path / "sw"
    proc = cli("sweep", sc, "--samples", "2000", "--workers", "2", "--out", out)
    workers = wait_for(lambda: len(children(proc.pid)) >= 2 and children(proc.pid),
                       what="two worker processes")
    _ORPHANS.extend(workers)
    time.sleep(1.0)                  # let them start their chunks
    assert proc.poll() is None
    return proc, workers, out


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_sweep_workers_die_with_the_parent(tmp_path, sig):
    proc, workers, out = _start_pool_sweep(tmp_path)
    proc.send_signal(sig)
    code, _, err = finish(proc, 20.0)
    wait_for(lambda: not any(pid_alive(p) for p in workers), timeout=10.0,
             what=f"the workers {workers} to exit")
    if sig == signal.SIGKILL:
        assert code == -signal.SIGKILL
        return
    lines = messages(err)
    assert "Traceback" not in err and len(lines) == 1, err
    if sig == signal.SIGTERM:
        assert code == 143 and lines[0].startswith("hydroqft: terminated (SIGTERM); kept ")
    else:
        assert code == 130 and lines[0].startswith("hydroqft: interrupted; kept ")
    assert "--resume" in lines[0] and not (out / LOCK_NAME).exists()


# ---------------------------------------------------------------- reproduce killed
def _old_run(out: Path) -> dict[str, bytes]:
    out.mkdir()
    (out / "report.html").write_text("old report")
    (out / "summary.json").write_text("{}")
    (out / "families").mkdir()
    (out / "families" / "old.json").write_text("{}")
    return _files(out)


def _files(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*")
            if p.is_file() and not p.name.startswith(".") and
            not any(part.startswith(".") for part in p.relative_to(out).parts)}


def test_a_killed_reproduce_leaves_the_previous_run_and_the_next_cleans_up(tmp_path):
    out = tmp_path / "r"
    before = _old_run(out)
    first = cli("reproduce", "--quick", "--out", out)
    staging = out / f".staging-{first.pid}"
    wait_for(lambda: staging.is_dir() and any(staging.iterdir()), what="the staging folder")
    time.sleep(0.3)                  # mid-run: files already staged, none published
    first.kill()
    finish(first)
    assert _files(out) == before                 # old results, old report, nothing new
    assert staging.is_dir()                      # what the kill left behind
    # the next run cleans the dead run's staging at its start; Ctrl-C keeps the old run
    second = cli("reproduce", "--quick", "--out", out)
    mine = out / f".staging-{second.pid}"
    wait_for(lambda: mine.is_dir() and not staging.exists(), what="the clean-up")
    # Ctrl-C once the work runs (the first progress line; a signal that lands while
    # Python is still importing modules is CPython's to lose or to die of, see
    # docs/reliability.md: the files are safe either way, test below)
    assert second.stderr.readline().startswith("[1/5]")
    second.send_signal(signal.SIGINT)
    code, _, err = finish(second)
    assert code == 130 and "Traceback" not in err
    assert messages(err)[-1] == "hydroqft: interrupted; nothing half-written"
    assert _files(out) == before
    assert sorted(p.name for p in out.iterdir()) == ["families", "report.html", "summary.json"]


def test_ctrl_c_while_reproduce_starts_leaves_the_previous_run(tmp_path):
    out = tmp_path / "r"
    before = _old_run(out)
    proc = cli("reproduce", "--quick", "--out", out)
    mine = out / f".staging-{proc.pid}"
    wait_for(lambda: mine.is_dir(), what="the staging folder")
    proc.send_signal(signal.SIGINT)          # still importing, most of the time
    code, _, err = finish(proc)
    # 130 with one line, or (a signal inside CPython's import machinery) ended by SIGINT;
    # never a published run: the previous one is intact in every case
    assert code in (130, -signal.SIGINT), err
    if code == 130:
        assert messages(err)[-1] == "hydroqft: interrupted; nothing half-written"
    assert _files(out) == before


# ---------------------------------------------------------------- Ctrl-C in the maths
def test_ctrl_c_during_the_qft_design_exits_130_in_one_line(tmp_path):
    proc = cli("qft", "design", "force_linear", "--out", tmp_path / "q", cwd=tmp_path)
    assert proc.stderr.readline().startswith("designing")
    time.sleep(1.0)                  # inside the bounds / loop-shaping maths (10+ s)
    assert proc.poll() is None
    os.kill(proc.pid, signal.SIGINT)
    code, _, err = finish(proc)
    assert code == 130 and "Traceback" not in err and "SystemError" not in err
    assert messages(err) == ["hydroqft: interrupted; nothing half-written"]
    assert not (tmp_path / "q").exists()
