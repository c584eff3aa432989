"""`hydroqft sweep` and `hydroqft worst-case` from the command line."""

from __future__ import annotations

import json

from hydroqft.cli import main


def test_sweep_json_and_files(tmp_path, capsys, monkeypatch):
    """The figures are built but not rendered (their PNGs, drawn by the same sweep_main,
    are tests/test_sweep.py's test_sweep_result_carries_the_table_summary_and_plots):
    rendering them was about two thirds of this test's time."""
    from matplotlib.figure import Figure

    def no_render(fig, buf, **kwargs):
        buf.write(b"png")

    monkeypatch.setattr(Figure, "savefig", no_render)
    out = tmp_path / "sw"
    assert main(["sweep", "fig4.20", "--samples", "8", "--method", "sobol", "--seed", "2",
                 "--out", str(out), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    for key in ("samples", "passed", "pass_rate", "worst", "files", "wall_time_s"):
        assert key in payload
    assert payload["samples"] == 8 and 0.0 <= payload["pass_rate"] <= 1.0
    assert (out / "results.parquet").exists()
    assert {str(out / n) for n in ("results.parquet", "histograms.png", "pass_fail.png",
                                   "summary.json")} <= set(payload["files"])
    # resume on a finished sweep recomputes nothing and gives the same summary
    assert main(["sweep", "fig4.20", "--samples", "8", "--method", "sobol", "--seed", "2",
                 "--out", str(out), "--resume", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["passed"] == payload["passed"] and again["worst"] == payload["worst"]


def test_sweep_no_plot_writes_the_tables_without_figures(tmp_path, capsys):
    out = tmp_path / "np"
    assert main(["sweep", "fig4.20", "--samples", "4", "--method", "sobol", "--seed", "2",
                 "--out", str(out), "--no-plot", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert not list(out.glob("*.png"))
    assert not any(f.endswith(".png") for f in payload["files"])
    assert (out / "results.parquet").exists() and (out / "summary.json").exists()
    assert json.loads((out / "summary.json").read_text())["samples"] == 4


def test_sweep_bad_input_exit_2(tmp_path, capsys):
    assert main(["sweep", "fig4.20", "--samples", "0"]) == 2
    assert main(["sweep", "fig4.20", "--samples", "4", "--workers", "0"]) == 2
    assert main(["sweep", "nope", "--samples", "4"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("hydroqft: error:") for line in err)


def test_worst_case_cli(capsys):
    assert main(["worst-case", "fig5.7", "--metric", "overshoot_percent", "--box", "5.1",
                 "--starts", "1", "--maxiter", "8", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["metric"] == "overshoot_percent" and payload["value"] >= 0.0
    assert set(payload["parameters"]) <= {"d", "m_a", "A_i", "A_o", "k_sp", "tau", "p_s", "w",
                                          "beta"}
