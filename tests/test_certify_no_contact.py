"""``contact certify`` on a scenario whose runs never touch the environment (issue 28): one
warning line saying no switch event was checked (it printed nothing before), and no solver
warning from the dwell LMIs on the terminal."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCENARIOS = Path(__file__).resolve().parents[1] / "src" / "hydroqft" / "sim" / "data" / "scenarios"


def test_a_scenario_that_never_touches_warns_in_one_line(tmp_path):
    text = (SCENARIOS / "table6.1.toml").read_text()
    text = text.replace('name = "table6.1"', 'name = "notouch"', 1)
    text = text.replace('x_star = "30 mm"', 'x_star = "90 mm"', 1)   # beyond every set-point
    path = tmp_path / "notouch.toml"
    path.write_text(text)
    # a real process: the dwell LMI's solver warning reached the terminal through Python's
    # warnings machinery, which pytest would capture
    cap = subprocess.run([sys.executable, "-m", "hydroqft", "contact", "certify", "--scenario",
                          str(path)], capture_output=True, text=True, timeout=120)
    lines = cap.stderr.strip().splitlines()
    assert lines == [line for line in lines if line.startswith("hydroqft: warning: ")], lines
    assert len(lines) == 1 and "no run of notouch touched the environment" in lines[0]
    assert "notouch" in cap.stdout
