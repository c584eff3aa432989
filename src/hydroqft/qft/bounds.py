"""QFT bounds on the nominal open loop ``L0 = P0 G`` (QFT step 2).

Convention: bounds are drawn for ``L0`` on the Nichols chart.  At each design
frequency and each phase ``phi`` of ``L0`` (degrees, default ``-360..0`` at
1 deg) the unknown is ``g = |L0|``; plant ``k`` gives ``L_k = g e^{j phi} p_k``
with ``p_k = P_k/P_0``.

* ``|f| <= W`` specs (stability, sensitivity, input disturbance, control
  effort, sensor noise) are quadratic inequalities ``A g^2 + B g + C >= 0``
  per plant, solved **in closed form**; the allowed set is the complement of
  the union of the per-plant forbidden intervals (exact up to rounding).
* Tracking (spread ``max_k |T_k| / min_k |T_k| <= delta = |Tu|/|Tl|``) is
  solved **exactly**, without a magnitude grid.  With ``v = 1/|L0|`` and
  ``c_k = cos(phi + theta_k)``, ``1/|T_k|^2 = |1 + L_k|^2/|L_k|^2 = 1 + v l_k(v)``
  with the straight line ``l_k(v) = 2 c_k/|p_k| + v/|p_k|^2``.  The condition is
  ``v (U(v) - W(v)) - (delta^2 - 1)(1 + v W(v)) <= 0`` with the upper and lower
  envelopes ``U = max_k l_k``, ``W = min_k l_k`` of the template's lines.  Both
  envelopes are piecewise linear (convex-hull trick: one sort of the slopes per
  frequency, ``O(K)`` per phase), so on every piece of their common breakpoints
  the condition is a quadratic in ``v`` solved in closed form.  The allowed set
  (an interval union, islands included, over ``|L0|`` in ``(0, inf)``) is exact
  up to floating-point rounding (relative 1e-12 in ``v``, i.e. ~1e-10 dB); no
  forbidden band of any width can be stepped over.  ``delta^2 - 1`` and
  ``1/|T_k|^2 - 1`` are formed directly, without the cancellation of
  ``|T_k| -> 1`` at large ``|L0|`` (where tracking is decided when ``delta -> 1``).

The allowed set per (frequency, phase) is a sorted list of disjoint dB
intervals ``[lo, hi]`` (``-inf``/``+inf`` for unbounded ends); multi-valued
bounds (forbidden islands) are represented exactly.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.qft import _kernels as K
from hydroqft.qft.specs import BoundGrid, Spec, spec_names
from hydroqft.qft.templates import PlantFamily, as_omega

__all__ = ["BoundSet", "IntervalBound", "bound_change_db", "compute_bounds", "converged_bounds",
           "template_density"]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class IntervalBound:
    """Allowed ``|L0|`` intervals (dB) of one spec: ``lo, hi`` ``(F, P, n)``, ``count (F, P)``.

    Entries beyond ``count`` are NaN.  ``active[f]`` is False where the spec
    does not apply (then everything is allowed).

    Parameters
    ----------
    name : str
        Name of the spec (``"composite"`` for the intersection).
    lo, hi : numpy.ndarray, dB
        ``(F, P, n)`` lower and upper ends of the allowed ``|L0|`` intervals.
    count : numpy.ndarray of int
        ``(F, P)`` number of valid intervals per frequency and phase.
    active : numpy.ndarray of bool
        ``(F,)`` frequencies where the spec applies.
    """

    name: str
    lo: np.ndarray
    hi: np.ndarray
    count: np.ndarray
    active: np.ndarray

    def intervals(self, f: int, p: int) -> list[tuple[float, float]]:
        """The allowed intervals at one grid point.

        Parameters
        ----------
        f : int
            Index of the frequency.
        p : int
            Index of the phase.

        Returns
        -------
        list of tuple of float, dB
            ``(lo, hi)`` allowed ``|L0|`` intervals, in increasing order.
        """
        n = int(self.count[f, p])
        return [(float(a), float(b)) for a, b in zip(self.lo[f, p, :n], self.hi[f, p, :n],
                                                     strict=True)]

    @property
    def empty(self) -> np.ndarray:
        """``(F, P)`` True where no ``|L0|`` at all satisfies the spec (an empty bound)."""
        return self.count == 0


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

    Parameters
    ----------
    omega : numpy.ndarray, rad/s
        ``(F,)`` bound frequencies.
    phases : numpy.ndarray, deg
        ``(P,)`` phases of ``L0`` on the Nichols grid.
    specs : dict of str to IntervalBound
        The bound of each spec, by spec name.
    composite : IntervalBound
        The intersection of all specs' bounds.
    template : dict or None
        How dense the template had to be for the bounds to converge (set by
        :func:`converged_bounds`: ``n_plants``, ``n_per_axis``, ``tol_db`` (dB),
        ``change_db`` (dB, the last refinement's boundary change), ``converged`` and
        ``rounds``); ``None`` for bounds of a given family.
    """

    omega: np.ndarray
    phases: np.ndarray
    specs: dict
    composite: IntervalBound
    template: dict | None = None

    def intervals(self, omega_index: int, phase_index: int, spec: str | None = None):
        """Allowed intervals at one grid point (composite unless ``spec`` is named).

        Parameters
        ----------
        omega_index : int
            Index into :attr:`omega`.
        phase_index : int
            Index into :attr:`phases`.
        spec : str or None
            Name of one spec; ``None``: the composite bound.

        Returns
        -------
        list of tuple of float, dB
            ``(lo, hi)`` allowed ``|L0|`` intervals.
        """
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

        Parameters
        ----------
        omega_index : int
            Index into :attr:`omega` of the frequency of ``L0``.
        L0 : complex
            ``L0(j omega)`` at that frequency (finite, non-zero).
        spec : str or None
            Name of one spec; ``None``: the composite bound.

        Returns
        -------
        float, dB
            Margin: positive inside the allowed region, negative outside.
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

    def empty_message(self, omega_index: int, phase_deg: float | None = None,
                      spec: str | None = None) -> str | None:
        """Plain statement of an empty bound at one frequency, or ``None``.

        An empty bound is not a violation of some size: no ``|L0|`` meets the spec
        there, whatever the controller's gain.

        Parameters
        ----------
        omega_index : int
            Index into :attr:`omega`.
        phase_deg : float or None, deg
            Phase of ``L0``: report the grid phase nearest to it only; ``None``: any phase.
        spec : str or None
            Name of one spec; ``None``: the composite bound (the binding spec is named
            when one spec alone is empty there).

        Returns
        -------
        str or None
            E.g. ``"no |L0| satisfies tracking at omega = 5 rad/s (phases -250..-180 deg)"``;
            ``None`` where the bound is not empty.
        """
        b = self.composite if spec is None else self._spec(spec)
        f = int(omega_index)
        e = b.empty[f]
        if phase_deg is not None:
            d = np.abs((self.phases - float(phase_deg) + 180.0) % 360.0 - 180.0)
            if not e[int(np.argmin(d))]:
                return None
        if not e.any():
            return None
        names = [k for k, sb in self.specs.items() if (sb.empty[f] & e).any()]
        what = spec if spec is not None else (" and ".join(names) if names else "the bounds")
        where = ("any phase" if e.all() else
                 f"phases {self.phases[e].min():g}..{self.phases[e].max():g} deg")
        return f"no |L0| satisfies {what} at omega = {self.omega[f]:g} rad/s ({where})"

    def at(self, omega) -> BoundSet:
        """The bounds at some of their frequencies.

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies, each one of :attr:`omega` (relative tolerance 1e-9).

        Returns
        -------
        BoundSet
            Same phases and specs, only those frequencies (in the order given).
        """
        idx = []
        for x in as_omega(omega):
            hit = np.flatnonzero(np.isclose(self.omega, x, rtol=1e-9, atol=0.0))
            if hit.size == 0:
                raise HydroqftError(f"{x:g} rad/s is not one of the bounds' frequencies; "
                                    "compute the bounds there")
            idx.append(int(hit[0]))
        sel = np.array(idx, dtype=int)

        def pick(b: IntervalBound) -> IntervalBound:
            return IntervalBound(b.name, _readonly(b.lo[sel]), _readonly(b.hi[sel]),
                                 _readonly(b.count[sel]), _readonly(b.active[sel]))

        return BoundSet(_readonly(self.omega[sel]), self.phases,
                        {k: pick(b) for k, b in self.specs.items()}, pick(self.composite),
                        self.template)

    def to_pandas(self):
        """The bounds as a long table, one row per interval.

        Returns
        -------
        pandas.DataFrame
            Columns ``spec``, ``omega`` (rad/s), ``phase_deg`` (deg), ``interval``
            (index), ``lo_db`` and ``hi_db`` (dB); sorted by spec, frequency,
            phase and interval.
        """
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


def compute_bounds(family: PlantFamily, specs: Sequence, omega, phases=None) -> BoundSet:
    """Bounds on ``L0`` for ``specs`` at the design frequencies ``omega``.

    Each spec computes its own bound (:meth:`~hydroqft.qft.specs.Spec.bound`); the
    composite is their intersection.

    Parameters
    ----------
    family : PlantFamily
        The plant family (its nominal is ``P0``).
    specs : sequence of Spec
        The specifications.
    omega : array_like, rad/s
        Bound frequencies.
    phases : array_like or None, deg
        Phase grid of ``L0`` (default ``-360..0`` at 1 deg).

    Returns
    -------
    BoundSet
    """
    if not isinstance(family, PlantFamily):
        raise HydroqftError("family must be a PlantFamily; build one with PlantFamily.from_*")
    specs = list(specs)
    if not specs:
        raise HydroqftError("no specifications given; pass at least one spec")
    w = as_omega(omega)
    ph = np.arange(-360.0, 0.5, 1.0) if phases is None else np.asarray(phases, dtype=float)
    if ph.ndim != 1 or ph.size < 1 or not np.all(np.isfinite(ph)) or np.any(np.diff(ph) <= 0):
        raise HydroqftError("phases must be a finite, strictly increasing 1-D grid in degrees")
    grid = BoundGrid(w, np.radians(ph), family.templates(w), family.nominal_response(w))
    out: dict[str, IntervalBound] = {}
    for spec, name in zip(specs, spec_names(specs), strict=True):
        if not isinstance(spec, Spec):
            raise HydroqftError(f"unsupported spec type {type(spec).__name__}; a spec "
                                "derives from hydroqft.qft.specs.Spec")
        active = spec.active(w)
        lo, hi, cnt = spec.bound(grid, active)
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
    lo, hi, cnt = K.run_with_cap(K.intersect_allowed, los, his, cnts)
    comp = IntervalBound("composite", _readonly(lo), _readonly(hi), _readonly(cnt),
                         _readonly(np.ones(F, dtype=bool)))
    return BoundSet(_readonly(w), _readonly(ph), out, comp)


# --------------------------------------------------------------------------- template adequacy
def _dist(x: float, ivs) -> float:
    return min(a - x if x < a else (x - b if x > b else 0.0) for a, b in ivs)


def _directed_change(A, B) -> float:
    """``sup_{x in A} dist(x, B)`` (dB) for sorted interval lists ``A``, ``B``."""
    if not A:
        return 0.0
    if not B or (A[0][0] == -np.inf and B[0][0] > -np.inf) or (
            A[-1][1] == np.inf and B[-1][1] < np.inf):
        return np.inf
    # dist(., B) is piecewise linear: its maxima on A lie at A's ends or mid-gap of B
    cand = [e for iv in A for e in iv if np.isfinite(e)]
    cand += [0.5 * (B[i][1] + B[i + 1][0]) for i in range(len(B) - 1)]
    best = 0.0
    for x in cand:
        if any(a <= x <= b for a, b in A):
            best = max(best, _dist(x, B))
    return best


def bound_change_db(old: IntervalBound, new: IntervalBound) -> np.ndarray:
    """How far one bound moved from another, at every frequency and phase (dB).

    The Hausdorff distance of the allowed sets along ``|L0|``: the largest distance
    from a point allowed by one to the nearest point allowed by the other, either
    way.  A boundary that moves by ``x`` dB counts ``x``; an allowed island that
    disappears counts the distance from its points to what stays allowed; an
    unbounded end lost counts ``inf``.

    Parameters
    ----------
    old, new : IntervalBound
        The same spec on the same frequency and phase grid.

    Returns
    -------
    numpy.ndarray, dB
        ``(F, P)`` distances (0 where the allowed sets are equal).
    """
    if old.count.shape != new.count.shape:
        raise HydroqftError("the two bounds are on different frequency/phase grids; "
                            "compute them on the same grid")
    F, P = old.count.shape
    out = np.zeros((F, P))
    for f in range(F):
        for p in range(P):
            A, B = old.intervals(f, p), new.intervals(f, p)
            if A != B:
                out[f, p] = max(_directed_change(A, B), _directed_change(B, A))
    return out


def converged_bounds(make_tf, box, specs: Sequence, omega, phases=None, *, n: int = 3,
                     tol_db: float = 0.25, nominal=None, max_per_axis: int = 65,
                     max_plants: int = 20000) -> BoundSet:
    """Bounds on a grid template refined until they stop moving.

    The template is a grid over ``box`` with ``n`` points per axis, refined
    ``n -> 2n - 1`` (all old points kept, the nominal fixed) until no bound of any spec
    nor the composite moves by more than ``tol_db`` between two refinements
    (:func:`bound_change_db`, islands included) at any frequency and phase.  An
    allowed island that belongs to the sample, not the family, shrinks under
    refinement and is closed in the result, which is the bound of the densest
    template.  The result's :attr:`BoundSet.template` says how dense the template
    had to be.

    Parameters
    ----------
    make_tf : callable
        ``make_tf(**point) -> TransferFunction``.
    box : UncertaintyBox, mapping of str to (low, high), or box name
        The parameters that vary (see :meth:`PlantFamily.from_box`).
    specs : sequence of Spec
        The specifications.
    omega : array_like, rad/s
        Bound frequencies.
    phases : array_like or None, deg
        Phase grid of ``L0`` (default ``-360..0`` at 1 deg).
    n : int
        Points per axis of the first template (>= 2).
    tol_db : float, dB
        Largest boundary change between two refinements accepted as converged.
    nominal : mapping or int, optional
        The nominal point (default: the box's nominal), as in :meth:`PlantFamily.from_box`.
    max_per_axis, max_plants : int
        Limits of the refinement; when reached, ``template["converged"]`` is False.

    Returns
    -------
    BoundSet
        The bounds of the densest template, with :attr:`BoundSet.template`.
    """
    if isinstance(n, bool) or int(n) != n or n < 2:
        raise HydroqftError(f"n must be an integer >= 2 points per axis, got {n!r}")
    if not (np.isfinite(tol_db) and tol_db > 0):
        raise HydroqftError(f"tol_db must be a finite number > 0 (dB), got {tol_db!r}")
    k = int(n)
    prev: BoundSet | None = None
    rounds: list[dict] = []
    while True:
        fam = PlantFamily.from_box(make_tf, box, sampling="grid", n=k, nominal=nominal)
        bs = compute_bounds(fam, specs, omega, phases)
        change = np.inf
        if prev is not None:
            change = max(float(bound_change_db(a, b).max()) for a, b in zip(
                [*prev.specs.values(), prev.composite], [*bs.specs.values(), bs.composite],
                strict=True))
        rounds.append({"n_plants": len(fam), "n_per_axis": k,
                       "change_db": None if not np.isfinite(change) else change})
        converged = change <= tol_db
        nxt = 2 * k - 1
        n_axes = len(fam.params[0]) if fam.params else 1
        if converged or nxt > max_per_axis or nxt ** n_axes > max_plants:
            info = {"n_plants": len(fam), "n_per_axis": k, "tol_db": float(tol_db),
                    "change_db": rounds[-1]["change_db"], "converged": bool(converged),
                    "rounds": rounds}
            return dataclasses.replace(bs, template=info)
        prev = bs
        k = nxt


def template_density(family: PlantFamily, bounds: BoundSet) -> dict:
    """How dense the template behind ``bounds`` is (JSON-ready).

    Parameters
    ----------
    family : PlantFamily
        The family the bounds were computed on.
    bounds : BoundSet
        The bounds.

    Returns
    -------
    dict
        ``{n_plants, refinement, convergence}``: the number of plants, the family's own
        template refinement report (:meth:`PlantFamily.from_box` with ``refine_omega``,
        else ``None``) and :attr:`BoundSet.template` (from :func:`converged_bounds`,
        else ``None``).
    """
    return {"n_plants": len(family), "refinement": family.refinement,
            "convergence": bounds.template}
