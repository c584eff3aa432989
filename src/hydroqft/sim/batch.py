"""Many runs of one scenario in one compiled call: :func:`simulate_batch`.

A sweep, a worst-case search or a rig-closed design round simulates the same scenario
at many parameter points.  One :func:`~hydroqft.sim.closed_loop.simulate` per point
pays, besides the kernel, the Python work of a run: discretizing four filters, drawing
the sensor noise, packing, checking, calling.  Here the runs of a batch share what they
have in common (filters, noise, schedule, open-loop input, external force: computed
once per distinct value) and the kernel :func:`run_batch_kernel` steps every run, each
with its own state arrays (plant state, stick state, controller mode and filter states,
saturation), in one compiled call, the runs spread over the cores with numba's
``prange``.

Every run executes the single-run kernel's own code
(:func:`hydroqft.sim.loop.run_loop`, which calls the integrator's step-count choice and
RK4 step), on the same arrays in the same order, so each result is **bit-identical** to
:func:`~hydroqft.sim.closed_loop.simulate` of the same setup (``tests/test_batch.py``
compares every channel with ``==``).  Only ``wall_time`` differs: a batched run reports
the batch's kernel time divided by its number of runs.

Runs are grouped by what the kernel takes once per call (samples, period, step choice,
control mode, schedule, open-loop input, external force, switching); a batch of setups
that differ there runs as several calls.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import config, get_num_threads, njit, prange, set_num_threads

from hydroqft._safety import in_background
from hydroqft.errors import ScenarioError
from hydroqft.plant import layout as L
from hydroqft.sim import loop
from hydroqft.sim.closed_loop import (
    RigSetup,
    control_code,
    filter_arrays,
    initial_state,
    packed_parameters,
    run_cost,
    sensor_noise,
    sensor_vector,
)
from hydroqft.sim.cost import MAX_RECORD_BYTES, MAX_RK4_STEPS, check_budget
from hydroqft.sim.profiles import Profile, schedule_arrays
from hydroqft.sim.result import SimulationResult

__all__ = ["run_batch_kernel", "run_batch_serial", "runs_per_call", "simulate_batch"]

#: runs per kernel call at most
MAX_BATCH_RUNS = 512
#: bytes of one kernel call's output array at most (23 channels per sample and run)
MAX_BATCH_BYTES = 64 * 2 ** 20


def runs_per_call(n_samples: int) -> int:
    """Runs of ``n_samples`` samples that one kernel call takes (its output array within
    :data:`MAX_BATCH_BYTES`, at most :data:`MAX_BATCH_RUNS`, at least 1).

    Parameters
    ----------
    n_samples : int
        Samples per run.

    Returns
    -------
    int
    """
    per_run = 8 * loop.N_OUT * max(1, int(n_samples))
    return max(1, min(MAX_BATCH_RUNS, MAX_BATCH_BYTES // per_run))


@njit(cache=True, error_model="numpy", nogil=True, parallel=True)
def run_batch_kernel(y, p, sensor, u_max, sup_t, sup_v, sup_n, ext_t, ext_v, n_samples,
                     period, fixed_sub, accuracy, control_mode, u_open, seg_t, seg_x, seg_f,
                     cb, ca, cn, filt, f_sw, hysteresis, min_dwell, bumpless, confirm, noise,
                     nidx, cs, out):
    """Simulate R runs of ``n_samples`` controller periods, in parallel over the runs.

    Run r is :func:`hydroqft.sim.loop.run_loop` on its own rows of the per-run arrays
    and on the shared ones, with fresh controller state (as
    :func:`hydroqft.sim.loop.new_controller_state`).  The loop body is written out here
    and in :func:`run_batch_serial` (not a shared compiled helper): each compiled layer
    around ``run_loop`` costs a second or more on a cold cache, and the helper's prange
    index compiled it twice (uint64 and int64).

    Parameters
    ----------
    y : ndarray, shape (R, N_STATES)
        Initial states, SI; each row is advanced in place to the run's final state.
    p : ndarray, shape (R, N_PARAMS)
        Packed parameters per run.
    sensor : ndarray, shape (R, N_SENSOR)
        Sensor configuration per run.
    u_max : ndarray, shape (R,), V
        Valve input saturation per run.
    sup_t, sup_v : ndarray, shape (R, K), s and Pa
        Supply-pressure table per run, its first ``sup_n[r]`` entries used.
    sup_n : ndarray of int, shape (R,)
        Table lengths.
    ext_t, ext_v : ndarray, s and N
        External-force table (shared).
    n_samples : int
        Samples per run.
    period : float, s
        Controller period.
    fixed_sub : int
        Fixed RK4 steps per period, 0 for the automatic choice.
    accuracy : float, -
        omega*h target of that choice.
    control_mode : int
        :data:`hydroqft.sim.loop.OPEN_LOOP`, ``POSITION``, ``FORCE`` or ``CONTACT``.
    u_open : ndarray, V
        Open-loop valve input, one value per sample (shared).
    seg_t, seg_x, seg_f : ndarray, s, m and N
        Set-point schedule (shared).
    cb, ca : ndarray, shape (G, 4, n_coeffs)
        Filter coefficients of G distinct controller sets.
    cn : ndarray of int, shape (G, 4)
        Their orders.
    filt : ndarray of int, shape (R,)
        The controller set of each run.
    f_sw, hysteresis, min_dwell : float, N, N and s
        Contact-mode switching (shared).
    bumpless : bool
        Controller state at a switch (shared).
    confirm : int
        Samples at or above ``f_sw`` before the switch to force control (shared).
    noise : ndarray, shape (M, n_samples, 5)
        M distinct sensor-noise sequences.
    nidx : ndarray of int, shape (R,)
        The noise sequence of each run.
    cs : ndarray, shape (R, N_CSTATE)
        Controller scalar states, filled in place (fresh per run at the start).
    out : ndarray, shape (R, n_samples, N_OUT)
        Output of every run, filled in place.
    """
    for r in prange(y.shape[0]):
        for i in range(cs.shape[1]):
            cs[r, i] = 0.0
        cs[r, loop.C_RX] = math.nan
        cs[r, loop.C_RF] = math.nan
        zc = np.zeros((4, cb.shape[2]))
        g = filt[r]
        m = sup_n[r]
        loop.run_loop(y[r], p[r], sup_t[r, :m], sup_v[r, :m], ext_t, ext_v, n_samples,
                      period, fixed_sub, accuracy, control_mode, u_open, seg_t, seg_x, seg_f,
                      cb[g], ca[g], cn[g], f_sw, hysteresis, min_dwell, bumpless, confirm,
                      u_max[r], sensor[r], noise[nidx[r]], cs[r], zc, out[r])


@njit(cache=True, error_model="numpy", nogil=True)
def run_batch_serial(y, p, sensor, u_max, sup_t, sup_v, sup_n, ext_t, ext_v, n_samples,
                     period, fixed_sub, accuracy, control_mode, u_open, seg_t, seg_x, seg_f,
                     cb, ca, cn, filt, f_sw, hysteresis, min_dwell, bumpless, confirm, noise,
                     nidx, cs, out):
    """:func:`run_batch_kernel` on the calling thread only (no thread pool: for pool
    workers, dask tasks and threads other than the main one); the same loop body."""
    for r in range(y.shape[0]):
        for i in range(cs.shape[1]):
            cs[r, i] = 0.0
        cs[r, loop.C_RX] = math.nan
        cs[r, loop.C_RF] = math.nan
        zc = np.zeros((4, cb.shape[2]))
        g = filt[r]
        m = sup_n[r]
        loop.run_loop(y[r], p[r], sup_t[r, :m], sup_v[r, :m], ext_t, ext_v, n_samples,
                      period, fixed_sub, accuracy, control_mode, u_open, seg_t, seg_x, seg_f,
                      cb[g], ca[g], cn[g], f_sw, hysteresis, min_dwell, bumpless, confirm,
                      u_max[r], sensor[r], noise[nidx[r]], cs[r], zc, out[r])


def _group_key(setup: RigSetup) -> tuple:
    """What one kernel call shares (runs with equal keys go into one call)."""
    return (setup.n_samples, setup.period, setup.substeps or 0, float(setup.accuracy),
            setup.control, id(setup.voltage), setup.schedule, id(setup.external_force),
            setup.switching)


class _Shared:
    """Per-batch caches of what runs share: filters by (controllers, rate), noise by
    (seed, samples, noise levels)."""

    def __init__(self) -> None:
        self.filters: dict[tuple, int] = {}
        self.filter_arrays: list[tuple[np.ndarray, ...]] = []
        self.noises: dict[tuple, int] = {}
        self.noise_arrays: list[np.ndarray] = []

    def filter_index(self, setup: RigSetup) -> int:
        fs = setup.params.sample_rate
        key = (id(setup.controllers), fs)
        if key not in self.filters:
            self.filters[key] = len(self.filter_arrays)
            self.filter_arrays.append(filter_arrays(setup.controllers, fs))
        return self.filters[key]

    def noise_index(self, setup: RigSetup) -> int:
        pr = setup.params
        key = (setup.seed, setup.n_samples, pr.position_noise, pr.force_noise,
               pr.pressure_noise)
        if key not in self.noises:
            self.noises[key] = len(self.noise_arrays)
            self.noise_arrays.append(sensor_noise(setup))
        return self.noises[key]


def _supply_table(setup: RigSetup) -> Profile:
    return setup.supply_profile or Profile.constant(setup.params.supply_pressure)


def _run_group(setups: Sequence[RigSetup], shared: _Shared, threads: int) -> list[Any]:
    """One kernel call over runs that share a group key; a result or an error per run."""
    first = setups[0]
    n = first.n_samples
    n_runs = len(setups)
    sups = [_supply_table(s) for s in setups]
    k = max(len(t.times) for t in sups)
    y = np.zeros((n_runs, L.N_STATES))
    p = np.zeros((n_runs, L.N_PARAMS))
    sensor = np.zeros((n_runs, loop.N_SENSOR))
    u_max = np.zeros(n_runs)
    sup_t = np.zeros((n_runs, k))
    sup_v = np.zeros((n_runs, k))
    sup_n = np.zeros(n_runs, dtype=np.int64)
    filt = np.zeros(n_runs, dtype=np.int64)
    nidx = np.zeros(n_runs, dtype=np.int64)
    for r, (s, sup) in enumerate(zip(setups, sups, strict=True)):
        y[r] = initial_state(s)
        p[r] = packed_parameters(s)
        sensor[r] = sensor_vector(s.params)
        u_max[r] = float(s.params.u_max)
        m = len(sup.times)
        sup_t[r, :m], sup_v[r, :m], sup_n[r] = sup.times, sup.values, m
        filt[r] = shared.filter_index(s)
        nidx[r] = shared.noise_index(s)
    cb = np.stack([f[0] for f in shared.filter_arrays])
    ca = np.stack([f[1] for f in shared.filter_arrays])
    cn = np.stack([f[2] for f in shared.filter_arrays])
    used, nidx = np.unique(nidx, return_inverse=True)    # this group's noise sequences
    noise = np.stack([shared.noise_arrays[i] for i in used])
    ext = first.external_force or Profile.constant(0.0)
    u_open = np.zeros(n)
    if first.voltage is not None:
        u_open = first.voltage(np.arange(n) * first.period)
    seg_t, seg_x, seg_f = schedule_arrays(first.schedule)
    sw = first.switching
    cs = np.zeros((n_runs, loop.N_CSTATE))
    out = np.zeros((n_runs, n, loop.N_OUT))
    start = time.perf_counter()
    kernel = run_batch_kernel if threads != 1 else run_batch_serial
    kernel(y, p, sensor, u_max, sup_t, sup_v, sup_n, ext.times, ext.values, n,
                     first.period, int(first.substeps or 0), float(first.accuracy),
                     control_code(first), u_open, seg_t, seg_x, seg_f, cb, ca, cn, filt,
                     float(sw.threshold), float(sw.hysteresis), float(sw.min_dwell),
                     bool(sw.bumpless), int(sw.confirm), noise, nidx, cs, out)
    wall = (time.perf_counter() - start) / n_runs
    state = out[:, :, [loop.OUT_X, loop.OUT_V, loop.OUT_PI, loop.OUT_PO]]
    finite = np.isfinite(state).all(axis=(1, 2))
    results: list[Any] = []
    for r, s in enumerate(setups):
        if not finite[r]:
            results.append(ScenarioError(
                f"{s.name}: the simulation diverged (non-finite state); check the "
                "parameters or fix a smaller step with substeps"))
            continue
        results.append(SimulationResult.from_array(s, out[r], wall_time=wall,
                                                   switches=int(cs[r, loop.C_SWITCHES])))
    return results


def simulate_batch(setups: Sequence[RigSetup], *, threads: int | None = None,
                   max_steps: float = MAX_RK4_STEPS,
                   max_memory: float = MAX_RECORD_BYTES) -> list[SimulationResult | Exception]:
    """Simulate many runs, each as :func:`~hydroqft.sim.closed_loop.simulate` would.

    Parameters
    ----------
    setups : sequence of RigSetup
        The runs (typically one scenario's run at many parameter points).
    threads : int, optional
        Threads of the compiled kernel (default: all of numba's, the cores); 1 runs on
        the calling thread without numba's thread pool, as does any call from a thread
        other than the main one or in a :class:`hydroqft._safety.Background` child.
    max_steps : float, optional
        Budget of each run in RK4 steps (default :data:`hydroqft.sim.cost.MAX_RK4_STEPS`).
    max_memory : float, optional, bytes
        Budget of each run's arrays (default :data:`hydroqft.sim.cost.MAX_RECORD_BYTES`).

    Returns
    -------
    list of SimulationResult or Exception
        Per setup, in order: its result, bit-identical to ``simulate(setup)`` (but
        ``wall_time``: the batch's kernel time per run), or the error ``simulate`` would
        have raised (over budget, a filter that cannot be discretized, divergence); one
        run's error does not stop the others.
    """
    results: list[Any] = [None] * len(setups)
    groups: dict[tuple, list[int]] = {}
    shared = _Shared()
    for i, s in enumerate(setups):
        try:
            check_budget(run_cost(s), s.name, max_steps=max_steps, max_memory=max_memory)
            shared.filter_index(s)
        except Exception as exc:  # this run fails as simulate() would; the others go on
            results[i] = exc
            continue
        groups.setdefault(_group_key(s), []).append(i)
    before = get_num_threads()
    if threading.current_thread() is not threading.main_thread() or in_background():
        threads = 1     # numba's default thread pool is not safe to share between threads,
        #                 nor to enter in a forked child after its parent has
    threads = config.NUMBA_NUM_THREADS if threads is None else \
        max(1, min(int(threads), config.NUMBA_NUM_THREADS))
    if threads > 1:
        set_num_threads(threads)
    try:
        for idx in groups.values():
            step = runs_per_call(setups[idx[0]].n_samples)
            for j in range(0, len(idx), step):
                part = idx[j:j + step]
                for i, res in zip(part, _run_group([setups[i] for i in part], shared,
                                                         threads),
                                  strict=True):
                    results[i] = res
    finally:
        set_num_threads(before)
    return results
