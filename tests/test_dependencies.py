"""Optional dependencies: dask is an extra, and asking for a scheduler without it says so."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import pytest

from hydroqft.errors import HydroqftError
from hydroqft.sweep.runner import run_sweep

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def _project() -> dict:
    with PYPROJECT.open("rb") as fh:
        return tomllib.load(fh)["project"]


def test_dask_is_an_extra_and_installed_for_tests():
    project = _project()
    names = [d.split(">")[0].split("[")[0].strip() for d in project["dependencies"]]
    assert "dask" not in names and "distributed" not in names
    assert "control" in names                       # python-control stays a dependency
    extras = project["optional-dependencies"]
    assert any(d.startswith("dask[distributed]") for d in extras["dask"])
    assert any(d.startswith("dask[distributed]") for d in extras["test"])  # .ci/run: '.[test]'


def test_scheduler_without_dask_is_one_clear_line(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)   # import distributed -> ImportError
    with pytest.raises(HydroqftError) as err:
        run_sweep("fig4.20", {"p_s": (3.5e6, 10.3e6)}, 4, scheduler="tcp://127.0.0.1:8786",
                  out_dir=tmp_path / "never")
    msg = str(err.value)
    assert msg == "a dask scheduler needs dask: pip install 'hydroqft[dask]'"
    assert "\n" not in msg
    assert not (tmp_path / "never").exists()


def test_cli_scheduler_without_dask(monkeypatch, capsys):
    from hydroqft.cli import main

    monkeypatch.setitem(sys.modules, "distributed", None)
    code = main(["sweep", "fig4.20", "--samples", "4", "--scheduler", "tcp://127.0.0.1:8786"])
    assert code != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'hydroqft[dask]'" in err[0]
