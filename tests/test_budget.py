"""Issue 28, "bounded before it starts": every count, size, duration, rate and delay a
user gives has a documented limit (hydroqft.budget.LIMITS), checked before any allocation
or compute, with one line naming the value, the limit and the flag that raises it."""

from __future__ import annotations

import math
import re
import resource
import time
from pathlib import Path

import numpy as np
import pytest

from hydroqft import budget
from hydroqft.cli import main

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "src" / "hydroqft" / "qft" / "data" / "force_nonlinear.toml"
SCENARIOS = ROOT / "src" / "hydroqft" / "sim" / "data" / "scenarios"


def _one_line_error(capsys, argv, *needles, seconds=10.0):
    """``main(argv)`` exits 2 within `seconds` with one line holding every needle."""
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    code = main([str(a) for a in argv])
    elapsed = time.perf_counter() - t0
    grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) * 1024
    err = capsys.readouterr().err
    assert code == 2, err
    lines = [ln for ln in err.splitlines() if ln.startswith("hydroqft: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert elapsed < seconds
    assert grown < 300 * 2**20         # refused before any large allocation (high-water RSS)
    return lines[0]


def test_estimate_bytes_is_the_product_in_floating_point():
    assert budget.estimate_bytes(1000, 10) == 80_000
    assert budget.estimate_bytes(3, 4, itemsize=4, copies=2) == 96
    assert budget.estimate_bytes(1e12, 1e12) == 8e24          # no integer overflow
    assert budget.estimate_bytes(-5, 3) == 0.0


def test_check_count_names_value_limit_and_flag():
    assert budget.check_count("--x", 7, 10) == 7
    assert budget.check_count("--x", 1e6, 1e7) == 1_000_000   # an integer-valued float
    with pytest.raises(budget.LimitError, match=r"^--x 11 is over the limit of 10; --big "
                       r"raises it$"):
        budget.check_count("--x", 11, 10, "--big")
    with pytest.raises(budget.LimitError, match=">= 1"):
        budget.check_count("--x", 0, 10)
    for bad in (True, 2.5, "3", math.nan, math.inf):
        with pytest.raises(budget.LimitError, match="whole number"):
            budget.check_count("--x", bad, 10)
    # a key of LIMITS brings its own bounds
    with pytest.raises(budget.LimitError, match="--samples 10000001 is over the limit of "
                       "10000000"):
        budget.check_count("sweep --samples", 10_000_001)


def test_check_number_and_seed():
    assert budget.check_number("[loop] delay", 0.5) == 0.5
    with pytest.raises(budget.LimitError, match=r"\[loop\] delay 2 s is over the limit of 1 s"):
        budget.check_number("[loop] delay", 2.0)
    with pytest.raises(budget.LimitError, match="finite"):
        budget.check_number("d", math.nan, 0, 1)
    with pytest.raises(budget.LimitError, match="> 0"):
        budget.check_number("d", 0.0, 0, 1, low_open=True)
    assert budget.check_seed(0) == 0 and budget.check_seed(2**32 - 1) == 2**32 - 1
    with pytest.raises(budget.LimitError, match="--seed -1 must be >= 0"):
        budget.check_seed(-1)


def test_memory_check_uses_budget_and_machine(monkeypatch):
    budget.check_memory("a", 1e6, 2e6)
    with pytest.raises(budget.LimitError, match=r"needs about 2.79 GiB, over the memory "
                       r"budget of 2 GiB; --max-memory raises it"):
        budget.check_memory("a", 3e9, 2 * 2**30)
    monkeypatch.setattr(budget, "available_memory", lambda: 1e9)
    with pytest.raises(budget.LimitError, match="more than the 954 MiB this process can get"):
        budget.check_memory("a", 2e9, None)


def test_available_memory_is_positive_and_below_the_machine():
    free = budget.available_memory()
    assert 0 < free
    total = None
    try:
        total = float(Path("/proc/meminfo").read_text().split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if total is not None:
        assert free <= total


def test_check_work():
    budget.check_work("w", 10.0, 10.0, "steps")
    with pytest.raises(budget.LimitError, match="w is about 11 steps, over the limit of 10 "
                       "steps; --w raises it, or ask for less"):
        budget.check_work("w", 11.0, 10.0, "steps", "--w")
    with pytest.raises(budget.LimitError):
        budget.check_work("w", math.inf, 10.0, "steps")


def test_every_limit_is_documented():
    text = (ROOT / "docs" / "reliability.md").read_text(encoding="utf-8")
    table = budget.markdown_table()
    assert table in text, "regenerate the table: python -c 'from hydroqft.budget import " \
        "markdown_table; print(markdown_table())'"
    assert len(table.splitlines()) == len(budget.LIMITS) + 2


# ------------------------------------------------------------------ entry points
@pytest.mark.parametrize("argv, needles", [
    (["sweep", "fig4.20", "--samples", 1_000_000_000], ["--samples 1000000000", "10000000"]),
    (["sweep", "fig4.20", "--samples", 10_000_000], ["11.2 GiB", "2 GiB", "--max-memory"]),
    (["sweep", "fig4.20", "--samples", 10, "--method", "grid"], ["1e+10 points"]),
    (["sweep", "fig4.20", "--samples", 5, "--seed", -1], ["--seed -1"]),
    (["sweep", "fig4.20", "--samples", 5, "--workers", 0], ["--workers 0"]),
    (["sweep", "fig4.20", "--samples", 5, "--max-memory", "1000TiB"], ["--max-memory"]),
    (["sweep", "fig4.20", "--samples", 1_000_000, "--max-time", "10 min"], ["--max-time"]),
    (["qft", "design", "position", "--rig", "fig5.7", "--box", "5.1", "--samples",
      1_000_000_000], ["--samples 1000000000", "1000000"]),
    (["qft", "design", "position", "--rig", "fig5.7", "--box", "5.1", "--seed", -1],
     ["--seed -1"]),
    (["qft", "design", "force_nonlinear", "--rig", "fig5.7", "--box", "5.1"],
     ["force design", "position control"]),
    (["qft", "design", "position", "--rig", "fig5.7", "--box", "5.1", "--rounds", 0],
     ["--rounds 0"]),
    (["simulate", "fig4.20", "--max-memory", "1000TiB"], ["--max-memory 1000TiB"]),
    (["simulate", "fig4.20", "--max-steps", 1e12], ["--max-steps 1e+12", "1e+11"]),
])
def test_cli_refuses_before_work(capsys, argv, needles):
    _one_line_error(capsys, argv, *needles)


def _design(tmp_path, old, new):
    text = DESIGN.read_text()
    assert old in text
    p = tmp_path / "d.toml"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize("old, new, needles", [
    ('delay = "0 s"', 'delay = "1e6 s"', ["loop.delay", "<= 1"]),
    ('delay = "0 s"', 'sample_rate = "1e12 Hz"', ["loop.sample_rate", "<= 100000"]),
    ("n = 3\n", "n = 60\n", ["60 x 60 x 60 = 216000 plants", "10000"]),
])
def test_design_file_loop_limits(capsys, tmp_path, old, new, needles):
    _one_line_error(capsys, ["qft", "design", _design(tmp_path, old, new)], *needles,
                    seconds=30.0)


def test_design_bound_work(capsys, tmp_path):
    extra = ", ".join(f"{w:.6g}" for w in np.geomspace(0.2, 900.0, 1000))
    text = DESIGN.read_text().replace("n = 3\n", "n = 10\n", 1)
    text = re.sub(r"extra_frequencies = \[[^\]]*\]", f"extra_frequencies = [{extra}]", text)
    p = tmp_path / "d.toml"
    p.write_text(text)
    # 1000 plants x 8 disturbance vertices x 1011 frequencies x 361 phases x 4 specs
    _one_line_error(capsys, ["qft", "design", p], "8000 plants x 1011 frequencies",
                    "1.17e+10 evaluations", "1e+09")


def test_design_file_frequency_count(capsys, tmp_path):
    freqs = ", ".join(f"{w:.6g}" for w in np.geomspace(0.01, 100.0, 20000))
    p = _design(tmp_path, "frequencies = [0.01, 0.05, 0.1, 1, 5, 7, 10, 30, 50, 70, 100]",
                f"frequencies = [{freqs}]")
    _one_line_error(capsys, ["qft", "design", p], "20000 frequencies", "1000")


def _scenario(tmp_path, name, *pairs):
    text = (SCENARIOS / f"{name}.toml").read_text()
    for old, new in pairs:
        assert old in text
        text = text.replace(old, new, 1)
    p = tmp_path / "sc.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name, pairs, needles", [
    ("table6.1", [('min_dwell = "0 s"', 'min_dwell = "-1 s"')], ["min_dwell", ">= 0"]),
    ("fig4.20", [('duration = "5 s"', 'duration = "0.001 s"')],
     ["0.2 controller periods", "at least 10 periods"]),
    ("table6.1", [('duration = "16 s"', 'duration = "3 s"')], ["starts at 4 s"]),
    ("fig4.20", [('label = "k_e = 100 kN/m"', 'label = "k_e = 35 kN/m"')],
     ["two runs are labelled"]),
])
def test_scenario_values(capsys, tmp_path, name, pairs, needles):
    p = _scenario(tmp_path, name, *pairs)
    _one_line_error(capsys, ["simulate", p, "--out", tmp_path / "o", "--no-plot"], *needles)
    assert not (tmp_path / "o").exists()


def test_min_dwell_refused_by_contact_certify(capsys, tmp_path):
    p = _scenario(tmp_path, "table6.1", ('min_dwell = "0 s"', 'min_dwell = "-1 s"'))
    _one_line_error(capsys, ["contact", "certify", "--scenario", p], "min_dwell")


def test_unknown_contact_key_of_a_rig_file(capsys, tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text('[parameters]\nk_e = "35 kN/m"\n[contact]\nscenarioz = ["table6.1"]\n')
    line = _one_line_error(capsys, ["simulate", "fig4.20", "--config", rig, "--out",
                                    tmp_path / "o"], "contact.scenarioz", "scenarios")
    assert re.search(r"did you mean 'scenarios'", line)
