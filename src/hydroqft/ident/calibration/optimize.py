"""The calibration's optimizer: a bounded Levenberg-Marquardt on the scaled box, the
global stage (scrambled Sobol' points costed on a coarse model, the best refined on it)
and the multi-start over the local fits."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydroqft.ident.calibration.problem import jacobian
from hydroqft.ident.calibration.space import DIFF_STEP

__all__ = ["COARSE_DIVISOR", "COARSE_MIN_SUBSTEPS", "GLOBAL_POINTS", "GLOBAL_REFINE",
           "AtSubsteps", "GlobalStage", "coarse_substeps", "global_stage", "levenberg_marquardt",
           "multistart", "search"]

#: Sobol' points of the global stage by default (the start values come on top)
GLOBAL_POINTS = 64
#: the global stage's coarse model runs every record at its converged RK4 step count per
#: sample divided by this (at least :data:`COARSE_MIN_SUBSTEPS`)
COARSE_DIVISOR = 16
#: fewest RK4 steps per sample of the coarse model
COARSE_MIN_SUBSTEPS = 8
#: local fits on the coarse model from the lowest points of the global stage
GLOBAL_REFINE = 4


def levenberg_marquardt(problem: Any, z: np.ndarray, max_nfev: int, *,
                         r0: np.ndarray | None = None, jac0: np.ndarray | None = None
                         ) -> tuple[np.ndarray, float]:
    """Bounded Levenberg-Marquardt on the scaled box [0, 1]^p.

    Central-difference Jacobians over :data:`DIFF_STEP` (one-sided at a bound);
    a step is kept only if it lowers the cost, the damping adapts (x 1/3 on success,
    x 4 on failure); steps are projected onto the box.  Stops when an accepted step
    lowers the cost by less than 1e-6 relative, the step is below 1e-5, or the residual
    evaluations reach ``max_nfev``.

    Parameters
    ----------
    problem : CalibrationProblem or FixedParameter
        Anything with ``residuals(z)``.
    z : ndarray
        Start, scaled.
    max_nfev : int
        Residual evaluations at most.
    r0, jac0 : ndarray, optional
        The residuals and Jacobian at ``z``, when known (they save the first
        evaluations).

    Returns
    -------
    tuple
        ``(z, cost)`` at the end.
    """
    r = problem.residuals(z) if r0 is None else r0
    cost = float(r @ r)
    nfev = 1 if r0 is None else 0
    lam = 1e-3
    p = z.size
    while nfev < max_nfev:
        if jac0 is not None:
            jac, jac0 = jac0, None
        else:
            jac = jacobian(problem, z, r, DIFF_STEP)
            nfev += 2 * p
        g = jac.T @ r
        hess = jac.T @ jac
        diag = np.maximum(np.diag(hess), 1e-12 * max(float(np.max(np.diag(hess))), 1e-300))
        accepted = False
        while nfev < max_nfev and lam < 1e8:
            try:
                dz = np.linalg.solve(hess + lam * np.diag(diag), -g)
            except np.linalg.LinAlgError:
                lam *= 4.0
                continue
            z_new = np.clip(z + dz, 0.0, 1.0)
            r_new = problem.residuals(z_new)
            nfev += 1
            c_new = float(r_new @ r_new)
            if c_new < cost:
                step = float(np.max(np.abs(z_new - z)))
                gain = (cost - c_new) / cost
                z, r, cost = z_new, r_new, c_new
                lam = max(lam / 3.0, 1e-9)
                accepted = True
                break
            lam *= 4.0
        if not accepted or gain < 1e-6 or step < 1e-5:
            break
    return z, cost


def multistart(problem: Any, z0: np.ndarray, starts: int, seed: int, max_nfev: int
               ) -> tuple[np.ndarray, float, int]:
    """The lowest-cost Levenberg-Marquardt fit from ``z0`` and ``starts - 1`` scrambled
    Sobol' points of the scaled box.

    Parameters
    ----------
    problem : CalibrationProblem
        The residuals.
    z0 : ndarray
        The start values, scaled.
    starts : int
        Starting points in all (``z0`` included).
    seed : int
        Seed of the Sobol' points.
    max_nfev : int
        Residual evaluations per start.

    Returns
    -------
    tuple
        ``(z, cost, starting points tried)``; the first start wins a tie.
    """
    from scipy.stats import qmc

    candidates = [z0]
    if starts > 1:
        sobol = qmc.Sobol(len(z0), scramble=True, seed=seed)
        # the first starts - 1 points of the smallest power-of-two draw: the same points
        # as sobol.random(starts - 1), without its warning on a count that is not 2^m
        m = math.ceil(math.log2(starts - 1)) if starts > 2 else 0
        candidates += list(sobol.random_base2(m)[:starts - 1])
    best_z, best_cost = None, math.inf
    for zc in candidates:
        zs, cs = levenberg_marquardt(problem, np.asarray(zc, dtype=float), max_nfev)
        if cs < best_cost:
            best_z, best_cost = zs, cs
    return best_z, best_cost, len(candidates)


class AtSubsteps:
    """A calibration problem at other RK4 step counts per sample (the coarse model).

    Parameters
    ----------
    problem : CalibrationProblem
        The problem.
    substeps : sequence of int
        Steps per sample per record.
    """

    def __init__(self, problem: Any, substeps: Sequence[int]) -> None:
        self.problem, self.substeps = problem, list(substeps)

    def residuals(self, z: np.ndarray) -> np.ndarray:
        """Residuals at ``z`` on this model.

        Parameters
        ----------
        z : ndarray
            Scaled parameters.

        Returns
        -------
        ndarray, shape (N,), -
        """
        return self.problem.residuals_many([z], self.substeps)[0]

    def residuals_many(self, zs: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Residuals at many points on this model (batched runs).

        Parameters
        ----------
        zs : sequence of ndarray
            Scaled parameters.

        Returns
        -------
        list of ndarray, shape (N,) each, -
        """
        return self.problem.residuals_many(zs, self.substeps)


def coarse_substeps(substeps: Sequence[int]) -> list[int]:
    """The coarse model's step counts: :data:`COARSE_DIVISOR` times fewer, at least
    :data:`COARSE_MIN_SUBSTEPS` (never more than the fit's own).

    Parameters
    ----------
    substeps : sequence of int
        The fit's converged counts per record.

    Returns
    -------
    list of int
    """
    return [min(n, max(COARSE_MIN_SUBSTEPS, n // COARSE_DIVISOR)) for n in substeps]


@dataclass(frozen=True)
class GlobalStage:
    """What the global stage found.

    Attributes
    ----------
    starts : list of ndarray
        The local optima on the coarse model, lowest coarse cost first: the starting
        points of the accurate local fits.
    costs : list of float, -
        Their coarse costs.
    points : int
        Points costed (the start values and the Sobol' points).
    substeps : list of int
        The coarse model's step counts per record.
    """

    starts: list[np.ndarray]
    costs: list[float]
    points: int
    substeps: list[int]


def global_stage(problem: Any, z0: np.ndarray, points: int, refine: int, seed: int,
                 max_nfev: int) -> GlobalStage:
    """Find the basins: cost the start values and ``points`` scrambled Sobol' points of the
    scaled box (log-uniform in every positive range) on the coarse model, in one batched
    run per record, then refine the ``refine`` lowest by Levenberg-Marquardt on the same
    model.

    A local fit from the start values alone stops in whatever basin of the rough
    stick-slip output error holds them; the coarse model (:func:`coarse_substeps`) keeps
    the basins' order at a fraction of the cost, and the accurate fit then starts from
    the best of them.

    Parameters
    ----------
    problem : CalibrationProblem
        The residuals (with ``residuals_many``).
    z0 : ndarray
        The start values, scaled.
    points : int
        Sobol' points (>= 1).
    refine : int
        Coarse local fits (>= 1).
    seed : int
        Seed of the Sobol' points.
    max_nfev : int
        Residual evaluations per coarse local fit.

    Returns
    -------
    GlobalStage
    """
    from scipy.stats import qmc

    coarse = AtSubsteps(problem, coarse_substeps(problem.substeps))
    m = max(0, math.ceil(math.log2(points)))
    cands = [np.asarray(z0, dtype=float)]
    cands += list(qmc.Sobol(len(z0), scramble=True, seed=seed).random_base2(m)[:points])
    costs = [float(r @ r) for r in coarse.residuals_many(cands)]
    order = sorted(range(len(cands)), key=lambda k: (costs[k], k))[:max(refine, 1)]
    found = [levenberg_marquardt(coarse, cands[k], max_nfev) for k in order]
    found.sort(key=lambda zc: zc[1])
    return GlobalStage(starts=[z for z, _ in found], costs=[c for _, c in found],
                       points=len(cands), substeps=coarse.substeps)


def search(problem: Any, z0: np.ndarray, *, starts: int, seed: int, max_nfev: int,
           global_points: int) -> tuple[np.ndarray, float, int, GlobalStage | None]:
    """The fit's optimum: the global stage (``global_points`` > 0) and ``starts`` accurate
    local fits from its best coarse optima; without it, :func:`multistart` from the start
    values and ``starts - 1`` Sobol' points.

    Parameters
    ----------
    problem : CalibrationProblem
        The residuals.
    z0 : ndarray
        The start values, scaled.
    starts : int
        Accurate local fits.
    seed : int
        Seed of the Sobol' points.
    max_nfev : int
        Residual evaluations per local fit.
    global_points : int
        Sobol' points of the global stage (0: none).

    Returns
    -------
    tuple
        ``(z, cost, accurate local fits run, the global stage or None)``; the first of
        equal costs wins.
    """
    if global_points <= 0:
        z, cost, n = multistart(problem, z0, starts, seed, max_nfev)
        return z, cost, n, None
    stage = global_stage(problem, z0, global_points, max(GLOBAL_REFINE, starts), seed,
                         max_nfev)
    best_z, best_cost = None, math.inf
    for zc in stage.starts[:starts]:
        zs, cs = levenberg_marquardt(problem, zc, max_nfev)
        if cs < best_cost:
            best_z, best_cost = zs, cs
    return best_z, best_cost, min(starts, len(stage.starts)), stage
