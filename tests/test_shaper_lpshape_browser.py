"""The loop shaper's lpshape views in headless Chromium (Selenium): the delay element,
the Bode view, the margins and cursor readouts, stored candidate loops, labels that do
not overprint, the starting loop of a design without a controller, the busy indicator
and the rig plot in mm, each checked against an independent computation in Python
(python-control's ``margin``, ``-w T``, the loop evaluated here, closed-loop roots).

One browser for the module; skipped like tests/test_shaper_browser.py.
"""

from __future__ import annotations

import json
import math
import re
import time
import warnings
from pathlib import Path

import control
import numpy as np
import pytest
from browser_support import chrome, skip_module_without_browser  # noqa: E402

from hydroqft.lti.discretization import discretize
from hydroqft.lti.sampled import implementation
from hydroqft.qft.design import analyze
from hydroqft.qft.design_file import DATA_DIR, load_design
from hydroqft.shaper import controller_from_json, serve

skip_module_without_browser()

FORCE = load_design("force_nonlinear")


@pytest.fixture(scope="module")
def driver():
    with chrome() as d:
        yield d


@pytest.fixture(scope="module")
def force(driver, tmp_path_factory):
    h = serve("force_nonlinear", save_path=tmp_path_factory.mktemp("s") / "shaped.toml")
    driver.get(h.url)
    _wait(driver, 0)
    try:
        yield h, driver
    finally:
        h.stop()


def _evals(d) -> int:
    return int(d.find_element("tag name", "body").get_attribute("data-evals") or 0)


def _wait(d, after: int, timeout: float = 20.0) -> None:
    end = time.monotonic() + timeout
    body = d.find_element("tag name", "body")
    while time.monotonic() < end:
        if _evals(d) > after and body.get_attribute("data-busy") == "0":
            time.sleep(0.05)
            if body.get_attribute("data-busy") == "0":
                return
        time.sleep(0.05)
    raise AssertionError("no evaluation finished")


def _set(d, element_id: str, value: str) -> None:
    n = _evals(d)
    d.execute_script("const e = document.getElementById(arguments[0]); e.value = arguments[1];"
                     " e.dispatchEvent(new Event('change'));", element_id, value)
    _wait(d, n)


def _js(d, expr: str):
    return json.loads(d.execute_script(f"return JSON.stringify({expr})"))


def _G(d):
    return controller_from_json(_js(d, "window.hqft.G"))


def _margin_rows(d) -> dict:
    out = {}
    for r in d.find_elements("css selector", "#loop-margins tr[data-loop]"):
        out[r.get_attribute("data-loop")] = {k: float(r.get_attribute(f"data-{k}") or "nan")
                                             for k in ("gm", "wpc", "pm", "wgc")}
    return out


def _control_margins(L) -> dict:
    with warnings.catch_warnings():     # "falling back to frd": its own accuracy note
        warnings.simplefilter("ignore", UserWarning)
        gm, pm, _, wpc, wgc = control.stability_margins(L)[:5]
    return {"gm": 20 * math.log10(gm), "pm": pm, "wpc": wpc, "wgc": wgc}


def _close(a: dict, b: dict, rel: float = 1e-6) -> None:
    for k in b:
        assert math.isclose(a[k], b[k], rel_tol=rel, abs_tol=1e-9), (k, a[k], b[k])


def _no_console_errors(d) -> None:
    bad = [e for e in d.get_log("browser") if e.get("level") == "SEVERE"]
    assert not bad, bad[:3]


# --------------------------------------------------------------------------- tests
def test_margins_readout_is_control_margin(force):
    """GM, PM and both crossovers of the page equal python-control's ``margin`` on the
    same loop: continuous P0 G, and sampled Tustin G x ZOH P0 at 200 Hz."""
    _, d = force
    G = _G(d).tf()
    rows = _margin_rows(d)
    P0 = FORCE.nominal
    _close(rows["continuous"], _control_margins(control.tf(*_coeffs(P0 * G))))
    Gd = implementation(G, 200.0)
    Pd = discretize(P0, 200.0, "zoh")
    # b, a of equal length in z^-1 are descending powers of z (np.polymul drops the
    # leading zero of b, as python-control would)
    assert Gd.b.size == Gd.a.size and Pd.b.size == Pd.a.size
    b, a = np.polymul(Gd.b, Pd.b), np.polymul(Gd.a, Pd.a)
    _close(rows["sampled"], _control_margins(control.tf(b, a, 1 / 200.0)), rel=1e-6)


def _coeffs(tf):
    return tf.num_coeffs, tf.den_coeffs


def test_delay_shifts_the_phase_by_omega_t(force, tmp_path):
    """A 5 ms delay: L0's phase moves by exactly -w T (magnitude unchanged), PM by
    -w_c T at the same crossover; the page names the Pade order and the rig's 1 sample;
    the sampled verification is analyze() of the saved file ([loop] delay = 5 ms)."""
    h, d = force
    before = _js(d, "window.hqft.res.loop")
    m0 = _margin_rows(d)["continuous"]
    _set(d, "G-delay", "5")
    after = _js(d, "window.hqft.res.loop")
    w = np.array(after["omega"])
    dph = (np.array(after["phase"]) - np.array(before["phase"])) + np.degrees(w * 0.005)
    dph = (dph + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(dph)) < 2e-3                      # phases are sent to 1e-4 deg
    assert np.max(np.abs(np.array(after["db"]) - np.array(before["db"]))) < 2e-4
    m = _margin_rows(d)["continuous"]
    assert math.isclose(m["wgc"], m0["wgc"], rel_tol=1e-9)
    assert math.isclose(m["pm"], m0["pm"] - math.degrees(m0["wgc"] * 0.005), abs_tol=1e-6)
    note = d.find_element("id", "delay-note")
    assert note.get_attribute("data-rig-samples") == "1"
    assert "Padé approximant of order" in note.text and "no continuous delay" in note.text
    # the sampled table is analyze()'s for the saved file with [loop] delay
    d.find_element("css selector", "#tabs button[data-tab=files]").click()
    path = tmp_path / "delayed.toml"
    d.execute_script("document.getElementById('save-path').value = arguments[0]", str(path))
    d.find_element("id", "save-btn").click()
    end = time.monotonic() + 10
    while not d.find_element("id", "save-status").get_attribute("data-path"):
        assert time.monotonic() < end
        time.sleep(0.05)
    res = analyze(str(path))
    dom = {r.get_attribute("data-spec"): float(r.find_element(
        "css selector", "td.margin").get_attribute("data-value"))
        for r in d.find_elements("css selector", "#sampled-margins tbody tr")}
    for c in res.sampled.checks:
        assert abs(dom[c.name] - c.worst_margin_db) <= 1e-9, c.name
    _set(d, "G-delay", "0")
    assert "delay" not in _js(d, "window.hqft.G")
    d.find_element("css selector", "#tabs button[data-tab=nichols]").click()


def test_bode_view_is_the_loop_and_controller(force):
    _, d = force
    d.find_element("css selector", "#tabs button[data-tab=bode]").click()
    time.sleep(0.2)
    lp = _js(d, "window.hqft.res.loop")
    w = np.array(lp["omega"])
    Gc = _G(d)
    Gw = Gc.freqresp(w)
    L = FORCE.nominal.freqresp(w) * Gw
    # the page's omega is sent to 6 digits: 1e-3 dB / 1e-2 deg
    assert np.max(np.abs(np.array(lp["controller"]["db"]) - 20 * np.log10(np.abs(Gw)))) < 1e-3
    assert np.max(np.abs(np.array(lp["db"]) - 20 * np.log10(np.abs(L)))) < 1e-3
    gph = (np.array(lp["controller"]["phase"]) - np.angle(Gw, deg=True) + 180) % 360 - 180
    assert np.max(np.abs(gph)) < 1e-2
    svg = d.find_element("id", "bode-svg")
    strokes = {p.get_attribute("stroke") for p in svg.find_elements("css selector", "path")}
    assert {"#0645ad", "#ff7f0e"} <= strokes
    labels = [t.text for t in svg.find_elements("css selector", "text.ylabel")]
    assert labels == ["magnitude, dB", "phase, deg"]
    assert svg.find_element("id", "bode-wc")
    d.find_element("css selector", "#tabs button[data-tab=nichols]").click()


def test_cursor_reads_the_nearest_point_of_l0(force):
    from selenium.webdriver import ActionChains

    _, d = force
    svg = d.find_element("id", "nichols-svg")
    for frac in (0.3, 0.6):
        x, y = d.execute_script(
            "const p = document.getElementById('l0-curve');"
            "const q = p.getPointAtLength(p.getTotalLength() * arguments[0]);"
            "return [q.x, q.y];", frac)
        ActionChains(d).move_to_element_with_offset(
            svg, int(x - svg.size["width"] / 2), int(y - svg.size["height"] / 2)).perform()
        time.sleep(0.15)
        r = d.find_element("id", "cursor-readout")
        w, ph, db = (float(r.get_attribute(f"data-{k}")) for k in ("omega", "phase", "db"))
        L = complex(FORCE.nominal.freqresp(np.array([w]))[0] * _G(d).freqresp([w])[0])
        assert abs(db - 20 * math.log10(abs(L))) < 1e-3
        assert abs((ph - math.degrees(math.atan2(L.imag, L.real)) + 180) % 360 - 180) < 1e-2
        assert _js(d, "window.hqft.cursor.dist") < 3.0              # px from the mouse
        assert d.find_element("id", "cursor-dot")
        assert f"{db:.2f} dB" in r.text


def test_candidates_overlay_dashed_with_legend(force):
    _, d = force
    d.find_element("id", "cand-store").click()
    g0 = _G(d)
    gain = float(d.find_element("id", "G-gain-db").get_attribute("value"))
    _set(d, "G-gain-db", f"{gain + 6:.3f}")
    d.find_element("id", "cand-store").click()
    paths = d.find_elements("css selector", "#nichols-svg path.cand")
    assert len(paths) == 2
    assert len({p.get_attribute("stroke") for p in paths}) == 2
    assert all(p.get_attribute("stroke-dasharray") not in (None, "", "none") for p in paths)
    legend = [t.text for t in d.find_elements("css selector", "#cand-legend text")]
    assert legend == ["L0 (current G)", "candidate 1", "candidate 2"]
    # candidate 1 is the loop of the G it stored, evaluated here
    c1 = _js(d, "window.hqft.candidates[0]")
    w = np.array(c1["loop"]["omega"])
    L = FORCE.nominal.freqresp(w) * g0.freqresp(w)
    assert np.max(np.abs(np.array(c1["loop"]["db"]) - 20 * np.log10(np.abs(L)))) < 1e-3
    assert controller_from_json(c1["G"]) == g0
    d.find_element("id", "cand-show-0").click()
    assert len(d.find_elements("css selector", "#nichols-svg path.cand")) == 1
    d.find_element("css selector", "#tabs button[data-tab=bode]").click()
    time.sleep(0.2)
    assert len(d.find_elements("css selector", "#bode-svg path[stroke-dasharray='7,4']")) == 2
    d.find_element("css selector", "#tabs button[data-tab=nichols]").click()
    d.find_element("id", "cand-load-0").click()                   # load: one undoable edit
    _wait(d, _evals(d) - 1)
    assert _G(d) == g0


def test_labels_do_not_overprint(force):
    _, d = force
    for view in (None, "zoom"):
        if view == "zoom":
            d.execute_script("window.hqft.view = {x0: -300, x1: -60, y0: -30, y1: 60};"
                             "document.getElementById('show-m').dispatchEvent("
                             "new Event('change'));")
        boxes = d.execute_script(
            "return [...document.querySelectorAll('#labels text')].map(t => {"
            "const b = t.getBBox(); return [b.x, b.y, b.x + b.width, b.y + b.height]; });")
        assert len(boxes) >= 8
        for i, a in enumerate(boxes):
            for b in boxes[i + 1:]:
                ov = min(a[2], b[2]) - max(a[0], b[0]), min(a[3], b[3]) - max(a[1], b[1])
                assert not (ov[0] > 0.5 and ov[1] > 0.5), (a, b)
    d.find_element("id", "zoom-reset").click()
    _no_console_errors(d)


def test_design_without_a_controller_starts_stable(driver, tmp_path):
    """Position without its thesis pair: the page opens on a G that keeps every closed
    loop stable (closed-loop roots computed here), L0 on the chart, no "thesis L0"; it
    states rig, box and plant count; a slow edit shows the busy line; the rig plot is in
    mm with a y label."""
    text = (Path(DATA_DIR) / "position.toml").read_text()
    text = re.sub(r'\nthesis = "[GF]_[0-9.]+"', "", text)
    path = tmp_path / "mine.toml"
    path.write_text(text)
    h = serve(path)
    d = driver
    try:
        d.get(h.url)
        _wait(d, 0)
        G = _G(d).tf()
        for P in load_design(path).family.transfer_functions:
            char = np.polyadd(np.polymul(P.den_coeffs, G.den_coeffs),
                              np.polymul(P.num_coeffs, G.num_coeffs))
            assert np.max(np.roots(char).real) < 0
        assert "every one of the 108 closed loops stable" in \
            d.find_element("id", "start-note").text
        cy = [float(c.get_attribute("cy")) for c in
              d.find_elements("css selector", "#nichols-svg circle.dmark")]
        assert len(cy) == 11 and all(10 <= y <= 585 for y in cy)
        assert not d.find_element("id", "show-thesis").is_selected()
        assert not d.find_element("id", "show-thesis-label").is_displayed()
        assert not d.find_element("id", "use-thesis").is_displayed()
        assert not d.find_elements("id", "thesis-l0")
        line = d.find_element("id", "rig-line").text
        assert line.startswith("rig: built-in default actuator") and "box 5.1" in line
        assert line.endswith("108 plants")
        d.execute_script("window.hqft.busyAfterMs = 0")
        seen = _js(d, "window.hqft.busySeen")
        gain = float(d.find_element("id", "G-gain-db").get_attribute("value"))
        _set(d, "G-gain-db", f"{gain - 1:.3f}")
        assert _js(d, "window.hqft.busySeen") == seen + 1
        assert d.find_element("id", "busy").get_attribute("textContent") == \
            "verifying 108 plants …"
        assert not d.find_element("id", "busy").is_displayed()
        d.find_element("css selector", "#tabs button[data-tab=rig]").click()
        d.find_element("id", "rig-run").click()
        end = time.monotonic() + 20
        while "done" not in d.find_element("id", "rig-status").text:
            assert time.monotonic() < end
            time.sleep(0.05)
        svg = d.find_element("id", "rig-svg")
        assert svg.get_attribute("data-unit") == "mm"
        assert [t.text for t in svg.find_elements("css selector", "text.ylabel")] == \
            ["position, mm"]
        y = np.array([v for v in _js(d, "window.hqft.rig.runs[0].y") if v is not None])
        ticks = [float(t.text) for t in svg.find_elements("css selector", "text")
                 if re.fullmatch(r"-?\d+(\.\d+)?", t.text or "")]
        assert max(ticks) >= 0.8 * 1000 * y.max()                 # ticks in mm, not m
        _no_console_errors(d)
    finally:
        h.stop()
