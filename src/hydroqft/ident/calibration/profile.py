"""Profile likelihoods of the calibration.

The parameter is stepped outward from its estimate on a grid and the others are
re-optimized at every point; the profile interval is where the cost increase Delta J
crosses the 95 % threshold of the Jacobian region (t^2 kappa s^2 + rho), interpolated
linearly in sqrt(Delta J) between grid points.  A side that does
not cross before the bound is *open*; a profile open on both sides is *flat*.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hydroqft.ident.calibration.optimize import levenberg_marquardt
from hydroqft.ident.calibration.problem import CalibrationProblem, FixedParameter
from hydroqft.ident.calibration.result import ParameterProfile
from hydroqft.ident.calibration.uncertainty import JacobianRegion

__all__ = ["PROFILE_POINTS", "Profiles", "profile_parameter", "profiled_symbols",
           "run_profiles"]

#: grid points per side of a profile at most
PROFILE_POINTS = 8


def profile_parameter(problem: CalibrationProblem, z: np.ndarray, cost: float, j: int,
                      step: float, threshold: float, max_nfev: int
                      ) -> tuple[ParameterProfile, np.ndarray | None]:
    """Profile of parameter ``j``: stepped outward from ``z[j]``, the others re-optimized.

    Parameters
    ----------
    problem : CalibrationProblem
        The residuals.
    z : ndarray
        The estimate, scaled.
    cost : float, -
        The fit's cost.
    j : int
        Column of the profiled parameter.
    step : float
        Grid step in z (the grid is 1, 2, 3, 4, 6, 8, 12, 16 steps each side, within the
        box).
    threshold : float, -
        The 95 % threshold on Delta J; a side stops where it is crossed.
    max_nfev : int
        Residual evaluations of each re-optimization.

    Returns
    -------
    tuple
        The :class:`ParameterProfile`, and the full z of its lowest point when that is
        below ``cost`` (else None).
    """
    sc = problem.scales[j]
    offsets = step * np.array([1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0])[:PROFILE_POINTS]
    zs: list[float] = [float(z[j])]
    dj: list[float] = [0.0]
    crossing: dict[int, float | None] = {}
    lowest: tuple[float, np.ndarray | None] = (cost, None)
    for side in (-1, 1):
        others = np.delete(z, j)
        prev_z, prev_d = float(z[j]), 0.0
        crossing[side] = None
        for off in offsets:
            zj = min(max(float(z[j]) + side * float(off), 0.0), 1.0)
            if zj == prev_z:
                break
            fixed = FixedParameter(problem, j, zj)
            if others.size:
                others, c = levenberg_marquardt(fixed, others, max_nfev)
            else:
                r = fixed.residuals(others)
                c = float(r @ r)
            d = c - cost
            if c < lowest[0]:
                lowest = (c, FixedParameter(problem, j, zj).full(others))
            zs.append(zj)
            dj.append(max(d, 0.0))
            if d > threshold:
                # linear in sqrt(Delta J): exact where the profile is quadratic (a coarse
                # grid step then still gives the right crossing)
                frac = ((math.sqrt(threshold) - math.sqrt(prev_d))
                        / (math.sqrt(d) - math.sqrt(prev_d)))
                crossing[side] = prev_z + frac * (zj - prev_z)
                break
            prev_z, prev_d = zj, max(d, 0.0)
    order = np.argsort(zs)
    lo, hi = crossing[-1], crossing[1]
    verdict = ("determined" if lo is not None and hi is not None
               else "flat" if lo is None and hi is None else "one-sided")
    return ParameterProfile(
        symbol=sc.symbol, values=np.array([sc.to_value(zs[k]) for k in order]),
        cost_increase=np.array([dj[k] for k in order]), threshold=threshold,
        interval=(sc.to_value(lo), sc.to_value(hi)) if verdict == "determined" else None,
        lower=sc.to_value(lo) if lo is not None else None,
        upper=sc.to_value(hi) if hi is not None else None, verdict=verdict,
        lower_cost=((lowest[0] - cost, sc.to_value(float(lowest[1][j])))
                    if lowest[1] is not None else None)), lowest[1]


def profiled_symbols(profile: int | Sequence[str], region: JacobianRegion,
                     symbols: Sequence[str]) -> list[str]:
    """The parameters to profile.

    Parameters
    ----------
    profile : int or sequence of str
        An int K: the K worst-determined parameters (singular ones first, then by scaled
        standard error) and, for K > 0, every estimate at a bound with the parameters
        its correlation exceeds 0.8 with (their Jacobian is one-sided: their verdict
        comes from their profiles).  A sequence: those symbols (validated before).
    region : JacobianRegion
        The region at the estimate.
    symbols : sequence of str
        The fitted parameters, in column order.

    Returns
    -------
    list of str
    """
    if not isinstance(profile, int):
        return list(profile)
    z, sd_all, in_null = region.z, region.sd, region.in_null
    p = z.size
    order = sorted(range(p), key=lambda j: (not in_null[j], -sd_all[j]))
    chosen = [symbols[j] for j in order[:max(profile, 0)]]
    if profile > 0:
        with np.errstate(invalid="ignore", divide="ignore"):
            rho = region.cov_z / np.outer(sd_all, sd_all)
        for j in range(p):
            if z[j] <= 1e-6 or z[j] >= 1 - 1e-6:
                for k in range(p):
                    if (k == j or abs(float(rho[j, k])) > 0.8) and symbols[k] not in chosen:
                        chosen.append(symbols[k])
    return chosen


@dataclass(frozen=True)
class Profiles:
    """The profiles of a fit and the lower costs they found.

    Attributes
    ----------
    profiles : dict of str to ParameterProfile
        Per profiled parameter.
    lows : list of tuple
        ``(cost, z)`` of every profile point below the fit's cost by more than the 95 %
        threshold (the fit stopped in a local minimum).
    notes : list of str
        One note per such point.
    """

    profiles: dict[str, ParameterProfile] = field(default_factory=dict)
    lows: list[tuple[float, np.ndarray]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def run_profiles(problem: CalibrationProblem, region: JacobianRegion,
                 chosen: Sequence[str]) -> Profiles:
    """Profile each chosen parameter (grid step from its scaled standard error).

    Parameters
    ----------
    problem : CalibrationProblem
        The residuals.
    region : JacobianRegion
        The region at the estimate (cost, standard errors, threshold).
    chosen : sequence of str
        Symbols to profile.

    Returns
    -------
    Profiles
    """
    symbols = [s.symbol for s in problem.scales]
    z, cost, sd_all, in_null, tq = region.z, region.cost, region.sd, region.in_null, region.tq
    p = z.size
    threshold = region.threshold
    out = Profiles()
    for sym in chosen:
        j = symbols.index(sym)
        step = (0.125 if (in_null[j] or not math.isfinite(sd_all[j]))
                else float(np.clip(0.5 * tq * sd_all[j], 0.002, 0.125)))
        prof, z_low = profile_parameter(problem, z, cost, j, step, threshold, 4 * (p - 1) + 6)
        out.profiles[sym] = prof
        # a lower cost within the 95 % threshold is the jitter of a rough output
        # error (statistically the same fit); beyond it, the fit missed its minimum
        if z_low is not None and prof.lower_cost[0] < -threshold:
            out.lows.append((cost + prof.lower_cost[0], z_low))
            out.notes.append(f"the profile of {sym} found a lower cost "
                             f"({prof.lower_cost[0]:.4g}) at {sym} = {prof.lower_cost[1]:.6g}: "
                             "the fit stopped in a local minimum; refit with --starts or from "
                             "that value")
    return out
