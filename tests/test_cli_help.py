"""Every subcommand's ``--help`` is the text the single-module CLI printed (recorded in
``tests/data/cli_help.json`` at 100 columns before the CLI became a package)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hydroqft.cli import SUBCOMMANDS, build_parser, main

HELP = json.loads((Path(__file__).parent / "data" / "cli_help.json").read_text())


@pytest.mark.parametrize("command", sorted(HELP))
def test_help_is_unchanged(command, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    with pytest.raises(SystemExit) as exc:
        main([*command.split(), "--help"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == HELP[command]


def test_every_subcommand_module_adds_one_parser():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert list(sub.choices) == ["scenarios", "parameters", "simulate", "identify",
                                 "calibrate", "equivalent", "sweep", "worst-case", "qft",
                                 "reproduce", "export-c", "contact",
                                 "commission"]
    assert len(SUBCOMMANDS) == len(sub.choices)
