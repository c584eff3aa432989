"""Commission a new actuator in one call: logs -> calibrated rig -> box -> designs ->
contact certificate -> C code -> report (``hydroqft commission``, docs/commissioning.md).

:func:`commission` chains what exists:

1. **calibrate**: :class:`~hydroqft.ident.calibration.Calibrator` fits ``fit`` on the
   logs, starting from the user's rig; a parameter declared not identifiable keeps its
   start value in ``rig.toml``.
2. **box**: the calibrated 95 % intervals of the identifiable parameters merged with
   the user's operating ranges (a box file), or, without one, with the thesis tables'
   relative ranges (Tables 4.2 and 5.1) about the calibrated rig
   (:func:`~hydroqft.ident.equivalent.default_box`); a symbol declared twice gets the
   hull of both ranges.  Written as ``box.toml`` (SI, :func:`load_box` reads it).
3. **families**: the LTI-equivalent families of the calibrated rig over the box
   (:func:`~hydroqft.studies.families.design_families`: the model-based route, its
   disturbance families and the experimental route), so that the designs are made for
   this actuator and not over the design files' own (thesis rig) families.
4. **designs**: the position and force design files' specs over those families
   (:func:`~hydroqft.studies.families.problem_over`), closed through the rig over the
   box (:func:`~hydroqft.studies.rig_design.design_on_rig`, scenarios ``fig5.7`` and
   ``fig4.20`` loaded onto the rig); ``controllers.json`` holds both kept pairs.
5. **certificate**: :func:`~hydroqft.contact.certificate.report.certify_contact` of
   ``table6.1`` on the rig with those controllers over the box.
6. **C export**: :func:`~hydroqft.controllers.c_export.export_c` at the rig's rate.
7. **report**: ``report.html`` and ``summary.json``.

Bad input (a log, the rig, the box, a design file, a setting) raises
:class:`~hydroqft.errors.HydroqftError` before anything is written.  A stage that
cannot produce its output *fails*: the verdict says which and why and the later stages
are skipped.  A stage whose result does not pass (a design that does not pass the rig,
a contact controller not certified) makes the verdict not ok, but the later stages still
run so that every file is there to look at.  Everything is written through
:func:`hydroqft._io.staged_directory`.
"""

from __future__ import annotations

import html
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from hydroqft._display import html_table, short_repr
from hydroqft.errors import HydroqftError

__all__ = ["DEFAULT_FIT", "SCENARIOS", "CommissionResult", "Stage", "commission", "merge_boxes",
           "box_toml"]

#: parameters fitted when the caller names none (docs/calibration.md's example)
DEFAULT_FIT = ("k_e", "tau", "k_sp")
#: per mode: the shipped design and the rig scenario it is closed through
SCENARIOS = {"position": ("position", "fig5.7"), "force": ("force_nonlinear", "fig4.20")}
STAGES = ("calibrate", "box", "families", "designs", "certificate", "c_export", "report")


@dataclass
class Stage:
    """One stage of :func:`commission`.

    Parameters
    ----------
    name : str
        ``"calibrate"``, ``"box"``, ``"families"``, ``"designs"``, ``"certificate"``,
        ``"c_export"``, ``"report"``.
    status : str
        ``"ok"``, ``"not passed"`` (ran, its result fails), ``"failed"`` (no output) or
        ``"skipped"`` (an earlier stage failed).
    seconds : float, s
        Wall time.
    line : str
        One line in words.
    data : dict
        Its numbers (JSON-ready).
    """

    name: str
    status: str = "skipped"
    seconds: float = 0.0
    line: str = "skipped: an earlier stage failed"
    data: dict[str, Any] = field(default_factory=dict)

    def verdict_line(self) -> str:
        """``"calibrate: ok (1.2 s): ..."``."""
        return f"{self.name}: {self.status} ({self.seconds:.1f} s): {self.line}"


@dataclass
class CommissionResult:
    """What :func:`commission` did.

    Parameters
    ----------
    out : Path
        The output folder.
    stages : list of Stage
        Every stage, in order.
    files : list of str
        Files written (relative to ``out``).
    """

    out: Path
    stages: list[Stage]
    files: list[str]

    @property
    def ok(self) -> bool:
        """Every stage ran and passed."""
        return all(s.status == "ok" for s in self.stages)

    def __repr__(self) -> str:
        stages = ", ".join(f"{s.name} {s.status}" for s in self.stages)
        return short_repr("CommissionResult", f"{'ok' if self.ok else 'NOT ok'}: {stages}; "
                          f"{len(self.files)} files in {self.out}")

    def _repr_html_(self) -> str:
        return html_table(self)

    def to_pandas(self) -> Any:
        """One row per stage.

        Returns
        -------
        pandas.DataFrame
            ``stage``, ``status``, ``seconds`` (s) and ``line`` (the stage in words); each
            stage's numbers stay in :meth:`to_json`.
        """
        import pandas as pd

        return pd.DataFrame({"stage": [s.name for s in self.stages],
                             "status": [s.status for s in self.stages],
                             "seconds": [float(s.seconds) for s in self.stages],
                             "line": [s.line for s in self.stages]})

    def verdict(self) -> dict[str, Any]:
        """``{"ok": bool, "stages": [one line per stage]}``."""
        return {"ok": self.ok, "stages": [s.verdict_line() for s in self.stages]}

    def to_json(self) -> dict[str, Any]:
        """The summary (``summary.json``): verdict first, then each stage's numbers."""
        from hydroqft._io import json_ready

        return json_ready({"verdict": self.verdict(), "files": list(self.files),
                           "stages": {s.name: {"status": s.status, "seconds": s.seconds,
                                               "line": s.line, **s.data}
                                      for s in self.stages}})


# ------------------------------------------------------------------ the box
def merge_boxes(*boxes: Any, name: str = "commissioning box") -> Any:
    """Merge uncertainty boxes: every symbol of any box, the hull of its ranges.

    Parameters
    ----------
    *boxes : UncertaintyBox or None
        The boxes, in order (the first declaring a symbol gives its nominal, clipped
        into the hull); None entries are left out.
    name : str
        The merged box's name.

    Returns
    -------
    UncertaintyBox
    """
    from hydroqft.params.uncertainty import Interval, UncertaintyBox

    merged: dict[str, Interval] = {}
    for b in boxes:
        if b is None:
            continue
        for sym, iv in b.items():
            if sym not in merged:
                merged[sym] = iv
                continue
            old = merged[sym]
            lo, hi = min(old.low, iv.low), max(old.high, iv.high)
            src = old.source if iv.source in ("", old.source) else f"{old.source}; {iv.source}"
            merged[sym] = Interval(min(max(old.nominal, lo), hi), lo, hi, old.unit, src,
                                   "hull of the ranges declared")
    return UncertaintyBox(merged, name=name,
                          source="; ".join(b.name for b in boxes if b is not None))


def box_toml(box: Any, title: str) -> str:
    """A box as the TOML :func:`~hydroqft.params.uncertainty.load_box` reads (SI values).

    Parameters
    ----------
    box : UncertaintyBox
        Physical symbols only.
    title : str
        The ``[meta]`` title.

    Returns
    -------
    str
    """
    from hydroqft.params.actuator import field_by_key

    lines = ["# Uncertainty box of `hydroqft commission` (SI values).", "[meta]",
             f"title = {_q(title)}", f"source = {_q(box.source)}", ""]
    for sym, iv in box.items():
        unit = field_by_key(sym).metadata["unit"]
        lines += [f"[parameters.{sym}]", f"nominal = {iv.nominal!r}",
                  f"range = [{iv.low!r}, {iv.high!r}]", f"unit = {_q(unit)}",
                  f"source = {_q(iv.source)}"]
        if iv.note:
            lines.append(f"note = {_q(iv.note)}")
        lines.append("")
    return "\n".join(lines)


def _q(text: str) -> str:
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"') + '"'


# ------------------------------------------------------------------ input checks
@dataclass
class _Inputs:
    records: list[Any]
    sources: list[str]
    rig: Any
    box: Any
    calibrator: Any
    designs: dict[str, Any]


def _check_inputs(logs: Sequence[str | Path], config: Any, box: Any, fit: Sequence[str],
                  designs: dict[str, Any], knobs: dict[str, int], starts: int,
                  bounds: Any = None) -> _Inputs:
    """Read and check every input; raise HydroqftError (one line) on the first bad one."""
    from hydroqft.errors import ParameterError
    from hydroqft.ident.calibration import Calibrator
    from hydroqft.ident.calibration.logs import read_log
    from hydroqft.ident.calibration.settings import prepare_records, validate_settings
    from hydroqft.params.actuator import ActuatorParameters, field_by_key
    from hydroqft.params.uncertainty import UncertaintyBox, load_box
    from hydroqft.qft.design_file import load_design

    for what, v in knobs.items():
        if not isinstance(v, int) or v < (0 if what == "seed" else 1):
            raise HydroqftError(f"commission: {what} {v!r} must be an integer >= "
                                f"{0 if what == 'seed' else 1}")
    if not logs:
        raise HydroqftError("commission: no log given; pass the logged experiments "
                            "(docs/calibration.md, the log format)")
    for p in logs:
        if not Path(p).is_file():
            raise HydroqftError(f"commission: log {p} does not exist; give the path of a "
                                "logged experiment (CSV with its TOML '#' header)")
    records = [read_log(p) for p in logs]
    if isinstance(config, ActuatorParameters):
        rig = config
    elif config is None:
        rig = ActuatorParameters.default()
    else:
        rig = ActuatorParameters.from_toml(config)
    b = None
    if box is not None:
        b = box if isinstance(box, UncertaintyBox) else load_box(box)
        for sym in b.symbols:
            try:
                field_by_key(sym)
            except ParameterError:
                raise HydroqftError(f"box {b.name!r}: {sym!r} is not an actuator parameter; "
                                    "an operating range must name one (hydroqft parameters "
                                    "lists them)") from None
    cal = Calibrator(list(fit), params=rig, bounds=dict(bounds) if bounds else None,
                     starts=starts, seed=knobs["seed"], profile=0)
    validate_settings(**cal.get_params())
    records = prepare_records(records, rig, check=True)
    loaded = {m: load_design(designs.get(m) or SCENARIOS[m][0], rig=rig) for m in SCENARIOS}
    return _Inputs(records, [Path(p).name for p in logs], rig, b, cal, loaded)


# ------------------------------------------------------------------ the stages
def _calibrate(inp: _Inputs, st: Stage) -> Any:
    """Stage 1: the fit; the calibrated rig (not identifiable: start value)."""
    from hydroqft.params.actuator import field_by_key

    cal = inp.calibrator.fit(inp.records)
    res = cal.result_
    keep = {s: float(getattr(inp.rig, field_by_key(s).name)) for s in res.symbols
            if res.intervals[s] is None}
    rig = res.params.with_overrides(**keep) if keep else res.params
    st.data = {"parameters": {s: {"start": float(getattr(res.start, field_by_key(s).name)),
                                  "estimate": res.estimates[s],
                                  "interval_95": res.intervals[s],
                                  "identifiable": res.intervals[s] is not None,
                                  "verdict": res.verdicts.get(s, ""),
                                  "value_in_rig": float(getattr(rig, field_by_key(s).name))}
                              for s in res.symbols},
               "fit_percent": dict(res.fit_percent), "cost": res.cost,
               "notes": list(res.notes)}
    parts = [f"{s} = {res.estimates[s]:.5g} [{res.intervals[s][0]:.5g}, "
             f"{res.intervals[s][1]:.5g}]" if res.intervals[s] is not None else
             f"{s} not identifiable (start {keep[s]:.5g} kept)" for s in res.symbols]
    st.status, st.line = "ok", "; ".join(parts)
    return res, rig


def _rig_toml(res: Any, rig: Any, sources: Sequence[str]) -> str:
    """``rig.toml``: every parameter (SI); fitted ones with their provenance."""
    from hydroqft.params.actuator import ActuatorParameters

    lines = ["# Rig calibrated by `hydroqft commission` (hydroqft.studies.commission).",
             f"# Records: {', '.join(sources)}.", f"# Fitted: {', '.join(res.symbols)}.",
             "# The other values are the start configuration's.", "", "[parameters]"]
    for f in fields(ActuatorParameters):
        sym = f.metadata["symbol"]
        value = float(getattr(rig, f.name))
        if sym in res.symbols:
            iv = res.intervals[sym]
            why = (f"95 % interval [{iv[0]:.6g}, {iv[1]:.6g}] {f.metadata['unit']}"
                   if iv is not None else "not identifiable from these records: start "
                   "value kept")
            lines.append(f"# {sym}: {why}")
        key = sym if sym.replace("_", "").isalnum() else f'"{sym}"'
        lines.append(f"{key} = {value!r}")
    return "\n".join(lines) + "\n"


def _box(inp: _Inputs, res: Any, rig: Any, st: Stage, note: Callable[[str], None]) -> Any:
    """Stage 2: calibrated intervals merged with the operating ranges."""
    from hydroqft.ident.equivalent import default_box
    from hydroqft.params.uncertainty import UncertaintyBox

    keep = [s for s in res.symbols if res.intervals[s] is not None]
    cal_box = UncertaintyBox({s: (min(max(res.estimates[s], res.intervals[s][0]),
                                      res.intervals[s][1]), *res.intervals[s])
                              for s in keep}, name="calibrated 95 %") if keep else None
    if cal_box is not None:
        cal_box = UncertaintyBox({s: type(iv)(iv.nominal, iv.low, iv.high, iv.unit,
                                              "calibrated (95 % interval)")
                                  for s, iv in cal_box.items()}, name=cal_box.name)
    if inp.box is not None:
        ranges = [inp.box]
    else:   # the tables are a fallback for what is not known: calibration replaces them
        tables = (default_box("force", rig), default_box("position", rig))
        ranges = [t.subset(rest) for t in tables
                  if (rest := [s for s in t.symbols if s not in keep])]
    box = merge_boxes(cal_box, *ranges)
    st.data = {"box": {s: {"nominal": iv.nominal, "low": iv.low, "high": iv.high,
                           "source": iv.source} for s, iv in box.items()},
               "ranges_from": "box file" if inp.box is not None else
               "thesis Tables 4.2 and 5.1 about the calibrated rig",
               "overrides": box.overrides(rig)}
    for line in st.data["overrides"]:
        note(f"commission: note: {line}")
    st.status = "ok"
    st.line = (f"{len(box)} parameters ({', '.join(box.symbols)}); calibrated intervals of "
               f"{', '.join(keep) or 'none'} merged with {st.data['ranges_from']}")
    return box


def _cert_sampler(box: Any, cert_points: int) -> tuple[str, int | None]:
    """The certificate's sampler of the box: its vertices when there are at most
    ``cert_points``, else that many Latin-hypercube points."""
    return ("vertices", None) if 2 ** len(box) <= cert_points else ("lhs", cert_points)


def _families(rig: Any, box: Any, knobs: dict[str, int], st: Stage,
              note: Callable[[str], None]) -> dict[str, dict[str, Any]]:
    """Stage 3: the LTI-equivalent families of the calibrated rig over the box."""
    from hydroqft.studies.families import design_families

    fams = {mode: design_families(mode, rig, box, samples=knobs["family_samples"],
                                  outputs=knobs["family_outputs"], seed=knobs["seed"],
                                  certificate_points=_cert_sampler(box, knobs["cert_points"]),
                                  note=lambda line: note(f"commission: families: {line}"))
            for mode in SCENARIOS}
    st.data = {kind: {"plants": len(f.transfer_functions),
                      "worst_fit_percent": float(min(f.fit_percent))
                      if len(getattr(f, "fit_percent", ())) else None}
               for by_mode in fams.values() for kind, f in by_mode.items()}
    st.status = "ok"
    st.line = "; ".join(f"{k} {v['plants']} plants" for k, v in st.data.items())
    return fams


def _worst_member(r: Any, members: Any, mode: str, rate: float) -> tuple[float, str]:
    """Largest spectral radius of the kept pair's sampled loop over the linearized
    members (those the contact certificate checks), and that member's label."""
    from hydroqft.contact.certificate.modes import sampled_mode

    if not members.transfer_functions:
        return 0.0, ""
    loops = sampled_mode(mode, r.controller, r.prefilter, list(members.transfer_functions),
                         sample_rate=rate)
    worst = max(loops.members, key=lambda m: m.spectral_radius)
    label = next((lab for tf, lab in zip(members.transfer_functions, members.labels,
                                         strict=True) if tf is worst.plant), "")
    return float(worst.spectral_radius), label


def _design_mode(inp: _Inputs, rig: Any, box: Any, fams: dict[str, Any], mode: str,
                 knobs: dict[str, int], note: Callable[[str], None]) -> tuple[Any, dict]:
    """One mode: designed over the rig's families and closed through the rig; when the
    kept pair's sampled loop is unstable on a linearized member of the contact
    certificate, designed again with those members pinned in every round's family."""
    from hydroqft.sim.scenario import load_scenario
    from hydroqft.studies.families import FAMILY_KINDS, problem_over
    from hydroqft.studies.rig_design import design_on_rig

    scenario = SCENARIOS[mode][1]
    problem = problem_over(inp.designs[mode], mode, fams,
                           name=f"{inp.designs[mode].name}@commissioned-rig")
    sc = load_scenario(scenario, base=rig)
    for line in sc.overrides:
        note(f"commission: note: {line}")
    run = dict(rounds=knobs["rounds"], samples=knobs["samples"], seed=knobs["seed"],
               workers=knobs["workers"], refit_prefilter=True)
    r = design_on_rig(problem, sc, box, **run)
    members = fams[FAMILY_KINDS[mode][3]]
    rho, where = _worst_member(r, members, mode, float(rig.sample_rate))
    pinned = None
    if rho >= 1.0:
        note(f"commission: designs: {mode}: the kept pair's sampled loop is unstable on a "
             f"linearized member of the certificate (spectral radius {rho:.4f}: {where}); "
             f"designing again with its {len(members.transfer_functions)} linearized "
             "members in every round")
        pinned = {"first_design_spectral_radius": rho, "member": where,
                  "first_design_G": str(r.controller.to_normalized()),
                  "first_design_pass_rate": r.rounds[r.chosen].pass_rate}
        r2 = design_on_rig(problem, sc, box, pinned=list(members.transfer_functions), **run)
        rho2, where2 = _worst_member(r2, members, mode, float(rig.sample_rate))
        pinned.update(pinned_G=str(r2.controller.to_normalized()),
                      pinned_pass_rate=r2.rounds[r2.chosen].pass_rate,
                      pinned_passed=r2.passed, pinned_spectral_radius=rho2)
        # the rig's verdict first: a pinned design that does not pass the rig is kept
        # only when the first one does not pass either and it passes more samples
        keep_first = not r2.passed and (r.passed or pinned["first_design_pass_rate"]
                                        >= pinned["pinned_pass_rate"])
        pinned["kept"] = "first" if keep_first else "pinned"
        if keep_first:
            note(f"commission: designs: {mode}: the redesign with the members pinned passes "
                 f"{100 * pinned['pinned_pass_rate']:.0f} % of the rig's samples; the first "
                 "design is kept (its contact loop is not certified there)")
        else:
            r, rho, where = r2, rho2, where2
    kept = r.rounds[r.chosen]
    data = {"design": problem.name, "plants": len(problem.family), "scenario": scenario,
            "passed": r.passed, "pass_rate": kept.pass_rate, "chosen_round": kept.round,
            "rounds": len(r.rounds), "scenario_overrides": list(sc.overrides),
            "linearized_members": len(members.transfer_functions),
            "prefilter_check": kept.prefilter_check, "lti_ok": kept.lti_ok,
            "max_spectral_radius_on_linearized": rho, "pinned_redesign": pinned,
            "G": str(r.controller.to_normalized()),
            "F": None if r.prefilter is None else str(r.prefilter.to_normalized()),
            "message": r.message}
    return r, data


def _pinned_words(pinned: dict[str, Any] | None) -> str:
    if not pinned:
        return ""
    if pinned["kept"] == "pinned":
        return ", redesigned with the certificate's members pinned"
    return (f"; its redesign with the certificate's members pinned passed only "
            f"{100 * pinned['pinned_pass_rate']:.0f} %, so the first design is kept")


def _designs(inp: _Inputs, rig: Any, box: Any, fams: dict[str, dict[str, Any]],
             knobs: dict[str, int], st: Stage, note: Callable[[str], None]) -> Any:
    """Stage 4: both designs over the rig's families, closed through the rig; the
    controllers file."""
    from hydroqft.controllers.file import ControllerPair, ControllerSet

    pairs, data, parts, passed = {}, {}, [], True
    for mode in SCENARIOS:
        r, data[mode] = _design_mode(inp, rig, box, fams[mode], mode, knobs, note)
        kept = r.rounds[r.chosen]
        pairs[mode] = ControllerPair(r.controller, r.prefilter)
        passed = passed and r.passed
        parts.append(f"{mode} {'passes' if r.passed else 'does NOT pass'} the rig "
                     f"({100 * kept.pass_rate:.0f} % of {knobs['samples']} samples, round "
                     f"{kept.round} of {len(r.rounds)}"
                     + _pinned_words(data[mode]["pinned_redesign"]) + ")")
        note(f"commission: designs: {parts[-1]}")
    ctl = ControllerSet(pairs, sample_rate=float(rig.sample_rate),
                        source="hydroqft commission (design_on_rig over the commissioning "
                        "box)")
    st.data = data
    st.status, st.line = ("ok" if passed else "not passed"), "; ".join(parts)
    return ctl


def _certificate(rig: Any, ctl: Any, box: Any, cert_points: int, st: Stage) -> Any:
    """Stage 5: the contact certificate of table6.1 on the rig."""
    from hydroqft.contact.certificate.report import certify_contact

    method, n = _cert_sampler(box, cert_points)
    cert = certify_contact("table6.1", params=rig, controllers=ctl, box=box,
                           box_method=method, box_n=n, bounce=False)
    js = cert.to_json()
    reasons = list(js.get("reasons") or [])
    st.data = {"certified": bool(js.get("certified")), "reasons": reasons,
               "box_points": f"{method}" + (f" ({n} points)" if n else "")}
    st.status = "ok" if st.data["certified"] else "not passed"
    more = f" (and {len(reasons) - 1} more, certificate.json)" if len(reasons) > 1 else ""
    st.line = ("certified" if st.data["certified"] else
               "NOT certified: " + (f"{reasons[0]}{more}" if reasons else
                                    "see certificate.json"))
    return cert


def _timed(st: Stage, note: Callable[[str], None], fn: Callable[[], Any]) -> Any:
    """Run one stage: time it; a HydroqftError or numerical failure marks it failed."""
    note(f"commission: {st.name} ...")
    t0 = time.perf_counter()
    try:
        value = fn()
    except (HydroqftError, ArithmeticError, ValueError, RuntimeError, MemoryError) as exc:
        st.status, st.line, value = "failed", f"{type(exc).__name__}: {exc}", None
    st.seconds = time.perf_counter() - t0
    note(f"commission: {st.verdict_line()}")
    return value


def commission(logs: Sequence[str | Path], out: str | Path, *, config: Any = None,
               box: Any = None, fit: Sequence[str] = DEFAULT_FIT,
               bounds: Any = None, position: str | Path | None = None,
               force: str | Path | None = None,
               samples: int = 100, rounds: int = 3, seed: int = 0, workers: int = 1,
               starts: int = 1, cert_points: int = 8, family_samples: int = 25,
               family_outputs: int = 4,
               note: Callable[[str], None] | None = None) -> CommissionResult:
    """Commission an actuator: calibrate, box, design, certify, export, report.

    Parameters
    ----------
    logs : sequence of path
        Logged experiments (docs/calibration.md's log format).
    out : path
        Output folder (written through a staged directory).
    config : path or ActuatorParameters, optional
        The user's rig, the start of the fit (default: the built-in rig).
    box : path or UncertaintyBox, optional
        Operating ranges (physical symbols only); default the thesis tables' relative
        ranges about the calibrated rig.
    fit : sequence of str
        Parameters to fit (thesis symbols); default :data:`DEFAULT_FIT`.
    bounds : mapping of str to (float, float), optional
        The fit's range per parameter (SI), over the calibration's default plausible
        ranges (:class:`~hydroqft.ident.calibration.Calibrator`'s ``bounds``).
    position, force : path, optional
        Design files (default the shipped ``position`` and ``force_nonlinear``).
    samples, rounds, seed, workers : int
        :func:`~hydroqft.studies.rig_design.design_on_rig`'s sweep samples, rounds,
        seed and worker processes (seed also of the calibration's starts).
    starts : int
        Calibration starting points.
    cert_points : int
        Most parameter points of the certificate: the box's vertices when there are
        at most this many, else this many Latin-hypercube points.
    family_samples, family_outputs : int
        Parameter sets per model-based family and acceptable outputs per set
        (:func:`~hydroqft.studies.families.design_families`).
    note : callable, optional
        Called with each progress line.

    Returns
    -------
    CommissionResult

    Raises
    ------
    HydroqftError
        Bad input (a log, the rig, the box, a fit symbol, a design file, a setting);
        nothing is written then.
    """
    from hydroqft._io import atomic_write_json, atomic_write_text, staged_directory

    say = note or (lambda _line: None)
    knobs = {"samples": samples, "rounds": rounds, "seed": seed, "workers": workers,
             "starts": starts, "cert_points": cert_points, "family_samples": family_samples,
             "family_outputs": family_outputs}
    inp = _check_inputs(logs, config, box, fit, {"position": position, "force": force},
                        knobs, starts, bounds)
    stages = [Stage(n) for n in STAGES]
    st = dict(zip(STAGES, stages, strict=True))
    files: list[str] = []
    with staged_directory(out) as tmp:
        def write(name: str, text: str) -> None:
            atomic_write_text(tmp / name, text)
            files.append(name)

        got = _timed(st["calibrate"], say, lambda: _calibrate(inp, st["calibrate"]))
        if got is not None:
            res, rig = got
            write("rig.toml", _rig_toml(res, rig, inp.sources))
            b = _timed(st["box"], say, lambda: _box(inp, res, rig, st["box"], say))
            if b is not None:
                write("box.toml", box_toml(b, "commissioning box: calibrated 95 % intervals "
                                              "and operating ranges"))
                fams = _timed(st["families"], say, lambda: _families(rig, b, knobs,
                                                                     st["families"], say))
                ctl = None if fams is None else _timed(
                    st["designs"], say, lambda: _designs(inp, rig, b, fams, knobs,
                                                         st["designs"], say))
                if ctl is not None:
                    ctl.write(tmp / "controllers.json")
                    files.append("controllers.json")
                    cert = _timed(st["certificate"], say, lambda: _certificate(
                        rig, ctl, b, cert_points, st["certificate"]))
                    if cert is not None:
                        atomic_write_json(tmp / "certificate.json", cert.to_json())
                        files.append("certificate.json")
                        _timed(st["c_export"], say, lambda: _export(tmp, rig, ctl,
                                                                    st["c_export"], files))
        rep = st["report"]
        rep.status, rep.line = "ok", "report.html and summary.json"
        result = CommissionResult(Path(out), stages, files)
        files += ["report.html", "summary.json"]
        atomic_write_text(tmp / "report.html", report_html(result))
        atomic_write_json(tmp / "summary.json", result.to_json())
        say(f"commission: {rep.verdict_line()}")
    return result


def _export(tmp: Path, rig: Any, ctl: Any, st: Stage, files: list[str]) -> None:
    """Stage 6: the C files at the rig's rate and saturation."""
    from hydroqft.controllers.c_export import export_c

    written = export_c(tmp / "c", controllers=ctl, sample_rate=float(rig.sample_rate),
                       u_max=float(rig.u_max), source=ctl.source)
    names = [f"c/{Path(p).name}" for p in written]
    files += names
    st.data = {"files": names, "sample_rate_hz": float(rig.sample_rate)}
    st.status, st.line = "ok", f"{', '.join(names)} at {float(rig.sample_rate):g} Hz"


# ------------------------------------------------------------------ the page
def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.5g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return "n/a" if v is None else str(v)


def _table(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    head = "".join(f"<th>{html.escape(k)}</th>" for k in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in r.values())
                   + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _refit_cell(check: dict[str, Any] | None) -> str:
    """The designs table's cell of the prefilter check (studies.rig_prefilter)."""
    if not check:
        return "n/a"
    before, after = check["step_limit_ratio_designed"], check["step_limit_ratio"]
    return f"yes ({before:.3g} -> {after:.3g})" if check["refit"] else f"no ({before:.3g})"


def report_html(result: CommissionResult) -> str:
    """``report.html``: the verdict, then one section per stage with its numbers.

    Parameters
    ----------
    result : CommissionResult

    Returns
    -------
    str
        A self-contained HTML page (no scripts, no external files).
    """
    v = result.verdict()
    out = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>hydroqft commission"
           "</title><style>body{font-family:sans-serif;max-width:60em;margin:2em auto}"
           "td,th{border:1px solid #ccc;padding:2px 6px}table{border-collapse:collapse}"
           ".ok{color:#070}.bad{color:#a00}</style></head><body>",
           "<h1>hydroqft commission</h1>",
           f"<h2 class='{'ok' if v['ok'] else 'bad'}'>Verdict: "
           f"{'OK' if v['ok'] else 'NOT OK'}</h2><ul>"
           + "".join(f"<li>{html.escape(line)}</li>" for line in v["stages"]) + "</ul>"]
    for s in result.stages:
        out.append(f"<h2>{html.escape(s.name)}: {html.escape(s.status)} "
                   f"({s.seconds:.1f} s)</h2><p>{html.escape(s.line)}</p>")
        d = s.data
        if s.name == "calibrate" and d:
            out.append(_table([{"parameter": k, **p} for k, p in d["parameters"].items()]))
            fits = ", ".join(f"{k} {v:.1f} %" for k, v in d["fit_percent"].items())
            out.append(f"<p>fit per record: {html.escape(fits)}</p>")
        elif s.name == "box" and d:
            out.append(_table([{"parameter": k, **p} for k, p in d["box"].items()]))
            out.append("<p>What the box replaces of the rig in the sweeps:</p><ul>"
                       + "".join(f"<li>{html.escape(x)}</li>" for x in d["overrides"])
                       + "</ul>" if d["overrides"] else "")
        elif s.name == "families" and d:
            out.append(_table([{"family": k, "plants": v["plants"],
                                "worst fit %": v["worst_fit_percent"]}
                               for k, v in d.items()]))
        elif s.name == "designs" and d:
            out.append(_table([{"mode": m, "design": p["design"], "scenario": p["scenario"],
                                "passed": p["passed"], "pass rate": p["pass_rate"],
                                "max spectral radius, linearized members":
                                p["max_spectral_radius_on_linearized"],
                                "redesigned with them pinned":
                                (p["pinned_redesign"] or {}).get("kept", "no"),
                                "F refit to the rig's limits (LTI step ratio)":
                                _refit_cell(p.get("prefilter_check")),
                                "LTI specs met": p.get("lti_ok"),
                                "G(s)": p["G"], "F(s)": p["F"]} for m, p in d.items()]))
        elif s.name == "certificate" and d:
            out.append("<ul>" + "".join(f"<li>{html.escape(str(r))}</li>"
                                        for r in d["reasons"]) + "</ul>")
        elif s.name == "c_export" and d:
            out.append("<ul>" + "".join(f"<li>{html.escape(f)}</li>" for f in d["files"])
                       + "</ul>")
    out.append("</body></html>")
    return "\n".join(out)
