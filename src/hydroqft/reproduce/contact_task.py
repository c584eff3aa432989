"""Step 4 of ``hydroqft reproduce``: the contact task of Ch. 6 (Figs. 6.2-6.4, Table
6.1) with the thesis's controllers and ours, reset vs bumpless switching, the mode
poles, the stability certificate, the C99 export, and their typed results."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydroqft._io import atomic_write_json, staged_directory
from hydroqft.errors import HydroqftError
from hydroqft.reproduce.config import CONTACT_SCENARIOS
from hydroqft.reproduce.context import LATER_NICE, Context, PendingFigures, one_line
from hydroqft.reproduce.scenarios import ScenarioEntry, ours_label, run_pair, scenario_outputs
from hydroqft.reproduce.status import summary_json_safe

__all__ = ["CExport", "ContactStep", "run_contact", "table61_targets"]


@dataclass(frozen=True)
class CExport:
    """The C99 export of our controllers: files (relative to the output folder),
    sample rate (Hz), saturation (V), switching threshold and hysteresis (N),
    minimum dwell (s), bumpless switching.

    Attributes
    ----------
    files : tuple of str
        The C files written, relative to the output folder.
    sample_rate_hz : float, Hz
        Sampling rate of the discretized controllers.
    u_max_v : float, V
        Saturation of the control voltage.
    threshold_n : float, N
        Force threshold of the position-to-force switch.
    hysteresis_n : float, N
        Hysteresis of the switch.
    min_dwell_s : float, s
        Minimum dwell time in a mode.
    bumpless : bool
        Bumpless switching (the new mode's state is initialized from the old).
    confirm_samples : int
        Samples at or above the threshold before the switch to force control
        (hydroqft's contact confirmation, :mod:`hydroqft.contact.confirmation`).
    """

    files: tuple[str, ...]
    sample_rate_hz: float
    u_max_v: float
    threshold_n: float
    hysteresis_n: float
    min_dwell_s: float
    bumpless: bool
    confirm_samples: int = 1

    def to_json(self) -> dict[str, Any]:
        """The export as JSON-ready data.

        Returns
        -------
        dict
            ``{files, sample_rate_hz (Hz), u_max_v (V), threshold_n (N),
            hysteresis_n (N), min_dwell_s (s), bumpless, confirm_samples}``.
        """
        return {"files": list(self.files), "sample_rate_hz": self.sample_rate_hz,
                "u_max_v": self.u_max_v, "threshold_n": self.threshold_n,
                "hysteresis_n": self.hysteresis_n, "min_dwell_s": self.min_dwell_s,
                "bumpless": self.bumpless, "confirm_samples": self.confirm_samples}


@dataclass(frozen=True)
class ContactStep:
    """Step 4: the contact scenarios by name, rebounds over the thesis-controller runs,
    Filippov uniqueness at every switch, reset vs bumpless switching and the mode poles
    (their JSON, or ``{"status": "pending", "reason": ...}``), the C export and the
    stability certificate (:class:`hydroqft.contact.certificate.report.ContactCertificate`,
    Sec. 6.2.3).

    Attributes
    ----------
    scenarios : mapping of str to ScenarioEntry
        The contact scenarios by name.
    total_rebounds : int
        Contact losses over the thesis-controller runs.
    filippov_all : bool
        Filippov uniqueness held at every switch (thesis-controller runs).
    total_rebounds_ours : int or None
        Contact losses over the runs with hydroqft's controllers (``None`` when they were
        not run).
    filippov_all_ours : bool or None
        Filippov uniqueness at every switch of those runs.
    switching : mapping
        Reset vs bumpless switching comparison (JSON, SI units).
    mode_poles : mapping
        The closed-loop poles of each mode (rad/s), or ``{"status": "pending",
        "reason": ...}``.
    c_export : CExport or None
        The C export (``None`` when not run).
    skipped : tuple of mapping
        The optional items left out, each with its ``reason``.
    certificate : ContactCertificate or None
        The stability certificate (``None`` when not computed).
    """

    scenarios: Mapping[str, ScenarioEntry]
    total_rebounds: int
    filippov_all: bool
    switching: Mapping[str, Any]
    mode_poles: Mapping[str, Any]
    c_export: CExport | None = None
    skipped: tuple[Mapping[str, Any], ...] = ()
    certificate: Any = None
    total_rebounds_ours: int | None = None
    filippov_all_ours: bool | None = None

    def to_json(self) -> dict[str, Any]:
        """The step as JSON-ready data.

        Returns
        -------
        dict
            ``{"contact": {<scenario>..., total_rebounds, filippov_all, switching,
            mode_poles, c_export, certificate}}`` without wall-clock timings.
        """
        out: dict[str, Any] = {k: e.to_json() for k, e in self.scenarios.items()}
        out["total_rebounds"] = self.total_rebounds
        out["filippov_all"] = self.filippov_all
        out["total_rebounds_ours"] = self.total_rebounds_ours
        out["filippov_all_ours"] = self.filippov_all_ours
        out["switching"] = dict(self.switching)
        out["mode_poles"] = dict(self.mode_poles)
        if self.c_export is not None:
            out["c_export"] = self.c_export.to_json()
        if self.certificate is not None:
            out["certificate"] = self.certificate.to_json()
        return {"contact": summary_json_safe(out)}


def table61_targets(metrics: dict[str, Any]) -> dict[str, Any]:
    """Table 6.1: every step's set-point reached (force within 2 %, position 0.5 mm)."""
    from hydroqft.contact import FORCE_TOLERANCE, POSITION_TOLERANCE

    checks = []
    for i, s in enumerate(metrics.get("steps", [])):
        target, final = s.get("target"), s.get("final_value")
        if target is None or final is None:
            checks.append({"step": i + 1, "met": False, "controlled": s.get("controlled")})
            continue
        if s["controlled"] == "force":
            tol = FORCE_TOLERANCE * abs(target)
        else:
            tol = POSITION_TOLERANCE
        err = final - target
        checks.append({"step": i + 1, "controlled": s["controlled"], "target": target,
                       "final_value": final, "error": err, "tolerance": tol,
                       "met": bool(abs(err) <= tol)})
    return {"steps": checks, "all_met": bool(checks) and all(c["met"] for c in checks)}


def _contact_module():
    try:
        import hydroqft.contact as contact
    except ImportError:
        return None
    if not all(hasattr(contact, n) for n in ("contact_mode_poles", "compare_switching")):
        return None
    return contact


def run_contact(ctx: Context) -> ContactStep:
    from hydroqft.controllers.library import PAIRS, get

    names = list(ctx.cfg.contact_scenarios or CONTACT_SCENARIOS)
    out: dict[str, ScenarioEntry] = {}
    skipped = []
    rebounds, filippov = {"thesis": 0, "ours": 0}, {"thesis": True, "ours": True}
    ran = set()
    c_export = None
    with staged_directory(ctx.out / "contact") as tmp, PendingFigures() as pending:
        for name in ctx.bar(names, "contact", "scenario"):
            t0 = time.perf_counter()
            sc, results = run_pair(ctx, name)
            entry = scenario_outputs(tmp, "contact", name, sc, results, ours_label(ctx),
                                     pending)
            targets = {}
            for v, (_, runs) in entry.variants().items():
                for rm in runs.values():
                    if v in rebounds:
                        ran.add(v)
                        rebounds[v] += int(rm.get("rebounds") or 0)
                        filippov[v] = filippov[v] and all(
                            e["filippov_unique"] for e in rm.get("contact_events", []))
                if name == "table6.1":
                    label = sc.runs[0][0]
                    src = results["hydroqft" if v == "ours" else "thesis"]
                    targets[v] = summary_json_safe(table61_targets(
                        src.metrics["runs"][label]))
            out[name] = dataclasses.replace(entry, targets=targets)
            ctx.log(f"contact task: {name}", time.perf_counter() - t0)
        contact = _contact_module()
        if contact is None:
            reason = "hydroqft.contact (mode poles, reset vs bumpless) not available"
            switching = {"status": "pending", "reason": reason}
            poles: dict[str, Any] = {"status": "pending", "reason": reason}
            skipped.append({"item": "switching and mode poles", "reason": reason})
        else:
            t0 = time.perf_counter()
            sw = contact.compare_switching("table6.1", params=ctx.cfg.params())
            switching = summary_json_safe(sw.to_json())
            atomic_write_json(tmp / "switching.json", switching)
            poles = {}
            pos_f = ctx.families.get("position")
            frc_f = ctx.families.get("force")
            if pos_f is not None and frc_f is not None:
                pairs = {"thesis": (tuple(get(n) for n in PAIRS["position"]),
                                    tuple(get(n) for n in PAIRS["force-nonlinear"]))}
                if _both_modes(ctx):
                    c = ctx.controllers
                    pairs["hydroqft"] = ((c["position"]["G"], c["position"]["F"]),
                                         (c["force"]["G"], c["force"]["F"]))
                for v, (pp, fp) in pairs.items():
                    poles[v] = summary_json_safe(contact.contact_mode_poles(
                        pp, fp, pos_f.transfer_functions, frc_f.transfer_functions,
                        sample_rate=ctx.cfg.params().sample_rate).to_json())
            atomic_write_json(tmp / "mode_poles.json", poles)
            ctx.log("contact task: reset vs bumpless, mode poles", time.perf_counter() - t0)
        certificate = _certificate(ctx, tmp, skipped)
        if _both_modes(ctx):
            c_export = _export_c(ctx, tmp)
        elif ctx.controllers:
            skipped.append({"item": "C99 export", "reason": "the controllers file holds "
                            f"only {', '.join(ctx.controllers)}; the contact task's C needs "
                            "position and force"})
    ours = "ours" in ran
    return ContactStep(out, total_rebounds=rebounds["thesis"], filippov_all=filippov["thesis"],
                       switching=switching, mode_poles=poles, c_export=c_export,
                       skipped=tuple(skipped), certificate=certificate,
                       total_rebounds_ours=rebounds["ours"] if ours else None,
                       filippov_all_ours=filippov["ours"] if ours else None)


def _both_modes(ctx: Context) -> bool:
    """Our controllers (designs or the controllers file) hold both modes."""
    return {"position", "force"} <= set(ctx.controllers)


def _certificate(ctx: Context, tmp: Path, skipped: list[dict[str, Any]]) -> Any:
    """The contact-task stability certificate (Sec. 6.2.3) of the thesis controllers on
    the configured rig, written to ``certificate.json``; None (and a skipped item) when
    it cannot be computed (the reason in the step's skipped items). Quick runs leave out
    the bouncing validation."""
    import numpy as np

    t0 = time.perf_counter()
    job = ctx.ahead.pop("certificate", None)
    try:
        cert = job.result() if job is not None else _certify(ctx.params, not ctx.quick)
    except (HydroqftError, ImportError, np.linalg.LinAlgError) as exc:
        # LinAlgError: a numerical failure of the LMI's linear algebra (the stiff
        # 25 kg / 2000 psi family that raised it is now solved in scaled coordinates,
        # tests/test_certificate_stiff.py); the rest of the contact task stands without it
        skipped.append({"item": "stability certificate", "reason": one_line(exc)})
        return None
    atomic_write_json(tmp / "certificate.json", summary_json_safe(cert.to_json()))
    ctx.log("contact task: stability certificate" + (
        " (computed in a second process meanwhile; the wait)"
        if job is not None and job.forked else ""), time.perf_counter() - t0)
    return cert


def start_ahead(ctx: Context) -> None:
    """Start the contact-task certificate in a second process (before the step that
    :data:`hydroqft.reproduce.pipeline.AHEAD_BEFORE` names): it depends only on the rig
    (the thesis's controllers), so it overlaps the families and/or the designs;
    :func:`_certificate` takes its result (the same as computed there)."""
    from hydroqft._safety import Background

    ctx.ahead["certificate"] = Background(_certify, ctx.params, not ctx.quick,
                                          nice=LATER_NICE)


def _certify(params: Any, bounce: bool) -> Any:
    from hydroqft.contact.certificate.report import certify_contact

    return certify_contact(params=params, bounce=bounce)


def _export_c(ctx: Context, tmp: Path) -> CExport:
    """Our designed force/position controllers and the contact switching logic of the
    Table 6.1 scenario as dependency-free C99 (``contact/c/``)."""
    from hydroqft.contact.confirmation import HYDROQFT_CONFIRM
    from hydroqft.controllers.c_export import LoopDesign, export_c

    setup = ctx.scenario("table6.1").runs[0][1]
    sw, pr = setup.switching, setup.params
    c = ctx.controllers
    files = export_c(tmp / "c", position=LoopDesign(c["position"]["G"], c["position"]["F"]),
                     force=LoopDesign(c["force"]["G"], c["force"]["F"]),
                     sample_rate=pr.sample_rate, u_max=pr.u_max, threshold=sw.threshold,
                     hysteresis=sw.hysteresis, min_dwell=sw.min_dwell, bumpless=sw.bumpless,
                     confirm=max(HYDROQFT_CONFIRM, sw.confirm),
                     source=ctx.controller_set.source if ctx.controller_set is not None
                     else "hydroqft reproduce (qft/controllers.json)")
    ctx.log("contact task: C99 export of our controllers", 0.0)
    return CExport(files=tuple(f"contact/c/{p.name}" for p in files),
                   sample_rate_hz=float(pr.sample_rate), u_max_v=float(pr.u_max),
                   threshold_n=float(sw.threshold), hysteresis_n=float(sw.hysteresis),
                   min_dwell_s=float(sw.min_dwell), bumpless=bool(sw.bumpless),
                   confirm_samples=max(HYDROQFT_CONFIRM, sw.confirm))
