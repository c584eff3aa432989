"""The loop shaper in a real browser (headless Chromium driven by Selenium).

Skipped only where Chromium/chromedriver (or selenium) are missing *and* ``CI`` is not
set; under CI a missing browser fails (``.ci/run`` installs it).
"""

from __future__ import annotations

import json
import time

import pytest
from browser_support import chrome, skip_module_without_browser

from hydroqft.controllers.library import get
from hydroqft.qft.design import analyze
from hydroqft.shaper import controller_from_json, controller_from_tf, serve

skip_module_without_browser()


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    h = serve("force_nonlinear", save_path=tmp_path_factory.mktemp("save") / "shaped.toml")
    try:
        with chrome(extra=("--metrics-recording-only",)) as driver:
            yield h, driver
    finally:
        h.stop()


def _evals(driver) -> int:
    return int(driver.find_element("tag name", "body").get_attribute("data-evals") or 0)


def _wait_idle(driver, after: int, timeout: float = 20.0) -> None:
    """Until an evaluation newer than ``after`` is drawn and no request is in flight."""
    end = time.monotonic() + timeout
    body = driver.find_element("tag name", "body")
    while time.monotonic() < end:
        if _evals(driver) > after and body.get_attribute("data-busy") == "0":
            time.sleep(0.05)
            if body.get_attribute("data-busy") == "0":
                return
        time.sleep(0.05)
    raise AssertionError(f"page did not finish an evaluation within {timeout} s")


def _dom_margins(driver) -> dict[str, float]:
    rows = driver.find_elements("css selector", "#margins tbody tr")
    return {r.get_attribute("data-spec"): float(
        r.find_element("css selector", "td.margin").get_attribute("data-value")) for r in rows}


def _page_pair(driver):
    G = json.loads(driver.execute_script("return JSON.stringify(window.hqft.G)"))
    F = json.loads(driver.execute_script("return JSON.stringify(window.hqft.F)"))
    return G, F


def _analyze_margins(G, F) -> dict[str, float]:
    res = analyze("force_nonlinear", controller_from_json(G).tf(),
                  None if F is None else controller_from_json(F).tf())
    return {c.name: c.worst_margin_db for c in res.checks}


def _dom_sampled(driver) -> dict[str, tuple[float, str]]:
    """The sampled loop's table: per spec its worst margin and required-margin verdict."""
    rows = driver.find_elements("css selector", "#sampled-margins tbody tr")
    return {r.get_attribute("data-spec"): (
        float(r.find_element("css selector", "td.margin").get_attribute("data-value")),
        r.find_element("css selector", "td.required").get_attribute("data-met"))
        for r in rows}


def _assert_sampled_is_analyze(driver, G, F) -> None:
    res = analyze("force_nonlinear", controller_from_json(G).tf(),
                  None if F is None else controller_from_json(F).tf())
    assert res.sampled is not None, res.sampled_error
    dom = _dom_sampled(driver)
    assert list(dom) == [c.name for c in res.sampled.checks]
    for c in res.sampled.checks:
        margin, met = dom[c.name]
        assert abs(margin - c.worst_margin_db) <= 1e-9, (c.name, margin, c.worst_margin_db)
        assert met == str(c.required_met).lower(), c.name
    assert driver.find_element("id", "sampled-error").get_attribute("hidden") is not None
    assert driver.find_element("id", "sampled-stability").get_attribute("data-family") == \
        str(res.sampled.stability.stable).lower()


def _assert_same(dom: dict, ref: dict) -> None:
    assert dom.keys() == ref.keys()
    for k in ref:
        assert abs(dom[k] - ref[k]) <= 1e-6, (k, dom[k], ref[k])


def test_shape_in_the_browser(app, tmp_path, capsys):
    from selenium.webdriver import ActionChains
    from selenium.webdriver.support.ui import Select

    h, d = app
    d.get(h.url)
    _wait_idle(d, 0)
    G0, F0 = _page_pair(d)
    assert G0 == controller_from_tf(get("G_4.54")).to_json()
    m0 = _dom_margins(d)
    _assert_same(m0, _analyze_margins(G0, F0))
    _assert_sampled_is_analyze(d, G0, F0)           # the 200 Hz loop next to it
    assert d.find_element("id", "thesis-l0")       # the thesis loop is drawn

    # drag the 10 rad/s marker up: the gain rises by the dragged dB
    marker = d.find_element("id", "dmark-6")
    n = _evals(d)
    ActionChains(d).click_and_hold(marker).move_by_offset(0, -30).move_by_offset(0, -30) \
        .release().perform()
    _wait_idle(d, n)
    G1, _ = _page_pair(d)
    assert G1["gain"] > G0["gain"] * 1.5
    assert G1["elements"] == G0["elements"]
    m1 = _dom_margins(d)
    assert m1 != m0
    _assert_same(m1, _analyze_margins(G1, F0))

    # add a pole at 300 rad/s with the editor
    Select(d.find_element("id", "G-add-kind")).select_by_value("pole")
    w = d.find_element("id", "G-add-w")
    w.clear()
    w.send_keys("300")
    n = _evals(d)
    d.find_element("id", "G-add-btn").click()
    _wait_idle(d, n)
    G2, _ = _page_pair(d)
    assert G2["elements"][-1] == {"kind": "pole", "w": 300.0}
    m2 = _dom_margins(d)
    assert m2 != m1
    _assert_same(m2, _analyze_margins(G2, F0))
    _assert_sampled_is_analyze(d, G2, F0)

    # undo: back to the dragged controller and its margins
    n = _evals(d)
    d.find_element("id", "undo").click()
    _wait_idle(d, n)
    assert _page_pair(d)[0] == G1
    _assert_same(_dom_margins(d), m1)
    n = _evals(d)
    d.find_element("id", "redo").click()
    _wait_idle(d, n)
    assert _page_pair(d)[0] == G2

    # drag the added pole (x on L0 at 300 rad/s) along L0: only its frequency moves
    pz = d.find_element("css selector", ".pzmark[data-el='4']")
    n = _evals(d)
    ActionChains(d).click_and_hold(pz).move_by_offset(-25, 0).move_by_offset(-25, 0) \
        .release().perform()
    _wait_idle(d, n)
    G3, _ = _page_pair(d)
    assert G3["elements"][4]["w"] != 300.0 and G3["gain"] == G2["gain"]
    assert G3["elements"][:4] == G2["elements"][:4]
    _assert_same(_dom_margins(d), _analyze_margins(G3, F0))
    n = _evals(d)
    d.find_element("id", "undo").click()
    _wait_idle(d, n)
    assert _page_pair(d)[0] == G2

    # save, then qft analyze the saved file: the page's margins
    d.find_element("css selector", "#tabs button[data-tab=files]").click()
    target = tmp_path / "mine.toml"
    box = d.find_element("id", "save-path")
    box.clear()
    box.send_keys(str(target))
    d.find_element("id", "save-btn").click()
    end = time.monotonic() + 10
    while d.find_element("id", "save-status").get_attribute("data-path") != str(target):
        assert time.monotonic() < end, "save did not finish"
        time.sleep(0.05)
    # the command in the process (a separate process's start is tests/test_cli.py's)
    from hydroqft.cli import main

    capsys.readouterr()
    assert main(["qft", "analyze", str(target), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["source"] == "file"
    _assert_same({s["name"]: s["worst_margin_db"] for s in out["specs"]}, m2)

    # run on the rig
    d.find_element("css selector", "#tabs button[data-tab=rig]").click()
    d.find_element("id", "rig-run").click()
    end = time.monotonic() + 20
    while "done" not in d.find_element("id", "rig-status").text:
        assert time.monotonic() < end, d.find_element("id", "rig-status").text
        time.sleep(0.05)
    cells = d.find_elements("css selector", "#rig-metrics td[data-metric=peak_control_voltage]")
    from dataclasses import replace

    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import load_scenario

    sc = load_scenario("fig4.20")        # the same runs, built here with the page's G/F
    Gt, Ft = controller_from_json(G2).tf(), controller_from_json(F0).tf()
    sc = replace(sc, runs=tuple((lab, replace(st, controllers=replace(
        st.controllers, force=Gt, force_prefilter=Ft))) for lab, st in sc.runs))
    ref = run_scenario(sc).metrics["runs"]
    want = [ref[lab]["peak_control_voltage"] for lab, _ in sc.runs]
    assert len(cells) == 2
    for c, v in zip(cells, want, strict=True):
        assert abs(float(c.text) - v) <= 1e-3 * abs(v), (c.text, v)

    # a pole beyond the Nyquist frequency: the sampled part is analyze()'s refusal line
    Select(d.find_element("id", "G-add-kind")).select_by_value("pole")
    w = d.find_element("id", "G-add-w")
    w.clear()
    w.send_keys("700")
    n = _evals(d)
    d.find_element("id", "G-add-btn").click()
    _wait_idle(d, n)
    G4, _ = _page_pair(d)
    ref = analyze("force_nonlinear", controller_from_json(G4).tf(),
                  controller_from_json(F0).tf())
    assert ref.sampled is None
    err = d.find_element("id", "sampled-error")
    assert err.is_displayed() and err.text == ref.sampled_error
    assert not d.find_element("id", "sampled-margins").is_displayed()
    n = _evals(d)
    d.find_element("id", "undo").click()
    _wait_idle(d, n)
    assert not err.is_displayed()
    _assert_sampled_is_analyze(d, G2, F0)

    # nothing left the machine, nothing was logged as an error
    urls = d.execute_script("return performance.getEntriesByType('resource')"
                            ".map(e => e.name).concat([location.href])")
    assert urls and all(u.startswith(f"http://127.0.0.1:{h.port}/") or u.startswith("blob:")
                        or u.startswith("data:") for u in urls), urls
    errors = [e for e in d.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
    assert errors == []


def test_page_states_the_rig(app, tmp_path):
    """On a user's rig (k_e = 1000 kN/m, f_samp = 500 Hz) the page's rig line names the
    file, its rate, the box about the rig and the plant count, lists what the scenarios
    replace, and the export names the rig's rate; the built-in session says so too."""
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.sim.scenario import load_scenario

    h0, d = app
    d.get(h0.url)
    _wait_idle(d, 0)
    line = d.find_element("id", "rig-line")
    assert line.text.startswith("rig: built-in default actuator, f_samp 200 Hz; box 4.2 "
                                "(table_4_2): k_e [30, 100] kN/m")
    assert not d.find_element("id", "overrides").is_displayed()
    (tmp_path / "stiff500.toml").write_text('[parameters]\nk_e = "1000 kN/m"\n'
                                            'f_samp = "500 Hz"\n')
    h = serve("force_nonlinear", rig=tmp_path / "stiff500.toml")
    try:
        d.get(h.url)
        _wait_idle(d, 0)
        line = d.find_element("id", "rig-line")
        n = len(h.session.design.family)
        assert line.text.startswith("rig: stiff500.toml, f_samp 500 Hz; box table_4_2 about "
                                    "the rig: k_e [428.6, 1429] kN/m"), line.text
        assert line.text.endswith(f"; {n} plants")
        assert (line.get_attribute("data-rig"), line.get_attribute("data-rate")) == \
            ("stiff500.toml", "500")
        params = ActuatorParameters.from_toml(tmp_path / "stiff500.toml")
        want = list(dict.fromkeys(o for s in ("fig4.20", "fig5.7", "table6.1")
                                  for o in load_scenario(s, base=params).overrides))
        items = [li.text for li in d.find_elements("css selector", "#overrides li")]
        assert items == [f"replaces the rig: {o}" for o in want]
        d.find_element("css selector", "#tabs button[data-tab=rig]").click()
        assert d.find_element("id", "rig-box").text.startswith(
            "rig stiff500.toml at 500 Hz; sweep box table_4_2 about the rig: k_e [428.6")
        d.find_element("css selector", "#tabs button[data-tab=files]").click()
        assert d.find_element("id", "export-rate").text.startswith("500 Hz, u_max 3 V")
        errors = [e for e in d.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
        assert errors == []
    finally:
        h.stop()


def test_autoshape_verdict_is_the_pages_and_stays(app):
    """Auto-shape's line is the verification the page then shows (``qft analyze`` of the
    page's G/F: a failing result says FAILS and is shown in red), it is not overwritten by
    the evaluations that follow, and the next action (undo) ends it."""
    h, d = app
    d.get(h.url)
    _wait_idle(d, 0)
    before = _evals(d)
    d.find_element("id", "autoshape").click()
    status = d.find_element("id", "status")
    end = time.monotonic() + 240
    while not status.text.startswith(("auto-shape done:", "auto-shape cancelled:")):
        assert time.monotonic() < end, status.text
        errs = d.find_element("id", "error")
        assert errs.get_attribute("hidden") is not None, errs.text
        time.sleep(0.2)
    _wait_idle(d, before)
    time.sleep(1.0)                              # later evaluations leave it on screen
    text = status.text
    assert text.startswith("auto-shape done:"), text
    G, F = _page_pair(d)
    res = analyze("force_nonlinear", controller_from_json(G).tf(),
                  None if F is None else controller_from_json(F).tf())
    ok = bool(res.satisfied and (res.sampled is None or res.sampled.satisfied))
    assert ("meets every spec" in text) is ok and ("FAILS" in text) is (not ok)
    assert ("bad" in (status.get_attribute("class") or "").split()) is (not ok)
    for c in res.checks:
        if not c.satisfied:
            assert f"{c.name} {c.worst_margin_db:+.2f} dB" in text
    n = _evals(d)
    d.find_element("id", "undo").click()
    _wait_idle(d, n)
    assert not status.text.startswith("auto-shape"), status.text
