"""Index layout of the state vector and of the packed parameter vector.

The compiled kernels work on flat float64 arrays; this module is the single
place where positions in those arrays are defined.  Module-level integer
constants are compile-time constants for numba.
"""

from __future__ import annotations

import numpy as np

from hydroqft.params.actuator import ActuatorParameters

# ------------------------------------------------------------------ state vector
X = 0          # piston position x, m (from mid-stroke, + = extension)
V = 1          # piston velocity, m/s
PI = 2         # blind-side (input) chamber pressure p_i, Pa
PO = 3         # rod-side (output) chamber pressure p_o, Pa
XSP = 4        # spool position x_sp, m
XSP_D = 5      # spool velocity (third-order valve only), m/s
XSP_DD = 6     # spool acceleration (third-order valve only), m/s^2
XE = 7         # environment mass position (full contact model), m
VE = 8         # environment mass velocity (full contact model), m/s
PS = 9         # supply pressure (pump + relief model), Pa
N_STATES = 10

STATE_NAMES = ("x", "v", "p_i", "p_o", "x_sp", "x_sp_dot", "x_sp_ddot", "x_e", "v_e", "p_s")

# ------------------------------------------------------------- model options
VALVE_FIRST_ORDER = 1
VALVE_THIRD_ORDER = 3

CONTACT_NONE = 0       # free space: no environment
CONTACT_LUMPED = 1     # rigid sensor + massless spring/damper environment (Ch. 4)
CONTACT_FULL = 2       # Volpe-Khosla: sensor k_s, d_s; environment m_e, d_e, k_e (2.2)-(2.3)

SUPPLY_CONSTANT = 0
SUPPLY_PROFILE = 1
SUPPLY_PUMP = 2

# ---------------------------------------------------------- parameter vector
P_AI = 0
P_AO = 1
P_MA = 2
P_D = 3
P_FC = 4
P_FS = 5
P_CL = 6
P_G = 7
P_XMIN = 8
P_XMAX = 9
P_VI0 = 10
P_VO0 = 11
P_KSTOP = 12
P_DSTOP = 13
P_KSP = 14
P_TAU = 15
P_WV = 16
P_XIV = 17
P_W = 18
P_CD = 19
P_RHO = 20
P_XOVL = 21        # spool overlap = k_sp * deadband, m
P_DPTR = 22
P_PS = 23
P_PE = 24
P_BETA = 25
P_PCAV = 26
P_QP = 27
P_DPRV = 28
P_VS = 29
P_KE = 30
P_DE = 31
P_ME = 32
P_XSTAR = 33
P_KS = 34
P_DS = 35
P_KV = 36          # loop gain K_v of the third-order valve (2.9), 1/s
P_VALVE_ORDER = 37
P_CONTACT = 38
P_SUPPLY = 39
P_FRICTION = 40    # 1: Tustin friction with sticking; 0: viscous only
P_SQRT2RHO = 41    # sqrt(2 / rho), precomputed
P_CIP = 42         # internal (cross-piston) leakage coefficient C_ip, m^3/(Pa s)
P_KP0 = 43         # servovalve null leakage coefficient per port K_p0, m^3/(Pa s)
N_PARAMS = 44


def third_order_loop_gain(tau: float, omega_v: float, xi_v: float) -> float:
    """K_v of (2.9) such that its real pole is exactly -1/tau.

    The characteristic polynomial s^3/w^2 + 2 xi s^2/w + s + K_v vanishes at
    s = -1/tau when K_v = 1/tau - 2 xi/(w tau^2) + 1/(w^2 tau^3); the first-order
    model (2.11) then has the same real pole and DC gain as (2.9).

    Parameters
    ----------
    tau : float, s
        Time constant of the first-order valve (2.11).
    omega_v : float, rad/s
        Flapper natural frequency w of (2.9).
    xi_v : float, -
        Flapper damping ratio xi of (2.9).

    Returns
    -------
    float, 1/s
        The loop gain K_v.
    """
    kv = 1.0 / tau - 2.0 * xi_v / (omega_v * tau**2) + 1.0 / (omega_v**2 * tau**3)
    if kv <= 0:
        raise ValueError("third-order valve: omega_v too low for tau; no real pole at -1/tau")
    return kv


def pack_parameters(params: ActuatorParameters, *, valve_order: int = VALVE_FIRST_ORDER,
                    contact: int = CONTACT_LUMPED, supply: int = SUPPLY_CONSTANT,
                    friction: bool = True) -> np.ndarray:
    """Flatten parameters and model options into the vector the kernels read.

    Parameters
    ----------
    params : ActuatorParameters
        The physical parameters (SI).
    valve_order : int, optional, -
        :data:`VALVE_FIRST_ORDER` (1, (2.11), default) or :data:`VALVE_THIRD_ORDER`
        (3, (2.9)).
    contact : int, optional, -
        :data:`CONTACT_NONE`, :data:`CONTACT_LUMPED` (default) or
        :data:`CONTACT_FULL`.
    supply : int, optional, -
        :data:`SUPPLY_CONSTANT` (default), :data:`SUPPLY_PROFILE` or
        :data:`SUPPLY_PUMP`.
    friction : bool, optional
        Whether the Tustin dry friction acts (default True).

    Returns
    -------
    ndarray, shape (N_PARAMS,)
        The packed vector; the ``P_*`` constants of this module index it, each
        entry in the SI unit of its parameter.

    Raises
    ------
    ValueError
        ``valve_order`` is neither 1 nor 3.
    """
    p = np.zeros(N_PARAMS)
    p[P_AI] = params.area_blind
    p[P_AO] = params.area_rod
    p[P_MA] = params.mass
    p[P_D] = params.viscous_damping
    p[P_FC] = params.coulomb_friction
    p[P_FS] = params.stiction
    p[P_CL] = params.lubrication_coefficient
    p[P_G] = params.gravity
    p[P_XMIN] = params.x_min
    p[P_XMAX] = params.x_max
    p[P_VI0] = params.volume_blind
    p[P_VO0] = params.volume_rod
    p[P_KSTOP] = params.end_stop_stiffness
    p[P_DSTOP] = params.end_stop_damping
    p[P_KSP] = params.spool_gain
    p[P_TAU] = params.valve_time_constant
    p[P_WV] = params.valve_natural_frequency
    p[P_XIV] = params.valve_damping_ratio
    p[P_W] = params.area_gradient
    p[P_CD] = params.discharge_coefficient
    p[P_RHO] = params.density
    p[P_XOVL] = params.spool_gain * params.deadband
    p[P_DPTR] = params.transition_pressure
    p[P_PS] = params.supply_pressure
    p[P_PE] = params.return_pressure
    p[P_BETA] = params.bulk_modulus
    p[P_PCAV] = params.cavitation_pressure
    p[P_QP] = params.pump_flow
    p[P_DPRV] = params.relief_override
    p[P_VS] = params.supply_volume
    p[P_KE] = params.environment_stiffness
    p[P_DE] = params.environment_damping
    p[P_ME] = params.environment_mass
    p[P_XSTAR] = params.environment_position
    p[P_KS] = params.sensor_stiffness
    p[P_DS] = params.sensor_damping
    if valve_order not in (VALVE_FIRST_ORDER, VALVE_THIRD_ORDER):
        raise ValueError(f"valve order must be 1 or 3, got {valve_order}")
    p[P_KV] = (third_order_loop_gain(params.valve_time_constant, params.valve_natural_frequency,
                                     params.valve_damping_ratio)
               if valve_order == VALVE_THIRD_ORDER else 1.0 / params.valve_time_constant)
    p[P_VALVE_ORDER] = valve_order
    p[P_CONTACT] = contact
    p[P_SUPPLY] = supply
    p[P_FRICTION] = 1.0 if friction else 0.0
    p[P_SQRT2RHO] = (2.0 / params.density) ** 0.5
    p[P_CIP] = params.internal_leakage
    p[P_KP0] = params.valve_null_leakage
    return p
