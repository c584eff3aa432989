"""The verdict of ``hydroqft reproduce``: one row per check and mode, the thesis's
controller pair and hydroqft's kept pair side by side, each cell computed from the run's
result objects (:class:`~hydroqft.reproduce.steps.RunSummary`), and the headline generated
from that table (every red cell named).

Margins. A spec's margin in a cell is its *informative* margin
(:func:`spec_margin`): for a violated spec the worst margin over frequency and plants
(the violation, with its frequency); for a met spec the least margin over the frequencies
where the margin says something about the loop (:attr:`SpecCheck.informative_margin_db
<hydroqft.qft.checks.SpecCheck.informative_margin_db>` at its ``binding_frequency``): for
tracking that is where the allowed spread ``|Tu|/|Tl|`` is at least 1 dB, leaving out the
frequencies near DC where ``|Tu| = |Tl|`` makes every loop's margin a structural 0 dB.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["RIG_SWEEPS", "VARIANTS", "VerdictCell", "VerdictRow", "headline_sentence",
           "headline_line", "loop_label", "spec_margin", "variant_summary", "verdict"]

#: the robustness sweep of each mode on the nonlinear rig (scenario name)
RIG_SWEEPS = {"force": "fig4.20", "position": "fig5.7"}
#: the verdict's controllers, in the words of the table's header and headline
CONTROLLERS = {"thesis": "The thesis's G/F", "ours": "Ours (hydroqft's kept G/F)"}


def _pct(x: float) -> str:
    return f"{100 * x:.0f} %" if abs(100 * x - round(100 * x)) < 1e-9 else f"{100 * x:.1f} %"


@dataclass(frozen=True)
class VerdictCell:
    """One cell of the verdict table: its text, whether the check passed (``None``: not
    computed in this run) and, for a failed check, what failed in a few words.

    Attributes
    ----------
    text : str
        The cell's text.
    ok : bool or None
        Whether the check passed (``None``: not computed in this run).
    why : str
        What failed (the headline's words for a red cell; ``""`` otherwise).
    """

    text: str
    ok: bool | None
    why: str = ""

    def html(self) -> str:
        """The cell's HTML (green when passed, red when not, grey when not computed).

        Returns
        -------
        str
            A ``<span>`` with class ``ok``, ``bad`` or ``skip`` around the escaped text.
        """
        import html

        cls = {True: "ok", False: "bad", None: "skip"}[self.ok]
        return f'<span class="{cls}">{html.escape(self.text)}</span>'


@dataclass(frozen=True)
class VerdictRow:
    """One check of one mode (``force``, ``position``, ``contact``): the thesis's
    controller pair and hydroqft's kept pair side by side.

    Attributes
    ----------
    mode : str
        ``"force"``, ``"position"`` or ``"contact"``.
    check : str
        What is checked, in words (with the family, box or scenarios).
    thesis : VerdictCell
        The result with the thesis's controller pair.
    ours : VerdictCell
        The result with hydroqft's kept pair.
    short : str
        The check in a few words (the headline's).
    """

    mode: str
    check: str
    thesis: VerdictCell
    ours: VerdictCell
    short: str = ""

    def cells(self) -> dict[str, VerdictCell]:
        """The two cells by controller (``"thesis"``, ``"ours"``)."""
        return {"thesis": self.thesis, "ours": self.ours}


_NOT_RUN = VerdictCell("not computed in this run", None)


def spec_margin(spec: Mapping[str, Any]) -> tuple[float | None, float | None]:
    """The informative margin of one spec (dB) and its frequency (rad/s).

    Parameters
    ----------
    spec : mapping
        One entry of a verification's ``to_json()["specs"]``.

    Returns
    -------
    margin : float or None, dB
        A violated spec's worst margin (negative); a met spec's informative margin (see
        the module doc); ``None`` when neither is defined (no frequency in range).
    frequency : float or None, rad/s
        Where it is least.
    """
    worst = spec.get("worst_margin_db")
    if not spec.get("satisfied") and worst is not None and worst < 0:
        return worst, spec.get("worst_frequency")
    info = spec.get("informative_margin_db")
    if info is None:
        return worst, spec.get("worst_frequency")
    return info, spec.get("binding_frequency")


def _margin_text(name: str, m: float | None, w: float | None) -> str:
    if m is None:
        return f"{name} (no frequency in range)"
    return f"{name} {m:+.2f} dB" + ("" if w is None else f" at {w:.3g} rad/s")


def loop_label(report: Any) -> str:
    """Which loop a verification checked: ``"sampled loop, 200 Hz"`` or ``"continuous
    loop"``.

    Parameters
    ----------
    report : VerificationResult or DesignResult
        A QFT report of the run.

    Returns
    -------
    str
    """
    rate = getattr(report, "sample_rate", None)
    if rate is None:
        rate = getattr(getattr(report, "verification", None), "sample_rate", None)
    return "continuous loop" if not rate else f"sampled loop, {rate:g} Hz"


def lti_cell(report: Any, missing: str = "not computed in this run") -> VerdictCell:
    """The verdict cell of one QFT verification: specs met, every failing spec with its
    margin and frequency, the least informative margin of the met ones, the loop.

    Parameters
    ----------
    report : VerificationResult, DesignResult or None
        The verification (``None``: not computed).
    missing : str
        The text of a cell not computed.

    Returns
    -------
    VerdictCell
    """
    if report is None:
        return VerdictCell(missing, None)
    rep = report.to_json()
    specs = rep.get("specs") or []
    met = [s for s in specs if s["satisfied"]]
    bad = [s for s in specs if not s["satisfied"]]
    parts = [f"{len(met)}/{len(specs)} specs met"]
    fails = [_margin_text(s["name"], *spec_margin(s)) for s in bad]
    if fails:
        parts.append("fails " + ", ".join(fails))
    margins = [(spec_margin(s), s["name"]) for s in met if spec_margin(s)[0] is not None]
    if margins:
        (m, w), name = min(margins, key=lambda x: x[0][0])
        parts.append(("least margin of the rest " if bad else "least margin ")
                     + _margin_text(name, m, w))
    parts.append(loop_label(report))
    worst = min(bad, key=lambda s: spec_margin(s)[0] if spec_margin(s)[0] is not None
                else float("inf"), default=None)
    why = ("closed loop not stable" if worst is None else
           _margin_text(worst["name"], *spec_margin(worst)) if len(bad) == 1 else
           f"{len(bad)} of {len(specs)} specs fail, worst "
           + _margin_text(worst["name"], *spec_margin(worst)))
    return VerdictCell("; ".join(parts), bool(rep.get("satisfied")),
                       "" if rep.get("satisfied") else why)


def _rig_cell(m: Any, samples: int) -> VerdictCell:
    if m is None:
        return _NOT_RUN
    passed = round(m.pass_rate * samples)
    text = f"{_pct(m.pass_rate)} pass ({passed}/{samples} runs)"
    if m.worst_overshoot_percent is not None:
        text += f", worst overshoot {m.worst_overshoot_percent:.2g} %"
    fails = ", ".join(f"{k}: {n}" for k, n in (m.failed_checks or {}).items())
    return VerdictCell(text, m.pass_rate >= 1.0,
                       f"{_pct(m.pass_rate)} pass" + (f" ({fails})" if fails else ""))


def _contact_runs(run: Any, variant: str) -> list[tuple[str, str, Mapping[str, Any]]]:
    if run.contact is None:
        return []
    out = []
    for name, e in run.contact.scenarios.items():
        runs = e.thesis_runs if variant == "thesis" else (e.ours_runs or {})
        out.extend((name, label, m) for label, m in runs.items())
    return out


def _targets_row(run: Any) -> list[VerdictRow]:
    t61 = run.contact.scenarios.get("table6.1")
    if t61 is None:
        return []
    cells = []
    for v in ("thesis", "ours"):
        tg = t61.targets.get(v)
        if tg is None:
            cells.append(_NOT_RUN)
            continue
        missed = [str(s["step"]) for s in tg["steps"] if not s["met"]]
        met = len(tg["steps"]) - len(missed)
        cells.append(VerdictCell(f"{met}/{len(tg['steps'])} set-points reached",
                                 bool(tg["all_met"]),
                                 "" if not missed else f"step {', '.join(missed)} missed"))
    return [VerdictRow("contact", "Table 6.1 targets on the rig (force within 2 %, position "
                       "within 0.5 mm)", *cells, short="Table 6.1 targets")]


def _switch_rows(run: Any) -> list[VerdictRow]:
    cells, fil = [], []
    for v in ("thesis", "ours"):
        runs = _contact_runs(run, v)
        if not runs:
            cells.append(_NOT_RUN)
            fil.append(_NOT_RUN)
            continue
        bounced = [(n, lab, int(m.get("rebounds") or 0)) for n, lab, m in runs
                   if int(m.get("rebounds") or 0)]
        total = sum(k for *_, k in bounced)
        where = "; ".join(f"{n}: {k} in the run '{lab}'" for n, lab, k in bounced)
        cells.append(VerdictCell(f"{total} rebound{'s' if total != 1 else ''} over "
                                 f"{len(runs)} contact runs" + (f" ({where})" if where else ""),
                                 total == 0, f"{total} rebound{'s' if total != 1 else ''} "
                                 f"({where})" if total else ""))
        events = [e for *_, m in runs for e in m.get("contact_events") or []]
        good = sum(bool(e["filippov_unique"]) for e in events)
        ok = good == len(events) and bool(events)
        fil.append(VerdictCell(f"holds at {good}/{len(events)} switches", ok,
                               "" if ok else f"holds at {good}/{len(events)} switches"))
    names = ", ".join(run.contact.scenarios)
    return [VerdictRow("contact", f"stable contact ({names})", *cells, short="stable contact"),
            VerdictRow("contact", "Filippov uniqueness at the switch (Sec. 6.2.2)", *fil,
                       short="Filippov uniqueness")]


def _poles_row(run: Any) -> list[VerdictRow]:
    poles = run.contact.mode_poles
    if not poles or poles.get("status") == "pending":
        return []
    cells = []
    for v in ("thesis", "hydroqft"):
        p = poles.get(v)
        if not isinstance(p, Mapping):
            cells.append(_NOT_RUN)
            continue
        ok = all(bool((p.get(m) or {}).get("all_stable")) for m in ("position", "force"))
        rho = max(float((p.get(m) or {}).get("max_spectral_radius") or 0.0)
                  for m in ("position", "force"))
        cells.append(VerdictCell(f"{'all' if ok else 'NOT all'} stable, max spectral "
                                 f"radius {rho:.3f}", ok,
                                 "" if ok else f"max spectral radius {rho:.3f}"))
    return [VerdictRow("contact", "sampled loops of both modes over our families "
                       "(closed-loop poles)", *cells, short="sampled-loop poles")]


def _certificate_row(run: Any) -> list[VerdictRow]:
    cert = run.contact.certificate
    if cert is None:
        return []
    js = cert.to_json()
    conf = js.get("configured") or {}
    covered = conf.get("covered")
    parts = ["certified" if js.get("certified") else
             "NOT certified (" + "; ".join(js.get("reasons") or ()) + ")"]
    if conf:
        parts.append(f"covers the {conf.get('scenario')} switching as configured "
                     f"({conf.get('switch')}, min dwell {conf.get('configured_samples')} "
                     f"sample(s); the certificate needs {conf.get('certified_samples')})"
                     if covered else
                     f"does NOT cover the {conf.get('scenario')} switching as configured "
                     f"({conf.get('switch')}, min dwell {conf.get('configured_samples')} "
                     f"sample(s); the certificate needs {conf.get('certified_samples')})")
    ok = bool(js.get("certified")) and covered is not False
    why = "" if ok else ("not certified" if not js.get("certified") else
                         f"does not cover {conf.get('scenario')} as configured (dwell "
                         f"{conf.get('configured_samples')} of "
                         f"{conf.get('certified_samples')} samples)")
    return [VerdictRow("contact", "stability certificate of the switched loop (Sec. 6.2.3; "
                       "the certificate is computed for the thesis's controllers)",
                       VerdictCell("; ".join(parts), ok, why), _NOT_RUN,
                       short="stability certificate")]


def _mode_rows(run: Any, mode: str) -> list[VerdictRow]:
    rows: list[VerdictRow] = []
    d = None if run.qft is None else run.qft.designs.get(mode)
    if d is not None:
        fam = d.family or "our family"
        rows.append(VerdictRow(mode, f"LTI specs over our family ({fam})",
                               lti_cell(d.thesis_on_our_family), lti_cell(d.ours),
                               short="LTI specs over our family"))
        rows.append(VerdictRow(mode, f"LTI specs over the thesis's family "
                               f"({d.design_file} design file)",
                               lti_cell(d.thesis_on_thesis_family),
                               lti_cell(d.ours_on_thesis_family),
                               short="LTI specs over the thesis's family"))
    rb = None if run.scenarios is None else run.scenarios.robustness
    e = None if rb is None else rb.runs.get(RIG_SWEEPS[mode])
    if e is not None:
        rows.append(VerdictRow(mode, f"nonlinear rig: {RIG_SWEEPS[mode]} over box {e.box}, "
                               f"{rb.samples} Latin-hypercube samples",
                               _rig_cell(e.thesis, rb.samples), _rig_cell(e.ours, rb.samples),
                               short=f"nonlinear rig ({RIG_SWEEPS[mode]} sweep)"))
    return rows


def verdict(run: Any) -> list[VerdictRow]:
    """The verdict per mode: LTI specs over our family and over the thesis's (the same
    kept G/F in both), pass rate on the nonlinear rig (force, position), targets,
    rebounds, the Filippov condition, sampled-loop stability and the certificate
    (contact); the thesis's controller pair next to hydroqft's kept pair.

    Parameters
    ----------
    run : RunSummary
        The run's typed step results.

    Returns
    -------
    list of VerdictRow
        In table order; a check whose step did not run is left out, a variant not
        computed is a cell with ``ok=None``.
    """
    rows = [r for mode in ("force", "position") for r in _mode_rows(run, mode)]
    if run.contact is not None:
        rows += (_targets_row(run) + _switch_rows(run) + _poles_row(run)
                 + _certificate_row(run))
    return rows


def headline_sentence(run: Any) -> str | None:
    """The verdict in words, generated from :func:`verdict`: per controller pair how many
    checks pass, and every red cell by mode and check with what failed; the cells not
    computed are counted.

    Parameters
    ----------
    run : RunSummary
        The run's step results.

    Returns
    -------
    str or None
        One sentence per controller pair (margins in dB at rad/s, pass rates in %), or
        ``None`` when the table is empty.
    """
    rows = verdict(run)
    if not rows:
        return None
    out = []
    for v in ("ours", "thesis"):
        cells = [(r, r.cells()[v]) for r in rows]
        done = [(r, c) for r, c in cells if c.ok is not None]
        red = [(r, c) for r, c in done if c.ok is False]
        if not done:
            continue
        text = f"{CONTROLLERS[v]} passes {len(done) - len(red)} of {len(done)} checks"
        if red:
            text += ("; it fails " + "; ".join(f"{r.mode} {r.short}: {c.why}" for r, c in red))
        skipped = len(cells) - len(done)
        if skipped:
            text += f" ({skipped} not computed in this run)"
        out.append(text + ".")
    return " ".join(out) or None


#: what each QFT variant of a mode verifies: (controller, family)
VARIANTS = {"ours": ("hydroqft kept G/F", "our family"),
            "ours_as_designed": ("hydroqft kept G/F", "the family of its rig-loop round, "
                                 "with the margins it asked for"),
            "thesis_on_our_family": ("thesis G/F", "our family"),
            "thesis_on_thesis_family": ("thesis G/F", "the thesis's family"),
            "ours_on_thesis_family": ("hydroqft kept G/F", "the thesis's family")}


def variant_summary(entry: Any, variant: str, report: Any) -> dict[str, Any]:
    """One QFT verification of the run in a few labelled numbers (``summary.json``'s
    headline and the CLI's lines).

    Parameters
    ----------
    entry : QftDesigns
        The mode's designs.
    variant : str
        A key of :data:`VARIANTS`.
    report : VerificationResult or DesignResult
        ``getattr(entry, variant)``.

    Returns
    -------
    dict
        ``{controller, family, loop, specs_satisfied (k/n), margin_db (dB), margin_spec,
        margin_frequency (rad/s)}``: the least informative margin over the specs
        (:func:`spec_margin`), with its spec and frequency.
    """
    specs = report.to_json().get("specs") or []
    margins = [(spec_margin(s), s["name"]) for s in specs if spec_margin(s)[0] is not None]
    (m, w), name = min(margins, key=lambda x: x[0][0]) if margins else ((None, None), None)
    ctl, fam = VARIANTS[variant]
    if entry.family is not None and fam == "our family":
        fam = f"our family ({entry.family})"
    elif entry.family is None and variant == "ours_on_thesis_family":
        ctl = "hydroqft design over it"
    return {"controller": ctl, "family": fam, "loop": loop_label(report),
            "specs_satisfied": f"{sum(bool(s['satisfied']) for s in specs)}/{len(specs)}",
            "margin_db": m, "margin_spec": name, "margin_frequency": w}


def headline_line(key: str, val: Any) -> str:
    """One entry of :meth:`RunSummary.headline <hydroqft.reproduce.steps.RunSummary.headline>`
    as the CLI prints it.

    Parameters
    ----------
    key : str
        ``"<mode>.<variant>"`` or ``"table6.1.<pair>.targets_met"``.
    val : object
        Its value.

    Returns
    -------
    str
        E.g. ``"position.ours: hydroqft kept G/F over our family (position+...), sampled
        loop, 200 Hz: 4/4 specs met, least margin tracking +0.77 dB at 2.2 rad/s"``.
    """
    if not isinstance(val, Mapping) or "controller" not in val:
        return f"{key}: {val}"
    m = val.get("margin_db")
    margin = ("no margin defined" if m is None else "least margin "
              + _margin_text(val["margin_spec"], m, val.get("margin_frequency")))
    return (f"{key}: {val['controller']} over {val['family']}, {val['loop']}: "
            f"{val['specs_satisfied']} specs met, {margin}")
