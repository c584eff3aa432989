"""The calibration's uncertainty: the 95 % region from the Jacobian at the optimum, the
roughness of the output error within it, and the intervals and verdicts it gives.

The region is Delta J <= t^2 kappa s^2 + rho: covariance (kappa s^2 + rho / t^2)
(J^T J)^+ in the scaled coordinates, with s^2 = J_min / (N - p), kappa the AR(1)
inflation for serially correlated residuals (:func:`correlation_inflation`) and rho the
roughness of J (:func:`error_roughness`), measured first over the noise-only region and
then over the region it widens to.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hydroqft.ident.calibration.problem import CalibrationProblem, jacobian
from hydroqft.ident.calibration.result import ParameterProfile
from hydroqft.ident.calibration.space import (
    DIFF_STEP,
    RANK_TOL,
    UNDETERMINED_SD,
    ParameterScale,
)

__all__ = ["JacobianRegion", "ParameterIntervals", "correlation_inflation", "correlation_matrix",
           "error_roughness", "jacobian_region", "parameter_intervals", "record_leverage"]


def _gauss_newton(jac: np.ndarray, smax: float | None = None
                  ) -> tuple[np.ndarray, np.ndarray, int, np.ndarray, list[bool]]:
    """SVD of a Jacobian and what it determines: ``(singular values, V^T, rank, (J^T J)^+
    within the rank, whether each parameter lies along a singular direction)``; the rank
    counts singular values above :data:`RANK_TOL` of ``smax`` (default: the largest)."""
    p = jac.shape[1]
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    if smax is None:
        smax = float(sv[0]) if sv.size else 0.0
    rank = int(np.sum(sv > RANK_TOL * smax)) if smax > 0 else 0
    inv = np.zeros_like(sv)
    inv[:rank] = 1.0 / sv[:rank] ** 2
    unit_cov = (vt.T * inv) @ vt
    null = vt[rank:] if rank < p else np.zeros((0, p))
    in_null = [bool(null.size) and float(np.max(np.abs(null[:, j]))) > 0.1 for j in range(p)]
    return sv, vt, rank, unit_cov, in_null


def record_leverage(jac_parts: Sequence[np.ndarray]) -> list[np.ndarray]:
    """How much each record determines each parameter: the Gauss-Newton standard error of
    every parameter from the other records' rows over the one from all rows.

    1 where the record adds nothing to that parameter, large where the others hardly
    determine it, ``inf`` where without the record it lies along a singular direction
    (rank counted against the whole Jacobian's largest singular value).  The noise scale
    cancels in the ratio, so it is a property of the experiments at the estimate.

    Parameters
    ----------
    jac_parts : sequence of ndarray, shape (N_i, p) each
        The scaled Jacobian's rows of each record, in order.

    Returns
    -------
    list of ndarray, shape (p,) each, -
        Per record, the ratio per parameter.
    """
    jac = np.vstack(jac_parts)
    sv, _, _, cov, null = _gauss_newton(jac)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    smax = float(sv[0]) if sv.size else 0.0
    out = []
    for i in range(len(jac_parts)):
        rest = [part for k, part in enumerate(jac_parts) if k != i]
        if not rest:
            out.append(np.full(jac.shape[1], math.inf))
            continue
        _, _, _, cov_i, null_i = _gauss_newton(np.vstack(rest), smax)
        sd_i = np.sqrt(np.clip(np.diag(cov_i), 0.0, None))
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(sd > 0, sd_i / sd, math.inf)
        ratio[np.asarray(null_i) & ~np.asarray(null)] = math.inf
        ratio[np.asarray(null)] = math.nan          # not determined with the record either
        out.append(ratio)
    return out


def error_roughness(problem: CalibrationProblem, z: np.ndarray, r0: np.ndarray,
                    jac: np.ndarray, seed: int, cov: np.ndarray, radius: float
                    ) -> tuple[float, dict[str, float]]:
    """Largest departure of the output error from its Gauss-Newton model, >= 0, and the
    largest departure of each record's share.

    At ``2 p + 2`` seeded random points of the region ``dz^T cov^+ dz <= radius^2``
    (uniform in the ellipsoid; each coordinate clipped to +-DIFF_STEP/2, where the
    Jacobian's slope holds, and to the box), the cost is compared with
    ``||r0 + J dz||^2`` (the points' runs batched); what the smooth model does not
    explain are the jumps of stick/slip decisions at the scale of the confidence region,
    below which the optimum is not resolved.

    Parameters
    ----------
    problem : CalibrationProblem
        The residuals.
    z, r0, jac : ndarray
        The estimate (scaled), its residuals and Jacobian.
    seed : int
        Seed of the points.
    cov : ndarray, shape (p, p)
        Shape of the region (a covariance in z).
    radius : float
        Its radius in standard deviations.

    Returns
    -------
    tuple
        ``(roughness, {record: roughness of its share})``, both >= 0.
    """
    rng = np.random.default_rng(seed)
    w, v = np.linalg.eigh(0.5 * (cov + cov.T))
    root = v * np.sqrt(np.clip(w, 0.0, None))
    bounds, start = [], 0
    for rec in problem.records:
        stop = start + len(rec.t) * len(rec.outputs)
        bounds.append((rec.name, start, stop))
        start = stop
    hi = 0.0
    per = {name: 0.0 for name, _, _ in bounds}
    p = z.size
    points = []
    for _ in range(2 * p + 2):
        g = rng.standard_normal(p)
        u = g / max(float(np.linalg.norm(g)), 1e-300) * rng.random() ** (1.0 / p)
        dz = np.clip(radius * (root @ u), -0.5 * DIFF_STEP, 0.5 * DIFF_STEP)
        points.append(np.clip(z + dz, 0.0, 1.0))
    for zp, r in zip(points, problem.residuals_many(points), strict=True):
        model = r0 + jac @ (zp - z)
        hi = max(hi, abs(float(r @ r) - float(model @ model)))
        for name, a, b in bounds:
            per[name] = max(per[name], abs(float(r[a:b] @ r[a:b])
                                           - float(model[a:b] @ model[a:b])))
    return hi, per


def correlation_inflation(problem: CalibrationProblem, r: np.ndarray) -> float:
    """Variance inflation for serially correlated residuals, >= 1.

    Per record and channel, the lag-1 autocorrelation rho of the residuals gives the
    AR(1) factor (1 + rho) / (1 - rho) (capped at the segment length); the factors are
    averaged with the segments' squared residuals as weights.

    Parameters
    ----------
    problem : CalibrationProblem
        The records (segment lengths and channels).
    r : ndarray
        Residuals, every record and channel in turn.

    Returns
    -------
    float, -
    """
    num = den = 0.0
    start = 0
    for rec in problem.records:
        for _ in rec.outputs:
            seg = r[start:start + len(rec.t)]
            start += len(rec.t)
            ss = float(seg @ seg)
            if seg.size < 3 or ss == 0.0:
                continue
            c = seg - seg.mean()
            rho = float(c[1:] @ c[:-1]) / max(float(c @ c), 1e-300)
            rho = min(max(rho, 0.0), 1.0 - 1.0 / seg.size)
            num += ss * min((1.0 + rho) / (1.0 - rho), float(seg.size))
            den += ss
    return max(num / den, 1.0) if den > 0 else 1.0


@dataclass(frozen=True, eq=False)
class JacobianRegion:
    """The linearized 95 % region of the fit at ``z`` (scaled coordinates).

    Attributes
    ----------
    z : ndarray
        The estimate, scaled.
    r0 : ndarray
        Scaled residuals at ``z``.
    jac : ndarray, shape (N, p)
        Central-difference Jacobian over :data:`DIFF_STEP`.
    cost : float, -
        ``r0 @ r0``.
    s2 : float, -
        Residual variance ``cost / dof``.
    singular_values, vt : ndarray
        SVD of ``jac``.
    rank : int
        Singular values above :data:`RANK_TOL` of the largest.
    condition_number : float, -
        Largest over smallest singular value.
    kappa : float, -
        AR(1) variance inflation.
    unit_cov : ndarray, shape (p, p)
        ``(J^T J)^+`` within the rank.
    tq : float, -
        Student's t quantile (97.5 %, ``dof`` degrees of freedom).
    roughness : float, -
        Largest departure of the cost from its Gauss-Newton model in the region.
    roughness_by_record : dict of str to float, -
        The same per record.
    cov_z : ndarray, shape (p, p)
        Covariance of the estimate, scaled.
    sd : ndarray, shape (p,)
        Its standard errors.
    in_null : list of bool
        Whether each parameter lies along a singular direction.
    """

    z: np.ndarray
    r0: np.ndarray
    jac: np.ndarray
    cost: float
    s2: float
    singular_values: np.ndarray
    vt: np.ndarray
    rank: int
    condition_number: float
    kappa: float
    unit_cov: np.ndarray
    tq: float
    roughness: float
    roughness_by_record: dict[str, float]
    cov_z: np.ndarray
    sd: np.ndarray
    in_null: list[bool]

    @property
    def noise_threshold(self) -> float:
        """The noise part of the 95 % threshold on Delta J, t^2 kappa s^2."""
        return self.tq**2 * self.kappa * self.s2

    @property
    def threshold(self) -> float:
        """The 95 % threshold on Delta J, t^2 kappa s^2 + roughness."""
        return self.tq**2 * self.kappa * self.s2 + self.roughness

    def reasons(self, scales: list[ParameterScale]) -> dict[str, str]:
        """Why each parameter the Jacobian cannot determine is not identifiable.

        Parameters
        ----------
        scales : list of ParameterScale
            The fitted parameters, in column order.

        Returns
        -------
        dict of str to str
            Only the parameters along a singular direction or with a scaled standard
            error above :data:`~hydroqft.ident.calibration.space.UNDETERMINED_SD`.
        """
        reasons: dict[str, str] = {}
        for j, sc in enumerate(scales):
            if self.in_null[j]:
                reasons[sc.symbol] = "along a singular direction of the sensitivity matrix"
            elif self.sd[j] > UNDETERMINED_SD:
                reasons[sc.symbol] = (f"standard error {self.sd[j]:.2f} of its (scaled) "
                                      f"range > {UNDETERMINED_SD}")
        return reasons


def jacobian_region(problem: CalibrationProblem, z: np.ndarray, seed: int) -> JacobianRegion:
    """The 95 % region at ``z``: Jacobian, SVD, AR(1) inflation, roughness (see the
    module doc).

    Parameters
    ----------
    problem : CalibrationProblem
        The residuals.
    z : ndarray
        The estimate, scaled.
    seed : int
        Seed of the roughness points (``seed`` and ``seed + 1``).

    Returns
    -------
    JacobianRegion
    """
    from scipy.stats import t as student_t

    r0 = problem.residuals(z)
    jac = jacobian(problem, z, r0, DIFF_STEP)
    cost = float(r0 @ r0)
    n, p = r0.size, z.size
    dof = max(n - p, 1)
    s2 = cost / dof
    sv, vt, rank, unit_cov, in_null = _gauss_newton(jac)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    kappa = correlation_inflation(problem, r0)
    tq = float(student_t.ppf(0.975, dof))
    # roughness at the scale of the 95 % region: first the noise-only region, then the
    # region it widens to (the larger of the two counts)
    rough, rough_by_record = error_roughness(problem, z, r0, jac, seed,
                                             kappa * s2 * unit_cov, tq)
    wider, wider_by_record = error_roughness(problem, z, r0, jac, seed + 1,
                                             (kappa * s2 + rough / tq**2) * unit_cov, tq)
    rough = max(rough, wider)
    rough_by_record = {k: max(v, wider_by_record[k]) for k, v in rough_by_record.items()}
    # 95 % region: Delta J <= t^2 kappa s^2 (noise) + roughness (jumps of the output error)
    spread = kappa * s2 + rough / tq**2
    cov_z = spread * unit_cov
    sd_all = np.sqrt(np.clip(np.diag(cov_z), 0.0, None))
    return JacobianRegion(z=z, r0=r0, jac=jac, cost=cost, s2=s2, singular_values=sv, vt=vt,
                          rank=rank, condition_number=cond, kappa=kappa, unit_cov=unit_cov,
                          tq=tq, roughness=rough, roughness_by_record=rough_by_record,
                          cov_z=cov_z, sd=sd_all, in_null=in_null)


@dataclass(frozen=True)
class ParameterIntervals:
    """Per parameter (thesis symbol): estimate, 95 % interval, standard error, verdict.

    Attributes
    ----------
    estimates : dict of str to float, SI
    intervals : dict of str to tuple of float or None, SI
    std_errors : dict of str to float or None, SI
    identifiable : dict of str to bool
    sources : dict of str to str
        ``"jacobian"`` or ``"profile"`` for each parameter with an interval.
    reasons : dict of str to str
        Why each non-identifiable parameter is so.
    """

    estimates: dict[str, float] = field(default_factory=dict)
    intervals: dict[str, tuple[float, float] | None] = field(default_factory=dict)
    std_errors: dict[str, float | None] = field(default_factory=dict)
    identifiable: dict[str, bool] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    reasons: dict[str, str] = field(default_factory=dict)


def parameter_intervals(scales: list[ParameterScale], region: JacobianRegion,
                        profiles: Mapping[str, ParameterProfile]) -> ParameterIntervals:
    """The intervals and verdicts of the Jacobian region, overruled by the profiles.

    A profile that is not determined makes its parameter not identifiable; one that
    closes where the Jacobian doubted gives the parameter the profile's interval.

    Parameters
    ----------
    scales : list of ParameterScale
        The fitted parameters, in column order.
    region : JacobianRegion
        The region at the estimate.
    profiles : mapping of str to ParameterProfile
        The profiles computed.

    Returns
    -------
    ParameterIntervals
    """
    out = ParameterIntervals(reasons=region.reasons(scales))
    reasons = out.reasons
    z, tq = region.z, region.tq
    for j, sc in enumerate(scales):
        sym = sc.symbol
        value = sc.to_value(float(z[j]))
        out.estimates[sym] = value
        sd_z = float(region.sd[j])
        prof = profiles.get(sym)
        ok = sym not in reasons
        if prof is not None and prof.verdict != "determined":
            ok = False
            one = (f"; the one 95 % bound it has: {sym} >= {prof.lower:.6g}"
                   if prof.lower is not None else
                   f"; the one 95 % bound it has: {sym} <= {prof.upper:.6g}"
                   if prof.upper is not None else "")
            reasons[sym] = (f"{prof.verdict} profile: the cost rises less than the 95 % "
                            "threshold " + ("on either side within the range"
                                            if prof.verdict == "flat" else "on one side")
                            + one)
        elif prof is not None and not ok:
            ok = True                    # the profile closes where the Jacobian doubted
            reasons.pop(sym)
            out.intervals[sym], out.std_errors[sym] = prof.interval, None
            out.identifiable[sym], out.sources[sym] = True, "profile"
            continue
        out.identifiable[sym] = ok
        if not ok:
            out.intervals[sym] = None
            out.std_errors[sym] = None
            continue
        out.sources[sym] = "jacobian"
        out.intervals[sym], out.std_errors[sym] = sc.interval(value, tq * sd_z, sd_z)
    return out


def correlation_matrix(region: JacobianRegion, symbols: list[str],
                       intervals: ParameterIntervals) -> np.ndarray:
    """Correlation of the estimates.

    Parameters
    ----------
    region : JacobianRegion
        The region (its covariance).
    symbols : list of str
        The fitted parameters, in column order.
    intervals : ParameterIntervals
        The verdicts.

    Returns
    -------
    ndarray, shape (p, p), -
        NaN rows and columns for the parameters without a Jacobian interval.
    """
    d = np.sqrt(np.clip(np.diag(region.cov_z), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = region.cov_z / np.outer(d, d)
    for j, sym in enumerate(symbols):
        if not intervals.identifiable[sym] or intervals.sources.get(sym) == "profile":
            corr[j, :] = corr[:, j] = math.nan
    return corr
