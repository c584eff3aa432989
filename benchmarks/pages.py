"""Pieces shared by the scripts that write generated pages (``*_numbers.py``,
``bench_commission.py``): the commit a page was measured on and a Markdown table."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def commit() -> str:
    """The checkout's short commit hash (``"unknown"`` outside git)."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                              capture_output=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def md_table(header: list[str], rows: list[list[object]]) -> list[str]:
    """A Markdown table's lines (``|`` and newlines inside a cell replaced)."""
    def cell(x: object) -> str:
        return str(x).replace("|", "/").replace("\n", " ")
    return (["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows])
