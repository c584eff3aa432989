"""Data safety in one process: output locks, manifest content hashes, injective run file
names, leftover clean-up, interrupts that compiled code wraps, and `sweep --metric` checked
before the sweep runs.  (Real concurrent and killed processes: test_safety_processes.py.)"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import hydroqft.sweep.runner as R
from hydroqft._safety import (
    LOCK_NAME,
    clean_leftovers,
    content_sha256,
    interrupt_in,
    output_lock,
    pid_alive,
    staged_run,
)
from hydroqft.cli import main
from hydroqft.errors import HydroqftError
from hydroqft.sim.runner import slugify
from hydroqft.sweep import run_sweep

SHORT = """name = "short"
title = "short force step"
duration = "0.05 s"
control = "force"
controller = "force-nonlinear"

[model]
contact = "lumped"

[parameters]
x_star = "0 m"

[[schedule]]
start = "0 s"
force = "{force} N"
"""
BOX = {"k_e": (30e3, 100e3)}

#: a progress line of :mod:`hydroqft.progress` (printed when stderr is not a terminal)
PROGRESS_LINE = re.compile(r"^.+: \d+(/\d+)? \w+( \([0-9.]+ %\))?, [0-9.]+ \w+ elapsed")


def messages(err: str) -> list[str]:
    """The lines of ``err`` other than progress lines."""
    return [line for line in err.strip().splitlines() if not PROGRESS_LINE.match(line)]



def short_scenario(path, force=1000):
    path.write_text(SHORT.format(force=force))
    return path


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    assert not pid_alive(proc.pid)
    return proc.pid


# ----------------------------------------------------------------------- locks
def test_output_lock_is_exclusive_named_and_released(tmp_path):
    out = tmp_path / "o"
    with output_lock(out, "sweep"):
        info = json.loads((out / LOCK_NAME).read_text())
        assert info["pid"] == os.getpid() and info["command"] == "sweep"
        with output_lock(out, "simulate"):      # re-entrant in the same process
            pass
        assert (out / LOCK_NAME).exists()
        # another process is refused, with the holder's pid in the one-line message
        code = ("import sys; from hydroqft._safety import output_lock\n"
                "try:\n    output_lock(sys.argv[1], 'x').__enter__()\n"
                "except Exception as e:\n    print(type(e).__name__, e); sys.exit(2)")
        proc = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True,
                              text=True)
        assert proc.returncode == 2, proc.stderr
        assert proc.stdout.startswith("OutputLockedError") and f"pid {os.getpid()}" in \
            proc.stdout and "(sweep, started" in proc.stdout
    assert not out.exists()          # created by the lock, empty: removed again


def test_a_ctrl_c_while_the_lock_is_taken_leaves_no_lock_file(tmp_path, monkeypatch):
    """A KeyboardInterrupt after the lock file is open and locked, before output_lock
    holds it (CI: a Ctrl-C 0.04-0.4 s into a reproduce left the file in its folder),
    leaves the folder as it was; a file another process holds is not touched."""
    import hydroqft._safety as S

    def interrupted(command):
        raise KeyboardInterrupt

    monkeypatch.setattr(S, "_lock_info", interrupted)
    with pytest.raises(KeyboardInterrupt):
        with output_lock(tmp_path, "reproduce"):
            pass
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    held = tmp_path / "held"
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(held)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "locked"
        S._remove_if_free(held / LOCK_NAME)
        assert (held / LOCK_NAME).exists()           # its holder still runs
    finally:
        proc.communicate("")
    assert not held.exists()


def test_an_interrupt_inside_numba_or_llvmlite_code_is_retried_not_raised():
    """A signal whose innermost Python frame is numba's or llvmlite's code (a cached kernel
    loads through llvmlite's wrappers of LLVM objects on its first call) is delivered again
    a moment later instead of raising there; in any other code it raises at once. CI saw
    `qft design` die of SIGSEGV (-11, not 130) on a Ctrl-C 1 s in, when the bound kernels
    load on a loaded machine."""
    import signal
    import types

    import llvmlite
    import numba

    from hydroqft import _safety as S

    def frame(path: str):
        return types.SimpleNamespace(f_code=types.SimpleNamespace(co_filename=path))

    try:
        for package, inside in ((llvmlite, ("binding", "ffi.py")),
                                (numba, ("core", "dispatcher.py"))):
            f = frame(os.path.join(os.path.dirname(package.__file__), *inside))
            assert S._in_glue_code(f)
            S._raise_interrupt(signal.SIGINT, f)      # no KeyboardInterrupt: a retry
            assert S._retry is not None
            S._cancel_retry()
        assert not S._in_glue_code(frame(__file__)) and not S._in_glue_code(None)
        with pytest.raises(KeyboardInterrupt):
            S._raise_interrupt(signal.SIGINT, frame(__file__))
    finally:
        S._cancel_retry()
        S._requested.clear()


def test_a_stale_lock_file_of_a_dead_process_does_not_block(tmp_path):
    (tmp_path / LOCK_NAME).write_text(json.dumps({"pid": dead_pid(), "command": "sweep",
                                                  "started": 0}))
    with output_lock(tmp_path, "sweep"):
        assert json.loads((tmp_path / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert not (tmp_path / LOCK_NAME).exists()


HOLD = ("import sys\nfrom hydroqft._safety import output_lock\n"
        "with output_lock(sys.argv[1], 'sweep'):\n    print('locked', flush=True)\n"
        "    sys.stdin.read()\n")


def test_cli_sweep_and_simulate_into_a_locked_folder_exit_2(tmp_path, capsys):
    sc = short_scenario(tmp_path / "short.toml")
    out = tmp_path / "o"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "locked\n"
        assert main(["sweep", str(sc), "--samples", "2", "--box", "4.2", "--out",
                     str(out)]) == 2
        assert main(["simulate", str(sc), "--no-plot", "--out", str(out)]) == 2
        err = messages(capsys.readouterr().err)
        assert len(err) == 2
        for line in err:
            assert line.startswith("hydroqft: error:") and f"pid {holder.pid}" in line
            assert "choose another output folder" in line
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]
    finally:
        holder.communicate("")
    assert holder.returncode == 0 and not out.exists()


# ------------------------------------------------------------ resume and hashes
def test_resume_refuses_an_edited_scenario_file(tmp_path, capsys):
    sc = short_scenario(tmp_path / "short.toml", force=1000)
    out = tmp_path / "sw"
    first = run_sweep(sc, BOX, 2, "lhs", seed=0, out_dir=out).to_pandas()
    manifest = json.loads((out / "sweep.json").read_text())
    assert set(manifest["content_sha256"]) == {"scenario", "spec", "box", "sampler"}
    # same file content: resumes (nothing recomputed, same table)
    again = run_sweep(sc, BOX, 2, "lhs", seed=0, out_dir=out, resume=True)
    assert again.computed_chunks == 0
    pd.testing.assert_frame_equal(again.to_pandas(), first)
    short_scenario(sc, force=3000)   # same name, other target
    with pytest.raises(HydroqftError, match=r"scenario content .* changed.*new --out"):
        run_sweep(sc, BOX, 2, "lhs", seed=0, out_dir=out, resume=True)
    capsys.readouterr()      # the API sweeps' progress lines (stderr is not a terminal)
    code = main(["sweep", str(sc), "--samples", "2", "--box", "4.2", "--out", str(out),
                 "--resume"])
    err = messages(capsys.readouterr().err)
    assert code == 2 and len(err) == 1 and "different sweep" in err[0]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), first)


def test_resume_refuses_a_manifest_without_content_hash(tmp_path):
    sc = short_scenario(tmp_path / "short.toml")
    out = tmp_path / "sw"
    run_sweep(sc, BOX, 2, "lhs", seed=0, out_dir=out)
    doc = json.loads((out / "sweep.json").read_text())
    del doc["content_sha256"]
    (out / "sweep.json").write_text(json.dumps(doc))
    with pytest.raises(HydroqftError, match="older hydroqft"):
        run_sweep(sc, BOX, 2, "lhs", seed=0, out_dir=out, resume=True)


def test_content_hash_is_canonical():
    from hydroqft.sim.scenario import load_scenario

    a = load_scenario("fig4.20")
    assert content_sha256(a) == content_sha256(load_scenario("fig4.20"))
    assert content_sha256(a) != content_sha256(load_scenario("fig4.20",
                                                             overrides={"p_s": "1500psi"}))
    assert content_sha256({"b": 1.0, "a": [np.float64(0.1)]}) == \
        content_sha256({"a": [0.1], "b": 1.0})
    assert content_sha256({"a": 0.1}) != content_sha256({"a": 0.1 + 1e-17 + 2e-17})


# ------------------------------------------------------------------- file names
def test_slugs_keep_the_sign():
    assert slugify("u = -0.07 V") == "u_m0.07_V"
    assert slugify("u = +0.07 V") == "u_p0.07_V"
    assert slugify("u = 0.07 V") == "u_0.07_V"
    assert slugify("k_e = 35 kN/m") == "k_e_35_kN_m"
    assert slugify("p_s ramp 1500 -> 750 psi during the step") == \
        "p_s_ramp_1500_750_psi_during_the_step"


def test_simulate_fig24_keeps_all_18_runs(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["simulate", "fig2.4", "--no-plot", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    csvs = sorted(out.glob("fig2.4_*.csv"))
    assert len(csvs) == 18
    assert {"fig2.4_u_m0.07_V.csv", "fig2.4_u_0.07_V.csv"} <= {p.name for p in csvs}
    written = sorted(p.name for p in out.iterdir())
    assert written == sorted([*(p.name for p in csvs), "metrics.json"])
    assert f"wrote 19 files to {out}/" in stdout
    # the -0.07 V run is the -0.07 V run
    df = pd.read_csv(out / "fig2.4_u_m0.07_V.csv")
    assert df["u_cmd [V]"].iloc[-1] == pytest.approx(-0.07)


def test_colliding_labels_get_run_numbers(tmp_path):
    from hydroqft.sim.runner import ScenarioResult
    from hydroqft.sim.scenario import load_scenario

    sc = load_scenario("fig4.20")
    fake = ScenarioResult(sc, (("a/b", None), ("a b", None), ("c", None)), {}, 0.0, ())
    assert fake.run_file_names() == ["fig4.20_01_a_b.csv", "fig4.20_02_a_b.csv",
                                     "fig4.20_03_c.csv"]


def test_simulate_refuses_a_folder_with_another_scenario(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["simulate", "fig5.7", "--no-plot", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert main(["simulate", "fig4.7", "--no-plot", "--out", str(out)]) == 2
    err = messages(capsys.readouterr().err)
    assert len(err) == 1 and "holds the results of scenario 'fig5.7'" in err[0]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # the same scenario again replaces its own results
    assert main(["simulate", "fig5.7", "--no-plot", "--out", str(out)]) == 0


# ---------------------------------------------------------------------- staging
def test_staged_run_replaces_the_previous_run_or_leaves_it(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    (out / "report.html").write_text("old")
    (out / "contact").mkdir()
    (out / "contact" / "x.json").write_text("old")
    (out / "notes.txt").write_text("the user's")
    with pytest.raises(RuntimeError), staged_run(out, owned=("contact", "report.html"),
                                                 last="report.html") as stage:
        (stage / "report.html").write_text("new")
        raise RuntimeError("killed")
    assert (out / "report.html").read_text() == "old"
    assert sorted(p.name for p in out.iterdir()) == ["contact", "notes.txt", "report.html"]
    with staged_run(out, owned=("contact", "report.html"), last="report.html") as stage:
        (stage / "report.html").write_text("new")
        (stage / "families").mkdir()
    # the old run's contact/ is gone (this run did not write one), the user's file stays
    assert sorted(p.name for p in out.iterdir()) == ["families", "notes.txt", "report.html"]
    assert (out / "report.html").read_text() == "new"


def test_leftovers_of_dead_processes_are_cleaned(tmp_path):
    pid = dead_pid()
    mine = os.getpid()
    names = [f".staging-{pid}", f".replaced-{pid}", f".qft.staging-{pid}-abc_1",
             f".chunk-00001.parquet.{pid}-x1y2.tmp", f".staging-{mine}",
             f".chunk-00002.parquet.{mine}-x1y2.tmp", ".staging-old", "chunk-00000.parquet"]
    for n in names:
        if "staging" in n or "replaced" in n:
            (tmp_path / n).mkdir()
            (tmp_path / n / "f").write_text("x")
        else:
            (tmp_path / n).write_text("x")
    removed = sorted(p.name for p in clean_leftovers(tmp_path))
    assert removed == sorted(names[:4])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names[4:])


def test_a_resumed_sweep_removes_temporary_files_of_a_killed_run(tmp_path):
    sc = short_scenario(tmp_path / "short.toml")
    out = tmp_path / "sw"
    run_sweep(sc, BOX, 2, "lhs", seed=0, out_dir=out)
    tmp = out / f".chunk-00000.parquet.{dead_pid()}-abcd.tmp"
    tmp.write_bytes(b"half")
    run_sweep(sc, BOX, 2, "lhs", seed=0, out_dir=out, resume=True)
    assert not tmp.exists()


# ------------------------------------------------------------------- interrupts
def test_interrupt_in_finds_a_wrapped_keyboard_interrupt():
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("<built-in function x> returned a result with an "
                              "exception set") from ki
    except SystemError as exc:
        assert isinstance(interrupt_in(exc), KeyboardInterrupt)
    assert interrupt_in(ValueError("x")) is None


def _fake_metrics(stop_after: int, wrapped: bool):
    calls = {"n": 0}

    def fake(scenario, overrides):
        calls["n"] += 1
        if calls["n"] > stop_after:
            if wrapped:
                raise SystemError("returned a result with an exception set") \
                    from KeyboardInterrupt()
            raise KeyboardInterrupt
        return {"settling_time": 0.1, "overshoot_percent": 0.0, "target": 1000.0,
                "steady_state_error": 0.0}
    return fake


def _fake_batch(stop_after: int, wrapped: bool):
    """A stand-in of the sweep's batched metrics: Ctrl-C after ``stop_after`` rows,
    raised (plain) or, as numba's glue hands it back, a wrapped error per row."""
    one = _fake_metrics(stop_after, wrapped)

    def fake(scenario, rows, threads=None):
        out = []
        for row in rows:
            try:
                out.append(one(scenario, row))
            except SystemError as exc:
                out.append(exc)
        return out
    return fake


@pytest.mark.parametrize("wrapped", [False, True])
def test_ctrl_c_in_a_sweep_exits_130_and_says_what_was_kept(tmp_path, capsys, monkeypatch,
                                                             wrapped):
    out = tmp_path / "sw"
    monkeypatch.setattr(R, "batch_metrics", _fake_batch(R.DEFAULT_CHUNK_SIZE, wrapped))
    code = main(["sweep", "fig4.20", "--samples", str(R.DEFAULT_CHUNK_SIZE + 5), "--out",
                 str(out)])
    err = messages(capsys.readouterr().err)
    assert code == 130
    assert err == [f"hydroqft: interrupted; kept 1 of 2 finished chunks and sweep.json in "
                   f"{out}; run the same command with --resume to continue"]
    assert sorted(p.name for p in out.iterdir()) == ["chunk-00000.parquet", "sweep.json"]


def test_ctrl_c_without_output_says_nothing_half_written(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(R, "batch_metrics", _fake_batch(0, True))
    assert main(["sweep", "fig4.20", "--samples", "3"]) == 130
    assert messages(capsys.readouterr().err) == [
        "hydroqft: interrupted; nothing half-written"]


def test_ctrl_c_in_a_reproduce_step_is_not_a_failed_step(tmp_path, capsys, monkeypatch):
    from hydroqft.reproduce import pipeline

    out = tmp_path / "out"
    out.mkdir()
    (out / "report.html").write_text("old report")
    (out / "families").mkdir()
    (out / "families" / "old.json").write_text("{}")

    def families(ctx):               # a finished step 1 (into the staging folder)
        (ctx.out / "families").mkdir()
        (ctx.out / "families" / "new.json").write_text("{}")

    def interrupted(ctx):            # Ctrl-C inside numba during the QFT maths
        raise SystemError("returned a result with an exception set") from KeyboardInterrupt()

    fake = {"families": families, "qft": interrupted}
    monkeypatch.setattr(pipeline, "STEPS", tuple(
        dataclasses.replace(s, run=fake.get(s.name, s.run)) for s in pipeline.STEPS))
    code = main(["reproduce", "--quick", "--out", str(out)])
    err = messages(capsys.readouterr().err)
    assert code == 130 and err[-1] == "hydroqft: interrupted; nothing half-written"
    assert not any("failed" in line for line in err)
    # the previous run is untouched, no staging left behind
    assert sorted(p.name for p in out.iterdir()) == ["families", "report.html"]
    assert (out / "report.html").read_text() == "old report"
    assert [p.name for p in (out / "families").iterdir()] == ["old.json"]


# ----------------------------------------------------------------- --metric bogus
def test_sweep_metric_bogus_is_refused_before_the_sweep(tmp_path, capsys, monkeypatch):
    sc = short_scenario(tmp_path / "short.toml")
    out = tmp_path / "sw"
    calls = []
    real = R.sample_metrics
    monkeypatch.setattr(R, "sample_metrics", lambda s, o: calls.append(o) or real(s, o))
    code = main(["sweep", str(sc), "--samples", "6", "--metric", "bogus", "--out", str(out)])
    err = messages(capsys.readouterr().err)
    assert code == 2 and len(err) == 1
    assert "no metric 'bogus' in sweeps of short" in err[0] and "settling_time" in err[0]
    assert len(calls) == 1           # one dry run, not the sweep
    assert not out.exists()
    # a real metric passes the check and ranks the worst sample
    assert main(["sweep", str(sc), "--samples", "2", "--metric", "overshoot_percent",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["worst"]["metric"] == "overshoot_percent"


def test_lock_without_flock_detects_live_and_stale_holders(tmp_path, monkeypatch):
    import hydroqft._safety as S

    monkeypatch.setattr(S, "fcntl", None)       # as on a system without fcntl
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        (tmp_path / LOCK_NAME).write_text(json.dumps({"pid": holder.pid, "command": "sweep",
                                                      "started": 0}))
        with pytest.raises(S.OutputLockedError, match=f"pid {holder.pid} "), \
                output_lock(tmp_path, "sweep"):
            pass
    finally:
        holder.kill()
        holder.wait()
    with output_lock(tmp_path, "sweep"):       # its holder is dead now: stale
        assert json.loads((tmp_path / LOCK_NAME).read_text())["pid"] == os.getpid()
    assert not (tmp_path / LOCK_NAME).exists()
