"""Metrics of one contact-task run: control jumps at the switches and Table 6.1's targets.

Table 6.1's acceptance is defined here once (:data:`FORCE_TOLERANCE`,
:data:`POSITION_TOLERANCE`); :mod:`hydroqft.reproduce` judges the same targets with
these constants.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hydroqft.controllers.modes import Mode

__all__ = [
    "FORCE_TOLERANCE",
    "POSITION_TOLERANCE",
    "SWITCH_WINDOW",
    "force_segments",
    "position_segments",
    "switch_jumps",
]

#: samples from a switch instant k searched for ``u_jump_window`` (max |u(j) - u(j-1)|,
#: j = k, k+1: the discontinuity and the first reaction of the incoming loop)
SWITCH_WINDOW = 2
#: Table 6.1 acceptance: the force ends within 2 % of each set-point (relative) ...
FORCE_TOLERANCE = 0.02
#: ... and every free-space position within 0.5 mm of its set-point, m
POSITION_TOLERANCE = 0.5e-3


def switch_jumps(res: Any) -> tuple[list[dict[str, Any]], float]:
    """The control discontinuity at every mode switch of a run, and the largest step elsewhere.

    Parameters
    ----------
    res : SimulationResult
        A contact run (channels ``u`` in V, ``mode``, ``t`` in s).

    Returns
    -------
    jumps : list of dict
        Per switch: ``time`` (s), ``to`` ("force" or "position"), ``u_jump`` =
        |u(k) - u(k-1)| at the switch sample k (V), ``u_jump_window`` = the largest
        such step over k .. k + :data:`SWITCH_WINDOW` - 1 (V), ``u_before``, ``u_after`` (V).
    quiet : float, V
        The largest sample-to-sample step of ``u`` away from switches and set-point
        changes, for scale.
    """
    u, mode, t = res["u"], res["mode"], res.t
    du = np.abs(np.diff(u, prepend=u[0]))
    ks = np.nonzero(mode[1:] != mode[:-1])[0] + 1
    jumps = []
    near = np.zeros(u.size, bool)
    for k in ks:
        near[max(k - 1, 0):k + SWITCH_WINDOW + 1] = True
        jumps.append({"time": float(t[k]),
                      "to": "force" if mode[k] == Mode.FORCE else "position",
                      "u_jump": float(du[k]),
                      "u_jump_window": float(np.max(du[k:k + SWITCH_WINDOW])),
                      "u_before": float(u[k - 1]), "u_after": float(u[k])})
    # the largest sample-to-sample step away from switches (for scale), over samples
    # where the loop is not being stepped by a new set-point either
    seg_starts = [int(round(s.start * res.setup.params.sample_rate))
                  for s in res.setup.schedule]
    for k in seg_starts:
        near[max(k - 1, 0):k + 3] = True
    quiet = float(np.max(du[~near])) if np.any(~near) else 0.0
    return jumps, quiet


def force_segments(res: Any, steps: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Step response and Table 6.1 target of every force set-point of a contact run.

    Parameters
    ----------
    res : SimulationResult
        The contact run (``f`` in N, ``mode``, ``t`` in s).
    steps : list of dict
        The run's ``steps`` metrics (:func:`hydroqft.sim.runner.run_metrics_for`).

    Returns
    -------
    list of dict
        Per force-controlled step with at least 4 samples in force control:
        ``start``, ``end``, ``from`` (first force-control sample, s), ``target``,
        ``final_value`` (N), ``final_error_percent``, ``met`` (final force within
        :data:`FORCE_TOLERANCE` of the target) and, when the force had to move,
        ``overshoot_percent``, ``settling_time`` (2 %, s; None if never settled) and
        ``peak_value`` (N), measured from the switch into force control.
    """
    from hydroqft.sim import metrics as M

    t, f, mode = res.t, res["f"], res["mode"]
    out = []
    for st in steps:
        if st.get("controlled") != "force":
            continue
        inside = (t >= st["start"] - 1e-12) & (t <= st["end"] + 1e-12)
        idx = np.nonzero(inside & (mode == Mode.FORCE))[0]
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


def position_segments(steps: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Table 6.1 target of every free-space position set-point of a contact run.

    Parameters
    ----------
    steps : list of dict
        The run's ``steps`` metrics (:func:`hydroqft.sim.runner.run_metrics_for`).

    Returns
    -------
    list of dict
        Per position-controlled step: ``start``, ``end``, ``target``, ``final_value``,
        ``final_error`` (m), ``settling_time`` (s) and ``met`` (final error within
        :data:`POSITION_TOLERANCE`).
    """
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
