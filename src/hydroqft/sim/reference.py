"""Reference integration of the same closed loop with scipy's ``solve_ivp``.

Same model (:func:`hydroqft.plant.model.derivatives`), same controller and
sensors (:func:`hydroqft.sim.loop.control_sample`), same zero-order hold; only
the integration differs: an adaptive implicit (Radau, BDF) or LSODA solver
between samples, with event location for stick-slip (the sliding piston stops
exactly where v = 0 and the applied force is within breakaway; a stuck piston
breaks away exactly where the applied force reaches f_c + f_s).

Used by the tests to validate the compiled fixed-step integrator and by the
benchmark as its baseline.  Cavitation is not projected here (the derivative
cut alone holds the pressure near p_cav), so compare on runs that do not
cavitate.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from hydroqft.errors import ScenarioError
from hydroqft.plant import layout as L
from hydroqft.plant.model import derivatives
from hydroqft.sim import loop
from hydroqft.sim.closed_loop import MAX_FILTER_ORDER, RigSetup, prepare
from hydroqft.sim.result import SimulationResult

#: absolute tolerances per state (position, velocity, pressures, spool, ...)
ATOL = np.array([1e-10, 1e-9, 1e-2, 1e-2, 1e-13, 1e-10, 1e-7, 1e-10, 1e-9, 1e-2])


def _slide_direction(t: float, y: np.ndarray, u: float, tables: tuple, scratch: np.ndarray
                     ) -> float:
    """Direction of sliding: sign of v, or at v = 0 the sign of the applied force."""
    if y[L.V] != 0.0:
        return float(np.sign(y[L.V]))
    return float(np.sign(derivatives(t, y, u, True, *tables, scratch))) or 1.0


def _first_crossing(sol, g, direction: float) -> float | None:
    """Earliest time after the start where g(t, y(t)) crosses zero in ``direction``
    (+1 upward, -1 downward) along a dense solution; None if it does not.

    The start itself never counts (a phase starts on its switching surface); the
    crossing is bracketed at the solver's step points and refined by bisection on
    the dense output.
    """
    ts = sol.t
    gs = np.array([g(ti, sol.y[:, i]) for i, ti in enumerate(ts)]) * direction
    gs[0] = min(gs[0], -1e-300)
    for i in np.nonzero((gs[:-1] < 0.0) & (gs[1:] >= 0.0))[0]:
        lo, hi = float(ts[i]), float(ts[i + 1])
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            if mid in (lo, hi):
                break
            if direction * g(mid, sol.sol(mid)) >= 0.0:
                hi = mid
            else:
                lo = mid
        if hi > ts[0] + 1e-13:
            return hi
    return None


def simulate_reference(setup: RigSetup, *, method: str = "Radau", rtol: float = 1e-9,
                       atol: np.ndarray | float | None = None) -> SimulationResult:
    """Run ``setup`` with ``solve_ivp(method=...)`` between samples (see module doc).

    Events are located on the dense output with Brent's method (not with
    ``solve_ivp(events=...)``, whose bracketing fails when a segment starts on
    the switching surface); each event restarts the integration with the
    right-hand side of the new phase.

    Parameters
    ----------
    setup : RigSetup
        The run, as for :func:`hydroqft.sim.closed_loop.simulate`.
    method : {"Radau", "BDF", "LSODA"}, optional
        scipy integrator (default ``"Radau"``).
    rtol : float, optional, -
        Relative tolerance (default 1e-9).
    atol : ndarray or float, optional, SI unit of each state
        Absolute tolerance per state; :data:`ATOL` by default.

    Returns
    -------
    SimulationResult
        The same channels as the compiled loop (``substeps`` is 0: the solver
        chooses its own steps).

    Raises
    ------
    hydroqft.errors.ScenarioError
        A controller or prefilter cannot be discretized, or the solver failed.
    """
    run = prepare(setup)
    y = run.y0.copy()
    out = np.zeros((setup.n_samples, loop.N_OUT))
    cs, zc = loop.new_controller_state(MAX_FILTER_ORDER + 1)
    tables = (run.p, run.sup_t, run.sup_v, run.ext_t, run.ext_v)
    atol = ATOL if atol is None else atol
    friction = setup.friction
    breakaway = setup.params.breakaway_force
    stuck = bool(loop.initial_stick(y, *tables))
    scratch = np.zeros(L.N_STATES)
    period = setup.period
    events = 0
    start = time.perf_counter()
    for k in range(setup.n_samples):
        t0 = k * period
        u = loop.control_sample(k, t0, y, *tables, *run.control_args(), cs, zc, out[k])
        out[k, loop.OUT_STUCK] = 1.0 if stuck else 0.0
        t_end = t0 + period
        t = t0
        while t < t_end - 1e-15:
            slide = 0.0 if (stuck or not friction) else _slide_direction(t, y, u, tables,
                                                                        scratch)

            def rhs(tt, yy, _stuck=stuck, _slide=slide, u=u):
                dy = np.empty(L.N_STATES)
                derivatives(tt, yy, u, _stuck, *tables, dy, _slide)
                return dy

            sol = solve_ivp(rhs, (t, t_end), y, method=method, rtol=rtol, atol=atol,
                            dense_output=friction)
            if sol.status < 0:
                raise ScenarioError(f"reference solver failed at t = {t:.6g} s (u = {u:.4g} V, "
                                    f"stuck = {stuck}): {sol.message}")
            t_event = None
            if friction and stuck:
                def f_app(tt, yy, u=u):
                    return derivatives(tt, yy, u, True, *tables, scratch)

                hits = [_first_crossing(sol, lambda tt, yy: f_app(tt, yy) - breakaway, 1.0),
                        _first_crossing(sol, lambda tt, yy: -f_app(tt, yy) - breakaway, 1.0)]
                hits = [h for h in hits if h is not None]
                t_event = min(hits) if hits else None
            elif friction:
                t_event = _first_crossing(sol, lambda tt, yy: yy[L.V], -slide)
            if t_event is None:
                y = sol.y[:, -1].copy()
                t = float(sol.t[-1])
                continue
            events += 1
            y = np.asarray(sol.sol(t_event), dtype=float).copy()
            t = t_event
            if stuck:
                stuck = False
            else:
                y[L.V] = 0.0
                stuck = abs(derivatives(t, y, u, True, *tables, scratch)) <= breakaway
        out[k, loop.OUT_NSUB] = 0
    wall = time.perf_counter() - start
    return SimulationResult.from_array(setup, out, wall_time=wall,
                                       switches=int(cs[loop.C_SWITCHES]))
