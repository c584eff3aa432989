"""The self-contained HTML report of ``hydroqft reproduce`` (inline CSS, PNGs as base64
data URIs, no external resources: it opens offline), rendered from the run's typed step
results (:class:`~hydroqft.reproduce.steps.RunSummary`)."""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hydroqft._io import atomic_write_text
from hydroqft.reproduce.corner_table import GAIN_UNITS, controller_table
from hydroqft.reproduce.scenarios import LINEAR_DESIGN_FIGURES, LINEAR_DESIGN_NOTE
from hydroqft.reproduce.steps import RunSummary
from hydroqft.reproduce.thesis import THESIS_VALUES
from hydroqft.reproduce.verdict import (
    VerdictCell,
    VerdictRow,
    headline_sentence,
    verdict,
)

__all__ = ["SECTIONS", "USER_RIG_SECTION", "VerdictCell", "VerdictRow", "headline_sentence",
           "render", "sections", "verdict", "write_report"]

#: section headings, in order (the tests check each is present)
SECTIONS = ("Verdict", "Steps", "Families", "QFT designs", "Scenarios", "Contact task",
            "Thesis vs hydroqft", "Calibrated thesis rig")
#: the last section of a run on a config file's rig: its parameters, not the thesis rig's
USER_RIG_SECTION = "Your actuator"

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:2em auto;
max-width:1100px;color:#222;line-height:1.4;padding:0 1em}
h1{font-size:1.6em}h2{border-bottom:2px solid #ccc;padding-bottom:.2em;margin-top:2em}
h3{margin-top:1.4em}table{border-collapse:collapse;margin:.6em 0;font-size:.85em}
th,td{border:1px solid #ccc;padding:.25em .55em;text-align:left;vertical-align:top}
th{background:#f2f2f2}td.num{text-align:right;font-family:ui-monospace,monospace}
.ok{color:#1a7f37;font-weight:600}.bad{color:#c62828;font-weight:600}
.skip{color:#8a6d00;font-weight:600}code{font-size:.9em}img{max-width:100%;height:auto}
.note{color:#555;font-size:.9em}.figs{display:flex;flex-wrap:wrap;gap:1em}
.figs figure{margin:0;flex:1 1 480px}figcaption{font-size:.8em;color:#555}
.wide figure{flex:1 1 100%;max-width:760px}
.headline{font-size:1.15em;font-weight:600;background:#f6f8fa;border-left:4px solid #0969da;
padding:.5em .8em}table.verdict{font-size:.95em}
"""


def _e(x: Any) -> str:
    return html.escape(str(x))


def _fmt(v: Any) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, bool):
        return '<span class="ok">yes</span>' if v else '<span class="bad">no</span>'
    if isinstance(v, float):
        return _e(f"{v:.4g}")
    if isinstance(v, list) and len(v) <= 4 and all(isinstance(x, int | float) for x in v):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return _e(v)


def _status(s: str) -> str:
    cls = {"ok": "ok", "failed": "bad", "skipped": "skip", "pending": "skip"}.get(s, "skip")
    return f'<span class="{cls}">{_e(s)}</span>'


def _table(header: list[str], rows: list[list[Any]], raw: bool = False) -> str:
    h = "".join(f"<th>{_e(c)}</th>" for c in header)
    body = []
    for r in rows:
        cells = []
        for c in r:
            text = c if raw and isinstance(c, str) and c.startswith("<") else _fmt(c)
            cls = ' class="num"' if isinstance(c, int | float) and not isinstance(c, bool) \
                else ""
            cells.append(f"<td{cls}>{text}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{h}</tr>{''.join(body)}</table>"


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %" if abs(100 * x - round(100 * x)) < 1e-9 else f"{100 * x:.1f} %"


def _rig_rate_hz(run: RunSummary) -> float:
    """The run's sample rate, Hz: the user's rig file's ``f_samp`` (the actuator
    section's rows), else the built-in actuator's."""
    for row in (run.actuator or {}).get("parameters", ()):
        if row["symbol"] == "f_samp":
            return float(row["value"])
    from hydroqft.params.actuator import ActuatorParameters

    return float(ActuatorParameters.default().sample_rate)


def _verdict(run: RunSummary) -> str:
    rows = verdict(run)
    head = headline_sentence(run)
    if not rows:
        return '<p class="skip">No verdict: the QFT and rig steps did not run.</p>'
    body = []
    for r in rows:
        body.append(f"<tr><td>{_e(r.mode)}</td><td>{_e(r.check)}</td><td>{r.thesis.html()}"
                    f"</td><td>{r.ours.html()}</td></tr>")
    table = ('<table class="verdict"><tr><th>mode</th><th>check</th>'
             "<th>thesis G/F ((4.54)/(4.55), (5.20)/(5.21))</th>"
             "<th>hydroqft kept G/F (the round the design loop through the rig kept; the "
             "same G/F in every row)</th></tr>" + "".join(body) + "</table>")
    note = ('<p class="note">LTI specs: every closed-loop spec checked for every plant of the '
            "family on a dense frequency grid, on the loop each cell names (a sampled "
            f"design at the rig's f_samp, {_rig_rate_hz(run):g} Hz: Tustin G and F, "
            "zero-order-hold plant, up to the Nyquist frequency), for the thesis's pairs as "
            "for ours. Margins in dB (negative = violated) at the frequency named: a "
            "violated spec's worst margin; a met spec's informative margin, the least over "
            "the frequencies where the margin says something about the loop (for tracking "
            "where |Tu|/|Tl| is at least 1 dB, not the structural 0 dB near DC where |Tu| = "
            "|Tl|; docs/qft.md). Nonlinear rig: the share of the robustness sweep's runs "
            'that pass every check (details under <a href="#scenarios">Scenarios</a>). '
            "Contact: every contact run of the Ch. 6 scenarios.</p>")
    return (f'<p class="headline">{_e(head)}</p>' if head else "") + table + note


def _img(out: Path, rel: str | None, caption: str = "") -> str:
    if not rel:
        return ""
    p = out / rel
    if not p.is_file():
        return f'<p class="note">(figure {_e(rel)} missing)</p>'
    data = base64.b64encode(p.read_bytes()).decode("ascii")
    return (f'<figure><img alt="{_e(caption or rel)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_e(caption or rel)}</figcaption></figure>")


def _pending(run: RunSummary, step: str) -> str | None:
    st = next((s for s in run.steps if s.name == step), None)
    if st is None or st.status == "ok":
        return None
    why = f": {st.error}" if st.error else ""
    return f'<p class="bad">Step {st.index} ({_e(st.title)}) {_e(st.status)}{_e(why)}.</p>'


def _steps(run: RunSummary) -> str:
    rows = []
    for s in run.steps:
        skipped = "; ".join(f"{k['item']}: {k['reason']}" for k in s.skipped)
        rows.append([s.index, s.title, _status(s.status),
                     None if s.seconds is None else round(s.seconds, 1),
                     s.error or skipped or ""])
    return _table(["#", "step", "status", "time [s]", "error / skipped items"], rows, raw=True)


def _family_notes() -> dict[tuple[str, str], Any]:
    """(family kind, coefficient) -> its row of the thesis table."""
    return {row.family_range: row for row in THESIS_VALUES if row.family_range is not None}


def _families(out: Path, run: RunSummary) -> str:
    if run.families is None or not run.families.families:
        return _pending(run, "families") or ""
    rows, figs = [], []
    notes = _family_notes()
    for kind, f in run.families.families.items():
        thesis = f.thesis_ranges or {}
        if f.family is None:
            rows.append([kind, "", "", _status(f.status), f.reason, ""])
            continue
        worst = float(f.family.fit_percent.min())
        for coef, rng in f.family.ranges().items():
            row = notes.get((kind, coef))
            base = notes.get((kind.split("-")[0], coef))
            if row is not None:
                src = f"{row.ref}"
                why = row.note(run) if row.note is not None else None
            else:      # no row of its own: compared with the same mode's model-based ranges
                src = (f"{base.ref} model-based: the thesis has no {kind} family"
                       if base is not None else "")
                why = None
            unit = row.shown_unit if row is not None else (
                base.shown_unit if base is not None else "")
            rows.append([kind, f"{coef} [{unit}]", _fmt(rng), _fmt(thesis.get(coef)), src,
                         f"{len(f.family.alphas)} models, worst fit {worst:.1f} %"
                         + (f"; {why}" if why else "")])
        figs.append(_img(out, f"families/{kind}_bode.png", f"Bode plot, {kind} family"))
    form = ('<p class="note">Tracking families: alpha_1/((s + alpha_2)(s + alpha_3)) from valve '
            "voltage to force or position; disturbance families: alpha_1/(s^2 + alpha_2 s + "
            "alpha_3) from the disturbance force.</p>")
    return (form + _table(["family", "coefficient [unit]", "hydroqft range", "thesis range",
                           "thesis source", "note"], rows, raw=True)
            + f'<div class="figs">{"".join(figs)}</div>')


def _spec_rows(rep: Mapping[str, Any] | None) -> str:
    if not rep:
        return "&ndash;"
    parts = []
    for s in rep.get("specs") or []:
        m = s.get("worst_margin_db")
        parts.append(f"{_e(s['name'])}: {'ok' if s['satisfied'] else 'VIOLATED'} "
                     f"({'&ndash;' if m is None else f'{m:+.3g} dB'})")
    return "<span>" + "<br>".join(parts) + "</span>"


_QFT_LABELS = {"ours": "hydroqft design over our family",
               "ours_as_designed": "hydroqft design over the family of its rig-loop round "
                                   "(the margins it asked for)",
               "thesis_on_our_family": "thesis G/F over our family",
               "thesis_on_thesis_family": "thesis G/F over the thesis family",
               "ours_on_thesis_family": "hydroqft design over the thesis family"}


def _qft(out: Path, run: RunSummary) -> str:
    if run.qft is None or not run.qft.designs:
        return _pending(run, "qft") or ""
    parts = []
    if run.qft.controllers_file is not None:
        parts.append(f'<p class="note">No design: the controllers of '
                     f"<code>{_e(run.qft.controllers_file)}</code> (reproduce --controllers) "
                     "run the scenarios, sweeps and contact task in place of hydroqft's "
                     "designs; the rows &ldquo;hydroqft design&rdquo; below are that file's "
                     "G/F, verified over our family.</p>")
    for mode, entry in run.qft.designs.items():
        parts.append(f"<h3>{_e(mode)} ({_e(entry.design_file)})</h3>")
        if entry.disturbance_family:
            parts.append(f'<p class="note">disturbance family: '
                         f"{_e(entry.disturbance_family)}</p>")
        rows = []
        for v, report in entry.reports().items():
            rep = report.to_json()
            g = (rep.get("controller") or {}).get("normalized")
            f = (rep.get("prefilter") or {}).get("normalized")
            rows.append([_QFT_LABELS[v],
                         f"<code>G = {_e(g)}</code><br><code>F = {_e(f)}</code>",
                         _fmt(rep.get("nominal_stable")), _fmt(rep.get("family_stable")),
                         _fmt(rep.get("satisfied")), _spec_rows(rep)])
        parts.append(_table(["design", "controller / prefilter (thesis normalized form)",
                             "nominal stable", "family stable", "all specs satisfied",
                             "per spec: worst margin"], rows, raw=True))
        if mode in run.qft.coefficients and mode in GAIN_UNITS:
            parts.append(controller_table(run, mode))
        if entry.rig is not None:
            parts.append(_rig_rounds(entry.rig))
        if getattr(entry, "limit", None) is not None:
            parts.append(_limit_note(entry))
        if entry.family is None:
            parts.append(_unmet_note(mode, entry))
        parts.append(_img(out, entry.nichols,
                          f"Nichols chart, {mode}: bounds over our family, the thesis's "
                          "L0 = G P0 and ours"))
    return "".join(parts)


def _limit_note(entry: Any) -> str:
    """The limit of any controller over our family, when our design misses a margin, and
    over the thesis's family when the kept pair misses there too."""
    lim = entry.limit
    thesis = getattr(entry, "thesis_limit", None)
    also = ("" if thesis is None else
            f" Over the thesis's family ({_e(entry.design_file)}'s own): least margin over "
            f"the required ones &le; <b>{thesis.uniform_db:+.2f} dB</b> "
            f"({_e(_limit_parts(thesis))}): {_limit_verdict(thesis)}.")
    return (f'<p class="note">Limit of any controller over our family on the '
            f"{lim.sample_rate:g} Hz sampled loop (docs/qft.md, &ldquo;Frontier&rdquo;): "
            f"least margin over the required ones &le; <b>{lim.uniform_db:+.2f} dB</b> "
            f"({_e(_limit_parts(lim))}): {_limit_verdict(lim)}.{also} At what rate, structure "
            "or relaxed spec design() keeps them over the design file's own family: "
            f"<code>hydroqft qft frontier {_e(entry.design_file)} --rates "
            f"{lim.sample_rate:g},1000,5000</code> (docs/qft.md, "
            "&ldquo;Frontier&rdquo;: for the thesis's force family at 4-5 kHz, where the "
            f"nonlinear rig does not follow the family).{_relaxed_note(entry)}</p>")


def _limit_parts(lim: Any) -> str:
    def part(x: float) -> str:
        return f"{x:+.2f} dB" if math.isfinite(x) else "no bound"

    return (f"per frequency {part(lim.pointwise_db)}, Bode's integral "
            f"{part(lim.integral_db)}, gain-spread integral {part(lim.spread_db)}")


def _limit_verdict(lim: Any) -> str:
    if lim.uniform_db < 0.0:
        return ("<b>no controller</b> whose poles lie in the closed unit disc (with a "
                "stable nominal loop) keeps every required margin at this rate: the "
                "specs, the rate or the family must change")
    return "a controller that keeps them is not ruled out; design() did not find one"


def _relaxed_note(entry: Any) -> str:
    """Where a relaxed version of the design file is shipped: its name and how to run it."""
    from hydroqft.qft.design import available_designs

    name = f"{entry.design_file}_relaxed"
    if name not in available_designs():
        return ""
    return (f" A relaxed problem is shipped: <code>{_e(name)}</code> (docs/qft.md, "
            "&ldquo;Frontier&rdquo;; <code>benchmarks/force_feasibility.md</code>), with "
            "which design() keeps every margin at 200 Hz over the thesis's family and over "
            "our family of the default rig; <code>hydroqft qft design "
            f"{_e(name)} --rig fig4.20 --box 4.2 --config RIG.toml</code> closes it "
            "through your rig, <code>hydroqft commission LOGS --force "
            f"{_e(name)}</code> through one calibrated from your logs.")


def _rig_rounds(rig: Any) -> str:
    """The design loop through the rig: one row per round and the outcome in words."""
    rows = []
    for r in rig.rounds:
        wc = r.worst_case
        rows.append([r.round, r.family_source, r.family_size, r.lti_ok, r.pass_rate,
                     r.worst_settling_time, r.worst_overshoot_percent, r.mean_settling_time,
                     r.peak_control_voltage,
                     f"{'pass' if wc.passed else 'FAIL'} (ratio {wc.value:.3g}, "
                     f"{wc.evaluations} runs)", r.identified, r.surveyed])
    return ('<p class="note">Design loop through the nonlinear rig ('
            f"{_e(rig.scenario)} over {_e(rig.box)}; each round: LTI design, "
            f"{rig.rounds[0].samples}-sample Latin-hypercube sweep, global worst case of the "
            "limit ratio, plants identified at the failing and near-failing conditions; "
            "family: what the round designed over, the model family, grown by the "
            "identified plants, or the rig's own surveyed and identified plants): "
            f"{_e(rig.message)}</p>"
            + _table(["round", "family", "plants", "LTI verified", "pass rate",
                      "worst settling [s]", "worst overshoot [%]", "mean settling [s]",
                      "peak |u| [V]", "worst case", "plants identified", "plants surveyed"],
                     rows))


#: why a design file checked on its own family misses its specs (docs/qft.md)
_UNMET_REASON = {
    "force_linear": "(4.18) with Table 4.1's values has a lightly damped mass/oil-compliance "
                    "resonance (about 135 rad/s, damping 0.15 at the nominal point; 100-170 "
                    "rad/s across the table), where (4.24) puts |L| close to 1. A loop that "
                    "stays clear of it cannot also give the low-frequency gain the disturbance "
                    "spec (4.23) and the tracking spread (K_p from 0) ask for, so no controller "
                    "of this structure meets every spec (docs/qft.md).",
}


def _unmet_note(mode: str, entry: Any) -> str:
    """Why the reports of a design file on its own family are not met: the measured
    worst violation and the documented reason; no chart is drawn for it."""
    bad = []
    for v, report in entry.reports().items():
        for s in report.to_json().get("specs") or []:
            if not s["satisfied"] and s.get("worst_margin_db") is not None:
                bad.append((s["worst_margin_db"], s["name"], s["worst_frequency"], v))
    if not bad:
        return ""
    m, name, w, v = min(bad)
    return (f'<p class="note">Not met: worst violation {m:+.1f} dB ({_e(name)} spec at '
            f"{w:.3g} rad/s, {_e(_QFT_LABELS[v])}). {_e(_UNMET_REASON.get(mode, ''))} "
            "This design file is only analysed on its own family, so no Nichols chart over "
            "our family is drawn for it.</p>")


_VARIANT_LABELS = {"thesis": "thesis G/F", "ours": "hydroqft"}


def _scenarios(out: Path, run: RunSummary) -> str:
    if run.scenarios is None or not run.scenarios.scenarios:
        return _pending(run, "scenarios") or ""
    rows, figs, elsewhere = [], [], []
    in_contact = set() if run.contact is None else set(run.contact.scenarios)
    for name, e in run.scenarios.scenarios.items():
        for v, (m, _) in e.variants().items():
            sse = m.get("steady_state_error")
            e_n = m.get("steady_state_error_force", sse if e.control == "force" else None)
            e_m = m.get("steady_state_error_position",
                        sse if e.control == "position" else None)
            rows.append([name, e.control, _VARIANT_LABELS[v], m["settling_time"],
                         m["overshoot_percent"], e_n, None if e_m is None else 1e3 * e_m,
                         m["peak_control_voltage"]])
        if name in in_contact and run.contact.scenarios[name].plot:
            elsewhere.append(name)       # its figure is shown once, under Contact task
        else:
            note = (f" ({LINEAR_DESIGN_NOTE})" if e.figure in LINEAR_DESIGN_FIGURES
                    and run.qft is not None and run.qft.controllers_file is None else "")
            figs.append(_img(out, e.plot, f"{name}: {e.title}{note}"))
    if elsewhere:
        figs.append(f'<p class="note">Figures of {_e(", ".join(elsewhere))}: under '
                    '<a href="#contact-task">Contact task</a>.</p>')
    figs.append(_characterization(out, run))
    note = ('<p class="note">Settling time (2 %) and overshoot of the step (the worst over '
            "a schedule's steps), steady-state error of the force steps in N and of the "
            "position steps in mm (&ndash;: no such step), first run "
            "of each scenario; per-run values in scenarios/*/ and summary.json.</p>")
    return (note + _table(["scenario", "control", "controllers", "settling time [s]",
                           "overshoot [%]", "steady-state error [N]",
                           "steady-state error [mm]", "peak |u| [V]"], rows)
            + f'<div class="figs wide">{"".join(figs)}</div>' + _robustness(run))


def _characterization(out: Path, run: RunSummary) -> str:
    ch = None if run.scenarios is None else run.scenarios.characterization
    if ch is None:
        return ""
    return _img(out, ch.plot, f"{ch.name}: {ch.title}")


def _robustness(run: RunSummary) -> str:
    rb = None if run.scenarios is None else run.scenarios.robustness
    if rb is None or not rb.runs:
        return ""
    lim = rb.limits
    rows = []
    for name, e in rb.runs.items():
        for label, m in (("thesis G/F", e.thesis), ("hydroqft", e.ours)):
            if m is None:
                continue
            fails = ", ".join(f"{k}: {n}" for k, n in m.failed_checks.items())
            rows.append([name, e.box, label, m.pass_rate, m.worst_settling_time,
                         m.never_settled, m.worst_overshoot_percent, fails or "-"])
    note = (f'<h3>Robustness on the nonlinear rig</h3><p class="note">{rb.samples} '
            f"Latin-hypercube samples of the uncertainty box per controller pair (seed "
            f"{rb.seed}); a run passes with 2 % settling within "
            f"{_fmt(lim['settling_time'])} s, overshoot at most "
            f"{_fmt(lim['overshoot_percent'])} %, steady-state error within "
            f"{_fmt(100 * lim['steady_state_error_fraction'])} % and the Tu/Tl "
            f"envelope within {_fmt(100 * lim['envelope_tolerance_fraction'])} %"
            " of the step. Every sample's metrics: scenarios/*_sweep.csv.</p>")
    return note + _table(["scenario", "box", "controllers", "pass rate", "worst settling [s]",
                          "never settled", "worst overshoot [%]", "failed checks (runs)"],
                         rows)


def _contact(out: Path, run: RunSummary) -> str:
    c = run.contact
    if c is None:
        return _pending(run, "contact") or ""
    parts = []
    t61 = c.scenarios.get("table6.1")
    for v, label in _VARIANT_LABELS.items():
        tg = None if t61 is None else t61.targets.get(v)
        if not tg:
            continue
        parts.append(f"<h3>Table 6.1 targets, {label}: "
                     f"{'met' if tg['all_met'] else 'NOT met'}</h3>")
        parts.append(_table(["step", "controlled", "target", "final value", "error",
                             "tolerance", "met"],
                            [[s["step"], s.get("controlled"), s.get("target"),
                              s.get("final_value"), s.get("error"), s.get("tolerance"),
                              s["met"]] for s in tg["steps"]]))
    rows = []
    for name, e in c.scenarios.items():
        for v, (_, runs) in e.variants().items():
            for label, m in runs.items():
                events = m.get("contact_events") or []
                ev = "; ".join(f"t={x['time']:.3g} s, v={x['approach_velocity']:.3g} m/s, "
                               f"v_d={x['desired_velocity']:.3g} m/s, Filippov "
                               f"{'holds' if x['filippov_unique'] else 'FAILS'}"
                               for x in events)
                rows.append([name, label, _VARIANT_LABELS[v], m.get("approach_velocity"),
                             m.get("rebounds"), m.get("switches"), ev or "no switch"])
    parts.append("<h3>Contact events</h3>")
    parts.append(_table(["scenario", "run", "controllers", "approach velocity [m/s]",
                         "rebounds", "switches", "contact events (switch to force control)"],
                        rows))
    parts.append(f"<p>Rebounds over the thesis-controller contact runs: "
                 f"{_fmt(c.total_rebounds)}; Filippov uniqueness at every switch: "
                 f"{_fmt(c.filippov_all)}</p>")
    if c.total_rebounds_ours is not None:
        parts.append(f"<p>Rebounds over the contact runs with hydroqft's controllers: "
                     f"{_fmt(c.total_rebounds_ours)}; Filippov uniqueness at every switch: "
                     f"{_fmt(c.filippov_all_ours)}</p>")
    for val, title in ((c.switching, "Reset vs bumpless transfer (Table 6.1)"),
                       (c.mode_poles, "Closed-loop poles of each mode's sampled loop")):
        parts.append(f"<h3>{_e(title)}</h3>")
        if val.get("status") == "pending":
            parts.append(f'<p class="skip">pending: {_e(val.get("reason"))}</p>')
        else:
            parts.append(_json_block(dict(val)))
    if c.certificate is not None:
        from hydroqft.contact.certificate.report import certificate_html

        parts.append(certificate_html(c.certificate))
    ce = c.c_export
    if ce is not None and ce.files:
        parts.append("<h3>C99 code of our controllers</h3>")
        parts.append(f"<p>Discrete force, position and contact-switching controllers at "
                     f"{_fmt(ce.sample_rate_hz)} Hz (saturation "
                     f"&plusmn;{_fmt(ce.u_max_v)} V, f_sw "
                     f"{_fmt(ce.threshold_n)} N, hysteresis "
                     f"{_fmt(ce.hysteresis_n)} N, bumpless "
                     f"{_fmt(ce.bumpless)}): "
                     + ", ".join(f"<code>{_e(f)}</code>" for f in ce.files) + "</p>")
    figs = [_img(out, e.plot, f"{n}: {e.title}") for n, e in c.scenarios.items() if e.plot]
    parts.append(f'<div class="figs wide">{"".join(figs)}</div>')
    return "".join(parts)


def _mode_poles_table(val: dict[str, Any]) -> str | None:
    rows = []
    for pair, modes in val.items():
        if not isinstance(modes, dict):
            return None
        for mode in ("position", "force"):
            m = modes.get(mode)
            if not isinstance(m, dict) or "all_stable" not in m:
                return None
            ld = m.get("least_damped") or {}
            rows.append([pair, mode, m.get("n_plants"), m.get("all_stable"),
                         m.get("max_spectral_radius"), ld.get("damping"),
                         ld.get("frequency")])
    if not rows:
        return None
    return ('<p class="note">Controller by Tustin, plant by zero-order hold at the rig\'s '
            "sampling rate; spectral radius below 1 = stable sampled loop.</p>"
            + _table(["controllers", "mode", "plants", "all stable",
                      "max spectral radius", "least damping", "at [rad/s]"], rows))


def _json_block(val: Any) -> str:
    if isinstance(val, dict) and "variants" not in val:
        table = _mode_poles_table(val)
        if table is not None:
            return table
    if isinstance(val, dict) and "variants" in val:
        rows = []
        for v in val["variants"]:
            rows.append([v.get("name"), v.get("run"), v.get("switches"), v.get("rebounds"),
                         v.get("max_u_jump"), v.get("targets_met")])
        return _table(["variant", "run", "switches", "rebounds", "max control jump [V]",
                       "targets met"], rows)
    text = json.dumps(val, indent=1)
    if len(text) > 6000:
        text = text[:6000] + "\n... (full data in contact/*.json)"
    return f"<pre>{_e(text)}</pre>"


def _compare(run: RunSummary) -> str:
    out = []
    for r in run.thesis_vs_hydroqft():
        t = r["thesis"]
        if isinstance(t, list) and len(t) == 2 and isinstance(t[0], str):
            t = f"{t[0]} {t[1]:g}"
        out.append([r["ref"], r["quantity"], t, r["hydroqft"], r["hydroqft_designed"],
                    r["unit"], r["compares"], r["why_ours_differs"]])
    return ('<p class="note">Every number of the thesis that this run reproduces. Each row '
            "compares like with like and says what (column &ldquo;compares&rdquo;): "
            "families with our family of the same route; the thesis's designed controllers "
            "with ours; the thesis's claim for its own G/F with our verification of that G/F; "
            "for the experiments, the thesis's measurement with the thesis's controllers on "
            "the virtual rig. Our own designed G/F is in the column &ldquo;hydroqft, designed "
            "G/F&rdquo; (&ndash;: not computed in this run). The CSV "
            "thesis_vs_hydroqft.csv has the same rows and columns (and the summary.json "
            "keys of each value).</p>"
            + _table(["reference", "quantity", "thesis", "hydroqft (same object as the thesis)",
                      "hydroqft, designed G/F", "unit", "compares", "why ours differs"], out))


def _calibrated_rig() -> str:
    """The two built-in rigs against the thesis's numbers (the shipped fit's cache,
    ``params/data/thesis_calibrated_fit.json`` of benchmarks/fit_thesis_rig.py)."""
    from importlib import resources

    try:
        data = json.loads(resources.files("hydroqft.params").joinpath(
            "data", "thesis_calibrated_fit.json").read_text())
    except (OSError, ValueError):
        return '<p class="skip">The shipped fit of the thesis-calibrated rig is missing.</p>'
    rows = [[k, t["source"], t["value"], data["default"][k], data["calibrated"][k]]
            for k, t in data["targets"].items()]
    par = [[s, e["default"], e["calibrated"],
            '<span class="ok">plausible</span>' if e["plausible"]
            else '<span class="bad">implausible</span>', e["why"]]
           for s, e in data["parameters"].items()]
    imp = [[e["implied_by"], e["symbol"], "none" if e["value"] is None else e["value"],
            e["unit"], e["how"], "plausible" if e["plausible"] else "implausible", e["why"]]
           for e in data["implied"]]
    fam = data.get("families")
    fam_html = ""
    if fam:
        def span(r: Any) -> str:
            return f"[{r[0]:.3g}, {r[1]:.3g}]"

        frows = [[kind, c, span(fam["thesis"][kind][c]), span(fam["default"][kind][c]),
                  span(fam["calibrated"][kind][c])]
                 for kind in fam["thesis"] for c in fam["thesis"][kind]]
        fam_html = (f"<h3>Equivalent families on each rig ({fam['samples']} parameter sets "
                    f"x {fam['outputs']} outputs, seed 0)</h3>"
                    '<p class="note">Over Table 4.2 (force) or 5.1 (position); on the '
                    "calibrated rig without " + ", ".join(fam.get("calibrated_fixed", []))
                    + " (held at the fitted values: Table 4.2's own beta range, 0.5-1.5 GPa, "
                    "contradicts Table 4.1's C).</p>"
                    + _table(["family", "coefficient", "thesis", "physical default",
                              "thesis-calibrated"], frows))
    return ('<p class="note">Two built-in rigs: <code>thesis</code>, the physical default '
            "(values the thesis does not give sized from physics), and "
            "<code>thesis-calibrated</code> (<code>--config thesis-calibrated</code>), the "
            "default with beta, K_p0, C_ip and c_d fitted by benchmarks/fit_thesis_rig.py to "
            "the numbers the thesis publishes (log-ratio least squares, measured behaviour "
            "weighted 3x the Table 4.1 coefficients). Numbers from the shipped fit; this run "
            "computed nothing for them.</p>"
            + _table(["quantity", "thesis source", "thesis", "physical default",
                      "thesis-calibrated"], rows)
            + "<h3>Fitted parameters</h3>"
            + _table(["parameter", "physical default", "thesis-calibrated", "plausible?",
                      "why"], par, raw=True)
            + "<h3>What single thesis numbers imply (the rest at the physical default)</h3>"
            + _table(["thesis number", "parameter", "implied value", "unit", "how",
                      "plausible?", "why"], imp) + fam_html)


def _user_rig(run: RunSummary) -> str:
    """A config file's rig: the parameters of the file (then the rest), the boxes the
    families and sweeps drew from, and what boxes and scenarios replaced of the rig."""
    from hydroqft.units import format_quantity

    act = run.actuator
    rows = [[p["symbol"], format_quantity(p["value"], p["unit"]),
             format_quantity(p["thesis"], p["unit"]),
             "your file" if p["from_file"] else "thesis rig (not in your file)"]
            for p in act["parameters"]]
    boxes = [[kind, b["name"], ", ".join(f"{k} x[{lo:.3g}, {hi:.3g}]"
                                         for k, (lo, hi) in b["relative_ranges"].items())]
             for kind, b in act["boxes"].items()]
    notes = ("".join(f"<li>{_e(n)}</li>" for n in run.notes) if run.notes
             else "<li>nothing: no box or scenario value replaces a parameter of your "
                  "rig</li>")
    ctl = act.get("controllers")
    return (f'<p class="note">This run\'s actuator is <code>{_e(act["source"])}</code>: '
            "every family, design, scenario, sweep, the contact task and the C export use "
            "these values (SI; the thesis rig beside them for comparison)."
            + (f" Controllers: <code>{_e(ctl)}</code> in place of hydroqft's designs."
               if ctl else "") + "</p>"
            + _table(["parameter", "this run", "thesis rig", "value from"], rows)
            + "<h3>Uncertainty boxes</h3>"
            + _table(["families and sweeps", "box", "relative ranges (x nominal)"], boxes)
            + "<h3>What replaces part of your rig</h3>"
            + f"<ul>{notes}</ul>")


def sections(run: RunSummary) -> tuple[str, ...]:
    """The report's section headings for ``run``: :data:`SECTIONS`, with the last one
    :data:`USER_RIG_SECTION` for a config file's rig.

    Parameters
    ----------
    run : RunSummary
        The run.

    Returns
    -------
    tuple of str
    """
    if run.actuator is None:
        return SECTIONS
    return (*SECTIONS[:-1], USER_RIG_SECTION)


def render(out_dir: str | Path, run: RunSummary) -> str:
    """The report's HTML for the run ``run`` whose files are under ``out_dir``.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The run's output folder (figures are linked relative to it).
    run : RunSummary
        The run's step results.

    Returns
    -------
    str
        The whole HTML document.
    """
    out = Path(out_dir)
    body = {"Verdict": _verdict(run), "Steps": _steps(run), "Families": _families(out, run),
            "QFT designs": _qft(out, run), "Scenarios": _scenarios(out, run),
            "Contact task": _contact(out, run), "Thesis vs hydroqft": _compare(run)}
    body[SECTIONS[-1]] = _calibrated_rig() if run.actuator is None else ""
    if run.actuator is not None:
        body[USER_RIG_SECTION] = _user_rig(run)
    html = "".join(f'<h2 id="{_e(k.lower().replace(" ", "-"))}">{_e(k)}</h2>{body[k]}'
                   for k in sections(run))
    info = run.info
    mode = "quick" if info.quick else "full"
    cfg = info.config.get("source") or "built-in thesis rig"
    failed = [s for s in run.steps if s.status == "failed"]
    banner = "" if not failed else (
        f'<p class="bad">Step {failed[0].index} ({_e(failed[0].title)}) failed: '
        f"{_e(failed[0].error)}. The sections below show what exists.</p>")
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f"<title>hydroqft reproduce</title><style>{_CSS}</style></head><body>"
            f"<h1>hydroqft reproduce: Niksefat (2002) on the virtual rig</h1>"
            f'<p class="note">hydroqft {_e(info.version)}, {mode} mode, '
            f"actuator: {_e(cfg)}; families of {_e(info.samples)} parameter sets x "
            f"{_e(info.outputs)} acceptable outputs, seed {_e(info.seed)}.</p>"
            f"{banner}{html}</body></html>")


def write_report(out_dir: str | Path, run: RunSummary) -> Path:
    """Write ``report.html`` of ``run`` into ``out_dir``; returns its path.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The run's output folder.
    run : RunSummary
        The run's step results.

    Returns
    -------
    pathlib.Path
        The report written (``out_dir/report.html``).
    """
    path = Path(out_dir) / "report.html"
    atomic_write_text(path, render(out_dir, run))
    return path
