"""The command line: outputs, JSON, and one-line errors with exit code 2."""

from __future__ import annotations

import json

import pytest

from hydroqft.cli import main


def test_scenarios_lists_every_builtin(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 16 and out[-1].startswith("table6.1")


def test_simulate_json_has_the_documented_keys(tmp_path, capsys):
    assert main(["simulate", "fig2.4", "--json", "--out", str(tmp_path / "o")]) == 0
    payload = json.loads(capsys.readouterr().out)
    for key in ("scenario", "parameters", "metrics", "files", "wall_time_s"):
        assert key in payload
    for sym in ("A_i", "A_o", "m_a", "d", "f_c", "f_s", "C_l", "k_sp", "tau", "p_s", "p_e",
                "w", "beta", "c_d", "rho", "k_e", "deadband", "u_max"):
        assert sym in payload["parameters"]
    assert payload["parameters"]["p_s"] == pytest.approx(6894757.29, rel=1e-9)
    pairs = payload["metrics"]["steady_velocity"]
    assert len(pairs) == 18 and pairs[0][0] == -1.5 and pairs[0][1] < 0
    for f in payload["files"]:
        assert (tmp_path / "o").joinpath(f.split("/")[-1]).exists()


def test_simulate_set_override_with_units(tmp_path, capsys):
    assert main(["simulate", "fig5.7", "--set", "p_s=1500psi", "--json", "--no-plot",
                 "--out", str(tmp_path)]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["parameters"]["p_s"] == pytest.approx(1500 * 6894.757293168361)
    assert payload["metrics"]["settling_time"] < 1.5


def test_main_job_writes_plot_data_and_metrics(tmp_path):
    """In the process (``main``): the files are the command's; a separate process's start
    and exit code are test_python_dash_m_runs_the_cli's."""
    assert main(["simulate", "table6.1", "--out", str(tmp_path / "t")]) == 0
    names = sorted(p.name for p in (tmp_path / "t").iterdir())
    assert names == ["metrics.json", "table6.1.csv", "table6.1.png"]
    m = json.loads((tmp_path / "t" / "metrics.json").read_text())
    assert len(m["metrics"]["runs"]["table6.1"]["steps"]) == 4


@pytest.mark.parametrize("args, message", [
    (["simulate", "nope"], "unknown scenario 'nope'"),
    (["simulate", "fig4.20", "--set", "zz=1"], "unknown parameter 'zz'"),
    (["simulate", "fig4.20", "--set", "p_s=-5psi"], "p_s"),
    (["simulate", "fig4.20", "--set", "deadband=4V"], "deadband"),
    (["simulate", "fig4.20", "--set", "f_samp=0"], "f_samp"),
    (["simulate", "fig4.20", "--set", "p_s"], "SYMBOL=VALUE"),
    (["simulate", "fig4.20", "--set", "p_s=12 kg"], "p_s"),
])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, args, message):
    """In the process (``main``): the exit code and the one line are main's; a separate
    process's exit and stderr are test_malformed_toml_scenario's."""
    out = tmp_path / "out"
    assert main([*args, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in captured.err
    assert captured.out == "" and not out.exists()


def test_malformed_toml_scenario(tmp_path, capsys):
    """In the process: a separate process's exit 2 with no traceback is
    test_python_dash_m_runs_the_cli's."""
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = [\n")
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "malformed TOML" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_python_dash_m_runs_the_cli():
    """``python -m hydroqft`` is the same command line as ``hydroqft``."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from hydroqft import __version__

    env = dict(os.environ)
    src = str(Path(__file__).resolve().parents[1] / "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    # --version: exit 0 with the package's version (the listing of test_scenarios_lists_
    # every_builtin, in the process, imports the simulator: seconds of a second start)
    out = subprocess.run([sys.executable, "-m", "hydroqft", "--version"], capture_output=True,
                         text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["hydroqft", __version__]
    bad = subprocess.run([sys.executable, "-m", "hydroqft", "simulate", "no-such-scenario"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip().splitlines()[-1].startswith("hydroqft: error: unknown scenario")
