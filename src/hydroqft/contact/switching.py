"""Contact-task experiments on the virtual rig (Chapter 6, Sec. 6.2).

* :func:`compare_switching`: the contact task (Table 6.1 by default) run with the
  incoming controller reset at the switch (the thesis's plain switch) and with
  bumpless transfer; per variant the control jump at each switch, the force
  overshoot and settling after contact, rebounds, the number of switches, the
  Filippov condition of Sec. 6.2.2 per contact event (taken from the runner's
  ``contact_events`` metric) and whether Table 6.1's targets are met
  (:mod:`hydroqft.contact.metrics`).
* :func:`chattering_demo`: a force set-point at the threshold with a noisy load
  cell makes the plain threshold switch chatter; hysteresis or a dwell time
  remove it (switch counts).

Every result is a frozen dataclass with ``to_json()`` giving JSON-ready dicts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hydroqft.contact.metrics import force_segments, position_segments, switch_jumps
from hydroqft.controllers.modes import Mode
from hydroqft.errors import HydroqftError

__all__ = [
    "ChatteringDemo",
    "SwitchingComparison",
    "SwitchingVariant",
    "chattering_demo",
    "compare_switching",
]



# --------------------------------------------------------------------------- switching
@dataclass(frozen=True)
class SwitchingVariant:
    """One run of the contact task with one switching configuration.

    ``u_jumps``: per switch (time, direction, ``u_jump`` = |u(k) - u(k-1)| at the
    switch sample k, the discontinuity the state initialization causes, and
    ``u_jump_window`` over k and k+1, V); ``max_u_step_elsewhere`` is the largest
    sample-to-sample step away from switches and set-point changes, for scale;
    ``force_segments``: per force set-point the overshoot (%) and 2 % settling time
    measured from the switch into force control (or the segment start when already
    in force control) and whether the force ends within 2 % of the set-point;
    ``position_segments``: whether free-space positions end within 0.5 mm;
    ``targets_met``: all of those (Table 6.1's targets).

    Parameters
    ----------
    name : str
        ``"reset"`` or ``"bumpless"``.
    run : str
        Label of the scenario's run.
    bumpless : bool
        Bumpless transfer at the switch (else the incoming controller is reset).
    hysteresis : float, N
        Hysteresis of the force threshold.
    min_dwell : float, s
        Minimum time between switches.
    switches : int
        Number of mode switches.
    rebounds : int
        Number of rebounds off the environment.
    u_jumps : tuple of dict
        Per switch: ``time`` (s), ``direction``, ``u_jump`` and ``u_jump_window`` (V).
    max_u_jump : float, V
        Largest ``u_jump``.
    max_u_step_elsewhere : float, V
        Largest sample-to-sample control step away from switches, for scale.
    force_segments : tuple of dict
        Per force set-point: overshoot (%), 2 % settling time (s), ``met``.
    position_segments : tuple of dict
        Per free-space set-point: final error and ``met`` (within 0.5 mm).
    contact_events : tuple of dict
        The runner's ``contact_events`` metric (Filippov condition per event).
    targets_met : bool
        Every segment meets Table 6.1's target.
    metrics : dict
        The runner's metrics of the run.
    """

    name: str
    run: str
    bumpless: bool
    hysteresis: float
    min_dwell: float
    switches: int
    rebounds: int
    u_jumps: tuple[dict[str, Any], ...]
    max_u_jump: float
    max_u_step_elsewhere: float
    force_segments: tuple[dict[str, Any], ...]
    position_segments: tuple[dict[str, Any], ...]
    contact_events: tuple[dict[str, Any], ...]
    targets_met: bool
    metrics: dict[str, Any]

    @property
    def filippov_unique(self) -> bool:
        return all(e["filippov_unique"] for e in self.contact_events)

    def to_json(self) -> dict[str, Any]:
        """The variant as JSON-ready data.

        Returns
        -------
        dict
            The fields (tuples as lists, without ``metrics``) plus ``filippov_unique``.
        """
        return {"name": self.name, "run": self.run, "bumpless": self.bumpless,
                "hysteresis": self.hysteresis, "min_dwell": self.min_dwell,
                "switches": self.switches, "rebounds": self.rebounds,
                "u_jumps": list(self.u_jumps), "max_u_jump": self.max_u_jump,
                "max_u_step_elsewhere": self.max_u_step_elsewhere,
                "force_segments": list(self.force_segments),
                "position_segments": list(self.position_segments),
                "contact_events": list(self.contact_events),
                "filippov_unique": self.filippov_unique, "targets_met": self.targets_met}


@dataclass(frozen=True)
class SwitchingComparison:
    """Reset vs bumpless switching on one scenario.

    Parameters
    ----------
    scenario : str
        Name of the scenario.
    variants : tuple of SwitchingVariant
        One per (switching variant, run).
    """

    scenario: str
    variants: tuple[SwitchingVariant, ...]

    def variant(self, name: str, run: str | None = None) -> SwitchingVariant:
        """One variant by name.

        Parameters
        ----------
        name : str
            ``"reset"`` or ``"bumpless"``.
        run : str, optional
            Label of the run (default: the first run with that variant).

        Returns
        -------
        SwitchingVariant
            The matching variant.

        Raises
        ------
        HydroqftError
            When there is none.
        """
        for v in self.variants:
            if v.name == name and (run is None or v.run == run):
                return v
        raise HydroqftError(f"no variant '{name}'" + (f" for run '{run}'" if run else ""))

    def to_json(self) -> dict[str, Any]:
        """The comparison as JSON-ready data.

        Returns
        -------
        dict
            ``{scenario, variants}`` with :meth:`SwitchingVariant.to_json` of each.
        """
        return {"scenario": self.scenario, "variants": [v.to_json() for v in self.variants]}


def compare_switching(scenario: str = "table6.1", *, switching: dict[str, Any] | None = None,
                      params: Any = None, **overrides: Any) -> SwitchingComparison:
    """Run a contact scenario with reset and with bumpless switching.

    The switch resets the incoming controller (``"reset"``, the thesis's plain
    switch) or transfers bumplessly (``"bumpless"``); every run of the scenario is
    simulated both ways and the switching metrics are collected.

    ``overrides`` are rig-parameter overrides (symbol -> value, units allowed, as
    ``load_scenario``); ``switching`` replaces fields of the scenario's
    :class:`~hydroqft.sim.closed_loop.SwitchingConfig` (threshold, hysteresis,
    min_dwell) for both variants.

    Parameters
    ----------
    scenario : str
        A built-in contact scenario name or a scenario file (``table6.1``, ``fig6.2``...).
    switching : dict, optional
        ``threshold`` (N), ``hysteresis`` (N) and/or ``min_dwell`` (s).
    params : ActuatorParameters, optional
        The rig the scenario runs on (``load_scenario(..., base=params)``; default the
        built-in actuator); the scenario's own values go on top of it.
    **overrides : float or str
        Rig-parameter overrides, SI or with a unit (``k_e="35 kN/m"``).

    Returns
    -------
    SwitchingComparison
        Both variants of every run.
    """
    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import load_scenario

    sc = load_scenario(scenario, overrides=overrides or None, base=params)
    if any(s.control != "contact" for _, s in sc.runs):
        raise HydroqftError(f"scenario '{sc.name}' is not a contact task (control = "
                            "'contact'); use table6.1, fig6.2 or fig6.3")
    sw_changes = dict(switching or {})
    bad = set(sw_changes) - {"threshold", "hysteresis", "min_dwell"}
    if bad:
        raise HydroqftError(f"switching: unknown field(s) {', '.join(sorted(bad))}; use "
                            "threshold, hysteresis, min_dwell")
    variants = []
    for name, bumpless in (("reset", False), ("bumpless", True)):
        runs = tuple((label, replace(s, switching=replace(s.switching, bumpless=bumpless,
                                                          **sw_changes)))
                     for label, s in sc.runs)
        result = run_scenario(replace(sc, runs=runs))
        for label, res in result.results:
            m = result.metrics["runs"][label]
            steps = m.get("steps", [])
            jumps, quiet = switch_jumps(res)
            fseg = force_segments(res, steps)
            pseg = position_segments(steps)
            sw = res.setup.switching
            variants.append(SwitchingVariant(
                name=name, run=label, bumpless=bumpless, hysteresis=sw.hysteresis,
                min_dwell=sw.min_dwell, switches=int(m["switches"]),
                rebounds=int(m["rebounds"]), u_jumps=tuple(jumps),
                max_u_jump=max((j["u_jump"] for j in jumps), default=0.0),
                max_u_step_elsewhere=quiet, force_segments=tuple(fseg),
                position_segments=tuple(pseg),
                contact_events=tuple(m.get("contact_events", [])),
                targets_met=bool(fseg or pseg) and all(s["met"] for s in fseg + pseg),
                metrics=m))
    return SwitchingComparison(sc.name, tuple(variants))


# --------------------------------------------------------------------------- chattering
@dataclass(frozen=True)
class ChatteringDemo:
    """Switch counts of the same run under several (hysteresis, min_dwell) settings.

    Parameters
    ----------
    description : str
        One line describing the run.
    threshold : float, N
        Switching force threshold ``f_sw``.
    force_setpoint : float, N
        Force set-point.
    force_noise : float, N
        RMS noise of the load cell.
    duration : float, s
        Length of each run.
    cases : tuple of dict
        Per setting: ``hysteresis`` (N), ``min_dwell`` (s), ``switches``,
        ``time_in_force_mode`` (s), ``final_force_mean`` and ``final_force_std`` (N).
    """

    description: str
    threshold: float
    force_setpoint: float
    force_noise: float
    duration: float
    cases: tuple[dict[str, Any], ...]

    def switches(self, hysteresis: float, min_dwell: float) -> int:
        """The switch count of one setting.

        Parameters
        ----------
        hysteresis : float, N
            Hysteresis of the case.
        min_dwell : float, s
            Dwell time of the case.

        Returns
        -------
        int
            Number of mode switches in that run.

        Raises
        ------
        HydroqftError
            When no case has that setting.
        """
        for c in self.cases:
            if c["hysteresis"] == hysteresis and c["min_dwell"] == min_dwell:
                return int(c["switches"])
        raise HydroqftError(f"no case with hysteresis {hysteresis} N, dwell {min_dwell} s")

    def to_json(self) -> dict[str, Any]:
        """The demonstration as JSON-ready data.

        Returns
        -------
        dict
            The fields (``cases`` as a list).
        """
        return {"description": self.description, "threshold": self.threshold,
                "force_setpoint": self.force_setpoint, "force_noise": self.force_noise,
                "duration": self.duration, "cases": list(self.cases)}


def chattering_demo(*, cases: Sequence[tuple[float, float]] = ((0.0, 0.0), (20.0, 0.0),
                                                                 (0.0, 0.5), (20.0, 0.5)),
                    force_setpoint: float = 50.0, threshold: float = 50.0,
                    force_noise: float = 5.0, duration: float = 4.0,
                    seed: int = 2) -> ChatteringDemo:
    """Provoke chattering at the switching surface and show what removes it.

    The actuator approaches the 35 kN/m spring at 30 mm under position control
    (set-point 50 mm) and is asked for a force equal to the threshold
    (``force_setpoint = f_sw``, which the mode logic also reads as a free-space
    request, like step 4 of Table 6.1); the load cell has ``force_noise`` N rms
    noise. With no hysteresis and no dwell the measured force crosses ``f_sw`` on
    every other sample and the controller chatters between the modes; hysteresis
    (return only below ``f_sw - hysteresis``) keeps it in force control; a dwell
    time bounds the rate. ``cases``: (hysteresis N, min_dwell s) pairs.
    (tests/test_rig.py covers the other chattering mechanism: a 0 N set-point with
    the position target inside the spring, a contact limit cycle.)

    Parameters
    ----------
    cases : sequence of (float, float)
        ``(hysteresis in N, min_dwell in s)`` settings to run.
    force_setpoint : float, N
        Force set-point.
    threshold : float, N
        Switching force threshold ``f_sw``.
    force_noise : float, N
        RMS noise of the load cell.
    duration : float, s
        Length of each run.
    seed : int
        Seed of the noise.

    Returns
    -------
    ChatteringDemo
        Switch counts and final forces per case.
    """
    from hydroqft.controllers.library import get
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.sim.closed_loop import Controllers, RigSetup, SwitchingConfig, simulate
    from hydroqft.sim.profiles import Segment

    params = ActuatorParameters.default().with_overrides(x_star=0.03, k_e=35e3,
                                                         sigma_f=force_noise)
    ctrl = Controllers(position=get("G_5.20"), position_prefilter=get("F_5.21"),
                       force=get("G_4.54"), force_prefilter=get("F_4.55"))
    sched = (Segment(0.0, 0.05, force_setpoint),)
    out = []
    for hyst, dwell in cases:
        sw = SwitchingConfig(threshold=threshold, hysteresis=float(hyst),
                             min_dwell=float(dwell))
        res = simulate(RigSetup(params, duration, control="contact", schedule=sched,
                                controllers=ctrl, switching=sw, seed=seed,
                                name=f"chatter h={hyst} d={dwell}"))
        f = res["f"]
        tail = res.t >= 0.5 * duration
        out.append({"hysteresis": float(hyst), "min_dwell": float(dwell),
                    "switches": int(res.switches),
                    "time_in_force_mode": float(np.mean(res["mode"] == Mode.FORCE) * duration),
                    "final_force_mean": float(np.mean(f[tail])),
                    "final_force_std": float(np.std(f[tail]))})
    desc = (f"force set-point {force_setpoint:g} N at f_sw = {threshold:g} N, load-cell noise "
            f"{force_noise:g} N rms, {duration:g} s")
    return ChatteringDemo(desc, float(threshold), float(force_setpoint), float(force_noise),
                          float(duration), tuple(out))
