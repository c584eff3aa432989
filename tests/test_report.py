"""The reproduce report states its verdict: one --quick run (shared, tests/conftest.py), the HTML
parsed (html.parser) and checked against summary.json and independent references."""

from __future__ import annotations

import hashlib
import html
import re
from html.parser import HTMLParser

import numpy as np
import pytest


class Page(HTMLParser):
    """Tables (rows of cell texts), headings, paragraphs by class, figure captions and
    image payloads of a report, in document order."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tables: list[list[list[str]]] = []
        self.order: list[tuple[str, str]] = []     # ("h2", text) / ("table", index)
        self.paragraphs: dict[str, list[str]] = {}
        self.captions: list[str] = []
        self.images: list[str] = []
        self.text: list[str] = []
        self._cell: list[str] | None = None
        self._row: list[str] | None = None
        self._grab: tuple[str, list[str]] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self.tables.append([])
            self.order.append(("table", str(len(self.tables) - 1)))
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []
        elif tag in ("h2", "figcaption") or (tag == "p" and a.get("class")):
            self._grab = (tag if tag != "p" else f"p.{a['class']}", [])
        elif tag == "img":
            self.images.append(a.get("src", ""))
        elif tag == "br" and self._cell is not None:
            self._cell.append("\n")

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[-1].append(self._row)
            self._row = None
        elif self._grab is not None and tag in ("h2", "figcaption", "p"):
            kind, parts = self._grab
            text = "".join(parts).strip()
            if kind == "h2":
                self.order.append(("h2", text))
            elif kind == "figcaption":
                self.captions.append(text)
            else:
                self.paragraphs.setdefault(kind[2:], []).append(text)
            self._grab = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)
        if self._grab is not None:
            self._grab[1].append(data)


@pytest.fixture(scope="module")
def quick_run(quick_reproduce):
    code, out, summary = quick_reproduce      # tests/conftest.py: one run for the session
    assert code == 0
    raw = (out / "report.html").read_text()
    page = Page()
    page.feed(raw)
    return out, summary, raw, page


def table_after(page: Page, heading: str, k: int = 0) -> list[list[str]]:
    """The k-th table after the h2 ``heading``."""
    seen, n = False, 0
    for kind, v in page.order:
        if kind == "h2":
            seen = v == heading
        elif seen:
            if n == k:
                return page.tables[int(v)]
            n += 1
    raise AssertionError(f"no table {k} under {heading}")


def pct(x):
    return f"{100 * x:.0f} %" if abs(100 * x - round(100 * x)) < 1e-9 else f"{100 * x:.1f} %"


def verdict_cells(raw: str) -> list[list[tuple[str, str]]]:
    """The verdict table's rows as (class, text) per cell (mode and check: class "")."""
    table = raw.split('<table class="verdict">')[1].split("</table>")[0]
    rows = []
    for tr in re.findall(r"<tr>(.*?)</tr>", table)[1:]:
        cells = []
        for td in re.findall(r"<td>(.*?)</td>", tr):
            m = re.fullmatch(r'<span class="(\w+)">(.*)</span>', td)
            cells.append((m.group(1), html.unescape(m.group(2))) if m else
                         ("", html.unescape(td)))
        rows.append(cells)
    return rows


def expected_lti(rep) -> tuple[str, str]:
    """A verification's cell, from its SpecCheck objects: specs met, each failing spec's
    worst margin and frequency, the least informative margin of the met ones, the loop."""
    checks = rep.verification.checks if hasattr(rep, "verification") else rep.checks
    met = [c for c in checks if c.satisfied]
    bad = [c for c in checks if not c.satisfied]
    text = f"{len(met)}/{len(checks)} specs met"
    if bad:
        text += "; fails " + ", ".join(f"{c.name} {c.worst_margin_db:+.2f} dB at "
                                       f"{c.worst_frequency:.3g} rad/s" for c in bad)
    if met:
        c = min(met, key=lambda c: c.informative_margin_db)
        text += (f"; least margin {'of the rest ' if bad else ''}{c.name} "
                 f"{c.informative_margin_db:+.2f} dB at {c.binding_frequency:.3g} rad/s")
    rate = getattr(rep, "sample_rate", None) or getattr(
        getattr(rep, "verification", None), "sample_rate", None)
    text += "; " + (f"sampled loop, {rate:g} Hz" if rate else "continuous loop")
    return ("ok" if rep.satisfied else "bad"), text


def test_verdict_cells_come_from_the_result_objects(quick_run, quick_reproduce_result):
    """Every verdict cell against the run's result objects (not the summary's strings)."""
    _, _, raw, page = quick_run
    run = quick_reproduce_result.run
    assert page.order[0] == ("h2", "Verdict") and page.order[1] == ("table", "0")
    head = page.tables[0][0]
    assert head[:2] == ["mode", "check"] and head[2].startswith("thesis G/F")
    assert head[3].startswith("hydroqft kept G/F")
    rows = {(r[0][1], r[1][1].split(" (")[0].split(":")[0]): (r[2], r[3])
            for r in verdict_cells(raw)}
    rb = run.scenarios.robustness
    for mode, sweep, box in (("force", "fig4.20", "4.2"), ("position", "fig5.7", "5.1")):
        d = run.qft.designs[mode]
        kept = d.rig.design                  # the round the design loop kept
        thesis, ours = rows[(mode, "LTI specs over our family")]
        assert thesis == expected_lti(d.thesis_on_our_family)
        assert ours == expected_lti(d.ours)
        thesis, ours = rows[(mode, "LTI specs over the thesis's family")]
        assert thesis == expected_lti(d.thesis_on_thesis_family)
        assert ours == expected_lti(d.ours_on_thesis_family)
        # the same kept G/F as over our family, not a separate design
        for a, b in ((d.ours_on_thesis_family.controller, kept.controller),
                     (d.ours_on_thesis_family.prefilter, kept.prefilter),
                     (d.ours.controller, kept.controller)):
            np.testing.assert_allclose(np.asarray(a.num[0][0], float),
                                       np.asarray(b.num[0][0], float), rtol=1e-12)
            np.testing.assert_allclose(np.asarray(a.den[0][0], float),
                                       np.asarray(b.den[0][0], float), rtol=1e-12)
        thesis, ours = rows[(mode, "nonlinear rig")]
        for (cls, cell), m in ((thesis, rb.runs[sweep].thesis), (ours, rb.runs[sweep].ours)):
            n = rb.samples
            assert cell.startswith(f"{pct(m.pass_rate)} pass ({round(m.pass_rate * n)}/{n} "
                                   "runs)"), cell
            assert cls == ("ok" if m.pass_rate == 1.0 else "bad")
        assert any(r[1][1].startswith(f"nonlinear rig: {sweep} over box {box}")
                   for r in verdict_cells(raw))
    t61 = run.contact.scenarios["table6.1"]
    for (cls, cell), v in zip(rows[("contact", "Table 6.1 targets on the rig")],
                              ("thesis", "ours"), strict=True):
        steps = t61.targets[v]["steps"]
        assert cell == f"{sum(x['met'] for x in steps)}/{len(steps)} set-points reached"
        assert cls == ("ok" if t61.targets[v]["all_met"] else "bad")
    for (cls, cell), v in zip(rows[("contact", "stable contact")], ("thesis", "ours"),
                              strict=True):
        runs = [m for e in run.contact.scenarios.values()
                for m in (e.thesis_runs if v == "thesis" else e.ours_runs).values()]
        n = sum(int(m.get("rebounds") or 0) for m in runs)
        assert cell.startswith(f"{n} rebound{'s' if n != 1 else ''} over {len(runs)} "
                               "contact runs"), cell
        assert cls == ("ok" if n == 0 else "bad")
    cert = run.contact.certificate.to_json()
    (cls, cell), (ocls, _) = rows[("contact", "stability certificate of the switched loop")]
    covered = cert["configured"]["covered"]
    assert cls == ("ok" if cert["certified"] and covered else "bad") and ocls == "skip"
    assert ("does NOT cover" in cell) == (not covered)
    assert f"the certificate needs {cert['configured']['certified_samples']}" in cell


def test_headline_is_the_verdict_table_in_words(quick_run, quick_reproduce_result):
    """The headline counts each column's green cells and names every red one."""
    from hydroqft.reproduce.verdict import verdict

    _, _, raw, page = quick_run
    (head,) = page.paragraphs["headline"]
    cells = verdict_cells(raw)
    rows = verdict(quick_reproduce_result.run)
    assert [(r[0][1], r[1][1]) for r in cells] == [(r.mode, r.check) for r in rows]
    for col, name in ((3, "Ours (hydroqft's kept G/F)"),
                      (2, "The thesis's G/F")):
        done = [r for r in cells if r[col][0] != "skip"]
        red = [i for i, r in enumerate(cells) if r[col][0] == "bad"]
        assert f"{name} passes {len(done) - len(red)} of {len(done)} checks" in head
        part = head.split(name)[1]
        for i in red:                                     # every red cell, by mode and check
            row = rows[i]
            assert f"{row.mode} {row.short}: " in part, (row.check, part)
    assert "miss" not in head and "up to -" not in head    # no double negatives


def test_no_escaped_markup_in_the_text(quick_run):
    _, _, raw, page = quick_run
    body = raw.split("<body>")[1]
    assert not re.search(r"&lt;/?[A-Za-z]", body)     # no tag escaped into the text
    text = "".join(page.text)
    assert "<span" not in text and "</" not in text
    for escaped in ("&#", "&amp;", "&lt;", "&gt;", "&quot;"):   # escaped twice
        assert escaped not in text, escaped
    assert re.search(r'bumpless <span class="(ok|bad)">(yes|no)</span>', raw)


def test_each_figure_appears_once_and_fig_2_4_is_there(quick_run):
    out, s, _, page = quick_run
    digests = [hashlib.sha256(src.encode()).hexdigest() for src in page.images]
    assert len(digests) == len(set(digests)), "a figure appears twice"
    assert len(page.captions) == len(set(page.captions))
    for name in ("table6.1", "fig6.2", "fig6.3"):
        assert sum(c.startswith(f"{name}:") for c in page.captions) == 1, name
    ch = s["characterization"]
    assert any("Fig. 2.4" in c for c in page.captions)
    assert (out / ch["plot"]).is_file()
    u, v = np.array(ch["steady_velocity"]).T
    assert len(u) == 18
    # dead-band +-0.05 V: the smallest inputs move little; the largest move fast, in sign
    assert v[np.argmax(u)] > 0.05 and v[np.argmin(u)] < -0.05
    big = np.abs(u) >= 0.5
    assert np.all(np.sign(v[big]) == np.sign(u[big]))
    assert np.all(np.diff(v[np.argsort(u)][big[np.argsort(u)]]) > 0)   # monotone in u


UNITS = {"force-experiment": ["N/(V s^2)", "rad/s", "rad/s"],
         "force": ["N/(V s^2)", "rad/s", "rad/s"],
         "position": ["m/(V s^2)", "rad/s", "rad/s"],
         "position-experiment": ["m/(V s^2)", "rad/s", "rad/s"],
         "force-disturbance": ["1/s^2", "1/s", "1/s^2"],
         "position-disturbance": ["m/(N s^2)", "1/s", "1/s^2"]}


def test_alpha_rows_carry_units(quick_run):
    _, _, _, page = quick_run
    fam = table_after(page, "Families")
    assert fam[0][:2] == ["family", "coefficient [unit]"]
    seen = 0
    for r in fam[1:]:
        m = re.fullmatch(r"alpha_(\d) \[(.+)\]", r[1])
        assert m, r
        assert m.group(2) == UNITS[r[0]][int(m.group(1)) - 1], r
        seen += 1
    assert seen == 18
    # the experimental position family says what it is compared with
    pos = [r for r in fam[1:] if r[0] == "position-experiment"]
    assert all("(5.9) model-based" in r[4] and "no position-experiment family" in r[4]
               for r in pos)
    cmp_ = table_after(page, "Thesis vs hydroqft")
    unit = cmp_[0].index("unit")
    for r in cmp_[1:]:
        if "alpha_" in r[1]:
            assert r[unit] in {"N/(V s^2)", "m/(V s^2)", "rad/s", "1/s", "1/s^2",
                               "m/(N s^2)"}, r


def test_thesis_rows_compare_like_with_like(quick_run):
    _, s, _, page = quick_run
    rows = {r["ref"]: r for r in s["thesis_vs_hydroqft"]}
    for ref, mode in (("(4.54)/(4.55)", "force"), ("(5.20)/(5.21)", "position")):
        r = rows[ref]
        # the thesis's claim for its pair against our verification of that same pair
        assert r["key"] == f"qft.{mode}.thesis_on_thesis_family.satisfied"
        assert r["hydroqft"] is s["qft"][mode]["thesis_on_thesis_family"]["satisfied"]
        assert r["hydroqft"] is False and r["thesis"] is True
        # our design over our family in the clearly labelled designed column
        assert r["alt_key"] == f"qft.{mode}.ours.satisfied"
        assert r["hydroqft_designed"] is s["qft"][mode]["ours"]["satisfied"]
        assert "thesis" in r["quantity"] and "our G/F over our family" in r["quantity"]
    table = table_after(page, "Thesis vs hydroqft")
    head = table[0]
    assert "compares" in head and "why ours differs" in head
    cmp_i, why_i = head.index("compares"), head.index("why ours differs")
    for r in table[1:]:
        assert r[cmp_i], r                     # every row says what it compares
        if r[0] == "(4.54)/(4.55)":
            assert "verification of that G/F over the thesis's family" in r[cmp_i]
            specs = s["qft"]["force"]["thesis_on_thesis_family"]["specs"]
            worst = min(specs, key=lambda x: x["worst_margin_db"])
            assert f"{worst['name']} {worst['worst_margin_db']:+.1f} dB" in r[why_i]


def test_explanations_sit_next_to_their_numbers(quick_run):
    from scipy import signal

    _, s, _, page = quick_run
    table = table_after(page, "Thesis vs hydroqft")
    why = table[0].index("why ours differs")
    by_ref = {}
    for r in table[1:]:
        by_ref.setdefault(r[0], []).append(r)
    # Fig. 5.8: the prefiltered 30 mm step through F (5.21), independently by scipy
    f = signal.lti([1 / 65, 1], np.polymul([1 / 3.8, 1], [1 / 25, 1]))
    t = np.linspace(0, 2, 20001)
    _, y = signal.step(f, T=t)
    v_ref = np.max(np.gradient(0.03 * y, t))
    (row,) = by_ref["Fig. 5.8"]
    peak = s["scenarios"]["fig5.7"]["thesis"]["peak_velocity"]
    assert f"ours {100 * (peak / 0.075 - 1):+.0f} %" in row[why]
    assert f"peaks at {v_ref:.3g} m/s" in row[why]
    # disturbance alpha_3: the measured ratio to the thesis's range
    lo, hi = s["families"]["force-disturbance"]["ranges"]["alpha_3"]
    (row,) = [r for r in by_ref["(4.53)"] if "alpha_3" in r[1]]
    r1, r2 = sorted((lo / 8.7e3, hi / 27.2e3))
    assert f"ours {r1:.0f}x-{r2:.0f}x the thesis's" in row[why]
    # force_linear: the measured violation and the reason, next to its rows
    specs = s["qft"]["force_linear"]["thesis_on_thesis_family"]["specs"]
    worst = min(specs, key=lambda x: x["worst_margin_db"])
    notes = page.paragraphs["note"]
    (fl,) = [n for n in notes if n.startswith("Not met")]
    assert f"worst violation {worst['worst_margin_db']:+.1f} dB ({worst['name']} spec" in fl
    assert "resonance" in fl


def test_rig_rounds_table_names_each_rounds_family(quick_run):
    """The design loop's table: one row per round of summary.json, with the family the
    round designed over and the plants identified and surveyed."""
    _, s, _, page = quick_run
    tables = [t for t in page.tables if t and t[0][:3] == ["round", "family", "plants"]]
    assert len(tables) == 2                            # force, position
    for t, mode in zip(tables, ("force", "position"), strict=True):
        assert t[0][-2:] == ["plants identified", "plants surveyed"]
        rounds = s["qft"][mode]["rig"]["rounds"]
        assert [r[:3] for r in t[1:]] == [[str(q["round"]), q["family_source"],
                                           str(q["family_size"])] for q in rounds]
        assert [r[-2:] for r in t[1:]] == [[str(q["identified"]), str(q["surveyed"])]
                                           for q in rounds]


def test_csv_has_the_html_rows_units_and_columns(quick_run):
    import csv

    out, s, _, page = quick_run
    with open(out / "thesis_vs_hydroqft.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    table = table_after(page, "Thesis vs hydroqft")
    head = table[0]
    assert len(rows) == len(table) - 1 == len(s["thesis_vs_hydroqft"])
    for r, h in zip(rows, table[1:], strict=True):
        assert (r["ref"], r["quantity"]) == (h[0], h[1])
        assert r["unit"] and r["unit"] == h[head.index("unit")], r      # a unit on every row
        assert r["compares"] == h[head.index("compares")]
        assert r["why_ours_differs"] == h[head.index("why ours differs")]
    units = {r["quantity"]: r["unit"] for r in rows}
    assert units["force controller pole pair zeta"] == "1"
    assert units["stable contact: rebounds"] == "count"
    assert units["Filippov uniqueness at every switch (xdot > xdot_d)"] == "true/false"
    assert units["force family (model-based) alpha_1"] == "N/(V s^2)"


def test_steady_state_error_columns_keep_n_and_mm_apart(quick_run, quick_reproduce_result):
    _, _, _, page = quick_run
    table = next(t for t in page.tables if t and "steady-state error [N]" in t[0])
    head = table[0]
    i_n, i_mm = head.index("steady-state error [N]"), head.index("steady-state error [mm]")
    sc = quick_reproduce_result.run.scenarios.scenarios
    for r in table[1:]:
        m = sc[r[0]].thesis if r[2] == "thesis G/F" else sc[r[0]].ours
        if r[1] == "force":
            assert float(r[i_n]) == pytest.approx(m["steady_state_error"], rel=1e-3)
            assert r[i_mm] == "\u2013"
        elif r[1] == "position":
            assert float(r[i_mm]) == pytest.approx(1e3 * m["steady_state_error"], rel=1e-3)
            assert r[i_n] == "\u2013"
        else:            # a schedule: its force steps in N, its position steps in mm
            steps = m["steps"]
            f = max((x["final_error"] for x in steps if x["controlled"] == "force"), key=abs)
            x = max((x["final_error"] for x in steps if x["controlled"] == "position"),
                    key=abs)
            assert float(r[i_n]) == pytest.approx(f, rel=1e-3)
            assert float(r[i_mm]) == pytest.approx(1e3 * x, rel=1e-3)
