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


def _log_records(tmp_path):
    """Three step tests of known a1/((s+a2)(s+a3)) plants in one CSV (record column)."""
    import numpy as np
    import pandas as pd
    from scipy import signal

    truth = [(2.0e4, 0.03, 20.0), (8.0e4, 0.05, 30.0), (1.5e5, 0.02, 40.0)]
    t = np.linspace(0.0, 2.0, 2001)
    u = np.where(t > 0.05, 0.2, 0.0) + 0.05 * np.sin(7.0 * t)
    rows = []
    for k, (a1, a2, a3) in enumerate(truth):
        _, y, _ = signal.lsim(([a1], np.polymul([1, a2], [1, a3])), u, t)
        rows.append(pd.DataFrame({"run": f"cond{k}", "time": t, "volt": u, "force": y}))
    path = tmp_path / "logs.csv"
    pd.concat(rows).to_csv(path, index=False)
    return path, np.array(truth)


def test_family_from_measured_logs(tmp_path, capsys):
    import numpy as np

    from hydroqft.qft.design import load_design

    path, truth = _log_records(tmp_path)
    out = tmp_path / "fam"
    assert main(["equivalent", "force", "--method", "logs", "--logs", str(path), "--input",
                 "volt", "--output", "force", "--time", "time", "--record", "run", "--json",
                 "--out", str(out)]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["pairs"] == 3 and payload["worst_fit_percent"] > 99.9
    for i, name in enumerate(("alpha_1", "alpha_2", "alpha_3")):
        lo, hi = payload["ranges"][name]
        assert lo == pytest.approx(truth[:, i].min(), rel=2e-2)
        assert hi == pytest.approx(truth[:, i].max(), rel=2e-2)
    text = (out / "force_family.toml").read_text()
    assert 'source = "logs"' in text
    design = tmp_path / "d.toml"
    design.write_text('[plant]\nfile = "fam/force_family.toml"\n[[specs]]\nkind = "stability"\n'
                      'M = 1.4\n[design]\nfrequencies = [1.0, 10.0]\n')
    d = load_design(design)
    assert len(d.family) == 3
    np.testing.assert_allclose(sorted(t.num_coeffs[0] for t in d.family._tfs), truth[:, 0],
                               rtol=2e-2)


def test_logs_route_needs_its_columns(tmp_path, capsys):
    path, _ = _log_records(tmp_path)
    assert main(["equivalent", "force", "--method", "logs", "--logs", str(path)]) == 2
    assert "--input" in capsys.readouterr().err
    assert main(["equivalent", "force", "--logs", str(path)]) == 2
    assert "--method logs" in capsys.readouterr().err


def test_config_without_box_draws_about_the_users_rig(tmp_path, capsys):
    """--config with no --box: Table 4.2's relative ranges about the rig file's values,
    said once on stderr; --box 4.2: each value it replaces of the rig said once."""
    import numpy as np

    from hydroqft.ident.equivalent import model_based_family
    from hydroqft.params.actuator import ActuatorParameters

    rig = tmp_path / "my_rig.toml"
    rig.write_text('[parameters]\nm_a = "25 kg"\np_s = "2000 psi"\n')
    args = ["equivalent", "force", "--config", str(rig), "--samples", "2", "--outputs", "1",
            "--json"]
    assert main(args) == 0
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert lines == ["box: table_4_2's relative ranges about my_rig.toml: k_e x[0.429, 1.43], "
                     "d x[0.75, 1.25], m_a x[0.99, 1.01], A_i x[0.974, 1.03], A_o x[0.968, "
                     "1.03], k_sp x[0.897, 1.1], tau x[0.667, 1.33], p_s x[0.5, 1.5], w x[0.95, "
                     "1.05], beta x[0.5, 1.5]"]
    mine = json.loads(out)["ranges"]["alpha_1"]
    params = ActuatorParameters.from_toml(rig)
    fam = model_based_family("force", samples=2, outputs_per_sample=1, params=params)
    assert mine == fam.ranges()["alpha_1"]
    assert all(24.75 <= c["m_a"] <= 25.25 for c in fam.conditions)   # 25 kg x[0.99, 1.01]

    assert main([*args, "--box", "4.2"]) == 0
    out, err = capsys.readouterr()
    assert err.splitlines() == [
        "m_a: box table_4_2 sweeps [9.9 kg, 10.1 kg] about 10 kg, the rig has 25 kg",
        "p_s: box table_4_2 sweeps [500 psi, 1500 psi] about 1000 psi, the rig has 2000 psi"]
    theirs = json.loads(out)["ranges"]["alpha_1"]
    # the thesis's box studies the thesis's 10 kg, 1000 psi actuator: other families
    assert not np.allclose(mine, theirs, rtol=0.05)
