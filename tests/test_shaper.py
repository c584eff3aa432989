"""The loop shaper without a browser: its verification against ``analyze``, its saved
files, its step responses and contours against independent formulas, and the HTTP API's
security checks (token, Host/Origin, body limits, one-line errors)."""

from __future__ import annotations

import http.client
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hydroqft.controllers.library import get
from hydroqft.errors import HydroqftError
from hydroqft.qft.design import analyze, load_design
from hydroqft.shaper import controller_from_json, controller_from_tf, serve
from hydroqft.shaper.chart import m_contours
from hydroqft.shaper.evaluate import FastVerifier, step_responses
from hydroqft.shaper.files import toml_text
from hydroqft.shaper.server import MAX_BODY

SRC = Path(__file__).resolve().parents[1] / "src"


@pytest.fixture(scope="module")
def shaper():
    h = serve("force_nonlinear", save_path=None)
    yield h
    h.stop()


def _margins(res) -> list[float]:
    return [c.worst_margin_db for c in res.checks]


# ------------------------------------------------------------------ verification
@pytest.mark.parametrize("name,g,f", [("force_nonlinear", "G_4.54", "F_4.55"),
                                      ("position", "G_5.20", "F_5.21")])
def test_fast_verifier_is_analyze(name, g, f):
    """The same margins (bit for bit) and stability verdicts as qft analyze, for the thesis
    pair, a detuned copy and a loop unstable for part of the family."""
    d = load_design(name)
    fv = FastVerifier(d)
    base = controller_from_tf(get(g)).to_json()
    tuned = {**base, "gain": base["gain"] * 1.7,
             "elements": base["elements"] + [{"kind": "pole", "w": 300.0}]}
    wild = {**base, "gain": base["gain"] * 300.0}
    for cj in (base, tuned, wild):
        G = controller_from_json(cj).tf()
        ref = analyze(d, G, get(f))
        ours = fv.verify(G, get(f))
        assert _margins(ours) == _margins(ref)
        assert [c.worst_frequency for c in ours.checks] == [c.worst_frequency
                                                           for c in ref.checks]
        assert ours.stability.unstable == ref.stability.unstable
        assert ours.ok == ref.ok and ours.nominal_stable == ref.nominal_stable
        for a, b in zip(ours.stability.reports, ref.stability.reports, strict=True):
            np.testing.assert_allclose(np.sort_complex(a.poles), np.sort_complex(b.poles),
                                       rtol=1e-9, atol=1e-9)
    assert fv.verify(controller_from_json(wild).tf(), None).stability.unstable


def _close_db(a, b, tol: float = 1e-9) -> bool:
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)):
        return a == b
    return abs(a - b) <= tol


@pytest.mark.parametrize("name,g,f", [("force_nonlinear", "G_4.54", "F_4.55"),
                                      ("position", "G_5.20", "F_5.21")])
def test_sampled_verification_is_analyze(name, g, f):
    """For a sampled design the session's sampled part is analyze()'s ``sampled`` (the
    Tustin G x ZOH members check of verify_sampled) to 1e-9 dB: the thesis pair, a
    detuned copy, a pole beyond the realizable band (numbers and its warning), a loop
    unstable in z for part of the family, and a pole beyond the Nyquist frequency
    (analyze's one-line refusal instead of numbers)."""
    from hydroqft.shaper.state import ShaperSession

    d = load_design(name)
    assert d.sampled and d.sample_rate == 200.0
    session = ShaperSession(d)
    base = controller_from_tf(get(g)).to_json()
    cases = {"thesis": base, "detuned": {**base, "gain": base["gain"] * 0.6},
             "beyond band": {**base, "elements": base["elements"] + [{"kind": "pole",
                                                                      "w": 400.0}]},
             "unstable": {**base, "gain": base["gain"] * 300.0},
             "beyond Nyquist": {**base, "elements": base["elements"] + [{"kind": "pole",
                                                                         "w": 700.0}]}}
    Fc = controller_from_tf(get(f))
    seen_unstable = False
    for label, cj in cases.items():
        Gc = controller_from_json(cj)
        ref = analyze(d, Gc.tf(), Fc.tf())
        out = json.loads(json.dumps(session.evaluate(Gc, Fc), allow_nan=False))
        sj = out["verification"]["sampled"]
        if label == "beyond Nyquist":
            assert ref.sampled is None and "Nyquist" in ref.sampled_error
            assert sj == {"error": ref.sampled_error}
            assert "\n" not in sj["error"]
            continue
        rs = ref.sampled
        ours = session.verifier.verify(Gc.tf(), Fc.tf()).sampled
        assert len(sj["specs"]) == len(rs.checks) == len(d.specs)
        for js, c, o in zip(sj["specs"], rs.checks, ours.checks, strict=True):
            assert js["name"] == c.name
            assert _close_db(js["worst_margin_db"], c.worst_margin_db), (label, c.name)
            assert _close_db(o.worst_margin_db, c.worst_margin_db), (label, c.name)
            assert _close_db(js["informative_margin_db"], c.informative_margin_db)
            assert js["binding_frequency"] == pytest.approx(c.binding_frequency, rel=1e-12)
            assert js["worst_frequency"] == pytest.approx(c.worst_frequency, rel=1e-12)
            assert js["required_margin_db"] == c.required_margin_db
            assert js["required_margin_met"] == c.required_met
            assert js["satisfied"] == c.satisfied
            np.testing.assert_allclose(o.margin_db, c.margin_db, rtol=0, atol=1e-9)
        assert sj["family_stable"] == rs.stability.stable
        assert sj["nominal_stable"] == rs.nominal_stable
        assert sj["stability"]["n_unstable"] == len(rs.stability.unstable)
        assert ours.stability.unstable == rs.stability.unstable
        for a, b in zip(ours.stability.reports, rs.stability.reports, strict=True):
            np.testing.assert_allclose(np.sort_complex(a.poles), np.sort_complex(b.poles),
                                       rtol=1e-9, atol=1e-9)
        mz = max(float(np.max(np.abs(r.poles))) for r in rs.stability.reports)
        assert sj["stability"]["max_abs_z"] == pytest.approx(mz, rel=1e-9)
        assert sj["ok"] == rs.ok and sj["margins_met"] == rs.margins_met
        assert sj["loop"] == json.loads(json.dumps(rs.loop_json()))
        assert ours.notes == rs.notes
        assert sj["loop"]["in_band"] == (label != "beyond band")
        assert sj["warnings"] == [n for n in rs.notes if "realizable" in n]
        assert bool(sj["warnings"]) == (label == "beyond band")
        seen_unstable |= not rs.stability.stable
        # the continuous checks carry their required margins too
        for js, c in zip(out["verification"]["specs"], ref.checks, strict=True):
            assert js["worst_margin_db"] == c.worst_margin_db
            assert _close_db(js["informative_margin_db"], c.informative_margin_db)
            assert js["required_margin_met"] == c.required_met
    assert seen_unstable


SPEC_KEYS = ("name", "satisfied", "worst_margin_db", "worst_frequency", "required_margin_db",
             "informative_margin_db", "binding_frequency", "required_margin_met", "reason")


@pytest.mark.parametrize("name", ["force_nonlinear", "position"])
def test_margins_are_the_clis_to_the_last_digit(name, tmp_path, capsys):
    """The page's margins are ``hydroqft qft analyze --json``'s, every spec, every digit:
    the shipped (sampled) design file's continuous and sampled loop, and the same file
    with a continuous loop; the page's G/F (an edit of the thesis pair) saved into the
    file that the CLI analyzes."""
    from hydroqft.cli import main
    from hydroqft.qft.design import DATA_DIR
    from hydroqft.shaper.state import ShaperSession

    shipped = Path(DATA_DIR) / f"{name}.toml"
    lines = shipped.read_text().splitlines()
    at = next(k for k, ln in enumerate(lines) if ln.startswith("[loop]"))
    continuous = tmp_path / f"{name}_continuous.toml"       # the rig's rate, or 0: continuous
    continuous.write_text("\n".join([*lines[:at + 1], 'sample_rate = "0 Hz"',
                                     *lines[at + 1:]]) + "\n")
    for path, sampled in ((shipped, True), (continuous, False)):
        session = ShaperSession(path)
        d = session.design
        assert d.sampled == sampled
        g = controller_from_tf(get(d.thesis_G)).to_json()
        Gc = controller_from_json({**g, "gain": g["gain"] * 0.9})
        Fc = controller_from_tf(get(d.thesis_F))
        page = json.loads(json.dumps(session.evaluate(Gc, Fc), allow_nan=False))["verification"]
        saved = session.save(Gc, Fc, tmp_path / f"{path.stem}_shaped.toml")
        assert main(["qft", "analyze", saved, "--json"]) == 0
        cli = json.loads(capsys.readouterr().out)
        assert cli["source"] == "file" and page["source"] == "shaper"
        assert cli["controller"] == page["controller"] and cli["prefilter"] == page["prefilter"]
        loops = [("continuous", cli, page)]
        if sampled:
            loops.append(("sampled", cli["sampled"], page["sampled"]))
        else:
            assert "sampled" not in cli and "sampled" not in page
        for loop, want, got in loops:
            assert len(want["specs"]) == len(got["specs"]) == len(d.specs)
            for w, g in zip(want["specs"], got["specs"], strict=True):
                for key in SPEC_KEYS:
                    assert g.get(key) == w.get(key), (name, loop, w["name"], key)
                assert isinstance(g["worst_margin_db"], float)
            for key in ("satisfied", "ok", "margins_met", "nominal_stable", "family_stable"):
                assert got[key] == want[key], (name, loop, key)


def test_controller_round_trip_and_validation():
    G = get("G_4.54")
    c = controller_from_tf(G)
    assert c.integrators == 1 and [e["kind"] for e in c.elements] == ["zero", "zero",
                                                                      "pole", "pole"]
    assert [e["w"] for e in c.elements] == [3.8, 38.0, 185.0, 185.0]
    np.testing.assert_allclose(c.tf().num_coeffs, G.num_coeffs, rtol=1e-12)
    np.testing.assert_allclose(c.tf().den_coeffs, G.den_coeffs, rtol=1e-12)
    # a notch and a lead/lag: (s/10 + 1)/(s/100 + 1) * (s^2/50^2 + 0.2 s/50 + 1)/(... 1.4 ...)
    n = controller_from_json({"gain": 2.0, "integrators": 0, "elements": [
        {"kind": "leadlag", "wz": 10.0, "wp": 100.0},
        {"kind": "notch", "wn": 50.0, "zeta_z": 0.1, "zeta_p": 0.7}]}).tf()
    s = 1j * np.array([1.0, 50.0, 400.0])
    want = 2 * (s / 10 + 1) / (s / 100 + 1) * (s**2 / 2500 + 0.2 * s / 50 + 1) / (
        s**2 / 2500 + 1.4 * s / 50 + 1)
    np.testing.assert_allclose(n.freqresp(s.imag), want, rtol=1e-12)
    for bad, word in [({"gain": "x"}, "gain"), ({"gain": 0}, "0"),
                      ({"gain": 1, "elements": [{"kind": "pole"}]}, "w"),
                      ({"gain": 1, "elements": [{"kind": "spring", "w": 1}]}, "kind"),
                      ({"gain": 1, "elements": [{"kind": "cpole", "wn": -1, "zeta": .5}]},
                       "wn"),
                      ({"gain": 1, "integrators": 9}, "integrators"),
                      ({"gain": 1, "extra": 1}, "extra")]:
        with pytest.raises(HydroqftError, match=word):
            controller_from_json(bad)


def test_step_responses_match_lsim():
    """Partial fractions against scipy's lsim (TransferFunction.step), plant by plant."""
    d = load_design("position")
    G, F = get("G_5.20"), get("F_5.21")
    fv = FastVerifier(d)
    stab = fv.stability(G)
    t = np.linspace(0.0, 3.0, 301)
    tfs = fv.tfs[::9]
    y = step_responses(tfs, G, F, t, [stab.reports[k].poles for k in range(0, len(fv.tfs), 9)])
    for k, P in enumerate(tfs):
        ref = (F * (P * G).feedback(1)).step(t)
        np.testing.assert_allclose(y[k], ref, atol=1e-7)


def test_m_contours_are_closed_loop_magnitudes():
    ph = np.arange(-358.0, 0.0, 2.0)
    for mc in m_contours(ph):
        pts = [p for ln in mc["lines"] for p in ln]
        assert pts, mc["db"]
        for phase, db in pts:
            L = 10 ** (db / 20) * np.exp(1j * np.radians(phase))
            assert abs(20 * np.log10(abs(L / (1 + L))) - mc["db"]) < 1e-2   # dB rounded to 1e-3


def test_toml_text_round_trip():
    doc = {"name": "x", "a": 1, "b": [1.5, 2.0], "t": {"k": "v\"q", "f": 1e-300,
                                                        "m": {"num": [1.0], "den": [1.0, 2.0]}},
           "specs": [{"kind": "stability", "M": 1.4}, {"kind": "tracking", "Tu": "Tu_4.22a"}]}
    assert tomllib.loads(toml_text(doc, header="h")) == doc


def test_save_is_loadable_and_analyzed(shaper, tmp_path):
    """The saved file's [controller] G / [prefilter] F are what qft analyze verifies."""
    s = shaper.session
    G = controller_from_json({"gain": 0.05, "integrators": 1, "elements": [
        {"kind": "zero", "w": 4.0}, {"kind": "zero", "w": 40.0},
        {"kind": "cpole", "wn": 190.0, "zeta": 0.9}]})
    F = controller_from_tf(get("F_4.55"))
    path = s.save(G, F, tmp_path / "sub" / "shaped.toml")
    d = load_design(path)
    res = analyze(d)
    assert res.source == "file"
    assert _margins(res) == _margins(s.verifier.verify(G.tf(), F.tf()))
    np.testing.assert_array_equal(d.G.num_coeffs, G.tf().num_coeffs)
    with pytest.raises(HydroqftError, match=".toml"):
        s.save(G, F, tmp_path / "shaped.txt")


def test_save_keeps_a_family_file_reachable(tmp_path):
    """A design on a family file (relative path) saved elsewhere still loads (the file
    written as ``hydroqft equivalent`` writes it, from three (5.9)-like members)."""
    from hydroqft.ident.equivalent import FamilyResult
    from hydroqft.ident.family_file import write_family_file

    fam = tmp_path / "fam"
    fam.mkdir()
    alphas = np.array([[0.8, 0.0, 17.0], [2.0, 0.01, 30.0], [4.0, 0.02, 44.0]])
    ff = fam / "position_family.toml"
    write_family_file(ff, FamilyResult("position", alphas, np.full(3, 99.0), [{}, {}, {}]))
    src = Path(load_design("position").path).read_text()
    head, _, rest = src.partition("[plant]")
    rest = rest.split("\n[", 1)[1]
    (fam / "d.toml").write_text(head + f'[plant]\nfile = "{ff.name}"\n\n[' + rest)
    h = serve(fam / "d.toml")
    try:
        out = h.session.save(controller_from_tf(get("G_5.20")), None,
                             tmp_path / "elsewhere" / "x.toml")
        assert analyze(out).source == "file"
    finally:
        h.stop()


# ------------------------------------------------------------------ HTTP API
def _req(h, method, path, body=None, headers=None, token=True, host=None):
    c = http.client.HTTPConnection("127.0.0.1", h.port, timeout=30)
    hd = {"Host": host or f"127.0.0.1:{h.port}"}
    if token:
        hd["X-Hydroqft-Token"] = h.token
    if body is not None and not isinstance(body, bytes):
        body = json.dumps(body).encode()
        hd["Content-Type"] = "application/json"
    hd.update(headers or {})
    c.request(method, path, body=body, headers=hd)
    r = c.getresponse()
    data = r.read()
    c.close()
    return r.status, data


def _one_line_error(data: bytes) -> str:
    obj = json.loads(data)
    assert set(obj) == {"error"}
    assert "\n" not in obj["error"] and "Traceback" not in obj["error"]
    return obj["error"]


def test_port_in_use_is_one_line(shaper):
    with pytest.raises(HydroqftError, match="--port"):
        serve("position", port=shaper.port)


def test_api_needs_the_token(shaper):
    st, data = _req(shaper, "GET", "/api/open", token=False)
    assert st == 403 and "token" in _one_line_error(data)
    st, _ = _req(shaper, "GET", "/api/open", headers={"X-Hydroqft-Token": "x" * 32},
                 token=False)
    assert st == 403
    st, _ = _req(shaper, "GET", "/", token=False)
    assert st == 403
    st, data = _req(shaper, "GET", f"/?token={shaper.token}", token=False)
    assert st == 200 and b"app.js" in data
    # the cookie set by the page is accepted
    c = http.client.HTTPConnection("127.0.0.1", shaper.port, timeout=30)
    c.request("GET", f"/?token={shaper.token}")
    r = c.getresponse()
    r.read()
    cookie = r.getheader("Set-Cookie").split(";")[0]
    assert "HttpOnly" in r.getheader("Set-Cookie")
    c.request("GET", "/static/app.js", headers={"Cookie": cookie})
    r = c.getresponse()
    assert r.status == 200 and b"hydroqft" in r.read()
    c.close()


def test_api_refuses_foreign_host_and_origin(shaper):
    st, data = _req(shaper, "GET", "/api/open", host="evil.example:80")
    assert st == 403 and "Host" in _one_line_error(data)
    st, _ = _req(shaper, "GET", "/api/open", host=f"attacker.test:{shaper.port}")
    assert st == 403
    st, data = _req(shaper, "GET", "/api/open", headers={"Origin": "http://evil.example"})
    assert st == 403 and "Origin" in _one_line_error(data)
    st, _ = _req(shaper, "GET", "/api/autoshape",
                 headers={"Origin": f"http://localhost:{shaper.port}"},
                 host=f"localhost:{shaper.port}")
    assert st == 200


def test_api_bad_requests_get_one_line_4xx(shaper):
    st, data = _req(shaper, "POST", "/api/evaluate", body=b"{not json",
                    headers={"Content-Type": "application/json"})
    assert st == 400 and _one_line_error(data).startswith("bad JSON")
    st, data = _req(shaper, "POST", "/api/evaluate", body=b"[1]",
                    headers={"Content-Type": "application/json"})
    assert st == 400
    big = b'{"G": "' + b"x" * (MAX_BODY + 1) + b'"}'
    st, data = _req(shaper, "POST", "/api/evaluate", body=big,
                    headers={"Content-Type": "application/json"})
    assert st == 413 and "limit" in _one_line_error(data)
    st, data = _req(shaper, "POST", "/api/evaluate", body={"G": {"gain": "a"}})
    assert st == 400 and "gain" in _one_line_error(data)
    st, data = _req(shaper, "POST", "/api/evaluate", body={"G": {"gain": 1}, "zzz": 1})
    assert st == 400 and "zzz" in _one_line_error(data)
    st, data = _req(shaper, "POST", "/api/rig", body={"G": {"gain": 1}, "scenario": "nope"})
    assert st == 400 and "scenario" in _one_line_error(data)
    st, data = _req(shaper, "POST", "/api/evaluate", body=b"G=1",
                    headers={"Content-Type": "text/plain"})
    assert st == 415
    assert _req(shaper, "GET", "/api/nothing")[0] == 404
    assert _req(shaper, "GET", "/static/../server.py")[0] == 404
    assert _req(shaper, "GET", "/api/evaluate")[0] == 405
    assert _req(shaper, "PUT", "/api/open", body={})[0] == 405
    st, data = _req(shaper, "OPTIONS", "/api/evaluate")
    assert st == 405 and _one_line_error(data)
    # a header line over the stdlib's limit: its refusal, as one-line JSON
    import socket

    with socket.create_connection(("127.0.0.1", shaper.port), timeout=10) as sock:
        sock.sendall(b"GET /api/open HTTP/1.1\r\nX-Long: " + b"a" * 70000 + b"\r\n\r\n")
        raw = b""
        while b"}" not in raw:
            chunk = sock.recv(65536)
            if not chunk:
                break
            raw += chunk
    head, _, body = raw.partition(b"\r\n\r\n")
    assert head.split()[1] == b"431" and b"application/json" in head
    _one_line_error(body)


def test_api_evaluate_is_analyze(shaper):
    G = controller_from_tf(get("G_4.54")).to_json()
    G["gain"] *= 1.3
    F = controller_from_tf(get("F_4.55")).to_json()
    st, data = _req(shaper, "POST", "/api/evaluate", body={"G": G, "F": F})
    assert st == 200
    out = json.loads(data)
    ref = analyze("force_nonlinear", controller_from_json(G).tf(), controller_from_json(F).tf())
    assert [s["worst_margin_db"] for s in out["verification"]["specs"]] == _margins(ref)
    assert out["verification"]["ok"] == ref.ok
    assert len(out["loop"]["markers"]) == 11


def test_cli_shape_prints_a_working_url(tmp_path, capsys, monkeypatch):
    """``qft shape`` in the process: the URL it prints answers with its token, the design
    and the save path while ``main`` waits in the server; a SIGTERM there (``Terminated``,
    what the handler raises) ends it with exit 143, one line and no traceback, and the
    port is freed.  The real signals of a separate process are tests/test_safety_
    processes.py's; the one ``python -m hydroqft`` start is tests/test_cli.py's.  On the
    cheaper position file of tests/design_support.py (its name stays ``position``)."""
    from design_support import small_position_file

    from hydroqft._safety import Terminated
    from hydroqft.cli import main
    from hydroqft.shaper.server import ShaperHandle

    seen = {}

    def wait(handle):               # instead of blocking until a signal: ask the server
        line = capsys.readouterr().out.strip().splitlines()[-1]
        assert "http://127.0.0.1:" in line and "token=" in line
        url = line.split()[-1]
        port = int(url.split(":")[2].split("/")[0])
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        c.request("GET", "/api/open", headers={"X-Hydroqft-Token": url.split("token=")[1]})
        r = c.getresponse()
        seen.update(status=r.status, body=json.loads(r.read()), port=port)
        c.close()
        raise Terminated()

    monkeypatch.setattr(ShaperHandle, "wait", wait)
    path = small_position_file(tmp_path)
    assert main(["qft", "shape", str(path), "--no-browser",
                 "--save", str(tmp_path / "x.toml")]) == 143
    assert seen["status"] == 200 and seen["body"]["design"]["name"] == "position"
    assert seen["body"]["save_path"] == str(tmp_path / "x.toml")
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == "hydroqft: terminated (SIGTERM); nothing half-written"
    with pytest.raises(OSError):        # stopped: nothing listens on the port any more
        http.client.HTTPConnection("127.0.0.1", seen["port"], timeout=5).connect()
    assert not (tmp_path / "x.toml").exists()


def test_cli_shape_bad_file_is_one_line(capsys):
    """In process (a separate process's start and exit are tests/test_cli.py's)."""
    from hydroqft.cli import main

    assert main(["qft", "shape", "nope.toml", "--no-browser"]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1].startswith("hydroqft: error:")
    assert "nope.toml" in err and "Traceback" not in err


def test_static_files_are_package_data():
    """pyproject's package-data ships every file of the page (``pip install .``)."""
    import fnmatch

    cfg = tomllib.loads((SRC.parent / "pyproject.toml").read_text())
    patterns = cfg["tool"]["setuptools"]["package-data"]["hydroqft"]
    static = sorted((SRC / "hydroqft" / "shaper" / "static").iterdir())
    assert {p.name for p in static} >= {"index.html", "app.js", "app.css"}
    for p in static:
        rel = p.relative_to(SRC / "hydroqft").as_posix()
        assert any(fnmatch.fnmatch(rel, pat) for pat in patterns), rel
    assert any(r.startswith("selenium>=") for r in cfg["project"]["optional-dependencies"]
               ["test"])


def test_page_loads_nothing_from_outside():
    """No URL to another host in the page's files (the browser test checks the requests)."""
    import re

    for name in ("index.html", "app.js", "app.css"):
        text = (SRC / "hydroqft" / "shaper" / "static" / name).read_text()
        urls = re.findall(r"(?:https?:)?//[A-Za-z0-9.-]+\.[A-Za-z]{2,}", text)
        assert [u for u in urls if u != "http://www.w3.org"] == [], (name, urls)   # SVG ns


# ------------------------------------------------------------------ more of the session
def test_design_file_own_controller_forms(tmp_path):
    """[controller] G as a library name or {num, den}: qft analyze verifies it (source
    "file") and gets the thesis pair's numbers for the thesis's G."""
    src = Path(load_design("force_nonlinear").path).read_text()
    thesis = analyze("force_nonlinear")
    G = get("G_4.54")
    for form in ('G = "G_4.54"', f"G = {{num = {G.num_coeffs.tolist()}, den = "
                 f"{G.den_coeffs.tolist()}}}"):
        text = src.replace('thesis = "G_4.54"', f'thesis = "G_4.54"\n{form}').replace(
            'thesis = "F_4.55"', 'thesis = "F_4.55"\nF = "F_4.55"')
        p = tmp_path / "own.toml"
        p.write_text(text)
        res = analyze(p)
        assert res.source == "file"
        assert _margins(res) == _margins(thesis)
    # the default without G stays the thesis pair
    assert analyze("force_nonlinear").source == "thesis"


def test_qft_shape_returns_at_once_and_stops():
    import hydroqft.qft as q

    h = q.shape("position")
    try:
        st, data = _req(h, "GET", "/api/open")
        assert st == 200 and json.loads(data)["design"]["n_plants"] == 108
        assert h.url.startswith(f"http://127.0.0.1:{h.port}/?token=")
        assert h.url in h._repr_html_()
    finally:
        h.stop()
    with pytest.raises(OSError):
        http.client.HTTPConnection("127.0.0.1", h.port, timeout=2).request("GET", "/")


def test_autoshape_meets_the_bounds_and_cancels():
    """The auto-shaped controller meets the session's bounds at every design frequency
    (checked with loop_check, apart from the shaper); a cancelled run stops early."""
    import time

    from hydroqft.qft.analysis import loop_check

    h = serve("position")
    try:
        s = h.session
        start = controller_from_tf(get("G_5.20"))
        s.start_autoshape(start, chunks=2, iterations=20)
        while s.job.state == "running":
            time.sleep(0.1)
        st = s.job.status()
        assert st["state"] == "done" and st["done"] == 2, st
        G = controller_from_json(st["result"]["controller"]).tf()
        m = loop_check(s.bounds, s.design.nominal.freqresp(s.design.omega) *
                       G.freqresp(s.design.omega))
        assert st["result"]["feasible"] == bool(np.all(m >= 0.0))
        assert st["result"]["feasible"], m
        assert abs(float(m.min()) - st["result"]["worst_bound_margin_db"]) < 1e-6
        s.start_autoshape(start, chunks=50, iterations=20)
        s.job.cancel()
        s.job.thread.join(timeout=60)
        st = s.job.status()
        assert st["state"] in ("cancelled", "done") and st["done"] < 50
        with pytest.raises(HydroqftError, match="notch"):
            s.start_autoshape(controller_from_json({"gain": 1.0, "elements": [
                {"kind": "notch", "wn": 50.0, "zeta_z": 0.1, "zeta_p": 0.7}]}))
    finally:
        h.stop()


def test_prefilter_rig_sweep_and_export(shaper, tmp_path):
    from hydroqft.controllers.c_export import discrete_coefficients
    from hydroqft.qft.prefilter import fit_prefilter, prefilter_band

    s = shaper.session
    d = s.design
    G = controller_from_tf(get("G_4.54"))
    F = controller_from_tf(get("F_4.55"))
    band = s.prefilter(G, F)
    w = np.array(band["omega"])
    ref = prefilter_band(d.family, G.tf(), d.tracking.Tu, d.tracking.Tl, s._band_omega())
    np.testing.assert_allclose(w, ref.omega, rtol=1e-4)
    assert abs(band["worst_margin_db"] - float(np.min(ref.margin_db(F.tf())))) < 1e-9
    fit = s.fit_prefilter(G)
    want = fit_prefilter(ref, structure=d.prefilter_structure)
    np.testing.assert_allclose(controller_from_json(fit["F"]).tf().freqresp(w),
                               want.F.freqresp(w), rtol=1e-9)
    # the rig: the scenario's own runs with the page's G/F in the force loop
    out = s.rig(G, F, "fig4.20")
    assert [r["label"] for r in out["runs"]] == ["k_e = 35 kN/m", "k_e = 100 kN/m"]
    assert all(0.3 < r["metrics"]["rise_time"] < 0.7 for r in out["runs"])
    sw = s.sweep(G, F, "fig4.20", samples=4)
    assert sw["samples"] == 4 and 0.0 <= sw["pass_rate"] <= 1.0 and sw["box"] == "4.2"
    with pytest.raises(HydroqftError, match="samples"):
        s.sweep(G, F, "fig4.20", samples=10**6)
    with pytest.raises(HydroqftError, match="position"):
        s.rig(G, F, "fig5.7")
    # C export: this loop's G discretized exactly as export_c does
    files = s.export_c(G, F, tmp_path / "c")
    assert sorted(Path(f).name for f in files) == ["example.c", "hqft_controllers.c",
                                                   "hqft_controllers.h"]
    b, _ = discrete_coefficients(G.tf(), 200.0)
    assert repr(float(b[0])) in (tmp_path / "c" / "hqft_controllers.c").read_text()
    (tmp_path / "afile").write_text("")
    with pytest.raises(HydroqftError, match="file"):
        s.export_c(G, F, tmp_path / "afile")


# ------------------------------------------------------------------ design through the rig
def test_rig_design_job_is_design_on_rig(monkeypatch, tmp_path):
    """The page's rig-design job (started over HTTP, tiny budget) keeps the same G/F, pass
    rate, worst case and message as design_on_rig called directly with its arguments; the
    editor JSON it returns is that controller.  On the cheaper position file of
    tests/design_support.py (served and passed to design_on_rig as the file, each loading
    it its own way); the LTI design of the two is made once when their problems are the
    same to the last coefficient (the memo there); the sweeps and worst-case searches run
    twice."""
    import time

    from design_support import memo_design, small_position_file

    from hydroqft.studies.rig_design import design_on_rig

    memo_design(monkeypatch)
    path = small_position_file(tmp_path)
    h = serve(path)
    try:
        assert json.loads(_req(h, "GET", "/api/rigdesign")[1]) == {"state": "idle"}
        st, data = _req(h, "POST", "/api/rigdesign",
                        body={"scenario": "fig5.7", "rounds": 1, "samples": 8, "seed": 0})
        assert st == 200 and json.loads(data)["state"] == "running"
        t0 = time.perf_counter()
        h.rig_design.job.thread.join(timeout=600)
        print(f"tiny rig design job: {time.perf_counter() - t0:.1f} s")
        st, data = _req(h, "GET", "/api/rigdesign")
        out = json.loads(data)
        assert st == 200 and out["state"] == "done", out
        assert (out["box"], out["done"], out["total"]) == ("5.1", 1, 1)
    finally:
        h.stop()
    ref = design_on_rig(path, "fig5.7", "5.1", rounds=1, samples=8, seed=0)
    job = h.rig_design.job.result
    for mine, theirs in ((job.controller, ref.controller), (job.prefilter, ref.prefilter)):
        np.testing.assert_allclose(mine.num_coeffs, theirs.num_coeffs, rtol=1e-12)
        np.testing.assert_allclose(mine.den_coeffs, theirs.den_coeffs, rtol=1e-12)
    for key, tf in (("G", ref.controller), ("F", ref.prefilter)):
        w = np.geomspace(0.1, 1e3, 50)
        np.testing.assert_allclose(controller_from_json(out["result"][key]).tf().freqresp(w),
                                   tf.freqresp(w), rtol=1e-9)
    r, q = out["rounds"][0], ref.rounds[0]
    assert r["pass_rate"] == q.pass_rate and r["samples"] == q.samples == 8
    assert r["worst_case_limit_ratio"] == q.worst_case.value
    assert r["mean_settling_time"] == q.mean_settling_time
    assert out["result"]["message"] == ref.message
    assert out["result"]["passed"] == ref.passed


def test_rig_design_job_cancels_and_validates(shaper, monkeypatch, tmp_path):
    """A cancel stops the job at the end of its round (a strict settling limit fails round
    1, so uncancelled it would go on to round 2); bad requests get a one-line 400.  On the
    cheaper position file, whose round-1 LTI design is the one the test above made, when
    it ran in this process (tests/design_support.py)."""
    from design_support import memo_design, small_position_file

    from hydroqft.sweep import PassSpec

    memo_design(monkeypatch)
    for body, word in (({"scenario": "nope"}, "scenario"),
                       ({"scenario": "table6.1"}, "fig4.20"),
                       ({"scenario": "fig5.7"}, "fig4.20"),
                       ({"scenario": 3}, "scenario"),
                       ({"rounds": 0}, "rounds"), ({"rounds": "2"}, "rounds"),
                       ({"samples": 10**6}, "samples"), ({"seed": -1}, "seed"),
                       ({"G": {"gain": 1}}, "'G'")):
        st, data = _req(shaper, "POST", "/api/rigdesign", body=body)
        assert st == 400 and word in _one_line_error(data), (body, data)
    assert shaper.rig_design.job is None
    assert _req(shaper, "GET", "/api/rigdesign/cancel")[0] == 405
    h = serve(small_position_file(tmp_path))
    try:
        run = h.rig_design
        run.start("fig5.7", rounds=3, samples=4, spec=PassSpec(settling_time=0.05))
        with pytest.raises(HydroqftError, match="already running"):
            run.start("fig5.7")
        st, data = _req(h, "POST", "/api/rigdesign/cancel", body={})
        assert st == 200
        run.job.thread.join(timeout=600)
        out = run.status()
        assert out["state"] == "cancelled" and out["done"] == 1, out
        assert out["result"] is None and not out["rounds"][0]["passed"]
    finally:
        h.stop()


def test_autoshape_message_is_the_verification_qft_analyze_gives():
    """The job's verdict is the page's verification of the result with the page's F (the
    same as ``qft analyze``: continuous and sampled loop), not the search's bound margin;
    checked against analyze() of the same G/F."""
    import time

    from hydroqft.qft.design import analyze
    from hydroqft.shaper.autoshape import verdict_line

    h = serve("position")
    try:
        s = h.session
        F = get("F_5.21")
        s.start_autoshape(controller_from_tf(get("G_5.20")), chunks=1, iterations=15,
                          Fc=controller_from_tf(F))
        while s.job.state == "running":
            time.sleep(0.1)
        res = s.job.status()["result"]
        G = controller_from_json(res["controller"]).tf()
        ref = analyze(s.design, G, F)
        ok = bool(ref.satisfied and (ref.sampled is None or ref.sampled.satisfied))
        assert res["passes"] is ok
        assert res["message"].startswith("meets every spec" if ok else "FAILS")
        assert res["search"].startswith(("feasible", "infeasible", "no ")) or res["search"]
        for c in ref.checks:                       # every failing spec is named
            if not c.satisfied:
                assert f"{c.name} {c.worst_margin_db:+.2f} dB" in res["message"]
        # verdict_line on a passing and a failing verification
        passing = analyze(s.design, get("G_5.20"), F)
        line = verdict_line(passing)[1]
        assert line.startswith(("meets", "FAILS"))
    finally:
        h.stop()
