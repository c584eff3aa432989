"""The calibration's least-squares problem: residuals of all records as a function of the
scaled parameters, the problem with one parameter held, and its finite-difference
Jacobian."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.ident.calibration.logs import CalibrationRecord
from hydroqft.ident.calibration.runs import (
    converged_substeps,
    noise_scale,
    simulate_record,
    simulate_record_many,
)
from hydroqft.ident.calibration.space import ParameterScale
from hydroqft.params.actuator import ActuatorParameters

__all__ = ["CalibrationProblem", "FixedParameter", "jacobian"]


class CalibrationProblem:
    """Residuals of all records as a function of the scaled parameters.

    Parameters
    ----------
    records : sequence of CalibrationRecord
        The logs.
    params : ActuatorParameters
        The rig; the fitted parameters are overridden from z.
    scales : sequence of ParameterScale
        One per fitted parameter, in column order.
    workers : int
        Threads across records.
    loop_sensors : bool, optional
        Closed-loop records run with the rig's sensors in the feedback path.

    Notes
    -----
    The noise scale of every record and channel and the fixed RK4 step count of every
    record are set here, once, so that the output error is a smooth function of z; the
    step count is the one whose step-doubling difference at the start values is at most
    :data:`~hydroqft.ident.calibration.runs.SUBSTEP_TOLERANCE` of the noise scale on every
    fitted channel (:func:`~hydroqft.ident.calibration.runs.converged_substeps`;
    :attr:`accuracy` holds the difference reached per record); :attr:`evaluations`
    counts record simulations.
    """

    def __init__(self, records: Sequence[CalibrationRecord], params: ActuatorParameters,
                 scales: Sequence[ParameterScale], workers: int,
                 loop_sensors: bool = False) -> None:
        self.loop_sensors = loop_sensors
        self.records = list(records)
        self.params = params
        self.scales = list(scales)
        self.workers = workers
        self.evaluations = 0
        self.sigma = [{c: noise_scale(r, c, params) for c in r.outputs} for r in records]
        chosen = [converged_substeps(r, params, sig, loop_sensors=loop_sensors)
                  for r, sig in zip(self.records, self.sigma, strict=True)]
        self.substeps = [n for n, _ in chosen]
        self.accuracy = [err for _, err in chosen]

    def with_z(self, z: np.ndarray) -> ActuatorParameters:
        """The rig at scaled parameters ``z``.

        Parameters
        ----------
        z : ndarray
            Scaled parameters, in column order.

        Returns
        -------
        ActuatorParameters
        """
        return self.params.with_overrides(**{s.symbol: s.to_value(float(zi))
                                             for s, zi in zip(self.scales, z, strict=True)})

    def outputs(self, z: np.ndarray) -> list[dict[str, np.ndarray]]:
        """Model outputs of every record at ``z`` (records in parallel threads).

        Parameters
        ----------
        z : ndarray
            Scaled parameters.

        Returns
        -------
        list of dict of str to ndarray
            Per record, one array per output channel (SI).
        """
        params = self.with_z(z)

        def one(i: int) -> dict[str, np.ndarray]:
            return simulate_record(self.records[i], params, substeps=self.substeps[i],
                                   loop_sensors=self.loop_sensors)

        self.evaluations += len(self.records)
        if self.workers > 1 and len(self.records) > 1:
            with ThreadPoolExecutor(self.workers) as pool:
                return list(pool.map(one, range(len(self.records))))
        return [one(i) for i in range(len(self.records))]

    def outputs_many(self, zs: Sequence[np.ndarray], substeps: Sequence[int] | None = None
                     ) -> list[list[dict[str, np.ndarray]] | None]:
        """Model outputs of every record at many points, each record's runs in one batched
        call of the compiled rig (records in parallel threads).

        Parameters
        ----------
        zs : sequence of ndarray
            Scaled parameters.
        substeps : sequence of int, optional
            RK4 steps per sample per record (default: the converged :attr:`substeps`;
            the global stage passes coarser ones).

        Returns
        -------
        list
            Per point, per record the outputs (as :meth:`outputs`), or None where a
            record's run failed (diverged, or a parameter set the rig refuses).
        """
        steps = self.substeps if substeps is None else list(substeps)
        rigs: list[ActuatorParameters | None] = []
        for z in zs:
            try:
                rigs.append(self.with_z(z))
            except HydroqftError:
                rigs.append(None)
        good = [k for k, rig in enumerate(rigs) if rig is not None]
        out: list[list[Any] | None] = [None] * len(rigs)
        if not good:
            return out

        # as many points as threads or more: each record's batch spreads its runs over
        # the threads (the kernel's own prange); fewer: the records run in parallel
        inner = self.workers if len(good) >= self.workers else 1

        def one(i: int) -> list[Any]:
            return simulate_record_many(self.records[i], [rigs[k] for k in good],
                                        substeps=steps[i], loop_sensors=self.loop_sensors,
                                        threads=inner)

        self.evaluations += len(self.records) * len(good)
        if inner == 1 and self.workers > 1 and len(self.records) > 1:
            with ThreadPoolExecutor(self.workers) as pool:
                per_record = list(pool.map(one, range(len(self.records))))
        else:
            per_record = [one(i) for i in range(len(self.records))]
        for n, k in enumerate(good):
            sims = [per_record[i][n] for i in range(len(self.records))]
            out[k] = None if any(isinstance(x, HydroqftError) for x in sims) else sims
        return out

    def residuals_many(self, zs: Sequence[np.ndarray],
                       substeps: Sequence[int] | None = None) -> list[np.ndarray]:
        """Scaled residuals at many points (:meth:`outputs_many`; a failed run gives the
        penalty of :meth:`residuals`).

        Parameters
        ----------
        zs : sequence of ndarray
            Scaled parameters.
        substeps : sequence of int, optional
            RK4 steps per sample per record (default: the converged ones).

        Returns
        -------
        list of ndarray, shape (N,) each, -
        """
        return [np.full(self.size, 1e3) if sims is None else self.residuals_from(sims)
                for sims in self.outputs_many(zs, substeps)]

    def residuals(self, z: np.ndarray) -> np.ndarray:
        """Scaled residuals at ``z``.

        Parameters
        ----------
        z : ndarray
            Scaled parameters.

        Returns
        -------
        ndarray, shape (N,), -
            Every record and channel in turn, ``sqrt(w) (y_sim - y) / sigma``; a
            diverged run gives a large, finite penalty (1e3 each).
        """
        try:
            sims = self.outputs(z)
        except HydroqftError:
            return np.full(self.size, 1e3)       # a diverged run: a large, finite penalty
        return self.residuals_from(sims)

    def residuals_from(self, sims: Sequence[Mapping[str, np.ndarray]]) -> np.ndarray:
        """Residuals of given model outputs (no simulation).

        Parameters
        ----------
        sims : sequence of mapping of str to ndarray
            Per record, the model outputs (SI).

        Returns
        -------
        ndarray, shape (N,), -
        """
        parts = []
        for rec, sim, sig in zip(self.records, sims, self.sigma, strict=True):
            w = math.sqrt(rec.weight)
            for c in rec.outputs:
                parts.append(w * (sim[c] - rec.signals[c]) / sig[c])
        return np.concatenate(parts)

    @property
    def size(self) -> int:
        """Number of residuals."""
        return sum(len(r.t) * len(r.outputs) for r in self.records)


def jacobian(problem: Any, z: np.ndarray, r0: np.ndarray, step: float) -> np.ndarray:
    """Jacobian of the residuals in z by central differences (one-sided at a bound).

    Parameters
    ----------
    problem : CalibrationProblem or FixedParameter
        Anything with ``residuals(z)``.
    z : ndarray
        Where, scaled.
    r0 : ndarray
        Residuals at ``z``.
    step : float
        Difference step in z.

    Returns
    -------
    ndarray, shape (N, p)
    """
    jac = np.zeros((r0.size, z.size))
    points: list[np.ndarray] = []
    plan = []
    for j in range(z.size):
        hp = min(step, 1.0 - z[j])
        hm = min(step, z[j])
        ends = []
        for h in (hp, -hm):
            if h != 0:
                zh = z.copy()
                zh[j] += h
                ends.append(len(points))
                points.append(zh)
            else:
                ends.append(None)
        plan.append((hp, hm, ends))
    many = getattr(problem, "residuals_many", None)
    rs = many(points) if many is not None else [problem.residuals(q) for q in points]
    for j, (hp, hm, (ip, im)) in enumerate(plan):
        rp = r0 if ip is None else rs[ip]
        rm = r0 if im is None else rs[im]
        jac[:, j] = (rp - rm) / (hp + hm)
    return jac


class FixedParameter:
    """The problem with parameter ``j`` held at ``zj`` (a profile point).

    Parameters
    ----------
    problem : CalibrationProblem
        The full problem.
    j : int
        Column of the held parameter.
    zj : float
        Its scaled value.
    """

    def __init__(self, problem: CalibrationProblem, j: int, zj: float) -> None:
        self.problem, self.j, self.zj = problem, j, zj

    def full(self, zs: np.ndarray) -> np.ndarray:
        """The full z from the free coordinates.

        Parameters
        ----------
        zs : ndarray, shape (p - 1,)
            The free coordinates.

        Returns
        -------
        ndarray, shape (p,)
        """
        return np.insert(zs, self.j, self.zj)

    def residuals_many(self, zss: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Residuals at many sets of free coordinates (batched runs).

        Parameters
        ----------
        zss : sequence of ndarray, shape (p - 1,) each
            The free coordinates.

        Returns
        -------
        list of ndarray, shape (N,) each, -
        """
        return self.problem.residuals_many([self.full(zs) for zs in zss])

    def residuals(self, zs: np.ndarray) -> np.ndarray:
        """Residuals at the free coordinates ``zs``.

        Parameters
        ----------
        zs : ndarray, shape (p - 1,)
            The free coordinates.

        Returns
        -------
        ndarray, shape (N,), -
        """
        return self.problem.residuals(self.full(zs))
