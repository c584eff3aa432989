"""Compiled sampled-data closed loop: sensors -> set-point schedule -> prefilter ->
controller -> zero-order hold -> plant integration, at the controller rate.

Control modes::

    OPEN_LOOP   the valve input is a given sequence, one value per sample.
    POSITION    u = G_p(F_p r_x - x_m)  (2-DOF loop of Fig. 3.1, position measured by the encoder)
    FORCE       u = G_f(F_f r_f - f_m)  (force measured by the load cell)
    CONTACT     switching controller (6.1)-(6.2): position control in free space, force control
                once the measured force reaches f_sw while the schedule asks for a force (with
                ``confirm`` > 1 only after confirm - 1 samples at or above f_sw - hysteresis;
                1, the thesis's switch: at the first sample at f_sw);
                back to position control when the schedule asks for free-space motion and the
                measured force has fallen below f_sw - hysteresis (and the force mode has lasted
                at least min_dwell).

Controller states at a switch (both documented in docs/controllers.md):
the incoming loop's prefilter starts at its DC steady state on the current measurement
(so the filtered reference departs from where the plant is), and the incoming controller
is either reset to zero state (``bumpless = False``, the thesis's plain switch: u jumps),
or set to the state that, with zero error, holds the previous output (``bumpless =
True``; requires an integrator, which all thesis controllers have).

Discrete filters run the one direct-form-II-transposed realization of
:mod:`hydroqft.lti.realization` (``filter_step``, ``filter_set_steady``), with a[0] = 1::

    y = b0 e + z0;  z_i = b_{i+1} e - a_{i+1} y + z_{i+1};  z_{n-1} = b_n e - a_n y.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hydroqft.controllers.modes import Mode
from hydroqft.lti.realization import (
    filter_dc_gain,
    filter_has_integrator,
    filter_set_steady,
    filter_step,
)
from hydroqft.plant.contact import contact_force
from hydroqft.plant.layout import (
    N_STATES,
    P_FC,
    P_FRICTION,
    P_FS,
    PI,
    PO,
    XE,
    XSP,
    V,
    X,
)
from hydroqft.plant.model import supply_pressure
from hydroqft.plant.supply import interp_table
from hydroqft.sim.integrators import STABILITY_LIMIT, advance, applied_force, local_substeps

OPEN_LOOP = 0
POSITION = 1
FORCE = 2
CONTACT = 3

# controller slots in the coefficient arrays
G_POS = 0
G_FORCE = 1
F_POS = 2
F_FORCE = 3

# recorded channels
OUT_T = 0
OUT_X = 1
OUT_V = 2
OUT_PI = 3
OUT_PO = 4
OUT_PS = 5
OUT_XSP = 6
OUT_F = 7
OUT_XM = 8
OUT_FM = 9
OUT_PIM = 10
OUT_POM = 11
OUT_PSM = 12
OUT_UCMD = 13
OUT_U = 14
OUT_MODE = 15
OUT_RX = 16
OUT_RF = 17
OUT_RFILT = 18
OUT_STUCK = 19
OUT_XE = 20
OUT_FEXT = 21
OUT_NSUB = 22
N_OUT = 23

CHANNELS = ("t", "x", "v", "p_i", "p_o", "p_s", "x_sp", "f", "x_meas", "f_meas", "p_i_meas",
            "p_o_meas", "p_s_meas", "u_cmd", "u", "mode", "r_x", "r_f", "r_filtered", "stuck",
            "x_e", "f_ext", "substeps")

# sensor configuration vector
S_ENC = 0
S_FLSB = 1
S_FHALF = 2
S_PLSB = 3
S_PRANGE = 4
N_SENSOR = 5


@njit(cache=True, error_model="numpy", inline="always")
def _quantize(value, lsb):
    if lsb <= 0.0:
        return value
    return math.floor(value / lsb + 0.5) * lsb


@njit(cache=True, error_model="numpy", inline="always")
def _clip(value, lo, hi):
    return lo if value < lo else (hi if value > hi else value)


@njit(cache=True, error_model="numpy")
def _enter_mode(mode, meas_x, meas_f, u_last, bumpless, cb, ca, cn, zc):
    """Initialise prefilter and controller states of the loop being switched in."""
    g = G_POS if mode == Mode.POSITION else G_FORCE
    fslot = F_POS if mode == Mode.POSITION else F_FORCE
    meas = meas_x if mode == Mode.POSITION else meas_f
    dc = filter_dc_gain(cb[fslot], ca[fslot], cn[fslot])
    filter_set_steady(cb[fslot], ca[fslot], cn[fslot], zc[fslot], meas / dc, meas)
    for i in range(zc.shape[1]):
        zc[g, i] = 0.0
    if bumpless and filter_has_integrator(ca[g], cn[g]):
        filter_set_steady(cb[g], ca[g], cn[g], zc[g], 0.0, u_last)


# controller scalar state vector
C_MODE = 0
C_RX = 1
C_RF = 2
C_ULAST = 3
C_SINCE = 4
C_SWITCHES = 5
C_SEG = 6
C_ABOVE = 7     # samples in a row with the measured force at or above f_sw - hysteresis
N_CSTATE = 8


def new_controller_state(n_coeffs: int) -> tuple[np.ndarray, np.ndarray]:
    """Fresh (scalar state, filter states) for :func:`control_sample`.

    Parameters
    ----------
    n_coeffs : int
        Coefficients per filter slot (maximum order + 1).

    Returns
    -------
    cs : ndarray, shape (N_CSTATE,)
        Scalar controller state (mode, held set-points as NaN, last output, ...).
    zc : ndarray, shape (4, n_coeffs)
        Zero DF2T states of the four filter slots.
    """
    cs = np.zeros(N_CSTATE)
    cs[C_RX] = math.nan
    cs[C_RF] = math.nan
    return cs, np.zeros((4, n_coeffs))


@njit(cache=True, error_model="numpy", inline="always")
def _schedule(t, seg_t, seg_x, seg_f, cs):
    """Advance the set-point schedule to t (segment k holds from seg_t[k]); hold its
    set-points in cs; return the segment's (position, force), NaN where it has none."""
    n_seg = seg_t.shape[0]
    seg = int(cs[C_SEG])
    while seg + 1 < n_seg and t >= seg_t[seg + 1] - 1e-12:
        seg += 1
    cs[C_SEG] = seg
    sx = seg_x[seg] if n_seg > 0 else math.nan
    sf = seg_f[seg] if n_seg > 0 else math.nan
    if not math.isnan(sx):
        cs[C_RX] = sx
    if not math.isnan(sf):
        cs[C_RF] = sf
    return sx, sf


@njit(cache=True, error_model="numpy", inline="always")
def _next_mode(k, t, control_mode, mode, sx, sf, fm, f_sw, hysteresis, min_dwell, since,
               above, confirm):
    """The mode of closed-loop sample k: the initial one at k = 0, then (contact task)
    the switching logic (6.1)-(6.2) from the present mode, entered at time ``since``;
    ``above`` samples in a row (this one included) have measured at least the release
    level f_sw - hysteresis, and the switch to force control needs ``confirm`` of them."""
    if k == 0:
        if control_mode == POSITION:
            return Mode.POSITION
        if control_mode == FORCE:
            return Mode.FORCE
        return Mode.FORCE if (not math.isnan(sf) and fm >= f_sw) else Mode.POSITION
    if control_mode == CONTACT:
        if mode == Mode.POSITION:
            if not math.isnan(sf) and fm >= f_sw and above >= confirm:
                return Mode.FORCE
        else:
            wants_free = not math.isnan(sx) and (math.isnan(sf) or sf <= f_sw)
            if wants_free and fm < f_sw - hysteresis and t - since >= min_dwell:
                return Mode.POSITION
    return mode


@njit(cache=True, error_model="numpy", inline="always")
def _record(row, t, y, p_s, f_true, xm, fm, pim, pom, psm, u_cmd, u, mode, rfilt, cs, f_ext):
    """Fill one output record (the channels of :data:`CHANNELS` but stuck and substeps)."""
    row[OUT_T] = t
    row[OUT_X] = y[X]
    row[OUT_V] = y[V]
    row[OUT_PI] = y[PI]
    row[OUT_PO] = y[PO]
    row[OUT_PS] = p_s
    row[OUT_XSP] = y[XSP]
    row[OUT_F] = f_true
    row[OUT_XM] = xm
    row[OUT_FM] = fm
    row[OUT_PIM] = pim
    row[OUT_POM] = pom
    row[OUT_PSM] = psm
    row[OUT_UCMD] = u_cmd
    row[OUT_U] = u
    row[OUT_MODE] = mode
    row[OUT_RX] = cs[C_RX]
    row[OUT_RF] = cs[C_RF]
    row[OUT_RFILT] = rfilt
    row[OUT_XE] = y[XE]
    row[OUT_FEXT] = f_ext


@njit(cache=True, error_model="numpy")
def control_sample(k, t, y, p, sup_t, sup_v, ext_t, ext_v, control_mode, u_open, seg_t, seg_x,
                   seg_f, cb, ca, cn, f_sw, hysteresis, min_dwell, bumpless, confirm, u_max,
                   sensor, noise, cs, zc, row):
    """Sample the sensors, run the schedule, mode logic, prefilter and controller.

    For sample k at time t; fills ``row`` (one output record) and returns the
    held input u.

    Parameters
    ----------
    k : int
        Sample index.
    t : float, s
        Sample time.
    y : ndarray, shape (N_STATES,)
        Plant state, SI.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).
    sup_t, sup_v, ext_t, ext_v : ndarray, s, Pa, s and N
        Supply-pressure and external-force tables.
    control_mode : int
        :data:`OPEN_LOOP`, :data:`POSITION`, :data:`FORCE` or :data:`CONTACT`.
    u_open : ndarray, V
        Open-loop valve input, one value per sample.
    seg_t, seg_x, seg_f : ndarray, s, m and N
        Set-point schedule: segment start times, positions and forces (NaN: no
        set-point of that kind).
    cb, ca : ndarray, shape (4, n_coeffs)
        DF2T numerator and denominator coefficients (``a[0] = 1``) of the
        position controller, force controller, position prefilter and force
        prefilter (slots ``G_POS``, ``G_FORCE``, ``F_POS``, ``F_FORCE``).
    cn : ndarray of int, shape (4,)
        Orders of those four filters.
    f_sw : float, N
        Contact-mode switching threshold.
    hysteresis : float, N
        Switch back to position control only below ``f_sw - hysteresis``.
    min_dwell : float, s
        Minimum time in force mode before switching back.
    bumpless : bool
        Incoming controller set to hold the last output (True) or reset (False).
    confirm : int
        Samples in a row at or above ``f_sw - hysteresis``, the last at ``f_sw``, before
        the switch to force control (1: at the first at ``f_sw``, the thesis's switch).
    u_max : float, V
        Valve input saturation.
    sensor : ndarray, shape (N_SENSOR,)
        Encoder step (m), force LSB and half range (N), pressure LSB and range
        (Pa).
    noise : ndarray, shape (n_samples, 5)
        Additive sensor noise: position (m), force (N), p_i, p_o, p_s (Pa).
    cs, zc : ndarray
        Controller scalar state and filter states from
        :func:`new_controller_state`, updated in place.
    row : ndarray, shape (N_OUT,)
        Output record of the sample, filled in place (channels of
        :data:`CHANNELS`, SI).

    Returns
    -------
    float, V
        The saturated valve input held over the next period.
    """
    # --- sensors
    f_true, _ = contact_force(y, p)
    p_s = supply_pressure(t, y, p, sup_t, sup_v)
    xm = _quantize(y[X] + noise[k, 0], sensor[S_ENC])
    fm = _quantize(_clip(f_true + noise[k, 1], -sensor[S_FHALF], sensor[S_FHALF]),
                   sensor[S_FLSB])
    pim = _quantize(_clip(y[PI] + noise[k, 2], 0.0, sensor[S_PRANGE]), sensor[S_PLSB])
    pom = _quantize(_clip(y[PO] + noise[k, 3], 0.0, sensor[S_PRANGE]), sensor[S_PLSB])
    psm = _quantize(_clip(p_s + noise[k, 4], 0.0, sensor[S_PRANGE]), sensor[S_PLSB])
    sx, sf = _schedule(t, seg_t, seg_x, seg_f, cs)
    # --- mode logic, prefilter, controller
    rfilt = math.nan
    if control_mode == OPEN_LOOP:
        u_cmd = u_open[k]
        mode = Mode.OPEN_LOOP
    else:
        mode = int(cs[C_MODE])
        # samples in a row in contact as the switching logic sees it (at or above the
        # release level f_sw - hysteresis): the switch to force control needs confirm
        cs[C_ABOVE] = cs[C_ABOVE] + 1.0 if fm >= f_sw - max(hysteresis, 0.0) else 0.0
        new_mode = _next_mode(k, t, control_mode, mode, sx, sf, fm, f_sw, hysteresis,
                              min_dwell, cs[C_SINCE], cs[C_ABOVE], confirm)
        if k == 0 or new_mode != mode:
            _enter_mode(new_mode, xm, fm, cs[C_ULAST] if k > 0 else 0.0, bumpless, cb, ca, cn,
                        zc)
            cs[C_SINCE] = t
            if k > 0:
                cs[C_SWITCHES] += 1
            mode = new_mode
        if mode == Mode.POSITION:
            ref = cs[C_RX] if not math.isnan(cs[C_RX]) else xm
            rfilt = filter_step(cb[F_POS], ca[F_POS], cn[F_POS], zc[F_POS], ref)
            u_cmd = filter_step(cb[G_POS], ca[G_POS], cn[G_POS], zc[G_POS], rfilt - xm)
        else:   # a loop without a set-point yet holds the present measurement
            ref = cs[C_RF] if not math.isnan(cs[C_RF]) else fm
            rfilt = filter_step(cb[F_FORCE], ca[F_FORCE], cn[F_FORCE], zc[F_FORCE], ref)
            u_cmd = filter_step(cb[G_FORCE], ca[G_FORCE], cn[G_FORCE], zc[G_FORCE],
                                rfilt - fm)
    cs[C_MODE] = mode
    u = _clip(u_cmd, -u_max, u_max)
    cs[C_ULAST] = u
    _record(row, t, y, p_s, f_true, xm, fm, pim, pom, psm, u_cmd, u, mode, rfilt, cs,
            interp_table(t, ext_t, ext_v))
    return u


@njit(cache=True, error_model="numpy")
def initial_stick(y, p, sup_t, sup_v, ext_t, ext_v):
    """Whether a piston starting at rest is held by stiction.

    Parameters
    ----------
    y : ndarray, shape (N_STATES,)
        Initial state, SI.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).
    sup_t, sup_v, ext_t, ext_v : ndarray, s, Pa, s and N
        Supply-pressure and external-force tables.

    Returns
    -------
    bool
        True when the applied force at rest is within the breakaway force.
    """
    if p[P_FRICTION] == 0.0 or y[V] != 0.0:
        return False
    scratch = np.zeros(N_STATES)
    return abs(applied_force(0.0, y, 0.0, p, sup_t, sup_v, ext_t, ext_v, scratch)) <= \
        p[P_FC] + p[P_FS]


@njit(cache=True, error_model="numpy", nogil=True)
def run_loop(y, p, sup_t, sup_v, ext_t, ext_v, n_samples, period, fixed_sub, accuracy,
             control_mode,
             u_open, seg_t, seg_x, seg_f, cb, ca, cn, f_sw, hysteresis, min_dwell, bumpless,
             confirm, u_max, sensor, noise, cs, zc, out):
    """Simulate ``n_samples`` controller periods; ``out`` gets one row per sample.

    Parameters
    ----------
    y : ndarray, shape (N_STATES,)
        Initial state, SI; modified in place to the final state.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).
    sup_t, sup_v, ext_t, ext_v : ndarray, s, Pa, s and N
        Supply-pressure and external-force tables.
    n_samples : int
        Number of samples.
    period : float, s
        Controller period.
    fixed_sub : int
        RK4 steps per period when > 0; 0 chooses them per period by
        :func:`hydroqft.sim.integrators.local_substeps`.
    accuracy : float, -
        omega*h target of that choice.
    control_mode : int
        :data:`OPEN_LOOP`, :data:`POSITION`, :data:`FORCE` or :data:`CONTACT`.
    u_open : ndarray, V
        Open-loop valve input, one value per sample.
    seg_t, seg_x, seg_f : ndarray, s, m and N
        Set-point schedule: segment start times, positions and forces (NaN: no
        set-point of that kind).
    cb, ca : ndarray, shape (4, n_coeffs)
        DF2T numerator and denominator coefficients (``a[0] = 1``) of the
        position controller, force controller, position prefilter and force
        prefilter (slots ``G_POS``, ``G_FORCE``, ``F_POS``, ``F_FORCE``).
    cn : ndarray of int, shape (4,)
        Orders of those four filters.
    f_sw : float, N
        Contact-mode switching threshold.
    hysteresis : float, N
        Switch back to position control only below ``f_sw - hysteresis``.
    min_dwell : float, s
        Minimum time in force mode before switching back.
    bumpless : bool
        Incoming controller set to hold the last output (True) or reset (False).
    confirm : int
        Samples in a row at or above ``f_sw - hysteresis``, the last at ``f_sw``, before
        the switch to force control.
    u_max : float, V
        Valve input saturation.
    sensor : ndarray, shape (N_SENSOR,)
        Encoder step (m), force LSB and half range (N), pressure LSB and range
        (Pa).
    noise : ndarray, shape (n_samples, 5)
        Additive sensor noise: position (m), force (N), p_i, p_o, p_s (Pa).
    cs, zc : ndarray
        Controller scalar state and filter states from
        :func:`new_controller_state`, updated in place.
    out : ndarray, shape (n_samples, N_OUT)
        Output, one row per sample (channels of :data:`CHANNELS`, SI), filled in
        place.
    """
    k1 = np.zeros(N_STATES)
    k2 = np.zeros(N_STATES)
    k3 = np.zeros(N_STATES)
    k4 = np.zeros(N_STATES)
    ytmp = np.zeros(N_STATES)
    ysave = np.zeros(N_STATES)
    stuck = initial_stick(y, p, sup_t, sup_v, ext_t, ext_v)
    for k in range(n_samples):
        t = k * period
        u = control_sample(k, t, y, p, sup_t, sup_v, ext_t, ext_v, control_mode, u_open,
                           seg_t, seg_x, seg_f, cb, ca, cn, f_sw, hysteresis, min_dwell,
                           bumpless, confirm, u_max, sensor, noise, cs, zc, out[k])
        out[k, OUT_STUCK] = 1.0 if stuck else 0.0
        n_sub = fixed_sub
        if n_sub <= 0:
            n_sub = local_substeps(y, u, p, period, accuracy, STABILITY_LIMIT)
        out[k, OUT_NSUB] = n_sub
        h = period / n_sub
        stuck = advance(t, y, h, n_sub, u, stuck, p, sup_t, sup_v, ext_t, ext_v,
                        k1, k2, k3, k4, ytmp, ysave)
