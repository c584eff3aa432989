"""The contact-task stability certificate end to end, and its report section.

:func:`certify_contact` joins the pieces of Sec. 6.2.3 for the thesis rig (or a
user's rig parameters):

1. per mode, the sampled closed loops over the design families (position (5.9) with
   G (5.20), F (5.21); force (4.46) with G (4.54), F (4.55)) and their Lyapunov
   certificates (:mod:`hydroqft.contact.certificate.modes`);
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

from hydroqft.contact.certificate.events import bouncing_validation, transition_events
from hydroqft.contact.certificate.family import DwellCertificate, certify_dwell
from hydroqft.contact.certificate.modes import ModeCertificate, certify_mode, sampled_mode
from hydroqft.errors import HydroqftError

if TYPE_CHECKING:
    from hydroqft.params.actuator import ActuatorParameters

__all__ = ["ContactCertificate", "certificate_html", "certify_contact"]


@dataclass(frozen=True, eq=False)
class ContactCertificate:
    """Everything :func:`certify_contact` found; ``to_json()`` gives a JSON-ready dict.

    ``dwell`` holds the reset and bumpless certificates; ``configured`` is the one of
    the scenario's switching (``switch`` says which); ``events`` are per run label.

    Attributes
    ----------
    fs : float, Hz
        Controller sampling rate.
    position, force : ModeCertificate
        The Lyapunov certificates of each mode over its family.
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
    """

    fs: float
    position: ModeCertificate
    force: ModeCertificate
    dwell: dict[str, DwellCertificate]
    switch: str
    scenario: str
    switching: dict[str, Any]
    events: dict[str, list[dict[str, Any]]]
    bouncing: list[dict[str, Any]]
    seconds: dict[str, float]

    @property
    def configured(self) -> DwellCertificate:
        return self.dwell[self.switch]

    @property
    def covered(self) -> bool:
        return self.configured.covered

    def to_json(self) -> dict[str, Any]:
        """The certificate as JSON-ready data.

        Returns
        -------
        dict
            ``{fs (Hz), modes: {position, force}, dwell: {reset, bumpless}, configured,
            transition, bouncing, seconds (s)}``.
        """
        return {"fs": self.fs,
                "modes": {"position": self.position.to_json(),
                          "force": self.force.to_json()},
                "dwell": {k: v.to_json() for k, v in self.dwell.items()},
                "configured": {"scenario": self.scenario, "switch": self.switch,
                               **self.switching,
                               "configured_samples": self.configured.configured_samples,
                               "certified_samples": self.configured.dwell_samples,
                               "covered": self.covered},
                "transition": self.events, "bouncing": self.bouncing,
                "seconds": self.seconds}


def certify_contact(*, params: ActuatorParameters | None = None, scenario: str = "table6.1",
                    bounce: bool = True, solver: str | None = None) -> ContactCertificate:
    """Certify the thesis contact controller over its families.

    Parameters
    ----------
    params : ActuatorParameters, optional
        The rig (sampling rate, environment stiffness); default the thesis rig.
    scenario : str
        Contact scenario whose switching configuration is checked and whose contact
        events get the transition checks (built-in name or TOML path).
    bounce : bool
        Run the forced bouncing validation.
    solver : str, optional
        cvxpy solver for the common Lyapunov LMI.

    Returns
    -------
    ContactCertificate
        The certificate.
    """
    from hydroqft.controllers.library import PAIRS, get
    from hydroqft.params.uncertainty import load_box
    from hydroqft.qft.design import load_design
    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import load_scenario

    t0 = time.perf_counter()
    sc = load_scenario(scenario, base=params)
    if any(s.control != "contact" for _, s in sc.runs):
        raise HydroqftError(f"scenario '{sc.name}' is not a contact task (control = "
                            "'contact'); use table6.1, fig6.2 or fig6.3")
    setup0 = sc.runs[0][1]
    fs = float(setup0.params.sample_rate)
    gp, fp = (get(n) for n in PAIRS["position"])
    gf, ff = (get(n) for n in PAIRS["force-nonlinear"])
    pos = certify_mode(sampled_mode("position", gp, fp, load_design("position").family,
                                    fs=fs), solver=solver)
    frc = certify_mode(sampled_mode("force", gf, ff, load_design("force_nonlinear").family,
                                    fs=fs), solver=solver)
    t1 = time.perf_counter()
    box = load_box("4.2").entries["k_e"]
    ks = sorted({box.low, box.high, *(float(s.params.environment_stiffness)
                                      for _, s in sc.runs)})
    sw = setup0.switching
    dwell = {name: certify_dwell(pos, frc, stiffness=ks, bumpless=b, min_dwell=sw.min_dwell,
                                 hysteresis=sw.hysteresis)
             for name, b in (("reset", False), ("bumpless", True))}
    t2 = time.perf_counter()
    result = run_scenario(sc)
    events = {label: transition_events(res, pos, frc) for label, res in result.results}
    for label, evs in events.items():     # beside the runner's own Filippov check
        ref = result.metrics["runs"][label].get("contact_events", [])
        for ev, r in zip(evs, ref, strict=False):
            ev["runner_filippov_unique"] = r.get("filippov_unique")
    t3 = time.perf_counter()
    switch = "bumpless" if sw.bumpless else "reset"
    rows: list[dict[str, Any]] = []
    if bounce:
        d = dwell[switch].dwell_samples
        cases = {"below (1 sample)": 1, "below (20 samples)": 20}
        if d is not None:
            cases = {"certified": d, **cases}
        # the environment keeps moving for three certified dwells, so the dwell expires
        # (and the logic may switch back) several times during the bouncing
        moving = max(2.0, 3.0 * (d or 1) / fs)
        rows = bouncing_validation(cases, fs=fs, bumpless=sw.bumpless,
                                   hysteresis=sw.hysteresis, threshold=sw.threshold,
                                   moving=moving, duration=moving + 1.0,
                                   certificates=(pos, frc), params=params)
    t4 = time.perf_counter()
    return ContactCertificate(
        fs=fs, position=pos, force=frc, dwell=dwell, switch=switch, scenario=sc.name,
        switching={"threshold": sw.threshold, "hysteresis": sw.hysteresis,
                   "min_dwell": sw.min_dwell, "bumpless": sw.bumpless},
        events=events, bouncing=rows,
        seconds={"modes": t1 - t0, "dwell": t2 - t1, "transition": t3 - t2,
                 "bouncing": t4 - t3, "total": t4 - t0})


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
             "(Sec. 6.2.3)</h2>"]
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

