"""Regenerate the stored reference curves used by tests/test_scenarios.py.

Run only after a deliberate change of the model or its defaults, and say why in the
commit:  python tests/data/regenerate_references.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hydroqft.sim.runner import run_scenario
from hydroqft.sim.scenario import load_scenario

SCENARIOS = ("fig4.20", "fig5.7", "fig5.14", "table6.1")
STRIDE = 10   # every 10th sample: 20 Hz
HERE = Path(__file__).parent / "reference"


def main() -> None:
    HERE.mkdir(exist_ok=True)
    for name in SCENARIOS:
        result = run_scenario(load_scenario(name))
        label, res = result.results[0]
        cols = {c: res[c][::STRIDE] for c in ("t", "x", "f", "u", "p_i", "p_o")}
        header = ",".join(cols)
        data = np.column_stack(list(cols.values()))
        np.savetxt(HERE / f"{name}.csv", data, delimiter=",", header=header, comments="",
                   fmt="%.10g")
        print(f"{name} ({label}): {len(data)} rows")


if __name__ == "__main__":
    main()
