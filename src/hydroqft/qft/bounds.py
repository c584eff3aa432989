"""QFT bounds on the nominal open loop ``L0 = P0 G`` (QFT step 2).

Convention: bounds are drawn for ``L0`` on the Nichols chart.  At each design
frequency and each phase ``phi`` of ``L0`` (degrees, default ``-360..0`` at
1 deg) the unknown is ``g = |L0|``; plant ``k`` gives ``L_k = g e^{j phi} p_k``
with ``p_k = P_k/P_0``.

* ``|f| <= W`` specs (stability, sensitivity, input disturbance, control
  effort, sensor noise) are quadratic inequalities ``A g^2 + B g + C >= 0``
  per plant, solved **in closed form**; the allowed set is the complement of
  the union of the per-plant forbidden intervals (exact up to rounding).
* Tracking (spread ``max_k |T_k| / min_k |T_k| <= |Tu|/|Tl|``) is solved on a
  magnitude grid of ``tracking_step_db`` (default 2 dB) followed by bisection
  of every sign change to ``tracking_tol_db`` (default 1e-3 dB).  Boundaries
  are accurate to ``tracking_tol_db``; an allowed or forbidden sliver narrower
  than the grid step can be missed.  The grid spans
  ``[-60 dB - max_k |p_k|dB, +60 dB - min_k |p_k|dB]`` where the loops are
  far below/above 1.  Below the grid the spread is constant (``max|p_k|/min|p_k|``)
  and the lower end state is extended to ``-inf``.  Above it the spread tends
  to 1 only like ``1/|L0|``; where ``|Tu|/|Tl|`` is close to 1 (low
  frequencies) the allowed set starts far above the grid, so while the top
  state is forbidden the scan is extended in 60 dB chunks (up to 300 dB,
  i.e. until ``|L0|`` reaches ``1e15``); the final top state is extended to
  ``+inf``.  The spread is evaluated as ``D_max - delta^2 D_min`` with
  ``D_k = |1 + L_k|^2/|L_k|^2``, without the cancellation of ``|T_k| -> 1``.

The allowed set per (frequency, phase) is a sorted list of disjoint dB
intervals ``[lo, hi]`` (``-inf``/``+inf`` for unbounded ends); multi-valued
bounds (forbidden islands) are represented exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft import _kernels as K
from hydroqft.qft.specs import (
    ControlEffort,
    InputDisturbance,
    RobustStability,
    Sensitivity,
    SensorNoise,
    Tracking,
    weight_magnitude,
)
from hydroqft.qft.templates import PlantFamily, _as_omega

__all__ = ["BoundSet", "IntervalBound", "compute_bounds"]

#: highest ``|L0|`` (dB) the tracking scan extends to while its top state is forbidden
_TRACKING_CAP_DB = 300.0


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class IntervalBound:
    """Allowed ``|L0|`` intervals (dB) of one spec: ``lo, hi`` ``(F, P, n)``, ``count (F, P)``.

    Entries beyond ``count`` are NaN.  ``active[f]`` is False where the spec
    does not apply (then everything is allowed).
    """

    name: str
    lo: np.ndarray
    hi: np.ndarray
    count: np.ndarray
    active: np.ndarray

    def intervals(self, f: int, p: int) -> list[tuple[float, float]]:
        n = int(self.count[f, p])
        return [(float(a), float(b)) for a, b in zip(self.lo[f, p, :n], self.hi[f, p, :n],
                                                     strict=True)]


def _margin_at(lo, hi, n, x) -> float:
    if n == 0:
        return -np.inf
    best = -np.inf
    for a, b in zip(lo[:n], hi[:n], strict=True):
        if a <= x <= b:
            return float(min(x - a, b - x))
        best = max(best, -(a - x) if x < a else -(x - b))
    return float(best)


@dataclass(frozen=True, eq=False)
class BoundSet:
    """Bounds per spec and composite (intersection of all specs).

    ``omega`` ``(F,)`` rad/s, ``phases`` ``(P,)`` deg (phase of ``L0``),
    ``specs``: name -> :class:`IntervalBound`, ``composite``: :class:`IntervalBound`.
    """

    omega: np.ndarray
    phases: np.ndarray
    specs: dict
    composite: IntervalBound

    def intervals(self, omega_index: int, phase_index: int, spec: str | None = None):
        """Allowed dB intervals at one grid point (composite unless ``spec`` is named)."""
        b = self.composite if spec is None else self._spec(spec)
        return b.intervals(omega_index, phase_index)

    def _spec(self, name: str) -> IntervalBound:
        if name not in self.specs:
            raise HydroqftError(f"no spec named {name!r}; choose one of {sorted(self.specs)}")
        return self.specs[name]

    def margin_db(self, omega_index: int, L0, spec: str | None = None) -> float:
        """dB by which ``L0(j omega)`` lies inside (+) or outside (-) the bound.

        The distance (along the magnitude axis) to the nearest boundary at the
        two neighbouring grid phases is interpolated linearly in phase.
        ``+inf``: no boundary at that phase; ``-inf``: nothing allowed there.
        """
        b = self.composite if spec is None else self._spec(spec)
        f = int(omega_index)
        if not -self.omega.size <= f < self.omega.size:
            raise HydroqftError(f"omega_index {f} out of range for {self.omega.size} "
                                "frequencies")
        L0 = complex(L0)
        if L0 == 0 or not np.isfinite(L0):
            raise HydroqftError("L0 must be finite and non-zero to place it on the Nichols chart")
        x = 20.0 * np.log10(abs(L0))
        ph = np.degrees(np.angle(L0))
        p0, p1 = self.phases[0], self.phases[-1]
        span = p1 - p0
        period = 360.0
        # bring the phase into the grid's range (grids covering 360 deg wrap)
        ph = p0 + np.mod(ph - p0, period)
        if ph > p1:
            if span >= period - 1e-9 or ph - p1 > period - (ph - p0):
                ph = p0 if ph - p1 > period - (ph - p0) else p1
            else:
                ph = p1
        j = int(np.clip(np.searchsorted(self.phases, ph), 1, self.phases.size - 1))
        ph_a, ph_b = self.phases[j - 1], self.phases[j]
        ma = _margin_at(b.lo[f, j - 1], b.hi[f, j - 1], b.count[f, j - 1], x)
        mb = _margin_at(b.lo[f, j], b.hi[f, j], b.count[f, j], x)
        w = 0.0 if ph_b == ph_a else float(np.clip((ph - ph_a) / (ph_b - ph_a), 0.0, 1.0))
        if w == 0.0:
            return ma
        if w == 1.0:
            return mb
        if np.isinf(ma) or np.isinf(mb):
            return ma if abs(w) < 0.5 else mb
        return (1.0 - w) * ma + w * mb

    def to_pandas(self):
        """Long table: spec, omega, phase_deg, interval, lo_db, hi_db (one row per interval)."""
        import pandas as pd

        rows = []
        for name, b in [*self.specs.items(), ("composite", self.composite)]:
            F, P = b.count.shape
            ff, pp = np.meshgrid(np.arange(F), np.arange(P), indexing="ij")
            for i in range(b.lo.shape[2]):
                sel = b.count > i
                rows.append(pd.DataFrame({
                    "spec": name,
                    "omega": self.omega[ff[sel]],
                    "phase_deg": self.phases[pp[sel]],
                    "interval": i,
                    "lo_db": b.lo[:, :, i][sel],
                    "hi_db": b.hi[:, :, i][sel],
                }))
        df = pd.concat(rows, ignore_index=True)
        return df.sort_values(["spec", "omega", "phase_deg", "interval"], ignore_index=True)


def _p2_magnitude(spec: InputDisturbance, omega, plants) -> np.ndarray:
    d = spec.disturbance_plant
    if d is None:
        return np.abs(plants)
    if isinstance(d, TransferFunction):
        mag = np.abs(d.freqresp(omega))[:, None] * np.ones(plants.shape[1])
    elif isinstance(d, PlantFamily):
        if len(d) != plants.shape[1]:
            raise HydroqftError(f"disturbance_plant has {len(d)} plants, the family has "
                                f"{plants.shape[1]}; give one P2 per plant")
        mag = np.abs(d.templates(omega))
    else:
        raise HydroqftError("disturbance_plant must be None, a TransferFunction or a "
                            "PlantFamily")
    if not np.all(np.isfinite(mag)):
        raise HydroqftError("disturbance plant P2 is infinite/NaN at a design frequency")
    return mag


def _quadratic_coeffs(spec, omega, r, p0mag, plants):
    """``alpha, beta, gamma`` ``(F, K)`` of ``alpha g^2 + beta cos(.) g + gamma >= 0``."""
    F, Kn = r.shape
    if isinstance(spec, (RobustStability, SensorNoise)):
        w = weight_magnitude(spec.M if isinstance(spec, RobustStability) else spec.W,
                             omega, spec.kind)[:, None]
        w2 = w * w
        return (w2 - 1.0) * r * r, 2.0 * w2 * r, np.broadcast_to(w2, (F, Kn))
    if isinstance(spec, Sensitivity):
        w = weight_magnitude(spec.M, omega, spec.kind)[:, None]
        return r * r, 2.0 * r, np.broadcast_to(1.0 - 1.0 / (w * w), (F, Kn))
    if isinstance(spec, InputDisturbance):
        w = weight_magnitude(spec.W, omega, spec.kind)[:, None]
        p2 = _p2_magnitude(spec, omega, plants)
        return r * r, 2.0 * r, 1.0 - (p2 / w) ** 2
    if isinstance(spec, ControlEffort):
        w = weight_magnitude(spec.W, omega, spec.kind)[:, None]
        w2 = w * w
        return w2 * r * r - 1.0 / (p0mag[:, None] ** 2), 2.0 * w2 * r, np.broadcast_to(w2, (F, Kn))
    raise HydroqftError(f"unsupported spec type {type(spec).__name__}")


def _run_with_cap(fn, *args, cap=8):
    while True:
        lo, hi, cnt = fn(*args, cap)
        need = int(cnt.max()) if cnt.size else 0
        if need <= cap:
            n = max(need, 1)
            return lo[:, :, :n], hi[:, :, :n], cnt
        cap = need


def compute_bounds(family: PlantFamily, specs: Sequence, omega, phases=None, *,
                   tracking_step_db: float = 2.0, tracking_tol_db: float = 1e-3) -> BoundSet:
    """Bounds on ``L0`` for ``specs`` at the design frequencies ``omega``.

    ``phases``: phase grid of ``L0`` in degrees (default ``-360..0`` at 1 deg).
    """
    if not isinstance(family, PlantFamily):
        raise HydroqftError("family must be a PlantFamily; build one with PlantFamily.from_*")
    specs = list(specs)
    if not specs:
        raise HydroqftError("no specifications given; pass at least one spec")
    w = _as_omega(omega)
    ph = np.arange(-360.0, 0.5, 1.0) if phases is None else np.asarray(phases, dtype=float)
    if ph.ndim != 1 or ph.size < 1 or not np.all(np.isfinite(ph)) or np.any(np.diff(ph) <= 0):
        raise HydroqftError("phases must be a finite, strictly increasing 1-D grid in degrees")
    if not (tracking_step_db > 0 and tracking_tol_db > 0):
        raise HydroqftError("tracking_step_db and tracking_tol_db must be > 0")
    plants = family.templates(w)
    p0 = family.nominal_response(w)
    ratio = plants / p0[:, None]
    r = np.ascontiguousarray(np.abs(ratio))
    theta = np.ascontiguousarray(np.angle(ratio))
    phi = np.radians(ph)
    out: dict[str, IntervalBound] = {}
    for spec in specs:
        active = spec.active(w)
        if isinstance(spec, Tracking):
            delta = spec.delta(w)
            rdb = 20.0 * np.log10(r)
            xlo = np.clip(-60.0 - rdb.max(axis=1), -300.0, 300.0)
            xhi = np.clip(60.0 - rdb.min(axis=1), -300.0, 300.0)
            # extremes of |p_k| first so that forbidden points exit early
            order = np.argsort(rdb.max(axis=0) + rdb.min(axis=0), kind="stable")
            order = np.ravel(np.column_stack([order, order[::-1]]))[: order.size]
            # delta^2 - 1 without cancellation (delta -> 1 at low frequencies)
            dm1 = np.ascontiguousarray((delta - 1.0) * (delta + 1.0), dtype=float)
            lo, hi, cnt = _run_with_cap(
                K.tracking_bounds, np.ascontiguousarray(r[:, order]),
                np.ascontiguousarray(theta[:, order]), phi, dm1, xlo, xhi,
                _TRACKING_CAP_DB, float(tracking_step_db), float(tracking_tol_db), active)
        else:
            a, b, c = (np.ascontiguousarray(v, dtype=float)
                       for v in _quadratic_coeffs(spec, w, r, np.abs(p0), plants))
            lo, hi, cnt = _run_with_cap(K.quadratic_bounds, a, b, c, theta, phi, active)
        name = spec.kind
        i = 2
        while name in out:
            name = f"{spec.kind}_{i}"
            i += 1
        out[name] = IntervalBound(name, _readonly(lo), _readonly(hi), _readonly(cnt),
                                  _readonly(active))
    cmax = max(b.lo.shape[2] for b in out.values())
    S = len(out)
    F, P = w.size, ph.size
    los = np.full((S, F, P, cmax), np.nan)
    his = np.full((S, F, P, cmax), np.nan)
    cnts = np.zeros((S, F, P), dtype=np.int64)
    for s, b in enumerate(out.values()):
        n = b.lo.shape[2]
        los[s, :, :, :n] = b.lo
        his[s, :, :, :n] = b.hi
        cnts[s] = b.count
    lo, hi, cnt = _run_with_cap(K.intersect_allowed, los, his, cnts)
    comp = IntervalBound("composite", _readonly(lo), _readonly(hi), _readonly(cnt),
                         _readonly(np.ones(F, dtype=bool)))
    return BoundSet(_readonly(w), _readonly(ph), out, comp)
