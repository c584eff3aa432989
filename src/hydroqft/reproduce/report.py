"""The self-contained HTML report of ``hydroqft reproduce`` (inline CSS, PNGs as base64
data URIs, no external resources: it opens offline), rendered from the run's typed step
results (:class:`~hydroqft.reproduce.steps.RunSummary`)."""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._io import atomic_write_text
from .steps import RunSummary

__all__ = ["SECTIONS", "render", "write_report"]

#: section headings, in order (the tests check each is present)
SECTIONS = ("Steps", "Families", "QFT designs", "Scenarios", "Contact task",
            "Thesis vs hydroqft")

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


def _families(out: Path, run: RunSummary) -> str:
    if run.families is None or not run.families.families:
        return _pending(run, "families") or ""
    rows, figs = [], []
    for kind, f in run.families.families.items():
        thesis = f.thesis_ranges or {}
        if f.family is None:
            rows.append([kind, "", _status(f.status), f.reason, ""])
            continue
        worst = float(f.family.fit_percent.min())
        for coef, rng in f.family.ranges().items():
            rows.append([kind, coef, _fmt(rng), _fmt(thesis.get(coef)),
                         f"{len(f.family.alphas)} models, worst fit {worst:.1f} %"])
        figs.append(_img(out, f"families/{kind}_bode.png", f"Bode plot, {kind} family"))
    return (_table(["family", "coefficient", "hydroqft range", "thesis range", "note"], rows,
                   raw=True) + f'<div class="figs">{"".join(figs)}</div>')


def _spec_rows(rep: Mapping[str, Any] | None) -> str:
    if not rep:
        return "&ndash;"
    parts = []
    for s in rep.get("specs") or []:
        m = s.get("worst_margin_db")
        parts.append(f"{_e(s['name'])}: {'ok' if s['satisfied'] else 'VIOLATED'} "
                     f"({'&ndash;' if m is None else f'{m:+.3g} dB'})")
    return "<span>" + "<br>".join(parts) + "</span>"


def _coef(c: Any, key: str) -> Any:
    v = None if c is None else getattr(c, key)
    return list(v) if isinstance(v, tuple) else v


_QFT_LABELS = {"ours": "hydroqft design over our family",
               "thesis_on_our_family": "thesis G/F over our family",
               "thesis_on_thesis_family": "thesis G/F over the thesis family",
               "ours_on_thesis_family": "hydroqft design over the thesis family"}


def _qft(out: Path, run: RunSummary) -> str:
    if run.qft is None or not run.qft.designs:
        return _pending(run, "qft") or ""
    parts = []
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
        c = run.qft.coefficients.get(mode)
        if c is not None:
            crow = []
            for key in ("gain", "zeros", "wn", "zeta"):
                crow.append([f"G {key}", _coef(c.thesis_G, key), _coef(c.G, key)])
            for key in ("zeros", "poles"):
                crow.append([f"F {key}", _coef(c.thesis_F, key), _coef(c.F, key)])
            names = " / ".join(c.thesis_names)
            parts.append(_table(["coefficient", f"thesis {names}", "hydroqft"], crow))
        parts.append(_img(out, entry.nichols,
                          f"Nichols chart, {mode}: bounds over our family, our L0"))
    return "".join(parts)


_VARIANT_LABELS = {"thesis": "thesis G/F", "ours": "hydroqft"}


def _scenarios(out: Path, run: RunSummary) -> str:
    if run.scenarios is None or not run.scenarios.scenarios:
        return _pending(run, "scenarios") or ""
    rows, figs = [], []
    for name, e in run.scenarios.scenarios.items():
        for v, (m, _) in e.variants().items():
            rows.append([name, e.control, _VARIANT_LABELS[v], m["settling_time"],
                         m["overshoot_percent"], m["steady_state_error"],
                         m["peak_control_voltage"]])
        figs.append(_img(out, e.plot, f"{name}: {e.title}"))
    note = ('<p class="note">Settling time (2 %) and overshoot of the step (the worst over '
            "a schedule's steps), steady-state error in N (force) or m (position), first run "
            "of each scenario; per-run values in scenarios/*/ and summary.json.</p>")
    return (note + _table(["scenario", "control", "controllers", "settling time [s]",
                           "overshoot [%]", "steady-state error", "peak |u| [V]"], rows)
            + f'<div class="figs">{"".join(figs)}</div>' + _robustness(run))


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
    for val, title in ((c.switching, "Reset vs bumpless transfer (Table 6.1)"),
                       (c.mode_poles, "Closed-loop poles of each mode's sampled loop")):
        parts.append(f"<h3>{_e(title)}</h3>")
        if val.get("status") == "pending":
            parts.append(f'<p class="skip">pending: {_e(val.get("reason"))}</p>')
        else:
            parts.append(_json_block(dict(val)))
    ce = c.c_export
    if ce is not None and ce.files:
        parts.append("<h3>C99 code of our controllers</h3>")
        parts.append(f"<p>Discrete force, position and contact-switching controllers at "
                     f"{_e(_fmt(ce.sampling_rate_hz))} Hz (saturation "
                     f"&plusmn;{_e(_fmt(ce.u_max_v))} V, f_sw "
                     f"{_e(_fmt(ce.threshold_n))} N, hysteresis "
                     f"{_e(_fmt(ce.hysteresis_n))} N, bumpless "
                     f"{_e(_fmt(ce.bumpless))}): "
                     + ", ".join(f"<code>{_e(f)}</code>" for f in ce.files) + "</p>")
    figs = [_img(out, e.plot, f"{n}: {e.title}") for n, e in c.scenarios.items() if e.plot]
    parts.append(f'<div class="figs">{"".join(figs)}</div>')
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
                    r["unit"]])
    return ('<p class="note">Every number of the thesis that this run reproduces, with ours '
            "next to it: families and controller coefficients are hydroqft's; for the "
            "experiments, the thesis's controllers on the virtual rig, and in the last "
            "column the same with hydroqft's designed controllers (&ndash;: not computed in "
            "this run).</p>"
            + _table(["reference", "quantity", "thesis", "hydroqft",
                      "hydroqft, designed G/F", "unit"], out))


def render(out_dir: str | Path, run: RunSummary) -> str:
    """The report's HTML for the run ``run`` whose files are under ``out_dir``."""
    out = Path(out_dir)
    body = {"Steps": _steps(run), "Families": _families(out, run),
            "QFT designs": _qft(out, run), "Scenarios": _scenarios(out, run),
            "Contact task": _contact(out, run), "Thesis vs hydroqft": _compare(run)}
    sections = "".join(f'<h2 id="{_e(k.lower().replace(" ", "-"))}">{_e(k)}</h2>{body[k]}'
                       for k in SECTIONS)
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
            f"{banner}{sections}</body></html>")


def write_report(out_dir: str | Path, run: RunSummary) -> Path:
    """Write ``report.html`` of ``run`` into ``out_dir``; returns its path."""
    path = Path(out_dir) / "report.html"
    atomic_write_text(path, render(out_dir, run))
    return path
