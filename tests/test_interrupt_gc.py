"""Issue 28: an interrupt that lands in a finalizer or a garbage-collector callback is not
lost (CPython prints such an exception as "Exception ignored" and goes on); and Ctrl-C at
random instants of a quick reproduce stops it within 2 s, exit 130, one line, nothing
half-published."""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hydroqft._safety import interrupt_handlers


@pytest.fixture(autouse=True)
def _sigint_is_pythons():
    """SIGINT raises KeyboardInterrupt in this process, as in a terminal: a test run
    started as a background job of a non-interactive shell inherits SIGINT ignored (and
    Python keeps it ignored), which would make every interrupt here vanish."""
    old = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)

ROOT = Path(__file__).resolve().parents[1]


class _SignalsInFinalizer:
    """An object whose finalizer receives SIGINT while it runs (the bug's situation)."""

    def __init__(self) -> None:
        self.me = self                      # a cycle: only the collector frees it

    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < 0.05:   # the handler runs here, in __del__
            pass


def _interrupted_after(make_garbage) -> float:
    """Seconds from the finalizer's signal to the KeyboardInterrupt in ordinary code."""
    with pytest.raises(KeyboardInterrupt):
        with interrupt_handlers():
            t0 = time.perf_counter()
            make_garbage()
            while time.perf_counter() - t0 < 5.0:
                sum(range(100))
            pytest.fail("the interrupt was lost")
    return time.perf_counter() - t0


def test_interrupt_in_a_gc_finalizer_is_raised_again(capfd):
    def cycle():
        _SignalsInFinalizer()
        gc.collect()

    assert _interrupted_after(cycle) < 2.0
    assert "Exception ignored" not in capfd.readouterr().err


def test_interrupt_in_a_gc_callback_is_raised_again(capfd):
    def callback(phase, info):
        if phase == "start":
            os.kill(os.getpid(), signal.SIGINT)
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < 0.05:
                pass

    def collect():
        gc.callbacks.append(callback)
        try:
            gc.collect()
        finally:
            gc.callbacks.remove(callback)

    assert _interrupted_after(collect) < 2.0
    assert "Exception ignored" not in capfd.readouterr().err


def test_other_unraisable_exceptions_still_reported(monkeypatch):
    seen = []
    monkeypatch.setattr(sys, "unraisablehook", seen.append)

    class Bad:
        def __del__(self):
            raise ValueError("boom in __del__")

    with interrupt_handlers():
        Bad()
    assert [type(u.exc_value) for u in seen] == [ValueError]
    assert sys.unraisablehook == seen.append          # restored on leaving


def test_without_the_hook_the_interrupt_is_lost(monkeypatch, capfd):
    """The reference: the situation the tests above build does lose the interrupt."""
    import hydroqft._safety as safety

    monkeypatch.setattr(safety, "_lost_interrupt_hook", sys.__unraisablehook__)
    with interrupt_handlers():
        t0 = time.perf_counter()
        _SignalsInFinalizer()
        gc.collect()
        while time.perf_counter() - t0 < 0.3:
            sum(range(100))
        safety._requested.clear()          # what check_interrupt would have raised
    assert "KeyboardInterrupt" in capfd.readouterr().err


def _published(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and not p.name.startswith(".")}


def interrupt_reproduce(out: Path, delay: float, timeout: float = 120.0) -> dict:
    """Start ``hydroqft reproduce --quick --out out``, send SIGINT after `delay` s; what
    happened (exit code, seconds from signal to exit, stderr)."""
    return interrupt_command(["reproduce", "--quick", "--out", str(out)], out.parent, delay,
                             timeout)


def _default_sigint() -> None:
    """In the child: SIGINT's default action, as in a terminal (a background job of a
    non-interactive shell starts with SIGINT ignored, and Python keeps it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interrupt_command(argv: list[str], cwd: Path, delay: float, timeout: float = 120.0) -> dict:
    """Start ``hydroqft ARGV``, send SIGINT after `delay` s; what happened (exit code,
    seconds from signal to exit, stderr, whether it had finished before the signal)."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "HYDROQFT_NO_PROGRESS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "hydroqft", *argv],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, cwd=cwd,
                            preexec_fn=_default_sigint)
    time.sleep(delay)
    sent = time.perf_counter()
    finished = proc.poll() is not None
    if not finished:
        proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return {"code": proc.returncode, "stop_s": time.perf_counter() - sent,
            "finished_before": finished, "stderr": err.decode(errors="replace")}


def check_interrupted(r: dict) -> None:
    """The contract of an interrupted run: exit 130 within 2 s, one line, no traceback."""
    if r["finished_before"]:
        return
    assert "Traceback" not in r["stderr"] and "Exception ignored" not in r["stderr"], r
    assert r["code"] == 130, r
    assert r["stop_s"] < 2.0, r
    assert "hydroqft: interrupted" in r["stderr"].splitlines()[-1], r


@pytest.mark.parametrize("seed", [0])
def test_sigint_at_random_instants_of_a_quick_reproduce(tmp_path, seed):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("a previous run")
    before = _published(out)
    for delay in np.random.default_rng(seed).uniform(1.5, 6.0, size=2):
        r = interrupt_reproduce(out, float(delay))
        check_interrupted(r)
        assert _published(out) == before     # nothing half-published


def test_sigint_while_the_command_starts_is_one_line(tmp_path):
    """A Ctrl-C in the first 0.4 s, while Python imports the command's modules (before the
    CLI's own handling is in place), is one line and exit 130: before the start guard, 0.03 to
    0.12 s after the start printed the traceback of the running import (exit -2). The first
    ~10 ms (longer on a loaded machine) are Python's own start (site, runpy), before any
    hydroqft code: an instant that lands there is left out, and at least 3 must count."""
    out = tmp_path / "out"
    out.mkdir()
    checked = 0
    for delay in np.linspace(0.04, 0.4, 7):
        r = interrupt_reproduce(out, float(delay), timeout=30.0)
        ours = "hydroqft/__init__.py" in r["stderr"] or "hydroqft/cli" in r["stderr"]
        if r["code"] != 130 and not ours:
            continue    # on a loaded machine the signal came in Python's own start (site:
            #             exit 1 "Fatal Python error"; runpy: -2), before any hydroqft line
        check_interrupted(r)
        checked += 1
    assert checked >= 3
    assert not any(out.iterdir())


def test_a_library_import_keeps_pythons_keyboard_interrupt():
    """The start guard is the command's only: ``import hydroqft`` in a script or notebook
    leaves SIGINT to Python (a KeyboardInterrupt), and the command line installs it."""
    code = ("import signal, hydroqft; "
            "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)")
    lib = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         preexec_fn=_default_sigint,
                         check=True)
    assert lib.stdout.strip() == "True"
    guard = subprocess.run([sys.executable, "-m", "hydroqft", "--version"],
                           capture_output=True, text=True, check=True)
    assert guard.stdout.startswith("hydroqft ")


def calibration_inputs(folder: Path) -> list[str]:
    """A calibration's command line (two logs of the virtual rig, tau hidden at 36 ms,
    fitting tau and d: about 30 s) with its rig file and logs written into `folder`."""
    from hydroqft import ActuatorParameters
    from hydroqft.ident.calibration.logs import write_log
    from hydroqft.ident.calibration.runs import virtual_log

    rig = folder / "rig.toml"
    rig.write_text("[parameters]\nsigma_f = 5.0\nsigma_x = 1e-5\n")
    truth = ActuatorParameters.from_toml(rig).with_overrides(tau=0.036)
    logs = [write_log(folder / "f.csv", virtual_log(
                truth, "f", "force_step", 2.0, ["f"], seed=2, set_point=1500.0,
                controller="force-nonlinear")),
            write_log(folder / "x.csv", virtual_log(
                truth, "x", "position_step", 1.5, ["x"], seed=4, set_point=0.05,
                controller="position"))]
    return ["calibrate", *map(str, logs), "--fit", "tau,d", "--config", str(rig)]


def test_sigint_at_random_instants_of_a_calibration(tmp_path):
    """Ctrl-C during a calibration (reading the logs, the converged-step search, the fit,
    the intervals): exit 130 within 2 s, one line, and the output folder as it was."""
    argv = calibration_inputs(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("a previous calibration")
    before = _published(out)
    for delay in np.random.default_rng(3).uniform(0.5, 8.0, size=3):
        r = interrupt_command([*argv, "--out", str(out)], tmp_path, float(delay))
        check_interrupted(r)
        assert not r["finished_before"]
        assert _published(out) == before


def test_the_command_handles_ctrl_c_itself_once_started(monkeypatch):
    """After its start the command's own handler holds SIGINT (clean-up, 'kept ...'), not the
    start guard's immediate exit: the guard is handed back before the subcommand runs."""
    import hydroqft
    from hydroqft import _safety, cli

    monkeypatch.setattr(sys, "orig_argv", [sys.executable, "-m", "hydroqft", "scenarios"])
    old = signal.getsignal(signal.SIGINT)
    try:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        hydroqft._guard_command_start()
        assert signal.getsignal(signal.SIGINT) is hydroqft._start_guard
        seen = []
        monkeypatch.setattr(cli, "_run_command",
                            lambda args: seen.append(signal.getsignal(signal.SIGINT)) or 0)
        assert cli.main(["scenarios"]) == 0
        assert seen == [_safety._raise_interrupt]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, old)
