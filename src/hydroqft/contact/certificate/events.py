"""The transition (6.8)-(6.10) at each contact event of a run, and a forced bouncing
run of the rig.

At every switch from position to force control the thesis builds
``V = V_p + nu`` before the switching surface S and ``V = V_f`` after it, with the
offset ``nu`` that makes V continuous on S (6.8), and argues that the derivative on
S lies in the convex hull of the two limit derivatives (6.10), both negative.
:func:`transition_events` evaluates that construction on a recorded run with the
sampled-data Lyapunov functions of :mod:`hydroqft.contact.certificate.modes`:

* the state just before the switch in position-mode coordinates (plant
  ``(x - x_d, x')`` for second-order plants; for the fourth-order linearized plants of
  :mod:`hydroqft.contact.certificate.rig_family` ``(x - x_d, x', x'', x''')``, ``x''``
  and ``x'''`` from the recorded pressures, spool and velocity through the same
  linearized model, :func:`plant_coordinates`), the position controller and prefilter
  states replayed from the recorded signals with the rig's DF2T kernel,
  :func:`hydroqft.lti.realization.filter_step`: ``replay_error`` is the largest
  difference to the recorded controller output), and just after it in force-mode
  coordinates (``(f - f_d, k_e x')``, the force controller reset or bumpless, its
  prefilter started on the measured force);
* ``V_p^-``, ``V_f^+`` and ``nu = V_f^+ - V_p^-``, with P_f scaled so that the nominal
  pair's two jump ratios are equal (V_p and V_f in one unit), and the event's jump
  ratio ``V_f^+ / V_p^-`` beside that pair's ``mu`` (the linear part's bound; set-point
  offsets make the real jump affine, so an event may exceed it);
* the limit derivatives ``Vdot_1* = fs (V_p(A_p xi^-) - V_p(xi^-))`` and
  ``Vdot_2* = fs (V_f(A_f xi^+) - V_f(xi^+))`` (one-sample differences: the loop is
  sampled) and the convex hull ``[min, max]`` with its sign, for the nominal members
  and for every member with its own P;
* the existing Filippov condition (``x' > x'_d``) of the runner's contact events. When
  it fails, Theorem 14 of Filippov does not apply (the case the thesis left open);
  the sampled-data loop is a difference equation with a unique solution regardless,
  and the event is covered by the jump bound of the dwell-time certificate.

:func:`bouncing_run` drives the rig sample by sample with the environment position
x* moving away and back (an environment the kernel holds fixed otherwise), for the
dwell-time validation.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from hydroqft._deprecated import renamed_keywords
from hydroqft.contact.certificate.dwell import jump_ratio, switch_matrix
from hydroqft.contact.certificate.modes import ModeCertificate
from hydroqft.controllers.modes import Mode
from hydroqft.errors import HydroqftError
from hydroqft.lti.realization import filter_step

__all__ = ["bouncing_run", "bouncing_validation", "plant_coordinates", "transition_events"]


def _V(P: np.ndarray, xi: np.ndarray) -> float:
    return float(xi @ P @ xi)


def plant_coordinates(res: Any, k: int, n_plant: int, *, position: float,
                      k_e: float | None = None) -> np.ndarray:
    """The plant part of a mode's error state at sample ``k`` of a recorded run.

    Output-derivative coordinates of :func:`hydroqft.contact.certificate.modes.plant_zoh`:
    position mode ``(x - x_d, x', x'', x''')``, force mode (``k_e`` given)
    ``(f - f_d, k_e x', k_e x'', k_e x''')`` with ``f_d = k_e (x_d - x*)``; second-order
    plants keep the first two. ``x''`` and ``x'''`` follow the linearized model of
    :mod:`hydroqft.contact.certificate.rig_family` (friction and leakage left out, as
    there): ``m_a x'' = A_i p_i - A_o p_o + m_a g - d x' - f`` and
    ``m_a x''' = F_h' - d x'' - k_e x'`` with
    ``C F_h' = K_s (A_i + A_o) x_sp - K_p (F_h - F_h0) - (A_i^2 + A_o^2) x'``.

    Parameters
    ----------
    res : SimulationResult
        The run (channels x, v, p_i, p_o, x_sp, f).
    k : int
        Sample index.
    n_plant : int
        Plant order of the mode (2 or 4).
    position : float, m
        The set-point x_d (force mode: the piston position of the force set-point).
    k_e : float, optional, N/m
        Environment stiffness: force-mode coordinates.

    Returns
    -------
    ndarray
        ``(n_plant,)`` plant coordinates.
    """
    if n_plant not in (2, 4):
        raise HydroqftError(f"transition checks need plants of order 2 or 4, not {n_plant}")
    p = res.setup.params
    x, v = float(res["x"][k]), float(res["v"][k])
    gain = 1.0 if k_e is None else float(k_e)
    y0 = x - position if k_e is None else k_e * (x - position)
    if n_plant == 2:
        return np.array([y0, gain * v])
    from hydroqft.plant import linearized

    if k_e is None:
        op = linearized.operating_point(p.with_overrides(x_star=position), 0.0)
    else:
        op = linearized.operating_point(p, k_e * (position - p.environment_position))
    c = linearized.coefficients(p, op)
    fh = c["A_i"] * float(res["p_i"][k]) - c["A_o"] * float(res["p_o"][k])
    fh0 = c["A_i"] * op.p_i - c["A_o"] * op.p_o
    acc = (fh + p.mass * p.gravity - c["d"] * v - float(res["f"][k])) / c["m_a"]
    dfh = (c["K_s"] * (c["A_i"] + c["A_o"]) * float(res["x_sp"][k]) - c["K_p"] * (fh - fh0)
           - (c["A_i"] ** 2 + c["A_o"] ** 2) * v) / c["C"]
    jerk = (dfh - c["d"] * acc - (0.0 if k_e is None else k_e) * v) / c["m_a"]
    return np.array([y0, gain * v, gain * acc, gain * jerk])


def _p_of(cert: ModeCertificate) -> tuple[np.ndarray, str]:
    if cert.common.feasible and cert.common.P is not None:
        return cert.common.P, "common"
    return cert.member_P[cert.mode.nominal], "nominal member"


def transition_events(res: Any, position: ModeCertificate, force: ModeCertificate, *,
                      k_e: float | None = None) -> list[dict[str, Any]]:
    """Evaluate (6.8)-(6.10) at every position -> force switch of a contact run.

    Parameters
    ----------
    res : SimulationResult
        A contact-task run (``control = "contact"``).
    position, force : ModeCertificate
        The per-mode certificates (their modes must use the run's controllers).
    k_e : float, optional, N/m
        Environment stiffness of the force-rate map ``f' = k_e x'`` (default: the run's).

    Returns
    -------
    list of dict
        One entry per event, JSON-ready.
    """
    setup = res.setup
    if setup.control != "contact":
        raise HydroqftError("transition checks need a contact-task run (control = 'contact')")
    pm, fm = position.mode, force.mode
    if pm.n_plant not in (2, 4) or fm.n_plant != pm.n_plant:
        raise HydroqftError("transition checks need plants of order 2 or 4, one order for "
                            f"both modes (got {pm.n_plant}, {fm.n_plant})")
    fs = pm.sample_rate
    ke = float(setup.params.environment_stiffness if k_e is None else k_e)
    bumpless = bool(setup.switching.bumpless)
    mode = res["mode"]
    x, f = res["x"], res["f"]
    xm, fmeas = res["x_meas"], res["f_meas"]
    rx, rf, ucmd, u = res["r_x"], res["r_f"], res["u_cmd"], res["u"]
    rfilt, t = res["r_filtered"], res.t
    Pp, p_src = _p_of(position)
    Pf, f_src = _p_of(force)
    nom_p, nom_f = pm.members[pm.nominal], fm.members[fm.nominal]
    # one unit for V_p and V_f: scale P_f so that the nominal pair's two jump ratios are
    # equal (only their product is coordinate-free); mu is then that common ratio
    mab = jump_ratio(switch_matrix(pm, pm.nominal, fm, ke, bumpless=bumpless), Pp, Pf)
    mba = jump_ratio(switch_matrix(fm, fm.nominal, pm, 1.0 / ke, bumpless=bumpless), Pf, Pp)
    Pf = Pf * math.sqrt(mba / mab)
    mu = math.sqrt(mab * mba)
    gb, ga = pm.controller
    pb, pa = pm.prefilter
    events = []
    for k in np.nonzero((mode[1:] == Mode.FORCE) & (mode[:-1] == Mode.POSITION))[0] + 1:
        k = int(k)
        if k < 2:
            continue
        prev = np.nonzero(mode[:k] != 1)[0]
        k0 = int(prev[-1]) + 1 if prev.size else 0
        # replay the position loop from its entry (as the simulator's _enter_mode)
        w = pm.prefilter_state * xm[k0]
        z = (pm.hold_state * (u[k0 - 1] if k0 > 0 else 0.0) if bumpless
             else np.zeros(pm.n_controller))
        err = 0.0
        for j in range(k0, k):
            ref = rx[j] if math.isfinite(rx[j]) else xm[j]
            r_f = filter_step(pb, pa, pa.size - 1, w, ref)
            uj = filter_step(gb, ga, ga.size - 1, z, r_f - xm[j])
            err = max(err, abs(uj - ucmd[j]), abs(r_f - rfilt[j]))
        xd = float(rx[k]) if math.isfinite(rx[k]) else float(x[k])
        fd = float(rf[k]) if math.isfinite(rf[k]) else float(f[k])
        plant_p = plant_coordinates(res, k, pm.n_plant, position=xd)
        plant_f = plant_coordinates(res, k, fm.n_plant, k_e=ke,
                                    position=setup.params.environment_position + fd / ke)
        plant_f[0] = f[k] - fd
        xi_p = np.concatenate([plant_p, z - pm.hold_state * nom_p.u_per_output * xd,
                               w - pm.prefilter_state * xd])
        zf = (fm.hold_state * u[k - 1] if bumpless else np.zeros(fm.n_controller))
        xi_f = np.concatenate([plant_f,
                               zf - fm.hold_state * nom_f.u_per_output * fd,
                               fm.prefilter_state * (fmeas[k] - fd)])
        Vp, Vf = _V(Pp, xi_p), _V(Pf, xi_f)
        vd1 = fs * (_V(Pp, nom_p.A @ xi_p) - Vp)
        vd2 = fs * (_V(Pf, nom_f.A @ xi_f) - Vf)
        all_neg = True
        for cert, xi in ((position, xi_p), (force, xi_f)):
            for m, P in zip(cert.mode.members, cert.member_P, strict=True):
                if not np.all(np.isfinite(P)) or _V(P, m.A @ xi) - _V(P, xi) >= 0:
                    all_neg = False
        dt = t[k] - t[k - 1]
        v_sw = float((x[k] - x[k - 1]) / dt)
        v_d = float((rfilt[k - 1] - rfilt[k - 2]) / dt)
        unique = bool(v_sw > v_d)
        hull = [min(vd1, vd2), max(vd1, vd2)]
        ev = {"time": float(t[k]), "approach_velocity": v_sw, "desired_velocity": v_d,
              "filippov_unique": unique, "V_p_minus": Vp, "V_f_plus": Vf, "nu": Vf - Vp,
              "jump_ratio": Vf / Vp if Vp > 0 else math.inf, "mu_nominal": mu,
              "Vdot_1": vd1, "Vdot_2": vd2, "hull": hull, "hull_negative": hull[1] < 0,
              "hull_negative_all_members": all_neg, "P_position": p_src, "P_force": f_src,
              "replay_error": err}
        if not unique:
            ev["note"] = ("x' < x'_d: Filippov's Theorem 14 does not apply (the thesis "
                          "stops here); the sampled loop has a unique solution and the "
                          "jump is bounded by the dwell-time certificate's mu")
        events.append(ev)
    return events


def bouncing_run(min_dwell: float, *, bumpless: bool = False, hysteresis: float = 20.0,
                 threshold: float = 50.0, amplitude: float = 4e-3, frequency: float = 4.0,
                 moving: float = 2.0, duration: float = 3.0, x_star: float = 0.03,
                 k_e: float = 35e3, position_target: float = 0.034, seed: int = 0,
                 params: Any = None, controllers: Any = None) -> Any:
    """A forced bouncing contact task: the environment moves away and back.

    The actuator is asked for a position ``position_target`` inside the spring and a
    force equal to ``threshold`` (so the switching logic may return to free space);
    the environment rest position moves as ``x*(t) = x_star + amplitude
    sin^2(pi frequency t)`` for ``t < moving`` and then stays at ``x_star``: contact is
    lost and regained twice per period.

    Parameters
    ----------
    min_dwell : float, s
        Configured force-mode dwell.
    bumpless : bool
        Switching with bumpless transfer.
    hysteresis, threshold : float, N
        Switching hysteresis and f_sw.
    amplitude : float, m
        Environment travel.
    frequency : float, Hz
        Environment motion frequency.
    moving : float, s
        End of the environment motion.
    duration : float, s
        Run length.
    x_star : float, m
        Environment rest position.
    k_e : float, N/m
        Environment stiffness.
    position_target : float, m
        Free-space position set-point.
    seed : int
        Noise seed.
    params : ActuatorParameters, optional
        The rig (default: the built-in actuator); ``x_star`` and ``k_e`` override its
        values; the loop runs at its ``sample_rate``.
    controllers : Controllers, optional
        The loop's controllers (:class:`hydroqft.sim.closed_loop.Controllers`, e.g. a
        scenario run's); default the thesis's (G_5.20, F_5.21, G_4.54, F_4.55).

    Returns
    -------
    SimulationResult
        The run; its ``x_e`` channel records the moving environment position x*.
    """
    from hydroqft.controllers.library import get
    from hydroqft.params.actuator import ActuatorParameters
    from hydroqft.plant.layout import P_XSTAR
    from hydroqft.sim import loop
    from hydroqft.sim.closed_loop import (
        MAX_FILTER_ORDER,
        Controllers,
        RigSetup,
        SwitchingConfig,
        prepare,
    )
    from hydroqft.sim.integrators import STABILITY_LIMIT, advance, local_substeps
    from hydroqft.sim.profiles import Segment
    from hydroqft.sim.result import SimulationResult

    base = ActuatorParameters.default() if params is None else params
    params = base.with_overrides(x_star=x_star, k_e=k_e)
    ctrl = controllers if controllers is not None else Controllers(
        position=get("G_5.20"), position_prefilter=get("F_5.21"), force=get("G_4.54"),
        force_prefilter=get("F_4.55"))
    sw = SwitchingConfig(threshold=threshold, hysteresis=hysteresis,
                         min_dwell=float(min_dwell), bumpless=bumpless)
    setup = RigSetup(params, duration, control="contact",
                     schedule=(Segment(0.0, position_target, threshold),),
                     controllers=ctrl, switching=sw, seed=seed,
                     name=f"bouncing dwell={min_dwell:g}s")
    run = prepare(setup)
    y = run.y0.copy()
    p = run.p.copy()
    n = setup.n_samples
    out = np.zeros((n, loop.N_OUT))
    cs, zc = loop.new_controller_state(MAX_FILTER_ORDER + 1)
    ks = [np.zeros(y.size) for _ in range(6)]
    stuck = loop.initial_stick(y, p, run.sup_t, run.sup_v, run.ext_t, run.ext_v)
    args = run.control_args()
    for k in range(n):
        t = k * setup.period
        p[P_XSTAR] = x_star + (amplitude * math.sin(math.pi * frequency * t) ** 2
                               if t < moving else 0.0)
        u = loop.control_sample(k, t, y, p, run.sup_t, run.sup_v, run.ext_t, run.ext_v,
                                *args, cs, zc, out[k])
        out[k, loop.OUT_XE] = p[P_XSTAR]
        out[k, loop.OUT_STUCK] = 1.0 if stuck else 0.0
        n_sub = local_substeps(y, u, p, setup.period, float(setup.accuracy), STABILITY_LIMIT)
        out[k, loop.OUT_NSUB] = n_sub
        stuck = advance(t, y, setup.period / n_sub, n_sub, u, stuck, p, run.sup_t, run.sup_v,
                        run.ext_t, run.ext_v, *ks)
        if not np.all(np.isfinite(y)):
            out = out[: k + 1]
            setup = replace(setup, duration=k * setup.period or setup.period)
            break
    return SimulationResult.from_array(setup, out, wall_time=0.0,
                                       switches=int(cs[loop.C_SWITCHES]))


@renamed_keywords(fs="sample_rate")
def bouncing_validation(dwells: dict[str, int], *, sample_rate: float | None = None,
                        bumpless: bool = False,
                        certificates: tuple[ModeCertificate, ModeCertificate] | None = None,
                        **kwargs: Any) -> list[dict[str, Any]]:
    """Run :func:`bouncing_run` at several force-mode dwells (in samples) and summarize.

    Parameters
    ----------
    dwells : dict of str to int
        Label -> force-mode dwell in samples (e.g. ``{"certified": 705, "below": 1}``).
    sample_rate : float, Hz, optional
        The loop rate (converts samples to ``min_dwell`` seconds); default the rig's
        (``params`` in ``kwargs``, else the built-in actuator's ``sample_rate``).
    bumpless : bool
        Switching with bumpless transfer.
    certificates : tuple of ModeCertificate, optional
        (position, force): also evaluate :func:`transition_events` at every contact
        event of each run (the environment moving in makes events with x' < x'_d).
    **kwargs
        Passed to :func:`bouncing_run`.

    Returns
    -------
    list of dict
        Per dwell: switches, the shortest force-mode segment (samples), the largest
        force and control, whether the state stayed finite and bounded, and the force
        statistics after the environment stops.
    """
    if sample_rate is None:
        from hydroqft.params.actuator import ActuatorParameters

        rig = kwargs.get("params") or ActuatorParameters.default()
        sample_rate = float(rig.sample_rate)
    fs = sample_rate
    rows = []
    for label, samples in dwells.items():
        # min_dwell just below samples/fs: the logic needs t - t_switch >= min_dwell
        res = bouncing_run((samples - 0.5) / fs if samples > 1 else 0.0, bumpless=bumpless,
                           **kwargs)
        mode = res["mode"]
        ks = np.nonzero(mode[1:] != mode[:-1])[0] + 1
        seg = []
        for a, b in zip(ks[:-1], ks[1:], strict=True):
            if mode[a] == Mode.FORCE:
                seg.append(int(b - a))
        f, u = res["f"], res["u"]
        finite = bool(np.all(np.isfinite(res["x"])))
        moving = kwargs.get("moving", 2.0)
        tail = res.t >= max(moving + 0.5, 0.0)
        row: dict[str, Any] = {}
        if certificates is not None:
            evs = transition_events(res, *certificates)
            row = {"events": len(evs),
                   "filippov_violations": sum(not e["filippov_unique"] for e in evs),
                   "hull_negative_all_events": all(e["hull_negative"] for e in evs),
                   "transition": evs}
        rows.append({"label": label, "dwell_samples": int(samples),
                     "switches": int(res.switches),
                     "shortest_force_segment": min(seg) if seg else None,
                     "max_force": float(np.max(np.abs(f))),
                     "max_abs_u": float(np.max(np.abs(u))),
                     "finite": finite,
                     "bounded": finite and float(np.max(np.abs(f))) < 1e5,
                     "final_force_mean": float(np.mean(f[tail])) if np.any(tail) else None,
                     "final_force_std": float(np.std(f[tail])) if np.any(tail) else None,
                     **row})
    return rows
