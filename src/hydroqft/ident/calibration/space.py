"""The calibration's parameter space: plausible ranges, the scaled box z in [0, 1], and the
resolution of the fit in it (derivative step, rank tolerance, the undetermined limit)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hydroqft.errors import HydroqftError
from hydroqft.params.actuator import ActuatorParameters, field_by_key

__all__ = ["DEAD_SHARE", "DIFF_STEP", "NOT_FITTED", "PLAUSIBLE", "RANK_TOL", "UNDETERMINED_SD",
           "ParameterScale", "parameter_bounds"]

#: default fit ranges of the parameters a calibration usually fits, wide enough for
#: servovalve-driven cylinders in general (not a thesis table): ``("abs", low, high)`` in
#: SI, or ``("rel", a, b)``: a and b times the start value (size-dependent friction and
#: damping)
PLAUSIBLE: dict[str, tuple[str, float, float]] = {
    # mineral oil with much entrained air (0.2 GPa) to stiff pure oil in steel (2 GPa)
    "beta": ("abs", 0.2e9, 2.0e9),
    # servovalve first-order time constant, 1 ms (high-response) to 100 ms
    "tau": ("abs", 1e-3, 0.1),
    # Stribeck decay 1 / (Stribeck velocity): 1 m/s to 1 mm/s
    "C_l": ("abs", 1.0, 1000.0),
    # friction and damping scale with the cylinder: a factor 10 to 20 either side
    "f_c": ("rel", 0.05, 20.0),
    "f_s": ("rel", 0.05, 20.0),
    "d": ("rel", 0.1, 10.0),
    # environment: soft rubber pads to steel structures
    "k_e": ("abs", 5e3, 5e6),
    # servovalve spool gain: a spool stroke of 0.1 mm at a 10 V rated input (1e-5 m/V) to
    # 1 mm at 1 V (1e-3 m/V); the thesis's 1.45e-4 and the commissioning actuators'
    # 0.9e-4 and 2.6e-4 lie well inside
    "k_sp": ("abs", 1e-5, 1e-3),
    # orifice area gradient: a partial slot of 1 mm to the full annulus of a 30 mm spool
    # (pi d = 0.1 m); a 5 mm spool's annulus is 16 mm, the thesis's w 10 mm
    "w": ("abs", 1e-3, 0.1),
    # piston areas: the drawing's value to within a factor 2 (effective areas differ
    # from the nominal by seals, rod and bore tolerances); the upper end is also held
    # below the area whose stroke would empty the chamber (see parameter_bounds)
    "A_i": ("rel", 0.5, 2.0),
    "A_o": ("rel", 0.5, 2.0),
    # moving mass: piston, rod, sensor, fixtures and entrained oil, a factor 4 either
    # side of the stated mass
    "m_a": ("rel", 0.25, 4.0),
    # supply pressure: 1 MPa (low-pressure hydraulics) to 35 MPa (350 bar, industrial)
    "p_s": ("abs", 1e6, 35e6),
    # orifice discharge coefficient: 0.3 (rounded, worn or low-Reynolds ports) to 0.9
    "c_d": ("abs", 0.3, 0.9),
    # third-order valve: flapper natural frequency 10 Hz to 500 Hz, damping 0.1 to 2
    "omega_v": ("abs", 2 * math.pi * 10.0, 2 * math.pi * 500.0),
    "xi_v": ("abs", 0.1, 2.0),
}

#: the share of a chamber's volume V_i0 (V_o0) that an area's upper bound leaves at the end
#: stop: A_i <= (1 - DEAD_SHARE) V_i0 / |x_min| (the rig refuses an area whose stroke
#: empties the chamber)
DEAD_SHARE = 0.05

#: parameters that are not physical unknowns of a rig: constants, the controller's rate
#: and the sensors' specifications (stated, never fitted)
NOT_FITTED = ("g", "f_samp", "enc_res", "f_range", "f_bits", "p_range", "p_bits", "sigma_x",
              "sigma_f", "sigma_p")

#: standard error in scaled units (z in [0, 1] across the plausible range) above which a
#: parameter counts as not determined by the data
UNDETERMINED_SD = 0.25
#: singular values below this fraction of the largest span the unidentifiable directions
RANK_TOL = 1e-6
#: finite-difference step in z for the Jacobians: the output error of a rig with
#: stick-slip jumps where a stop/breakaway decision flips (steps below ~1e-3 of the range
#: see those jumps, not the slope), so the slope is taken over 5 % of the range
#: (central differences)
DIFF_STEP = 0.05


def parameter_bounds(symbol: str, params: ActuatorParameters) -> tuple[float, float]:
    """Plausible range (low, high) of a parameter, SI, used as the fit's bounds.

    From the field's metadata ``plausible`` when it has one; else :data:`PLAUSIBLE`
    (physically plausible ranges of beta, tau, C_l, f_c, f_s, d, k_e, k_sp, w, A_i, A_o,
    m_a, p_s, c_d, omega_v, xi_v; a piston area's upper end also below the area whose
    stroke would empty its chamber, leaving :data:`DEAD_SHARE` of its volume); else a
    factor 3 either side of the value in ``params`` (within the field's physical
    limits).

    Parameters
    ----------
    symbol : str
        Thesis symbol or field name.
    params : ActuatorParameters
        The start values.

    Returns
    -------
    tuple of float, SI unit of the parameter
        ``(low, high)`` with ``low < high``.

    Raises
    ------
    hydroqft.errors.HydroqftError
        Unknown parameter, or no finite range can be formed (a zero start value
        without metadata).
    """
    f = field_by_key(symbol)
    meta = f.metadata
    sym = meta["symbol"]
    value = float(getattr(params, f.name))
    rng = meta.get("plausible")
    if rng is None and "plausible_lower" in meta:
        rng = (meta["plausible_lower"], meta["plausible_upper"])
    if rng is None and sym in PLAUSIBLE:
        kind, a, b = PLAUSIBLE[sym]
        if kind == "abs":
            rng = (a, b)
        elif value > 0.0:
            rng = (a * value, b * value)
    if rng is None:
        if value == 0.0:
            raise HydroqftError(f"parameter {sym}: no plausible range is known and its start "
                                "value is 0; give a non-zero start value")
        lo, hi = sorted((value / 3.0, value * 3.0))
        if meta["lower"] is not None:
            lo = max(lo, meta["lower"])
        if meta["upper"] is not None:
            hi = min(hi, meta["upper"])
        rng = (lo, hi)
    lo, hi = float(rng[0]), float(rng[1])
    if sym in ("A_i", "A_o"):
        stroke = -params.x_min if sym == "A_i" else params.x_max
        volume = params.volume_blind if sym == "A_i" else params.volume_rod
        if stroke > 0.0:
            hi = min(hi, max((1.0 - DEAD_SHARE) * volume / stroke, value))
    if not lo < hi:
        raise HydroqftError(f"parameter {sym}: empty plausible range [{lo:.6g}, {hi:.6g}]")
    return lo, hi


@dataclass(frozen=True)
class ParameterScale:
    """Map between a parameter's SI value and z in [0, 1] across its bounds.

    Logarithmic for a positive lower bound, linear otherwise.

    Parameters
    ----------
    symbol : str
        Thesis symbol.
    low, high : float, SI unit of the parameter
        The fit's bounds (z = 0 and z = 1).
    """

    symbol: str
    low: float
    high: float

    @property
    def log(self) -> bool:
        """Whether z is logarithmic in the value (a positive lower bound)."""
        return self.low > 0.0

    def to_z(self, value: float) -> float:
        """Scaled coordinate of an SI value.

        Parameters
        ----------
        value : float, SI unit of the parameter

        Returns
        -------
        float, -
        """
        if self.log:
            return (math.log(value) - math.log(self.low)) / math.log(self.high / self.low)
        return (value - self.low) / (self.high - self.low)

    def to_value(self, z: float) -> float:
        """SI value of a scaled coordinate.

        Parameters
        ----------
        z : float, -

        Returns
        -------
        float, SI unit of the parameter
        """
        if self.log:
            return math.exp(math.log(self.low) + z * math.log(self.high / self.low))
        return self.low + z * (self.high - self.low)

    def interval(self, value: float, half_z: float, sd_z: float
                 ) -> tuple[tuple[float, float], float]:
        """A symmetric interval of half-width ``half_z`` in z around ``value`` and its SI
        standard error.

        Parameters
        ----------
        value : float, SI unit of the parameter
            The centre (the estimate).
        half_z, sd_z : float, -
            Half-width and standard error in z.

        Returns
        -------
        tuple
            ``((low, high), standard error)``, SI; asymmetric about ``value`` for a
            log-scaled parameter; a linear one's low end stops at the physical limit.
        """
        if self.log:
            dlog = math.log(self.high / self.low)
            return ((value * math.exp(-half_z * dlog), value * math.exp(half_z * dlog)),
                    value * sd_z * dlog)
        width = self.high - self.low
        lo, hi = value - half_z * width, value + half_z * width
        phys_lo = field_by_key(self.symbol).metadata["lower"]
        if phys_lo is not None and lo < phys_lo:
            lo = float(phys_lo)
        return (float(lo), float(hi)), sd_z * width
