"""The loop shaper on the user's rig: the rig, its rate and its box reach the page, the
rig runs, the sweep, the rig design, the C export and the saved controllers file; the
built-in rig keeps the thesis's tables.

Every reference is built here independently of the shaper: ``load_scenario(...,
base=params)`` with the controllers replaced by hand, ``UncertaintyBox.centred_on``,
``discrete_coefficients``, ``read_controllers``.
"""

from __future__ import annotations

import http.client
import json
from dataclasses import replace

import numpy as np
import pytest

from hydroqft.controllers.file import read_controllers
from hydroqft.controllers.library import get
from hydroqft.errors import HydroqftError
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.qft.design_file import load_design
from hydroqft.shaper import controller_from_json, controller_from_tf, serve
from hydroqft.shaper.jsonnum import rounded
from hydroqft.shaper.rig import RIG_POINTS, ShaperRig
from hydroqft.sim.scenario import load_scenario
from hydroqft.sweep import sweep_box

#: the user's rig: a stiff environment and a 500 Hz controller
RIG_TOML = '[parameters]\nk_e = "1000 kN/m"\nf_samp = "500 Hz"\n'


@pytest.fixture(scope="module")
def params():
    return ActuatorParameters.default().with_overrides(k_e=1.0e6, sample_rate=500.0)


@pytest.fixture(scope="module")
def force_rig(params, tmp_path_factory):
    folder = tmp_path_factory.mktemp("rig")
    (folder / "stiff500.toml").write_text(RIG_TOML)
    h = serve("force_nonlinear", rig=folder / "stiff500.toml",
              save_path=folder / "shaped.toml")
    yield h
    h.stop()


def _req(h, method, path, body=None):
    c = http.client.HTTPConnection("127.0.0.1", h.port, timeout=60)
    hd = {"Host": f"127.0.0.1:{h.port}", "X-Hydroqft-Token": h.token}
    if body is not None:
        body = json.dumps(body).encode()
        hd["Content-Type"] = "application/json"
    c.request(method, path, body=body, headers=hd)
    r = c.getresponse()
    data = json.loads(r.read())
    c.close()
    return r.status, data


def _thesis_pair(g="G_4.54", f="F_4.55"):
    return controller_from_tf(get(g)).to_json(), controller_from_tf(get(f)).to_json()


def _by_hand(name, params, slot, G, F):
    """The scenario on ``params`` with ``G``/``F`` put in by hand (not the shaper's code)."""
    sc = load_scenario(name, base=params)
    return replace(sc, runs=tuple((lab, replace(st, controllers=replace(
        st.controllers, **{slot: G, f"{slot}_prefilter": F}))) for lab, st in sc.runs))


def test_the_page_states_the_rig_its_rate_and_box(force_rig, params):
    """/api/open (what the page reads): the rig file's name, 500 Hz, the user's u_max, the
    Table 4.2 ranges about k_e = 1000 kN/m, the plant count and every override line."""
    st, o = _req(force_rig, "GET", "/api/open")
    assert st == 200
    rig = o["rig"]
    assert rig["label"] == "stiff500.toml" and rig["user"] is True
    assert rig["sample_rate_hz"] == 500.0 and rig["u_max_v"] == params.u_max
    assert force_rig.session.design.sample_rate == 500.0      # the design's sampled loop
    assert force_rig.session.verifier.sampled.sample_rate == 500.0
    ref = sweep_box("4.2").centred_on(params)
    label = rig["scenario_boxes"]["fig4.20"]
    assert label == ref.name == "table_4_2 about the rig"
    box = rig["boxes"][label]
    assert box["symbols"] == list(ref.symbols)
    ke = next(r for r in box["ranges"] if r["symbol"] == "k_e")
    assert ke["low"] == pytest.approx(1.0e6 * 30 / 70, rel=1e-12)
    assert ke["high"] == pytest.approx(1.0e6 * 100 / 70, rel=1e-12)
    assert ke["text"] == "k_e [428.6, 1429] kN/m"
    want = []
    for n in ("fig4.20", "fig5.7", "table6.1"):
        want += load_scenario(n, base=params).overrides
    assert ref.overrides(params) == []                  # centred: it replaces nothing
    assert rig["overrides"] == list(dict.fromkeys(want))
    assert "k_e: scenario table6.1 35 kN/m overrides rig 1000 kN/m" in rig["overrides"]
    assert rig["summary"].startswith("rig: stiff500.toml, f_samp 500 Hz; box table_4_2 "
                                     "about the rig: k_e [428.6, 1429] kN/m")
    assert rig["summary"].endswith(f"; {len(force_rig.session.design.family)} plants")


def test_rig_run_is_run_scenario_on_that_rig(force_rig, params):
    """The page's rig run: signals identical to run_scenario(load_scenario(fig4.20,
    base=params)) with the same G/F, each run at 500 Hz; they differ from the default
    rig's (the rate is not ignored)."""
    from hydroqft.sim.runner import run_scenario

    G, F = _thesis_pair()
    st, out = _req(force_rig, "POST", "/api/rig", {"G": G, "F": F, "scenario": "fig4.20"})
    assert st == 200 and out["sample_rate_hz"] == 500.0 and out["rig"] == "stiff500.toml"
    Gt, Ft = controller_from_json(G).tf(), controller_from_json(F).tf()
    ref = run_scenario(_by_hand("fig4.20", params, "force", Gt, Ft))
    other = run_scenario(_by_hand("fig4.20", ActuatorParameters.default(), "force", Gt, Ft))
    assert len(out["runs"]) == len(ref.results) == 2
    for run, (label, r), (_, r0) in zip(out["runs"], ref.results, other.results, strict=True):
        assert run["label"] == label
        assert run["params"]["f_samp"] == 500.0 == r.setup.params.sample_rate
        assert run["params"]["k_e"] == r.setup.params.environment_stiffness
        sl = slice(None, None, max(1, r.t.size // RIG_POINTS))
        for key, ch in (("t", "t"), ("y", "f"), ("u", "u"), ("ref", "r_filtered")):
            got = run[key]
            assert got == rounded((r.t if ch == "t" else r[ch])[sl]), (label, key)
        assert r.t.size != r0.t.size or not np.array_equal(r["u"], r0["u"])
        assert run["metrics"]["rise_time"] == ref.metrics["runs"][label]["rise_time"]
    assert out["overrides"] == list(load_scenario("fig4.20", base=params).overrides)


def test_sweep_is_run_sweep_over_the_centred_box(force_rig, params):
    """The page's sweep: run_sweep of the hand-built scenario over Table 4.2 centred on
    the rig, same samples and seed: the same pass count and failed checks."""
    from hydroqft.sweep.runner import run_sweep

    G, F = _thesis_pair()
    st, out = _req(force_rig, "POST", "/api/sweep",
                   {"G": G, "F": F, "scenario": "fig4.20", "samples": 6, "seed": 3})
    assert st == 200, out
    sc = _by_hand("fig4.20", params, "force", controller_from_json(G).tf(),
                  controller_from_json(F).tf())
    ref = run_sweep(sc, sweep_box("4.2").centred_on(params), n_samples=6, method="lhs",
                    seed=3, progress=False)
    assert out["box"] == "table_4_2 about the rig" and out["rig"] == "stiff500.toml"
    assert out["passed"] == int(ref.table["passed"].sum()) and out["samples"] == 6
    assert sum(out["failed_checks"].values()) == sum(
        len(list(filter(None, str(f).split(";")))) for f in ref.table["failed"])


def test_save_writes_the_controllers_file(force_rig, params, tmp_path):
    """Save: the design file and NAME_controllers.json next to it (both paths in the
    answer); read_controllers gives the page's G/F under force at 500 Hz, and the rig
    accepts it (a 200 Hz rig refuses it)."""
    G, F = _thesis_pair()
    G = {**G, "gain": G["gain"] * 1.3}
    target = tmp_path / "out" / "mine.toml"
    st, out = _req(force_rig, "POST", "/api/save", {"G": G, "F": F, "path": str(target)})
    assert st == 200, out
    ctl_path = tmp_path / "out" / "mine_controllers.json"
    assert out == {"path": str(target), "controllers_path": str(ctl_path)}
    ctl = read_controllers(ctl_path)
    assert ctl.sample_rate == 500.0 and ctl.source == "mine.toml" and list(ctl.pairs) == \
        ["force"]
    for mine, tf in ((ctl.pair("force").G, controller_from_json(G).tf()),
                     (ctl.pair("force").F, controller_from_json(F).tf())):
        np.testing.assert_array_equal(mine.num_coeffs, tf.num_coeffs)
        np.testing.assert_array_equal(mine.den_coeffs, tf.den_coeffs)
    d = load_design(target, rig=params)
    np.testing.assert_array_equal(d.G.num_coeffs, controller_from_json(G).tf().num_coeffs)
    sc = load_scenario("fig4.20", base=params, controllers=ctl_path)
    np.testing.assert_array_equal(sc.runs[0][1].controllers.force.num_coeffs,
                                  ctl.pair("force").G.num_coeffs)
    with pytest.raises(HydroqftError, match="500 Hz"):
        load_scenario("fig4.20", controllers=ctl_path)
    # no prefilter: F null in the file
    st, out = _req(force_rig, "POST", "/api/save", {"G": G, "path": str(tmp_path / "g.toml")})
    assert st == 200 and read_controllers(out["controllers_path"]).pair("force").F is None


def test_export_c_runs_at_the_rigs_rate(force_rig, tmp_path):
    """The C export: Tustin at 500 Hz (the 200 Hz coefficient is absent); an explicit other
    rate is refused; rate_hz is the deprecated name; the page may not send a rate."""
    from hydroqft.controllers.c_export import discrete_coefficients

    G, F = _thesis_pair()
    st, out = _req(force_rig, "POST", "/api/export_c", {"G": G, "F": F,
                                                        "folder": str(tmp_path / "c")})
    assert st == 200 and out["sample_rate_hz"] == 500.0
    text = (tmp_path / "c" / "hqft_controllers.c").read_text()
    Gt = controller_from_json(G).tf()
    b500, _ = discrete_coefficients(Gt, 500.0)
    b200, _ = discrete_coefficients(Gt, 200.0)
    assert repr(float(b500[0])) in text and repr(float(b200[0])) not in text
    st, out = _req(force_rig, "POST", "/api/export_c", {"G": G, "folder": "x", "rate": 200})
    assert st == 400 and "rate" in out["error"]
    s = force_rig.session
    Gc, Fc = controller_from_json(G), controller_from_json(F)
    with pytest.raises(HydroqftError, match="500 Hz"):
        s.export_c(Gc, Fc, tmp_path / "c2", sample_rate=200.0)
    with pytest.warns(DeprecationWarning, match="sample_rate"):
        files = s.export_c(Gc, Fc, tmp_path / "c3", rate_hz=500.0)
    assert (tmp_path / "c3" / "hqft_controllers.c").read_text() == text
    assert len(files) == 3


def test_builtin_rig_keeps_the_thesis_tables():
    """Without a rig: the built-in default actuator at 200 Hz, Tables 4.2 / 5.1 as they are
    (the labels the page always showed), nothing replaced; a given box is used as given
    and its overrides of a user's rig are listed."""
    r = ShaperRig("position")
    assert (r.label, r.user, r.sample_rate) == ("built-in default actuator", False, 200.0)
    assert [r.box_for(n) for n in ("fig4.20", "fig5.7", "table6.1")] == \
        [("5.1", "5.1"), ("5.1", "5.1"), ("4.2", "4.2")]
    assert r.override_lines() == []
    assert r.scenario("fig4.20").runs[0][1].params == load_scenario("fig4.20").runs[0][1].params
    stiff = ActuatorParameters.default().with_overrides(k_e=1.0e6)
    u = ShaperRig("force", stiff, box="4.2")
    label, box = u.box_for("fig4.20")
    assert label == "table_4_2" and box.entries == sweep_box("4.2").entries
    assert "k_e: box table_4_2 sweeps [30 kN/m, 100 kN/m] about 70 kN/m, the rig has " \
           "1000 kN/m" in u.override_lines()
    assert set(sweep_box("4.2").overrides(stiff)) <= set(u.override_lines())
    with pytest.raises(HydroqftError, match="scenario"):
        u.box_for("nope")


def test_a_design_at_another_rate_is_refused(params):
    """A DesignProblem sampled at 200 Hz opened on a 500 Hz rig: one line naming both."""
    with pytest.raises(HydroqftError, match="200 Hz.*500 Hz") as exc:
        serve(load_design("position"), rig=params)
    assert "\n" not in str(exc.value)


def test_rig_design_runs_on_the_users_rig(params, monkeypatch, tmp_path):
    """The page's rig-design job on the user's rig: the same G/F and pass rate as
    design_on_rig of the design at 500 Hz, fig5.7 on the rig, Table 5.1 about the rig.
    On the cheaper position file of tests/design_support.py; the two share their LTI
    design when their problems are equal to the last coefficient (the memo there); the
    sweeps and worst-case searches run twice."""
    from design_support import memo_design, small_position_file

    from hydroqft.studies.rig_design import design_on_rig

    memo_design(monkeypatch)
    path = small_position_file(tmp_path)
    h = serve(path, rig=params, rig_name="stiff rig")
    try:
        st, out = _req(h, "POST", "/api/rigdesign",
                       {"scenario": "fig5.7", "rounds": 1, "samples": 4, "seed": 1})
        assert st == 200, out
        h.rig_design.job.thread.join(timeout=600)
        st, out = _req(h, "GET", "/api/rigdesign")
        assert out["state"] == "done", out
        assert (out["rig"], out["sample_rate_hz"], out["box"]) == \
            ("stiff rig", 500.0, "table_5_1 about the rig")
    finally:
        h.stop()
    ref = design_on_rig(load_design(path, rig=params),
                        load_scenario("fig5.7", base=params),
                        sweep_box("5.1").centred_on(params), rounds=1, samples=4, seed=1)
    job = h.rig_design.job.result
    np.testing.assert_allclose(job.controller.num_coeffs, ref.controller.num_coeffs,
                               rtol=1e-12)
    np.testing.assert_allclose(job.controller.den_coeffs, ref.controller.den_coeffs,
                               rtol=1e-12)
    assert out["rounds"][0]["pass_rate"] == ref.rounds[0].pass_rate


def test_cli_shape_config_and_box(tmp_path, capsys, monkeypatch):
    """qft shape --config RIG --box BOX: the rig line and each override line once on
    stderr, the URL on stdout, the API's rig; a bad --config is one line, exit 2.  In
    process: the server is asked while ``main`` waits in it (a separate process's start
    is tests/test_cli.py's; the end on SIGTERM tests/test_shaper.py's
    test_cli_shape_prints_a_working_url)."""
    from hydroqft.cli import main
    from hydroqft.shaper.server import ShaperHandle

    (tmp_path / "stiff500.toml").write_text(RIG_TOML)
    seen = {}

    def wait(handle):               # instead of blocking until Ctrl-C: ask the server
        printed = capsys.readouterr()
        seen["err"] = printed.err
        url = printed.out.strip().splitlines()[-1].split()[-1]
        port = int(url.split(":")[2].split("/")[0])
        assert port == handle.port
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        c.request("GET", "/api/open", headers={"X-Hydroqft-Token": url.split("token=")[1]})
        seen["body"] = json.loads(c.getresponse().read())
        c.close()

    monkeypatch.setattr(ShaperHandle, "wait", wait)
    assert main(["qft", "shape", "position", "--config", str(tmp_path / "stiff500.toml"),
                 "--box", "4.2", "--no-browser", "--save", str(tmp_path / "x.toml")]) == 0
    body = seen["body"]
    assert body["rig"]["label"] == "stiff500.toml"
    assert body["rig"]["sample_rate_hz"] == 500.0
    assert body["rig"]["scenario_boxes"] == {"fig4.20": "table_4_2", "fig5.7": "table_4_2",
                                             "table6.1": "table_4_2"}
    err = seen["err"] + capsys.readouterr().err
    assert "Traceback" not in err
    assert "hydroqft: rig: stiff500.toml, f_samp 500 Hz; box table_4_2: k_e [30, 100] " \
           "kN/m" in err
    params = ActuatorParameters.from_toml(tmp_path / "stiff500.toml")
    lines = [*load_scenario("table6.1", base=params).overrides,
             *sweep_box("4.2").overrides(params)]
    assert lines
    for line in lines:
        assert err.count(f"hydroqft: note: {line}\n") == 1, line
    assert main(["qft", "shape", "position", "--config", str(tmp_path / "nope.toml"),
                 "--no-browser"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "nope.toml" in err
    assert err.strip().splitlines()[-1].startswith("hydroqft: error:")
