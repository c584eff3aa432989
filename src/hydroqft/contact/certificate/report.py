"""The contact-task stability certificate end to end, and its report section.

:func:`certify_contact` joins the pieces of Sec. 6.2.3 for the rig it is given (the
user's rig file with the scenario's values on top) and the controllers the scenario
runs:

1. per mode, the sampled closed loops over the rig's own family (the linearized model
   of Ch. 4/5 at every parameter point and operating point,
   :mod:`hydroqft.contact.certificate.rig_family`, ZOH-sampled at the rig's
   ``sample_rate``, closed with the scenario's controllers) and their Lyapunov
   certificates (:mod:`hydroqft.contact.certificate.modes`). A member whose sampled loop
   has spectral radius >= 1 makes the certificate fail (``certified = False``, the
   member and its radius in ``reasons``); the later steps are then skipped;
2. the dwell time for any contact sequence, with reset and with bumpless switching
   (:mod:`hydroqft.contact.certificate.dwell`), against the scenario's configured
   switching;
3. the transition construction (6.8)-(6.10) at every contact event of the scenario's
   runs (:mod:`hydroqft.contact.certificate.events`);
4. a forced bouncing run of the rig at and below the certified dwell.

:func:`certificate_html` renders the result as an HTML fragment for the report.
"""

from __future__ import annotations

import html
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hydroqft._display import fmt, html_table, short_repr
from hydroqft.contact.certificate.events import bouncing_validation, transition_events
from hydroqft.contact.certificate.family import DwellCertificate, certify_dwell
from hydroqft.contact.certificate.modes import ModeCertificate, certify_mode, sampled_mode
from hydroqft.contact.certificate.rig_family import RigFamily, rig_family
from hydroqft.errors import HydroqftError

if TYPE_CHECKING:
    from pathlib import Path

    from hydroqft.controllers.file import ControllerSet
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.params.uncertainty import UncertaintyBox

__all__ = ["ContactCertificate", "certificate_html", "certify_contact"]


@dataclass(frozen=True, eq=False)
class ContactCertificate:
    """Everything :func:`certify_contact` found; ``to_json()`` gives a JSON-ready dict.

    ``certified`` is the verdict: every member of both modes' families has a stable
    sampled closed loop (so each mode has its Lyapunov functions); ``reasons`` says why
    not. ``dwell`` holds the reset and bumpless certificates (empty when not certified);
    ``configured`` is the one of the scenario's switching (``switch`` says which);
    ``events`` are per run label.

    Attributes
    ----------
    sample_rate : float, Hz
        The rig's controller rate.
    position, force : ModeCertificate
        The Lyapunov certificates of each mode over its family.
    family : RigFamily
        The members (parameters, operating points) of both modes.
    dwell : dict of str to DwellCertificate
        The ``"reset"`` and ``"bumpless"`` dwell certificates.
    switch : str
        The scenario's switching, ``"reset"`` or ``"bumpless"``.
    scenario : str
        The contact scenario checked.
    switching : dict
        Its switching configuration: ``threshold`` (N), ``hysteresis`` (N),
        ``min_dwell`` (s), ``bumpless``.
    events : dict of str to list of dict
        The transition checks of every contact event, by run label.
    bouncing : list of dict
        The forced bouncing validation, one row per dwell (empty when not run).
    seconds : dict of str to float, s
        Wall time of each part and the total.
    overrides : tuple of str
        The rig parameters the scenario's own values replace (``Scenario.overrides``).
    controllers : str
        Where the controllers come from (a controllers file, or the scenario's names).
    """

    sample_rate: float
    position: ModeCertificate
    force: ModeCertificate
    family: RigFamily
    dwell: dict[str, DwellCertificate]
    switch: str
    scenario: str
    switching: dict[str, Any]
    events: dict[str, list[dict[str, Any]]]
    bouncing: list[dict[str, Any]]
    seconds: dict[str, float]
    overrides: tuple[str, ...] = ()
    controllers: str = ""

    @property
    def configured(self) -> DwellCertificate | None:
        return self.dwell.get(self.switch)

    @property
    def covered(self) -> bool:
        return self.configured is not None and self.configured.covered

    @property
    def certified(self) -> bool:
        """Every member of both families has a stable sampled loop."""
        return self.position.all_stable and self.force.all_stable

    @property
    def reasons(self) -> list[str]:
        """One line per member whose sampled closed loop is not stable."""
        out = []
        for cert in (self.position, self.force):
            members = self.family.members(cert.mode.name)
            for m, r in zip(members, cert.spectral_radii, strict=True):
                if r >= 1.0:
                    out.append(f"{cert.mode.name} mode not certified: the sampled loop of "
                               f"member {m.label()} has spectral radius {r:.4f} >= 1 "
                               f"(unstable at {self.sample_rate:g} Hz)")
        return out

    def verdict(self) -> str:
        """The one-line verdict the CLI prints first."""
        n = len(self.family.position) + len(self.family.force)
        if not self.certified:
            return (f"NOT CERTIFIED: {len(self.reasons)} of {n} members have an unstable "
                    f"sampled loop at {self.sample_rate:g} Hz")
        cov = ("covered" if self.covered else "NOT covered") if self.configured else "n/a"
        return (f"CERTIFIED: both modes stable for all {n} members at "
                f"{self.sample_rate:g} Hz (configured dwell {cov} by the dwell certificate)")

    def __repr__(self) -> str:
        cfg = self.configured
        items = [(name, f"{len(c.spectral_radii)} members, max |z| "
                        f"{fmt(float(max(c.spectral_radii, default=math.nan)))}")
                 for name, c in (("position", self.position), ("force", self.force))]
        items += [("scenario", self.scenario), ("switch", self.switch),
                  ("dwell", "none" if cfg is None or cfg.dwell_samples is None
                   else f"{cfg.dwell_samples} samples, configured {cfg.configured_samples}")]
        return short_repr(type(self).__name__, self.verdict(), items)

    def _repr_html_(self) -> str:
        return html_table(self)

    def to_pandas(self) -> Any:
        """One row per member of each mode.

        Returns
        -------
        pandas.DataFrame
            ``mode``, ``member`` (its label: parameters, operating point, run),
            ``spectral_radius`` of its sampled closed loop (stable below 1) and ``rho``
            (its own Lyapunov function's contraction factor per sample).
        """
        import pandas as pd

        rows = []
        for cert in (self.position, self.force):
            members = self.family.members(cert.mode.name)
            for m, r, rho in zip(members, cert.spectral_radii, cert.member_rho, strict=True):
                rows.append({"mode": cert.mode.name, "member": m.label(),
                             "spectral_radius": float(r), "rho": float(rho)})
        return pd.DataFrame(rows, columns=["mode", "member", "spectral_radius", "rho"])

    def _family_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"source": self.family.source}
        for cert in (self.position, self.force):
            out[cert.mode.name] = [{**m.to_json(), "spectral_radius": float(r)}
                                   for m, r in zip(self.family.members(cert.mode.name),
                                                   cert.spectral_radii, strict=True)]
        return out

    def summary_lines(self) -> list[str]:
        """What ``hydroqft contact certify`` prints: the verdict first, its reasons, each
        mode's family, the dwell bounds, the configured switch and the switch events.

        Returns
        -------
        list of str
            One line each (from :meth:`to_json`).
        """
        j = self.to_json()
        lines = [self.verdict()]
        for reason in j["reasons"]:
            lines.append(f"  {reason}")
        for name in ("position", "force"):
            m = j["modes"][name]
            common = (f"common P, rho = {m['common']['rho']:.5f}" if m["common"]["feasible"]
                      else "no common P (per-member P only)")
            lines.append(f"{name}: {m['n_members']} members, max |z| = "
                         f"{m['max_spectral_radius']:.5f}, {common}, decay "
                         f"{m['decay_rate']:.3g} 1/s")
        for name, d in j["dwell"].items():
            lines.append(f"dwell ({name}): {d['dwell_samples']} samples in force mode "
                         f"(rate/jump bound {d['rate_jump_dwell_samples']}; worst pair by LMI "
                         f"{d['worst_pair_lmi_dwell_samples']}; periodic switching diverges "
                         f"up to {d['brute_force'].get('longest_divergent_force_samples')})")
        c = j["configured"]
        if j["dwell"]:
            lines.append(f"{c['scenario']} ({c['switch']}): configured "
                         f"{c['configured_samples']} samples -> "
                         f"{'covered' if c['covered'] else 'NOT covered'}")
        for label, evs in j["transition"].items():
            for e in evs:
                lines.append(f"  {label} t={e['time']:.3f} s: Filippov {e['filippov_unique']},"
                             f" nu = {e['nu']:.4g}, hull < 0: {e['hull_negative']}")
        return lines

    def to_json(self) -> dict[str, Any]:
        """The certificate as JSON-ready data.

        Returns
        -------
        dict
            ``{certified, reasons, overrides, sample_rate_hz, controllers, family,
            modes: {position, force}, dwell: {reset, bumpless}, configured, transition,
            bouncing, seconds (s)}``.
        """
        cfg = self.configured
        return {"certified": self.certified, "reasons": self.reasons,
                "overrides": list(self.overrides), "sample_rate_hz": self.sample_rate,
                "controllers": self.controllers, "family": self._family_json(),
                "modes": {"position": self.position.to_json(),
                          "force": self.force.to_json()},
                "dwell": {k: v.to_json() for k, v in self.dwell.items()},
                "configured": {"scenario": self.scenario, "switch": self.switch,
                               **self.switching,
                               "configured_samples": cfg.configured_samples if cfg else None,
                               "certified_samples": cfg.dwell_samples if cfg else None,
                               "covered": self.covered},
                "transition": self.events, "bouncing": self.bouncing,
                "seconds": self.seconds}


def _contact_scenario(scenario: str | Path, params: ActuatorParameters | None,
                      controllers: ControllerSet | str | Path | None) -> Any:
    from hydroqft.sim.scenario import load_scenario

    sc = load_scenario(scenario, base=params, controllers=controllers)
    if any(s.control != "contact" for _, s in sc.runs):
        raise HydroqftError(f"scenario '{sc.name}' is not a contact task (control = "
                            "'contact'); use table6.1, fig6.2 or fig6.3")
    ctl = sc.runs[0][1].controllers
    for what in ("position", "force"):
        if getattr(ctl, what) is None:
            raise HydroqftError(f"scenario '{sc.name}' has no {what} controller; give one "
                                "in its [controllers] or with a controllers file")
    return sc


def _bounce(dwell: DwellCertificate, setup: Any, certs: tuple[ModeCertificate, ...],
            fs: float) -> list[dict[str, Any]]:
    """The forced bouncing validation at and below the certified dwell, on the run's rig
    and controllers."""
    sw = setup.switching
    d = dwell.dwell_samples
    cases = {"below (1 sample)": 1, "below (20 samples)": 20}
    if d is not None:
        cases = {"certified": d, **cases}
    # the environment keeps moving for three certified dwells, so the dwell expires
    # (and the logic may switch back) several times during the bouncing
    moving = max(2.0, 3.0 * (d or 1) / fs)
    p = setup.params
    return bouncing_validation(cases, sample_rate=fs, bumpless=sw.bumpless,
                               hysteresis=sw.hysteresis, threshold=sw.threshold,
                               moving=moving, duration=moving + 1.0, certificates=certs,
                               params=p, k_e=p.environment_stiffness,
                               x_star=p.environment_position, controllers=setup.controllers)


def certify_contact(scenario: str | Path = "table6.1", *,
                    params: ActuatorParameters | None = None,
                    controllers: ControllerSet | str | Path | None = None,
                    box: UncertaintyBox | None = None, box_method: str = "vertices",
                    box_n: int | None = None, bounce: bool = True,
                    solver: str | None = None) -> ContactCertificate:
    """Certify the contact controller the scenario runs, on the rig it is given.

    Parameters
    ----------
    scenario : str or path-like
        Contact scenario (built-in name or TOML path): its runs give the operating
        points, the controllers, the switching and the contact events checked.
    params : ActuatorParameters, optional
        The user's rig (the scenario's values go on top); default the built-in actuator.
    controllers : ControllerSet or path-like, optional
        A controllers file replacing the scenario's controllers.
    box : UncertaintyBox, optional
        Parameter points of the family (its physical symbols applied to every run's rig);
        default the runs' rigs and the rig's own k_e.
    box_method : str
        Sampler of ``box`` (``"vertices"``, ``"lhs"``, ...).
    box_n : int, optional
        Points of the sampler.
    bounce : bool
        Run the forced bouncing validation.
    solver : str, optional
        cvxpy solver for the common Lyapunov LMI.

    Returns
    -------
    ContactCertificate
        The certificate; ``certified`` is False when a member's sampled loop is unstable
        (the dwell, transition and bouncing steps are then skipped).
    """
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.sim.runner import run_scenario

    t0 = time.perf_counter()
    base = params if params is not None else ActuatorParameters.default()
    sc = _contact_scenario(scenario, params, controllers)
    setup0 = sc.runs[0][1]
    fam = rig_family(sc, base, box=box, box_method=box_method, box_n=box_n)
    fs = fam.sample_rate
    ctl = setup0.controllers
    pos = certify_mode(sampled_mode("position", ctl.position, ctl.position_prefilter,
                                    [m.plant for m in fam.position], sample_rate=fs),
                       solver=solver)
    frc = certify_mode(sampled_mode("force", ctl.force, ctl.force_prefilter,
                                    [m.plant for m in fam.force], sample_rate=fs),
                       solver=solver)
    t1 = time.perf_counter()
    sw = setup0.switching
    switch = "bumpless" if sw.bumpless else "reset"
    dwell: dict[str, DwellCertificate] = {}
    events: dict[str, list[dict[str, Any]]] = {}
    rows: list[dict[str, Any]] = []
    t2 = t3 = t1
    if pos.all_stable and frc.all_stable:
        dwell = {name: certify_dwell(pos, frc, stiffness=fam.stiffnesses, bumpless=b,
                                     min_dwell=sw.min_dwell, hysteresis=sw.hysteresis)
                 for name, b in (("reset", False), ("bumpless", True))}
        t2 = time.perf_counter()
        result = run_scenario(sc)
        events = {label: transition_events(res, pos, frc) for label, res in result.results}
        for label, evs in events.items():     # beside the runner's own Filippov check
            ref = result.metrics["runs"][label].get("contact_events", [])
            for ev, r in zip(evs, ref, strict=False):
                ev["runner_filippov_unique"] = r.get("filippov_unique")
        t3 = time.perf_counter()
        if bounce:
            rows = _bounce(dwell[switch], setup0, (pos, frc), fs)
    t4 = time.perf_counter()
    return ContactCertificate(
        sample_rate=fs, position=pos, force=frc, family=fam, dwell=dwell, switch=switch,
        scenario=sc.name,
        switching={"threshold": sw.threshold, "hysteresis": sw.hysteresis,
                   "min_dwell": sw.min_dwell, "bumpless": sw.bumpless},
        events=events, bouncing=rows,
        seconds={"modes": t1 - t0, "dwell": t2 - t1, "transition": t3 - t2,
                 "bouncing": t4 - t3, "total": t4 - t0},
        overrides=tuple(sc.overrides),
        controllers=sc.controllers_source or "the scenario's controllers")


def _f(v: Any, digits: int = 4) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "&infin;"
        return f"{v:.{digits}g}"
    return html.escape(str(v))


def _table(head: list[str], rows: list[list[Any]]) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{_f(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def certificate_html(cert: ContactCertificate) -> str:
    """HTML fragment (a ``<section>``) of the contact-task stability certificate.

    Parameters
    ----------
    cert : ContactCertificate
        From :func:`certify_contact`.

    Returns
    -------
    str
        Per mode the certificate (common P or not, decay rate), the dwell time in
        samples against the configured one, the transition checks per contact event
        and the bouncing validation.
    """
    j = cert.to_json()
    parts = ["<section id=\"contact-certificate\"><h2>Contact-task stability certificate "
             "(Sec. 6.2.3)</h2>", f"<p><b>{html.escape(cert.verdict())}</b></p>"]
    if j["reasons"]:
        parts.append("<ul>" + "".join(f"<li>{html.escape(r)}</li>" for r in j["reasons"])
                     + "</ul>")
    parts += [f"<p>{html.escape(line)}</p>" for line in j["overrides"]]
    rows = []
    for name in ("position", "force"):
        m = j["modes"][name]
        c = m["common"]
        rows.append([name, m["n_members"], m["max_spectral_radius"],
                     "yes" if c["feasible"] else "no", c["rho"] if c["feasible"] else None,
                     m["member_lyapunov"]["max_rho"], m["rho"], m["decay_rate"]])
    parts.append(_table(["mode", "members", "max |z|", "common P", "rho (common P)",
                         "rho (worst member P)", "rho used", "decay rate 1/s"], rows))
    for name in ("position", "force"):
        c = j["modes"][name]["common"]
        if not c["feasible"]:
            parts.append(f"<p><b>{name}:</b> {html.escape(c['reason'])}</p>")
    if not j["dwell"]:
        parts.append("</section>")
        return "\n".join(parts)
    rows = []
    for name, d in j["dwell"].items():
        rows.append([name, d["dwell_samples"], d["dwell_seconds"],
                     d["rate_jump_dwell_samples"], d["worst_pair"]["mu_balanced"],
                     d["worst_pair_lmi_dwell_samples"],
                     d["brute_force"].get("longest_divergent_force_samples"),
                     d["configured_samples"], d["covered"]])
    parts.append("<h3>Dwell time for any contact sequence</h3>")
    parts.append(_table(["switch", "certified force-mode dwell (samples)", "(s)",
                         "rate/jump bound (samples)", "jump ratio mu (worst pair)",
                         "worst pair by LMI (samples)",
                         "longest divergent periodic force segment (samples)",
                         "configured (samples)", "covered"], rows))
    cfg = j["configured"]
    verdict = "covered" if cfg["covered"] else "NOT covered"
    parts.append(f"<p>Scenario {html.escape(cfg['scenario'])}: {cfg['switch']} switch, "
                 f"min_dwell {_f(cfg['min_dwell'])} s (force mode at least "
                 f"{cfg['configured_samples']} sample(s)), "
                 f"hysteresis {_f(cfg['hysteresis'])} N: <b>{verdict}</b> by the certified "
                 f"{_f(cfg['certified_samples'])} samples. The hysteresis does not bound the "
                 "dwell in this analysis.</p>")
    rows = []
    for label, evs in j["transition"].items():
        for e in evs:
            rows.append([label, e["time"], e["approach_velocity"], e["desired_velocity"],
                         e["filippov_unique"], e["V_p_minus"], e["V_f_plus"], e["nu"],
                         e["Vdot_1"], e["Vdot_2"], e["hull_negative"],
                         e["hull_negative_all_members"]])
    parts.append("<h3>Transition (6.8)-(6.10) per contact event</h3>")
    parts.append(_table(["run", "t (s)", "x' (m/s)", "x'_d (m/s)", "Filippov unique",
                         "V_p-", "V_f+", "nu", "Vdot_1*", "Vdot_2*", "hull < 0",
                         "hull < 0 (all members)"], rows) if rows
                 else "<p>No position-to-force switch in the runs.</p>")
    if cert.bouncing:
        parts.append("<h3>Forced bouncing (environment moves away and back)</h3>")
        parts.append(_table(["dwell", "samples", "switches", "shortest force segment",
                             "max force (N)", "max |u| (V)", "bounded",
                             "final force mean (N)", "std (N)", "contact events",
                             "x' < x'_d", "hull < 0 at every event"],
                            [[r["label"], r["dwell_samples"], r["switches"],
                              r["shortest_force_segment"], r["max_force"], r["max_abs_u"],
                              r["bounded"], r["final_force_mean"], r["final_force_std"],
                              r.get("events"), r.get("filippov_violations"),
                              r.get("hull_negative_all_events")]
                             for r in cert.bouncing]))
    parts.append("</section>")
    return "\n".join(parts)

