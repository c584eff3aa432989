"""The calibration's optimizer: a bounded Levenberg-Marquardt on the scaled box, and the
multi-start over scrambled Sobol' points."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hydroqft.ident.calibration.problem import jacobian
from hydroqft.ident.calibration.space import DIFF_STEP

__all__ = ["levenberg_marquardt", "multistart"]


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
