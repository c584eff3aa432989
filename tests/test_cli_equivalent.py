"""'hydroqft equivalent' for all four kinds: JSON, family file, plots, errors."""

from __future__ import annotations

import json

import pytest

from hydroqft.cli import main
from hydroqft.ident.family_file import read_family_file


@pytest.mark.parametrize("kind,form", [("force", "alpha"), ("position", "alpha"),
                                       ("force-disturbance", "quadratic"),
                                       ("position-disturbance", "quadratic")])
def test_cli_writes_family_json_and_plots(tmp_path, capsys, kind, form):
    out = tmp_path / "out"
    assert main(["equivalent", kind, "--samples", "1", "--outputs", "2", "--json",
                 "--out", str(out)]) == 0
    js = json.loads(capsys.readouterr().out)
    assert set(js["ranges"]) == {"alpha_1", "alpha_2", "alpha_3"}
    assert js["pairs"] == 2 and js["worst_fit_percent"] > 90.0
    names = {p.split("/")[-1] for p in js["files"]}
    assert names == {f"{kind}_family.toml", f"{kind}_family.json", f"{kind}_bode.png",
                     f"{kind}_pairs.png"}
    assert sorted(p.name for p in out.iterdir()) == sorted(names)   # nothing staged left
    tfs, nominal, meta = read_family_file(out / f"{kind}_family.toml")
    assert meta["kind"] == kind and meta["form"] == form and len(tfs) == 2
    assert meta["ranges"] == js["ranges"]
    assert (out / f"{kind}_bode.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_bad_input(tmp_path, capsys):
    assert main(["equivalent", "position-disturbance", "--method", "experiment"]) == 2
    assert main(["equivalent", "force-disturbance", "--samples", "0"]) == 2
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["equivalent", "force", "--samples", "1", "--outputs", "1",
                 "--out", str(blocker)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line for line in err)
    assert blocker.read_text() == "x"
