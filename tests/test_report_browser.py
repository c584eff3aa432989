"""The reproduce report as a reader sees it: the session's quick run's ``report.html``
(tests/conftest.py, no run of its own) opened in headless Chromium (Selenium), and the
rendered verdict table, headline and controller tables checked against the run's result
objects (the SpecCheck objects, sweep metrics, contact runs and certificate; the kept and
the thesis's G/F by ``numpy.roots``), not against the strings the report was built from.

Skipped only where Chromium/chromedriver (or selenium) are missing *and* ``CI`` is not
set; under CI a missing browser fails (``.ci/run`` installs it).
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from browser_support import chrome, skip_module_without_browser  # noqa: E402

skip_module_without_browser()

#: the gain units the report prints, by mode (the prefilter's gain is dimensionless)
UNITS = {"force": "V/N", "position": "V/m"}


@pytest.fixture(scope="module")
def page(quick_reproduce):
    """The report of the session's quick run, loaded in headless Chromium."""
    code, out, _ = quick_reproduce
    assert code == 0
    with chrome(1200, 900) as driver:
        driver.get((out / "report.html").resolve().as_uri())
        yield driver


def _rendered_rows(driver, css: str) -> list[list[tuple[str, str]]]:
    """The rows of the table ``css`` as rendered: per cell (class of its span or "",
    visible text), the header row left out. One script call (fast)."""
    return [[(c[0], c[1]) for c in r] for r in driver.execute_script(
        "const t = document.querySelector(arguments[0]); if (!t) return null;"
        "return Array.from(t.querySelectorAll('tr')).slice(1).map(tr =>"
        " Array.from(tr.querySelectorAll('td')).map(td => {"
        "  const s = td.querySelector('span');"
        "  return [s && td.children.length === 1 ? s.className : '', td.innerText]; }));",
        css)]


def pct(x: float) -> str:
    return f"{100 * x:.0f} %" if abs(100 * x - round(100 * x)) < 1e-9 else f"{100 * x:.1f} %"


def _margin(c, violated: bool) -> tuple[float, float]:
    return ((c.worst_margin_db, c.worst_frequency) if violated else
            (c.informative_margin_db, c.binding_frequency))


def expected_lti(rep) -> tuple[str, str]:
    """A verification's cell from its SpecCheck objects (class, text)."""
    ver = rep.verification if hasattr(rep, "verification") else rep
    checks = ver.checks
    met = [c for c in checks if c.satisfied]
    bad = [c for c in checks if not c.satisfied]
    text = f"{len(met)}/{len(checks)} specs met"
    if bad:
        text += "; fails " + ", ".join(
            "{} {:+.2f} dB at {:.3g} rad/s".format(c.name, *_margin(c, True)) for c in bad)
    if met:
        c = min(met, key=lambda c: c.informative_margin_db)
        text += "; least margin {}{} {:+.2f} dB at {:.3g} rad/s".format(
            "of the rest " if bad else "", c.name, *_margin(c, False))
    rate = getattr(ver, "sample_rate", None)
    text += "; " + (f"sampled loop, {rate:g} Hz" if rate else "continuous loop")
    return ("ok" if rep.satisfied else "bad"), text


def _rows_by_check(rows):
    return {(r[0][1], r[1][1].split(" (")[0].split(":")[0]): (r[2], r[3]) for r in rows}


def test_verdict_table_cells_are_the_result_objects(page, quick_reproduce_result):
    """Each rendered cell of the verdict table, text and colour, recomputed from the run's
    result objects."""
    run = quick_reproduce_result.run
    rendered = _rendered_rows(page, "table.verdict")
    rows = _rows_by_check(rendered)
    rb = run.scenarios.robustness
    seen = 0
    for mode, sweep in (("force", "fig4.20"), ("position", "fig5.7")):
        d = run.qft.designs[mode]
        for check, pair in (("LTI specs over our family", (d.thesis_on_our_family, d.ours)),
                            ("LTI specs over the thesis's family",
                             (d.thesis_on_thesis_family, d.ours_on_thesis_family))):
            got = rows[(mode, check)]
            assert got == tuple(expected_lti(r) for r in pair), (mode, check)
            seen += 1
        for (cls, text), m in zip(rows[(mode, "nonlinear rig")],
                                  (rb.runs[sweep].thesis, rb.runs[sweep].ours), strict=True):
            n = rb.samples
            want = f"{pct(m.pass_rate)} pass ({round(m.pass_rate * n)}/{n} runs)"
            if m.worst_overshoot_percent is not None:
                want += f", worst overshoot {m.worst_overshoot_percent:.2g} %"
            assert (cls, text) == ("ok" if m.pass_rate >= 1.0 else "bad", want)
        seen += 1
    c = run.contact
    t61 = c.scenarios["table6.1"]
    for (cls, text), v in zip(rows[("contact", "Table 6.1 targets on the rig")],
                              ("thesis", "ours"), strict=True):
        steps = t61.targets[v]["steps"]
        assert text == f"{sum(bool(s['met']) for s in steps)}/{len(steps)} set-points reached"
        assert cls == ("ok" if all(s["met"] for s in steps) else "bad")
    for v, (cls, text), (fcls, ftext) in zip(
            ("thesis", "ours"), rows[("contact", "stable contact")],
            rows[("contact", "Filippov uniqueness at the switch")], strict=True):
        runs = [m for e in c.scenarios.values()
                for m in (e.thesis_runs if v == "thesis" else e.ours_runs or {}).values()]
        n = sum(int(m.get("rebounds") or 0) for m in runs)
        assert text.startswith(f"{n} rebound{'s' if n != 1 else ''} over {len(runs)} "
                               "contact runs"), text
        assert cls == ("ok" if n == 0 else "bad")
        ev = [e for m in runs for e in m.get("contact_events") or []]
        good = sum(bool(e["filippov_unique"]) for e in ev)
        assert ftext == f"holds at {good}/{len(ev)} switches"
        assert fcls == ("ok" if ev and good == len(ev) else "bad")
    (cls, text), (ocls, otext) = rows[("contact", "stability certificate of the switched "
                                       "loop")]
    cert = c.certificate.to_json()
    conf = cert["configured"]
    assert cls == ("ok" if cert["certified"] and conf["covered"] else "bad")
    assert ("does NOT cover" in text) == (not conf["covered"])
    assert f"the certificate needs {conf['certified_samples']}" in text
    assert (ocls, otext) == ("skip", "not computed in this run")
    poles = c.mode_poles
    for (cls, text), v in zip(rows[("contact", "sampled loops of both modes over our "
                                    "families")], ("thesis", "hydroqft"), strict=True):
        p = poles[v]
        ok = all(p[m]["all_stable"] for m in ("position", "force"))
        rho = max(float(p[m]["max_spectral_radius"]) for m in ("position", "force"))
        assert (cls, text) == ("ok" if ok else "bad",
                               f"{'all' if ok else 'NOT all'} stable, max spectral radius "
                               f"{rho:.3f}")
    # six rows per mode pair and the five contact rows checked above, nothing else
    assert seen == 6 and len(rendered) == seen + 5
    # every cell is coloured: green, red, or grey for "not computed"
    assert all(cell[0] in ("ok", "bad", "skip") for r in rendered for cell in r[2:])


def test_headline_names_every_red_cell(page, quick_reproduce_result):
    """The rendered headline counts each column's green cells and names every red one by
    mode and check, with what failed; no green cell is named."""
    from hydroqft.reproduce.verdict import verdict

    rows = verdict(quick_reproduce_result.run)
    rendered = _rendered_rows(page, "table.verdict")
    head = page.find_element("css selector", "p.headline").text
    assert [(r[0][1], r[1][1]) for r in rendered] == [(r.mode, r.check) for r in rows]
    ours, thesis = head.split("The thesis's G/F")
    assert ours.startswith("Ours (hydroqft's kept G/F)")
    for col, part in ((3, ours), (2, thesis)):
        done = [r for r in rendered if r[col][0] != "skip"]
        red = [(i, r) for i, r in enumerate(rendered) if r[col][0] == "bad"]
        assert f"passes {len(done) - len(red)} of {len(done)} checks" in part
        named = re.findall(r"(force|position|contact) ([^:;]+?): ", part)
        assert len(named) == len(red), (named, part)
        for i, _ in red:
            cell = rows[i].cells()["thesis" if col == 2 else "ours"]
            assert f"{rows[i].mode} {rows[i].short}: {cell.why}" in part
        skipped = len(rendered) - len(done)
        assert (f"({skipped} not computed in this run)" in part) == bool(skipped)


_CORNER = re.compile(r"^(pole|zero) ([\d.e+-]+) rad/s, (real|pair, damping ([\d.-]+))"
                     r"(, right half plane)?( \[(.*)\])?$")


def _parse_corners(text: str) -> tuple[int, list[tuple[float, float | None, bool]]]:
    """Origin count and (frequency, damping or None for real, flagged) per line."""
    origin, out = 0, []
    for line in text.splitlines():
        line = line.strip()
        if not line or line == "none":
            continue
        if " at 0 (" in line:
            origin += 1
            continue
        m = _CORNER.match(line)
        assert m, line
        out.append((float(m.group(2)), None if m.group(4) is None else float(m.group(4)),
                    m.group(6) is not None))
    return origin, out


def _expected_corners(coeffs) -> tuple[int, list[tuple[float, float | None]]]:
    r = np.roots(np.trim_zeros(np.asarray(coeffs, float), "f"))
    at0 = int(np.sum(np.abs(r) < 1e-9 * max(1.0, float(np.max(np.abs(r), initial=1.0)))))
    rest = [x for x in r if abs(x) >= 1e-9 * max(1.0, float(np.max(np.abs(r))))
            and x.imag >= -1e-9 * abs(x)]
    return at0, sorted((abs(x), None if abs(x.imag) <= 1e-9 * abs(x) else -x.real / abs(x))
                       for x in rest)


def _normalized_gain(num, den) -> float:
    """lim s->0 of s^k G(s) for the k that makes it finite: the last non-zero
    coefficients' ratio."""
    b = np.trim_zeros(np.asarray(num, float), "b")
    a = np.trim_zeros(np.asarray(den, float), "b")
    return float(b[-1] / a[-1])


def test_controller_tables_are_the_controllers_roots(page, quick_reproduce_result):
    """Each mode's controller table: gain (with its unit), zeros and poles (frequency and
    damping) of the thesis's and the kept G and F, against numpy.roots of their
    coefficients; the flag only on a corner within 0.1 % of a limit the row checked."""
    from hydroqft.controllers.library import get

    run = quick_reproduce_result.run
    tables = page.find_elements("css selector", "table.controllers")
    assert len(tables) == 2
    for mode, table in zip(("force", "position"), tables, strict=True):
        head = table.find_element("xpath", "preceding::h3[1]").text
        assert head.startswith(mode), head
        kept = run.qft.designs[mode].rig.design
        tg, tf = run.qft.coefficients[mode].thesis_names
        want = {f"thesis G {tg}": get(tg), "hydroqft G (kept)": kept.controller,
                f"thesis F {tf}": get(tf), "hydroqft F (kept)": kept.prefilter}
        rows = page.execute_script(
            "return Array.from(arguments[0].querySelectorAll('tr')).slice(1).map(tr =>"
            " Array.from(tr.querySelectorAll('td')).map(td => td.innerText));", table)
        assert [r[0] for r in rows] == list(want)
        for (name, gain, zeros, poles, checked), tfn in zip(rows, want.values(),
                                                            strict=True):
            num = np.asarray(tfn.num[0][0], float)
            den = np.asarray(tfn.den[0][0], float)
            value, unit = gain.split(" ", 1)
            assert unit == (UNITS[mode] if " G" in name else "(dimensionless)"), (name, gain)
            np.testing.assert_allclose(float(value), _normalized_gain(num, den), rtol=1e-5)
            limits = [float(x) for x in re.findall(r" ([\d.e+]+)(?:,|$)", checked)]
            for cell, coeffs in ((zeros, num), (poles, den)):
                n0, got = _parse_corners(cell)
                e0, exp = _expected_corners(coeffs)
                assert n0 == e0 and len(got) == len(exp), (name, cell, exp)
                for (w, zeta, flagged), (ew, ez) in zip(got, exp, strict=True):
                    np.testing.assert_allclose(w, ew, rtol=1e-5)
                    assert (zeta is None) == (ez is None), (name, cell)
                    if ez is not None:
                        assert abs(zeta - ez) <= 6e-4
                    on_limit = any(abs(ew / lim - 1) <= 1e-3 for lim in limits)
                    assert flagged == on_limit or (flagged and any(ew > lim for lim in
                                                                   limits)), (name, w)


def test_page_has_no_console_errors(page):
    errors = [e for e in page.get_log("browser") if e.get("level") == "SEVERE"]
    assert not errors, errors[:3]
