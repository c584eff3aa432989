"""Contact-task analysis (Chapter 6): the linear loops of both modes and the switch.

The switching controller (6.1)-(6.2) runs two linear sampled-data loops, position
control in free space and force control in contact, and switches between them at
the force threshold ``f_sw``. This module answers, for a report:

* :func:`mode_poles` / :func:`contact_mode_poles`: the closed-loop poles of each
  mode's linear loop over a plant family, sampled exactly as the virtual rig runs
  it (controller by Tustin at ``fs``, as :mod:`hydroqft.sim.closed_loop` does;
  plant by zero-order hold, since the valve input is held for one period and the
  control is applied at the sample instant with no computation delay). Each plant
  gives the characteristic polynomial of ``1 + G_d(z) P_d(z)``.
* :func:`compare_switching`: the contact task (Table 6.1 by default) run with the
  incoming controller reset at the switch (the thesis's plain switch) and with
  bumpless transfer; per variant the control jump at each switch, the force
  overshoot and settling after contact, rebounds, the number of switches, the
  Filippov condition of Sec. 6.2.2 per contact event (taken from the runner's
  ``contact_events`` metric) and whether Table 6.1's targets are met.
* :func:`chattering_demo`: a force set-point at the threshold with a noisy load
  cell makes the plain threshold switch chatter; hysteresis or a dwell time
  remove it (switch counts).

Every result is a frozen dataclass with ``to_json()`` giving JSON-ready dicts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.signal import cont2discrete, tf2ss

from ..errors import HydroqftError
from ..lti import TransferFunction, tustin, zoh_matrices

__all__ = [
    "ChatteringDemo",
    "ContactModePoles",
    "ModePoles",
    "PlantPoles",
    "SwitchingComparison",
    "SwitchingVariant",
    "chattering_demo",
    "closed_loop_matrix",
    "closed_loop_polynomial",
    "compare_switching",
    "contact_mode_poles",
    "mode_poles",
    "thesis_mode_poles",
]

#: samples from a switch instant k searched for ``u_jump_window`` (max |u(j) - u(j-1)|,
#: j = k, k+1: the discontinuity and the first reaction of the incoming loop)
SWITCH_WINDOW = 2
#: Table 6.1 acceptance: force within 2 % of each set-point, free-space positions 0.5 mm
FORCE_TOLERANCE = 0.02
POSITION_TOLERANCE = 0.5e-3


# --------------------------------------------------------------------------- poles
@dataclass(frozen=True)
class PlantPoles:
    """Closed-loop poles of one plant's sampled loop.

    ``spectral_radius`` is max |z|; ``damping`` and ``frequency`` (rad/s) are those
    of the equivalent continuous pole ``s = ln(z) fs`` of the least damped pole.
    """

    index: int
    poles: tuple[complex, ...]
    spectral_radius: float
    damping: float
    frequency: float

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def to_json(self) -> dict[str, Any]:
        return {"index": self.index, "spectral_radius": self.spectral_radius,
                "stable": self.stable, "damping": self.damping, "frequency": self.frequency,
                "poles": [[float(p.real), float(p.imag)] for p in self.poles]}


@dataclass(frozen=True)
class ModePoles:
    """Closed-loop poles of one mode's sampled loop over a plant family."""

    fs: float
    plants: tuple[PlantPoles, ...]

    @property
    def spectral_radii(self) -> np.ndarray:
        return np.array([p.spectral_radius for p in self.plants])

    @property
    def worst(self) -> PlantPoles:
        """The plant with the largest spectral radius."""
        return self.plants[int(np.argmax(self.spectral_radii))]

    @property
    def max_spectral_radius(self) -> float:
        return self.worst.spectral_radius

    @property
    def all_stable(self) -> bool:
        return bool(np.all(self.spectral_radii < 1.0))

    @property
    def least_damped(self) -> PlantPoles:
        """The plant whose least damped closed-loop pole has the smallest damping."""
        return min(self.plants, key=lambda p: p.damping)

    def to_json(self, *, per_plant: bool = False) -> dict[str, Any]:
        ld = self.least_damped
        out: dict[str, Any] = {
            "fs": self.fs, "n_plants": len(self.plants), "all_stable": self.all_stable,
            "max_spectral_radius": self.max_spectral_radius, "worst_plant": self.worst.index,
            "min_spectral_radius": float(np.min(self.spectral_radii)),
            "least_damped": {"plant": ld.index, "damping": ld.damping,
                             "frequency": ld.frequency},
            "spectral_radii": [float(r) for r in self.spectral_radii],
        }
        if per_plant:
            out["plants"] = [p.to_json() for p in self.plants]
        return out


@dataclass(frozen=True)
class ContactModePoles:
    """Both modes of the contact task: position (free space) and force (contact)."""

    position: ModePoles
    force: ModePoles

    @property
    def all_stable(self) -> bool:
        return self.position.all_stable and self.force.all_stable

    def to_json(self, *, per_plant: bool = False) -> dict[str, Any]:
        return {"position": self.position.to_json(per_plant=per_plant),
                "force": self.force.to_json(per_plant=per_plant),
                "all_stable": self.all_stable}


def _plant_list(plants: Any) -> list[TransferFunction]:
    if isinstance(plants, TransferFunction):
        plants = [plants]
    elif not isinstance(plants, Sequence):
        tfs = getattr(plants, "transfer_functions", None)   # PlantFamily, EquivalentFamily
        if tfs is None:
            if hasattr(plants, "templates"):
                raise HydroqftError("the plant family holds frequency data only; closed-loop "
                                    "poles need transfer functions")
            raise HydroqftError(f"plants must be TransferFunctions or a PlantFamily, got "
                                f"{type(plants).__name__}")
        plants = tfs
    plants = list(plants)
    if not plants:
        raise HydroqftError("plant family is empty; give at least one plant")
    for k, tf in enumerate(plants):
        if isinstance(tf, tuple) and len(tf) == 2:       # (num, den), descending powers
            try:
                tf = plants[k] = TransferFunction(*tf)
            except (TypeError, ValueError) as exc:
                raise HydroqftError(f"plant {k}: {exc}") from None
        if not isinstance(tf, TransferFunction):
            raise HydroqftError(f"plant {k} is a {type(tf).__name__}, not a TransferFunction")
        _check_tf(tf, f"plant {k}")
    return plants


def _check_tf(tf: TransferFunction, what: str) -> None:
    if not isinstance(tf, TransferFunction):
        raise HydroqftError(f"{what} is a {type(tf).__name__}, not a TransferFunction")
    if not (np.all(np.isfinite(tf.num_coeffs)) and np.all(np.isfinite(tf.den_coeffs))):
        raise HydroqftError(f"{what} has non-finite coefficients")
    if not tf.is_proper:
        raise HydroqftError(f"{what} is not proper; it cannot be sampled")


def _check_fs(fs: float) -> float:
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        raise HydroqftError(f"fs = {fs!r} must be a positive number (Hz)") from None
    if not (math.isfinite(fs) and fs > 0):
        raise HydroqftError(f"fs = {fs} must be a positive, finite sampling rate (Hz)")
    return fs


def _zoh(P: TransferFunction, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH-sampled plant, (num, den) in descending powers of z, equal length."""
    num, den, _ = cont2discrete((np.asarray(P.num_coeffs, float), np.asarray(P.den_coeffs, float)),
                                1.0 / fs, method="zoh")
    num = np.atleast_1d(np.squeeze(num))
    den = np.atleast_1d(np.squeeze(den))
    n = max(num.size, den.size)
    return np.pad(num, (n - num.size, 0)), np.pad(den, (n - den.size, 0))


def closed_loop_polynomial(G: TransferFunction, P: TransferFunction, fs: float) -> np.ndarray:
    """Characteristic polynomial of ``1 + G_d P_d`` in descending powers of z:
    ``A_G A_P + B_G B_P`` with G Tustin-sampled (:func:`hydroqft.lti.tustin`, the
    simulator's coefficients) and P ZOH-sampled at ``fs`` Hz.

    Its roots are the closed-loop poles; :func:`mode_poles` computes the same poles
    as eigenvalues of a state-space realization, which stays accurate at high
    sampling rates where the roots of this polynomial cluster at z = 1 and lose
    precision (about 1e-3 in z at 20 kHz)."""
    d = tustin(G, fs)
    bg, ag = np.asarray(d.b, float), np.asarray(d.a, float)   # z^-n..: same as z^n desc.
    bp, ap = _zoh(P, fs)
    return np.polyadd(np.polymul(ag, ap), np.polymul(bg, bp))


def _ss(tf: TransferFunction) -> tuple[np.ndarray, ...]:
    A, B, C, D = tf2ss(np.asarray(tf.num_coeffs, float), np.asarray(tf.den_coeffs, float))
    return (np.atleast_2d(A), np.atleast_2d(B).reshape(-1, 1), np.atleast_2d(C).reshape(1, -1),
            float(np.squeeze(D)))


def closed_loop_matrix(G: TransferFunction, P: TransferFunction, fs: float) -> np.ndarray:
    """State matrix of the sampled loop ``u = G_d (r - y)``, ``y = P_d u``: G by
    Tustin (bilinear map of its state-space realization, the same transfer function
    as :func:`hydroqft.lti.tustin`), P by zero-order hold (matrix exponential). Its
    eigenvalues are the roots of :func:`closed_loop_polynomial`."""
    T = 1.0 / fs
    Ag, Bg, Cg, Dg = _ss(G)
    Ap, Bp, Cp, Dp = _ss(P)
    ng, n_p = Ag.shape[0], Ap.shape[0]
    if ng:
        M = np.linalg.inv(np.eye(ng) - 0.5 * T * Ag)
        Agd = M @ (np.eye(ng) + 0.5 * T * Ag)
        Bgd = M @ Bg * T
        Cgd = Cg @ M
        Dgd = Dg + (Cg @ M @ Bg).item() * 0.5 * T
    else:
        Agd, Bgd, Cgd, Dgd = Ag, Bg, Cg, Dg
    if n_p:
        Apd, Bpd = zoh_matrices(Ap, Bp, T)
    else:
        Apd, Bpd = Ap, Bp
    den = 1.0 + Dgd * Dp
    if abs(den) < 1e-12:
        raise HydroqftError("the sampled loop is ill-posed (1 + G_d(inf) P_d(inf) = 0)")
    # u = (Cgd xg - Dgd Cp xp) / den ; e = -y = -(Cp xp + Dp u)
    Ku_g, Ku_p = Cgd / den, -Dgd * Cp / den
    Ke_g, Ke_p = -Dp * Ku_g, -(Cp + Dp * Ku_p)
    top = np.hstack([Agd + Bgd @ Ke_g, Bgd @ Ke_p])
    bot = np.hstack([Bpd @ Ku_g, Apd + Bpd @ Ku_p])
    return np.vstack([top, bot])


def _equivalent(z: np.ndarray, fs: float) -> tuple[float, float]:
    """(damping, frequency rad/s) of the least damped pole, via s = ln(z) fs."""
    z = z[np.abs(z) > 1e-300]
    if z.size == 0:
        return 1.0, 0.0
    s = np.log(z.astype(complex)) * fs
    wn = np.abs(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(wn > 0, -s.real / wn, 1.0)
    i = int(np.argmin(zeta))
    return float(zeta[i]), float(wn[i])


def mode_poles(G: TransferFunction, F: TransferFunction | None, plants: Any, *,
               fs: float = 200.0) -> ModePoles:
    """Closed-loop poles of one mode's sampled loop for every plant.

    Parameters
    ----------
    G : TransferFunction
        Continuous controller, Tustin-discretized at ``fs`` (as the simulator does).
    F : TransferFunction or None
        The prefilter; outside the loop, so it does not move the closed-loop poles.
        It is only checked (finite, proper), so a (G, F) pair can be passed as is.
    plants : TransferFunction, sequence of them (or of (num, den) pairs), or a PlantFamily
        The plant set, each ZOH-sampled at ``fs``.
    fs : float
        Sampling rate, Hz (the rig's 200 Hz by default).
    """
    fs = _check_fs(fs)
    _check_tf(G, "controller G")
    if F is not None:
        _check_tf(F, "prefilter F")
    out = []
    for k, P in enumerate(_plant_list(plants)):
        A = closed_loop_matrix(G, P, fs)
        if not np.all(np.isfinite(A)):
            raise HydroqftError(f"plant {k}: the sampled loop has non-finite coefficients")
        z = np.linalg.eigvals(A) if A.size else np.zeros(0, complex)
        zeta, wn = _equivalent(z, fs)
        out.append(PlantPoles(k, tuple(complex(p) for p in z),
                              float(np.max(np.abs(z))) if z.size else 0.0, zeta, wn))
    return ModePoles(fs, tuple(out))


def contact_mode_poles(position: tuple[TransferFunction, TransferFunction | None],
                       force: tuple[TransferFunction, TransferFunction | None],
                       position_plants: Any, force_plants: Any, *,
                       fs: float = 200.0) -> ContactModePoles:
    """:func:`mode_poles` of the position loop over ``position_plants`` and of the
    force loop over ``force_plants``; ``position`` and ``force`` are (G, F) pairs."""
    return ContactModePoles(mode_poles(*position, position_plants, fs=fs),
                            mode_poles(*force, force_plants, fs=fs))


def thesis_mode_poles(fs: float = 200.0) -> ContactModePoles:
    """:func:`contact_mode_poles` of the thesis pairs (G_5.20, F_5.21) and
    (G_4.54, F_4.55) over the position (5.9) and force (4.46) design families."""
    from ..qft.design import load_design
    from .library import PAIRS, get

    pos = tuple(get(n) for n in PAIRS["position"])
    frc = tuple(get(n) for n in PAIRS["force-nonlinear"])
    return contact_mode_poles(pos, frc, load_design("position").family,
                              load_design("force_nonlinear").family, fs=fs)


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
    """Reset vs bumpless switching on one scenario."""

    scenario: str
    variants: tuple[SwitchingVariant, ...]

    def variant(self, name: str, run: str | None = None) -> SwitchingVariant:
        for v in self.variants:
            if v.name == name and (run is None or v.run == run):
                return v
        raise HydroqftError(f"no variant '{name}'" + (f" for run '{run}'" if run else ""))

    def to_json(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "variants": [v.to_json() for v in self.variants]}


def _u_jumps(res: Any) -> tuple[list[dict[str, Any]], float]:
    u, mode, t = res["u"], res["mode"], res.t
    du = np.abs(np.diff(u, prepend=u[0]))
    ks = np.nonzero(mode[1:] != mode[:-1])[0] + 1
    jumps = []
    near = np.zeros(u.size, bool)
    for k in ks:
        near[max(k - 1, 0):k + SWITCH_WINDOW + 1] = True
        jumps.append({"time": float(t[k]),
                      "to": "force" if mode[k] == 2 else "position",
                      "u_jump": float(du[k]),
                      "u_jump_window": float(np.max(du[k:k + SWITCH_WINDOW])),
                      "u_before": float(u[k - 1]), "u_after": float(u[k])})
    # the largest sample-to-sample step away from switches (for scale), over samples
    # where the loop is not being stepped by a new set-point either
    seg_starts = [int(round(s.start * res.setup.params.sampling_rate))
                  for s in res.setup.schedule]
    for k in seg_starts:
        near[max(k - 1, 0):k + 3] = True
    quiet = float(np.max(du[~near])) if np.any(~near) else 0.0
    return jumps, quiet


def _force_segments(res: Any, steps: list[dict[str, Any]]) -> list[dict[str, Any]]:
    from ..sim import metrics as M

    t, f, mode = res.t, res["f"], res["mode"]
    out = []
    for st in steps:
        if st.get("controlled") != "force":
            continue
        inside = (t >= st["start"] - 1e-12) & (t <= st["end"] + 1e-12)
        idx = np.nonzero(inside & (mode == 2))[0]
        if idx.size < 4:
            continue
        k0 = int(idx[0])
        t0 = float(t[k0])
        sel = idx[idx >= k0]
        y0 = float(f[k0])
        target = float(st["target"])
        final = float(st["final_value"])
        item = {"start": st["start"], "end": st["end"], "target": target, "from": t0,
                "final_value": final, "final_error_percent": abs(target - final)
                / abs(target) * 100.0 if target else None,
                "met": bool(abs(target - final) <= FORCE_TOLERANCE * abs(target))}
        if abs(target - y0) > 1e-9:
            m = M.step_metrics(t[sel], f[sel], target, y0=y0, t0=t0)
            item["overshoot_percent"] = m["overshoot_percent"]
            item["settling_time"] = (None if math.isnan(m["settling_time"])
                                     else m["settling_time"])
            item["peak_value"] = m["peak_value"]
        out.append(item)
    return out


def _position_segments(steps: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for st in steps:
        if st.get("controlled") != "position":
            continue
        err = abs(st["target"] - st["final_value"])
        out.append({"start": st["start"], "end": st["end"], "target": st["target"],
                    "final_value": st["final_value"], "final_error": err,
                    "settling_time": st.get("settling_time"),
                    "met": bool(err <= POSITION_TOLERANCE)})
    return out


def compare_switching(scenario: str = "table6.1", *, switching: dict[str, Any] | None = None,
                      **overrides: Any) -> SwitchingComparison:
    """Run a contact scenario with the switch resetting the incoming controller
    (``"reset"``, the thesis's plain switch) and with bumpless transfer
    (``"bumpless"``), every run of the scenario, and collect the switching metrics.

    ``overrides`` are rig-parameter overrides (symbol -> value, units allowed, as
    ``load_scenario``); ``switching`` replaces fields of the scenario's
    :class:`~hydroqft.sim.closed_loop.SwitchingConfig` (threshold, hysteresis,
    min_dwell) for both variants.
    """
    from ..sim.runner import run_scenario
    from ..sim.scenario import load_scenario

    sc = load_scenario(scenario, overrides=overrides or None)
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
            jumps, quiet = _u_jumps(res)
            fseg = _force_segments(res, steps)
            pseg = _position_segments(steps)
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
    """Switch counts of the same run under several (hysteresis, min_dwell) settings."""

    description: str
    threshold: float
    force_setpoint: float
    force_noise: float
    duration: float
    cases: tuple[dict[str, Any], ...]

    def switches(self, hysteresis: float, min_dwell: float) -> int:
        for c in self.cases:
            if c["hysteresis"] == hysteresis and c["min_dwell"] == min_dwell:
                return int(c["switches"])
        raise HydroqftError(f"no case with hysteresis {hysteresis} N, dwell {min_dwell} s")

    def to_json(self) -> dict[str, Any]:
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
    """
    from ..control.library import get
    from ..params.actuator import ActuatorParameters
    from ..sim.closed_loop import Controllers, RigSetup, SwitchingConfig, simulate
    from ..sim.profiles import Segment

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
                    "time_in_force_mode": float(np.mean(res["mode"] == 2) * duration),
                    "final_force_mean": float(np.mean(f[tail])),
                    "final_force_std": float(np.std(f[tail]))})
    desc = (f"force set-point {force_setpoint:g} N at f_sw = {threshold:g} N, load-cell noise "
            f"{force_noise:g} N rms, {duration:g} s")
    return ChatteringDemo(desc, float(threshold), float(force_setpoint), float(force_noise),
                          float(duration), tuple(out))
