"""hydroqft._safety.Background: one independent job in a forked child, the same answer
whichever way it ran."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

#: the checks, run in a fresh interpreter: a test process may hold other threads (an xdist
#: worker after a server test), and Background forks only in a process without any
_CHECKS = r"""
import os, sys, threading, time
import numpy as np
from hydroqft._safety import Background
from hydroqft.errors import HydroqftError

def work(n, parent):
    x = np.random.default_rng(n).standard_normal(1000)
    return n, float(np.sum(x * x)), os.getpid() != parent

def fails(parent):
    raise HydroqftError(f"no good (child: {os.getpid() != parent})")

def dies_in_child(parent, n):
    if os.getpid() != parent:
        os._exit(3)                   # killed, out of memory, ...
    return work(n, parent)

def sleeps():
    time.sleep(60)

me = os.getpid()
assert threading.active_count() == 1
job = Background(work, 7, me)
n, value, in_child = job.result()
print("forked", job.forked, "child", in_child, "same", n == 7 and value == work(7, me)[1])
try:
    Background(fails, me).result()
except HydroqftError as exc:
    print("raised", str(exc))
n, value, in_child = Background(dies_in_child, me, 5).result()
print("redone", not in_child and (n, value) == work(5, me)[:2])
job = Background(sleeps)
proc = job._proc
t0 = time.perf_counter()
job.cancel()
print("cancelled", job.forked and not proc.is_alive() and time.perf_counter() - t0 < 5.0)
stop = threading.Event()
t = threading.Thread(target=stop.wait)
t.start()
job = Background(work, 2, me)
print("with a thread", job.forked, job.result()[2])
stop.set()
t.join()
"""


@pytest.fixture(scope="module")
def checked():
    """The output lines of :data:`_CHECKS`, :data:`_RIG_CHECKS` and :data:`_FIGURE_CHECKS`,
    run in one fresh interpreter (one start and import for the three tests)."""
    return subprocess.run([sys.executable, "-c", _CHECKS + _RIG_CHECKS + _FIGURE_CHECKS],
                          capture_output=True, text=True, timeout=300,
                          check=True).stdout.splitlines()


def test_background_forks_returns_raises_redoes_and_cancels(checked):
    out = checked[:5]
    assert out == ["forked True child True same True",     # bit for bit, from the child
                   "raised no good (child: True)",         # the child's error, re-raised
                   "redone True",                          # a dead child: done here
                   "cancelled True",                       # cancel kills a running child
                   "with a thread False False"]            # another thread: in the caller


_BAR = r'''
import sys, threading, time
from hydroqft.progress import progress_bar
for i in progress_bar(range(3), desc="x", unit="u", enabled=True, leave=False):
    time.sleep(0.02)
print("THREADS", threading.active_count(), sys.stderr.isatty())
'''


def test_a_terminal_progress_bar_leaves_no_thread_that_would_stop_a_fork():
    """On a terminal the bar is tqdm's; its monitor thread would make the sweep's workers
    spawn and Background run in the caller (it did before: 2 threads)."""
    import pty
    import sys

    pid, fd = pty.fork()
    if pid == 0:                                    # the child: stderr is the terminal
        os.execv(sys.executable, [sys.executable, "-c", _BAR])
    out = b""
    while True:
        try:
            chunk = os.read(fd, 1024)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    os.waitpid(pid, 0)
    assert "THREADS 1 True" in out.decode(errors="replace")


#: a child that simulates after its parent has entered numba's thread pool
_RIG_CHECKS = r"""
import os
import numpy as np
from hydroqft._safety import Background, in_background
from hydroqft.sim.batch import simulate_batch
from hydroqft.sim.scenario import load_scenario
from hydroqft.sweep import run_sweep

setup = load_scenario("fig4.20").runs[0][1]
setups = [setup.__class__(**{**setup.__dict__, "duration": 0.5,
                             "params": setup.params.with_overrides(f_s=fs)})
          for fs in (200.0, 300.0, 400.0)]

def batch(parent):
    res = simulate_batch(setups)            # all threads asked: one in the child
    return os.getpid() != parent, in_background(), [r["f"] for r in res]

def sweep(parent):
    r = run_sweep("fig4.20", "4.2", 6, "lhs", seed=0, workers=2, progress=False)
    return os.getpid() != parent, r.table

me = os.getpid()
here = batch(me)                           # the parent runs the prange kernel first
job = Background(batch, me)
child, flag, there = job.result()
print("batch", job.forked, child, flag, not in_background(),
      all(np.array_equal(a, b) for a, b in zip(here[2], there, strict=True)))
_, table = sweep(me)
job = Background(sweep, me)
child, table_child = job.result()
print("sweep", job.forked, child, table.equals(table_child))
"""

#: reproduce's figures drawn in forked children: the same bytes, nothing after a failure
_FIGURE_CHECKS = r"""
import pathlib, tempfile
from hydroqft.plotting.reproduce import png_bytes
from hydroqft.plotting.rig import plot_steady_velocity
from hydroqft.reproduce.context import PendingFigures

u = np.linspace(-1.0, 1.0, 9)
v = 0.1 * u ** 3
with tempfile.TemporaryDirectory() as d:
    d = pathlib.Path(d)
    with PendingFigures() as figs:
        figs.add(d / "a.png", plot_steady_velocity, u, v, title="t", label="rig")
        forked = figs._jobs[0][1].forked
        written_early = (d / "a.png").exists()
    here = png_bytes(plot_steady_velocity(u, v, title="t", label="rig"))
    same = (d / "a.png").read_bytes() == here
    try:
        with PendingFigures() as figs:
            figs.add(d / "b.png", plot_steady_velocity, u, v, title="t", label="rig")
            proc = figs._jobs[0][1]._proc
            raise KeyError("the step failed")
    except KeyError:
        pass
    print("figures", forked, not written_early, same, not (d / "b.png").exists(),
          not proc.is_alive())
"""


def test_a_background_child_simulates_on_one_thread_with_the_same_results(checked):
    """After the parent has run the batched kernel's prange, a forked child cannot enter
    numba's omp pool (numba terminates it): the child's batched runs and sweeps run on
    its thread (in-process), bit for bit the parent's."""
    assert checked[5:7] == ["batch True True True True True", "sweep True True True"]


def test_figures_drawn_in_children_are_the_same_bytes_and_none_after_a_failure(checked):
    """PendingFigures (reproduce's figures): drawn in a forked child, written only when
    the block ends, byte for byte the in-process drawing; a block left by an exception
    writes nothing and kills its children."""
    assert checked[7:] == ["figures True True True True True"]
