"""hydroqft._safety.Background: one independent job in a forked child, the same answer
whichever way it ran."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from hydroqft._safety import Background
from hydroqft.errors import HydroqftError


def _work(n: int, parent: int) -> tuple[int, float, bool]:
    x = np.random.default_rng(n).standard_normal(1000)
    return n, float(np.sum(x * x)), os.getpid() != parent


def _fails(parent: int) -> None:
    raise HydroqftError(f"no good (child: {os.getpid() != parent})")


def _dies_in_child(parent: int, n: int) -> tuple[int, float, bool]:
    if os.getpid() != parent:
        os._exit(3)                   # killed, out of memory, ...
    return _work(n, parent)


def _sleeps() -> None:
    time.sleep(60)


def test_the_child_returns_what_the_caller_would_compute():
    me = os.getpid()
    job = Background(_work, 7, me)
    assert job.forked
    n, value, in_child = job.result()
    assert in_child and n == 7
    assert value == _work(7, me)[1]                 # bit for bit


def test_an_error_in_the_child_is_raised_in_the_caller():
    job = Background(_fails, os.getpid())
    with pytest.raises(HydroqftError, match=r"^no good \(child: True\)$"):
        job.result()


def test_a_child_that_dies_is_redone_in_the_caller():
    me = os.getpid()
    n, value, in_child = Background(_dies_in_child, me, 5).result()
    assert not in_child and (n, value) == _work(5, me)[:2]


def test_with_another_thread_it_runs_in_the_caller():
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        job = Background(_work, 2, os.getpid())
        assert not job.forked
        assert job.result()[2] is False
    finally:
        stop.set()
        t.join()


def test_cancel_kills_a_running_child():
    job = Background(_sleeps)
    assert job.forked
    proc = job._proc
    t0 = time.perf_counter()
    job.cancel()
    assert not proc.is_alive() and time.perf_counter() - t0 < 5.0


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
