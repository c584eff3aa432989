"""Rig characterization from steady runs (thesis Sec. 2.2, Figs. 2.4, 2.5, 2.7).

From free-space runs at constant valve input, each reduced to its steady
velocity and chamber pressures:

* friction force by (2.4):  F = p_i A_i - p_o A_o + m_a g   (moving at constant v);
* Tustin parameters f_c, f_s, d, C_l fitted to (2.5) by nonlinear least squares;
* valve orifice area by (2.12): extension  Delta = A_i v / (c_d sqrt(2 (p_s - p_i) / rho)),
  retraction  Delta = A_o |v| / (c_d sqrt(2 (p_s - p_o) / rho)); and the area
  gradient and dead-band from a straight-line fit of Delta against the input (2.13).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from hydroqft.errors import HydroqftError
from hydroqft.params.actuator import ActuatorParameters


@dataclass(frozen=True)
class SteadyRuns:
    """Steady operating points of free-space runs at constant valve input.

    Parameters
    ----------
    u : array_like, V
        Valve input of each run.
    v : array_like, m/s
        Steady piston velocity.
    p_i : array_like, Pa
        Steady blind-side chamber pressure.
    p_o : array_like, Pa
        Steady rod-side chamber pressure.
    p_s : array_like, Pa
        Supply pressure.

    Raises
    ------
    hydroqft.errors.HydroqftError
        Unequal lengths, no data, or NaN/inf.
    """

    u: np.ndarray
    v: np.ndarray
    p_i: np.ndarray
    p_o: np.ndarray
    p_s: np.ndarray

    def __post_init__(self) -> None:
        arrays = [np.asarray(getattr(self, k), dtype=float).ravel()
                  for k in ("u", "v", "p_i", "p_o", "p_s")]
        n = arrays[0].size
        if any(a.size != n for a in arrays):
            raise HydroqftError("steady runs: u, v, p_i, p_o, p_s must have equal lengths")
        if n == 0:
            raise HydroqftError("steady runs: no data")
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise HydroqftError("steady runs contain NaN or inf; drop those runs")
        for k, a in zip(("u", "v", "p_i", "p_o", "p_s"), arrays, strict=True):
            object.__setattr__(self, k, a)

    @classmethod
    def from_scenario_result(cls, result, *, steady_std: float = 0.01) -> SteadyRuns:
        """Steady runs of an open-loop characterization (e.g. the ``fig2.4`` scenario).

        Each run is averaged over its last quarter; runs that stick-slip (velocity
        std above ``steady_std`` of the mean there) are left out.

        Parameters
        ----------
        result : ScenarioResult
            Result of :func:`hydroqft.sim.runner.run_scenario` on an open-loop
            scenario (its ``results`` are ``(label, SimulationResult)`` pairs).
        steady_std : float, optional, -
            Largest velocity std relative to the mean velocity (default 0.01).

        Returns
        -------
        SteadyRuns
            One point per steady run.

        Raises
        ------
        hydroqft.errors.HydroqftError
            No run is steady.
        """
        rows = []
        for _label, res in result.results:
            t = res.t
            tail = t >= 0.75 * t[-1]
            v = res["v"][tail]
            if np.std(v) > steady_std * abs(np.mean(v)) or np.mean(v) == 0.0:
                continue
            rows.append((np.mean(res["u"][tail]), np.mean(v), np.mean(res["p_i"][tail]),
                         np.mean(res["p_o"][tail]), np.mean(res["p_s"][tail])))
        if not rows:
            raise HydroqftError("no steady run found: every run stick-slipped; use larger "
                                "inputs")
        return cls(*np.array(rows).T)


def friction_force(runs: SteadyRuns, params: ActuatorParameters) -> np.ndarray:
    """Friction force (2.4) of each steady run, N.

    F = p_i A_i - p_o A_o + m_a g (moving at constant velocity).

    Parameters
    ----------
    runs : SteadyRuns
        Steady operating points.
    params : ActuatorParameters
        Areas, mass and gravity.

    Returns
    -------
    ndarray, N
        Friction (with viscous damping) of each run.
    """
    return (runs.p_i * params.area_blind - runs.p_o * params.area_rod
            + params.mass * params.gravity)


@dataclass(frozen=True)
class TustinFit:
    """Fitted Tustin parameters of (2.5) and the fit's RMS residual (N).

    Parameters
    ----------
    coulomb_friction : float, N
        f_c.
    stiction : float, N
        f_s.
    viscous_damping : float, N s/m
        d.
    lubrication_coefficient : float, s/m
        C_l.
    rms_residual : float, N
        RMS of the fit residual.
    """

    coulomb_friction: float
    stiction: float
    viscous_damping: float
    lubrication_coefficient: float
    rms_residual: float

    def predict(self, v: np.ndarray) -> np.ndarray:
        """Friction force of the fitted model (2.5) at velocities ``v``.

        Parameters
        ----------
        v : array_like, m/s
            Velocities.

        Returns
        -------
        ndarray, N
            [f_c + f_s exp(-C_l |v|)] sign(v) + d v.
        """
        v = np.asarray(v, dtype=float)
        return tustin_force(v, self.coulomb_friction, self.stiction, self.viscous_damping,
                            self.lubrication_coefficient)


def tustin_force(v, f_c: float, f_s: float, d: float, c_l: float) -> np.ndarray:
    """(2.5): [f_c + f_s exp(-C_l |v|)] sign(v) + d v.

    Parameters
    ----------
    v : array_like, m/s
        Velocities.
    f_c : float, N
        Coulomb friction.
    f_s : float, N
        Stiction.
    d : float, N s/m
        Viscous damping.
    c_l : float, s/m
        Lubrication coefficient.

    Returns
    -------
    ndarray, N
        Friction force at each velocity.
    """
    v = np.asarray(v, dtype=float)
    return (f_c + f_s * np.exp(-c_l * np.abs(v))) * np.sign(v) + d * v


def fit_tustin(velocity, friction, *, initial=(20.0, 300.0, 400.0, 50.0)) -> TustinFit:
    """Least-squares fit of f_c, f_s, d, C_l (all >= 0) to friction-velocity pairs.

    Needs data on both sides of the Stribeck dip: the stiction part decays with
    exp(-C_l |v|), so velocities well below 1/C_l are needed to identify f_s and C_l.

    Parameters
    ----------
    velocity : array_like, m/s
        Steady velocities, none zero.
    friction : array_like, N
        Friction force at each velocity (:func:`friction_force`).
    initial : tuple of float, optional, N, N, N s/m, s/m
        Starting point (f_c, f_s, d, C_l).

    Returns
    -------
    TustinFit
        The fitted parameters and RMS residual.

    Raises
    ------
    hydroqft.errors.HydroqftError
        Unequal lengths, fewer than 4 points, NaN/inf, or a zero velocity.
    """
    v = np.asarray(velocity, dtype=float).ravel()
    f = np.asarray(friction, dtype=float).ravel()
    if v.size != f.size:
        raise HydroqftError("fit_tustin: velocity and friction must have equal lengths")
    if v.size < 4:
        raise HydroqftError(f"fit_tustin: need at least 4 points for 4 parameters, got {v.size}")
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(f))):
        raise HydroqftError("fit_tustin: NaN or inf in the data")
    if np.any(v == 0.0):
        raise HydroqftError("fit_tustin: zero velocity has no defined friction in (2.5); "
                            "drop those points")
    scale = max(float(np.max(np.abs(f))), 1.0)

    def residual(theta):
        return (tustin_force(v, *theta) - f) / scale

    sol = least_squares(residual, np.asarray(initial, dtype=float), bounds=(0.0, np.inf),
                        x_scale=np.array([10.0, 100.0, 100.0, 10.0]), xtol=1e-14,
                        ftol=1e-14, gtol=1e-14, max_nfev=20000)
    f_c, f_s, d, c_l = (float(x) for x in sol.x)
    rms = float(np.sqrt(np.mean((tustin_force(v, f_c, f_s, d, c_l) - f) ** 2)))
    return TustinFit(f_c, f_s, d, c_l, rms)


@dataclass(frozen=True)
class OrificeFit:
    """Straight-line fit of the orifice area against input (2.13).

    Delta = slope (|u| - u_db) for |u| > u_db, with slope = w k_sp (m^2/V).

    Parameters
    ----------
    slope : float, m^2/V
        Area per volt of input, w k_sp.
    deadband : float, V
        Input dead-band u_db where the line crosses zero area.
    areas : ndarray, m^2
        Opening area of each run (:func:`orifice_areas`).
    inputs : ndarray, V
        Valve input of each run.
    """

    slope: float
    deadband: float
    areas: np.ndarray
    inputs: np.ndarray

    def area_gradient(self, spool_gain: float) -> float:
        """w = slope / k_sp, m.

        Parameters
        ----------
        spool_gain : float, m/V
            Spool gain k_sp.

        Returns
        -------
        float, m
            Orifice area gradient w of (2.13).
        """
        return self.slope / spool_gain


def orifice_areas(runs: SteadyRuns, params: ActuatorParameters) -> np.ndarray:
    """Valve opening area of each steady run from (2.12), m^2 (meter-in orifice).

    Parameters
    ----------
    runs : SteadyRuns
        Steady operating points.
    params : ActuatorParameters
        Areas, discharge coefficient and density.

    Returns
    -------
    ndarray, m^2
        Opening area of each run.

    Raises
    ------
    hydroqft.errors.HydroqftError
        A run has no pressure drop across the supply-side orifice.
    """
    c = params.discharge_coefficient * np.sqrt(2.0 / params.density)
    ext = runs.v > 0
    dp = np.where(ext, runs.p_s - runs.p_i, runs.p_s - runs.p_o)
    if np.any(dp <= 0):
        raise HydroqftError("orifice area: a run has no pressure drop across the supply "
                            "orifice; it is not a free-space steady run")
    q = np.where(ext, params.area_blind * runs.v, params.area_rod * np.abs(runs.v))
    return q / (c * np.sqrt(dp))


def fit_orifice(runs: SteadyRuns, params: ActuatorParameters) -> OrificeFit:
    """Fit Delta = slope (|u| - deadband) to the areas of the steady runs.

    Parameters
    ----------
    runs : SteadyRuns
        Steady operating points at two or more input levels.
    params : ActuatorParameters
        Areas, discharge coefficient and density.

    Returns
    -------
    OrificeFit
        Slope (m^2/V), dead-band (V) and the data.

    Raises
    ------
    hydroqft.errors.HydroqftError
        Fewer than two input levels, or an area that does not grow with input.
    """
    areas = orifice_areas(runs, params)
    u = np.abs(runs.u)
    if np.unique(u).size < 2:
        raise HydroqftError("orifice fit needs runs at two or more input levels")
    slope, intercept = np.polyfit(u, areas, 1)
    if slope <= 0:
        raise HydroqftError("orifice fit: area does not grow with input; check the data")
    return OrificeFit(float(slope), float(-intercept / slope), areas, runs.u)
