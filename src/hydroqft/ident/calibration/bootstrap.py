"""The calibration's moving-block residual bootstrap over segments.

Each replicate adds, to the fitted outputs, the fit's residuals resampled in blocks (per
record and channel; block length from the residuals' lag-1 autocorrelation, so serially
correlated model error is resampled as such) and refits by one Gauss-Newton step from
the estimate on the smoothed model (the same central-difference Jacobian).  The
interval is estimate +- t x sqrt(var of the steps + the roughness term of the Jacobian
region), in the scaled coordinates.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from hydroqft.ident.calibration.problem import CalibrationProblem
from hydroqft.ident.calibration.space import RANK_TOL, ParameterScale
from hydroqft.ident.calibration.uncertainty import JacobianRegion

__all__ = ["block_length", "block_resample", "bootstrap_intervals", "one_step_refits"]


def block_length(seg: np.ndarray) -> int:
    """Moving-block length for one residual segment.

    Parameters
    ----------
    seg : ndarray
        The residuals of one record and channel.

    Returns
    -------
    int
        At least n^(1/3) and twice the AR(1) integrated correlation time
        (1 + rho) / (1 - rho), at most n / 3.
    """
    n = seg.size
    c = seg - seg.mean()
    rho = float(c[1:] @ c[:-1]) / max(float(c @ c), 1e-300) if n > 2 else 0.0
    rho = min(max(rho, 0.0), 0.99)
    return int(min(max(math.ceil(n ** (1.0 / 3.0)), math.ceil(2.0 * (1.0 + rho) / (1.0 - rho))),
                   max(n // 3, 1)))


def block_resample(e: np.ndarray, length: int, rng: np.random.Generator) -> np.ndarray:
    """A moving-block bootstrap copy of ``e``.

    Parameters
    ----------
    e : ndarray
        The series.
    length : int
        Block length.
    rng : numpy.random.Generator
        Draws the blocks' random starts.

    Returns
    -------
    ndarray
        Blocks of ``length`` from random starts, cut to ``e``'s length.
    """
    n = e.size
    starts = rng.integers(0, n - length + 1, size=math.ceil(n / length))
    return np.concatenate([e[k:k + length] for k in starts])[:n]


def one_step_refits(problem: CalibrationProblem, sims: Sequence[Mapping[str, np.ndarray]],
                    jac: np.ndarray, draws: int, seed: int) -> np.ndarray:
    """One-step refits on block-resampled residuals.

    Each replicate's data are the fitted outputs plus the residuals resampled in blocks;
    its refit is the Gauss-Newton step from the estimate on the smoothed model (the
    central-difference Jacobian over :data:`~hydroqft.ident.calibration.space.DIFF_STEP`),
    which needs no simulation.

    Parameters
    ----------
    problem : CalibrationProblem
        Records, weights and noise scales.
    sims : sequence of mapping of str to ndarray
        The fitted outputs of every record.
    jac : ndarray, shape (N, p)
        Jacobian of the scaled residuals at the estimate.
    draws : int
        Replicates B.
    seed : int
        Seed of the resampling.

    Returns
    -------
    ndarray, shape (B, p)
        The steps in z.
    """
    rng = np.random.default_rng(seed)
    pinv = np.linalg.pinv(jac, rcond=RANK_TOL)
    segments = []
    for rec, sim, sig in zip(problem.records, sims, problem.sigma, strict=True):
        w = math.sqrt(rec.weight)
        for c in rec.outputs:
            e = w * (rec.signals[c] - sim[c]) / sig[c]
            segments.append((e, block_length(e)))
    out = np.empty((draws, jac.shape[1]))
    for b in range(draws):
        r_star = -np.concatenate([block_resample(e, ln, rng) for e, ln in segments])
        out[b] = -pinv @ r_star
    return out


def bootstrap_intervals(problem: CalibrationProblem, region: JacobianRegion,
                        sims: Sequence[Mapping[str, np.ndarray]], draws: int, seed: int,
                        identifiable: Mapping[str, bool]
                        ) -> tuple[dict[str, tuple[float, float]], dict[str, float]]:
    """Bootstrap 95 % intervals of the identifiable parameters, and the variance ratio.

    Parameters
    ----------
    problem : CalibrationProblem
        The residuals (records, noise scales).
    region : JacobianRegion
        The region at the estimate (its Jacobian, AR(1) factor and roughness).
    sims : sequence of mapping of str to ndarray
        The fitted outputs of every record.
    draws : int
        Replicates (2 or more).
    seed : int
        Seed of the resampling.
    identifiable : mapping of str to bool
        Verdict per parameter: intervals only for the identifiable ones.

    Returns
    -------
    intervals : dict of str to tuple of float, SI
        Estimate +- t x sqrt(var of the steps + roughness / t^2 (J^T J)^+), scaled.
    variance_ratio : dict of str to float, -
        Variance of the steps over the Jacobian's noise variance kappa s^2 (J^T J)^+.
    """
    scales: list[ParameterScale] = problem.scales
    z, tq = region.z, region.tq
    dzb = one_step_refits(problem, sims, region.jac, draws, seed)
    dzb -= dzb.mean(axis=0)
    # the spread of the refits (noise, resampled with its correlation) plus the
    # roughness term of the Jacobian region, which a smooth refit cannot see
    var_noise = np.var(dzb, axis=0, ddof=1)
    ar1 = region.kappa * region.s2 * np.diag(region.unit_cov)
    ratio = {sc.symbol: float(var_noise[j] / ar1[j]) if ar1[j] > 0 else math.nan
             for j, sc in enumerate(scales)}
    var_b = var_noise + region.roughness / tq**2 * np.diag(region.unit_cov)
    boot = {sc.symbol: sc.interval(sc.to_value(float(z[j])), tq * math.sqrt(float(var_b[j])),
                                   math.sqrt(float(var_b[j])))[0]
            for j, sc in enumerate(scales) if identifiable[sc.symbol]}
    return boot, ratio
