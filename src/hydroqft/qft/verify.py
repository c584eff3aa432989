"""One verifier: a design's specs checked for every member of its family, for many
controllers.

:class:`Verifier` is the verification of :mod:`hydroqft.qft.analysis` (the continuous loop
``L_k = P_k G`` on a dense grid) and of :mod:`hydroqft.qft.sampled` (the sampled loop
that runs: Tustin ``G_d``/``F_d``, ZOH members ``P_{d,k}``, at the true frequencies up to
the Nyquist frequency).  :func:`~hydroqft.qft.analysis.verify` and
:func:`~hydroqft.qft.sampled.verify_sampled` are one call of it; the loop shaper keeps one
per design and calls :meth:`Verifier.verify` after every edit.

What does not depend on ``G``/``F`` is computed once, when the verifier is built (the
cache, one per family, frequency grid and sample rate): the grid of every spec, the
members' responses on it (``P_k(j omega)``, or ``P_{d,k}(e^{j omega T})`` with the ZOH
equivalents themselves), the disturbance paths' responses (held as a
:meth:`~hydroqft.qft.templates.PlantFamily.from_frequency_data` family on the spec's
grid), the weights, the members' poles and zeros (cancellation checks) and, sampled, the
intersample ratio.  Specs on the same grid share one
:class:`~hydroqft.qft.specs.LoopResponse` per call.  Every number is the one the
per-call computation gives, operation for operation: the characteristic polynomials are
formed member by member as :func:`~hydroqft.qft.analysis.nominal_stability` and
:func:`~hydroqft.qft.sampled.closed_loop_stability` form them, and their roots come from
one batched eigenvalue call on the very companion matrices :func:`numpy.roots` builds.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti import DiscreteTransferFunction, discretize, implementation, nyquist_frequency
from hydroqft.lti.transfer import TransferFunction, as_transfer_function
from hydroqft.qft.checks import (
    CANCEL_RTOL,
    FamilyStability,
    SpecCheck,
    StabilityReport,
    VerificationResult,
    default_verification_grid,
    family_transfer_functions,
    nominal_stability,
)
from hydroqft.qft.loop import check_loop
from hydroqft.qft.sampled_loop import CANCEL_RTOL as Z_CANCEL_RTOL
from hydroqft.qft.sampled_loop import (
    GRID_POINTS,
    GRID_TOP,
    TRACKING_FLOOR,
    SampledVerification,
    closed_loop_stability,
    corner_notes,
    member_transfer_functions,
    realizable_band,
    sampled_check,
    tracking_resolution_db,
    z_stability_report,
)
from hydroqft.qft.specs import LoopResponse, Spec, spec_names
from hydroqft.qft.templates import PlantFamily
from hydroqft.qft.verify_grid import (
    END_FALL_DB,
    W_CEIL,
    W_FLOOR,
    Lattice,
    corner_magnitudes,
    decades_out,
    loop_top,
    probe_frequencies,
    spec_range,
    spec_transfer_functions,
)

__all__ = ["Verifier"]


# ----------------------------------------------------------------------------- roots
def convolve_rows(X: np.ndarray, g: np.ndarray, rows_first: bool) -> np.ndarray:
    """:func:`numpy.convolve` of every row of ``X`` with ``g``, summed in numpy's order.

    :func:`numpy.convolve` sums each coefficient over the longer factor's coefficients
    in ascending order (on a tie, over its first argument's) from 0; this sums the same
    products in the same order, for all rows at once, so each row is the one
    :func:`numpy.convolve` gives, to the bit (tested).

    Parameters
    ----------
    X : numpy.ndarray
        ``(m, n)`` polynomials, one per row.
    g : numpy.ndarray
        ``(q,)`` the other factor.
    rows_first : bool
        The rows are :func:`numpy.convolve`'s first argument (``convolve(x, g)``), else
        its second (``convolve(g, x)``).

    Returns
    -------
    numpy.ndarray
        ``(m, n + q - 1)`` products.
    """
    m, n = X.shape
    q = g.size
    out = np.zeros((m, n + q - 1))
    if n > q or (n == q and rows_first):
        for i in range(n):
            out[:, i:i + q] += X[:, i:i + 1] * g
    else:
        for i in range(q):
            out[:, i:i + n] += g[i] * X
    return out


def companion_roots(chars: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """:func:`numpy.roots` of each row of ``chars``, in one eigenvalue call.

    The companion matrices are the ones :func:`numpy.roots` builds, so the roots are the
    same to the bit (real-valued where all of a row's imaginary parts are zero, as
    :func:`numpy.roots` returns them).

    Parameters
    ----------
    chars : numpy.ndarray
        ``(m, n + 1)`` polynomials (descending powers), ``n >= 1``, with non-zero first
        and last coefficients.

    Returns
    -------
    roots : list of numpy.ndarray
        The ``n`` roots of each row.
    all_roots : numpy.ndarray, complex
        ``(m, n)`` the same, stacked (for row-wise reductions).
    """
    m, n1 = chars.shape
    n = n1 - 1
    A = np.zeros((m, n, n))
    A[:, 0, :] = -chars[:, 1:] / chars[:, :1]
    if n > 1:
        i = np.arange(n - 1)
        A[:, i + 1, i] = 1.0
    roots = np.linalg.eigvals(A).astype(complex)
    real = ~np.any(roots.imag, axis=1)
    return [r.real.copy() if real[k] else r for k, r in enumerate(roots)], roots


def _fast_rows(char: np.ndarray) -> np.ndarray:
    """Rows whose roots :func:`companion_roots` finds as :func:`numpy.roots` would."""
    if char.shape[1] < 2:
        return np.zeros(char.shape[0], dtype=bool)
    return (char[:, 0] != 0) & (char[:, -1] != 0)


def _left_padded(X: np.ndarray, width: int) -> np.ndarray:
    if X.shape[1] == width:
        return X
    return np.concatenate([np.zeros((X.shape[0], width - X.shape[1])), X], axis=1)


def _padded(arrays: list[np.ndarray]) -> np.ndarray:
    width = max((a.size for a in arrays), default=0)
    out = np.full((len(arrays), max(width, 1)), np.nan + 0j)
    for k, a in enumerate(arrays):
        out[k, :a.size] = a
    return out


def _near(a: np.ndarray, b: np.ndarray, rtol: float) -> np.ndarray:
    """Rows of ``a`` ``(m, i)`` with an entry within ``10 rtol`` (relative) of an entry of
    ``b`` ``(m, j)`` or ``(j,)``; NaN entries never match."""
    if b.ndim == 1:
        b = np.broadcast_to(b, (a.shape[0], b.size))
    if a.shape[1] == 0 or b.shape[1] == 0:
        return np.zeros(a.shape[0], dtype=bool)
    with np.errstate(invalid="ignore"):
        d = np.abs(a[:, :, None] - b[:, None, :])
        scale = np.maximum(1.0, np.abs(a))[:, :, None]
        return np.any(d <= 10.0 * rtol * scale, axis=(1, 2))


def _outside(poles: np.ndarray, continuous: bool) -> np.ndarray:
    """Entries of ``poles`` (padded rows) that can cancel unstably: closed right half plane
    (continuous) or on/outside the unit circle (sampled); the rest become NaN."""
    with np.errstate(invalid="ignore"):
        if continuous:
            keep = poles.real >= -CANCEL_RTOL * np.maximum(1.0, np.abs(poles))
        else:
            keep = np.abs(poles) >= 1.0 - 10.0 * Z_CANCEL_RTOL
    return np.where(keep, poles, np.nan + 0j)


class _Members:
    """The distinct members of a family (a family repeats a plant when it pairs plants
    with disturbance paths), with their unstable poles and their zeros padded into rows."""

    def __init__(self, plants: list, continuous: bool):
        first: dict[int, int] = {}
        self.unique: list = []
        self.index = np.empty(len(plants), dtype=int)
        for k, P in enumerate(plants):
            if id(P) not in first:
                first[id(P)] = len(self.unique)
                self.unique.append(P)
            self.index[k] = first[id(P)]
        self.continuous = continuous
        self.poles = _outside(_padded([P.poles() for P in self.unique]), continuous)
        self.zeros = _padded([P.zeros() for P in self.unique])
        coeffs = ((lambda P: (P.num_coeffs, P.den_coeffs)) if continuous else
                  (lambda Pd: (Pd.b, Pd.a)))
        by_shape: dict[tuple[int, int], list[int]] = {}
        for k, P in enumerate(self.unique):
            num, den = coeffs(P)
            by_shape.setdefault((num.size, den.size), []).append(k)
        #: (distinct members, numerators, denominators) of each coefficient shape
        self.groups = [(np.array(idx), np.stack([coeffs(self.unique[k])[0] for k in idx]),
                        np.stack([coeffs(self.unique[k])[1] for k in idx]))
                       for idx in by_shape.values()]

    def suspects(self, c_poles: np.ndarray, c_zeros: np.ndarray, rtol: float) -> np.ndarray:
        """Distinct members that may cancel an unstable pole with the controller's
        (poles ``c_poles``, zeros ``c_zeros``): checked exactly by the caller."""
        c_out = _outside(c_poles[None, :], self.continuous)[0]
        c_out = c_out[np.isfinite(c_out)]
        suspect = _near(self.poles, c_zeros, rtol)
        if c_out.size:
            suspect |= _near(self.zeros, c_out, rtol)
        return suspect

    def family(self, reports: list) -> FamilyStability:
        return FamilyStability(tuple(reports[i] for i in self.index))


def continuous_stability(members: _Members, G: TransferFunction) -> FamilyStability:
    """:func:`~hydroqft.qft.analysis.family_stability` of ``members`` with ``G``: the
    characteristic polynomials ``den_P den_G + num_P num_G`` as
    :func:`~hydroqft.qft.analysis.nominal_stability` forms them, each distinct member
    once, the roots from one eigenvalue call per coefficient shape."""
    gn, gd = G.num_coeffs, G.den_coeffs
    suspect = members.suspects(G.poles(), G.zeros(), CANCEL_RTOL)
    reports: list = [None] * len(members.unique)
    for idx, NUM, DEN in members.groups:
        den, num = convolve_rows(DEN, gd, True), convolve_rows(NUM, gn, True)
        width = max(den.shape[1], num.shape[1])
        char = _left_padded(den, width) + _left_padded(num, width)     # numpy.polyadd
        fast = _fast_rows(char)
        roots, top = companion_roots(char[fast]) if np.any(fast) else ([], None)
        quick = iter(zip(roots, [] if top is None else top.real.max(axis=1).tolist(),
                         strict=True))
        for k, ok in zip(idx, fast, strict=True):
            if ok and not suspect[k]:
                poles, max_re = next(quick)
                reports[k] = StabilityReport.of_poles(poles, max_re)
            else:
                reports[k] = nominal_stability(members.unique[k], G,
                                               poles=next(quick)[0] if ok else None)
    return members.family(reports)


def sampled_stability(members: _Members, Gd: DiscreteTransferFunction) -> FamilyStability:
    """The closed-loop stability in z of every ZOH member with ``Gd``
    (:func:`~hydroqft.qft.sampled.closed_loop_stability`): the polynomials
    ``A_G A_P + B_G B_P`` as :func:`~hydroqft.qft.sampled.characteristic_polynomial`
    forms them, each distinct member once, the roots in one eigenvalue call per shape."""
    suspect = members.suspects(Gd.poles(), Gd.zeros(), Z_CANCEL_RTOL)
    reports: list = [None] * len(members.unique)
    for idx, PB, PA in members.groups:
        n = max(Gd.order + PA.shape[1] - 1, 0)
        char = np.zeros((idx.size, n + 1))
        for x in (convolve_rows(PA, Gd.a, False), convolve_rows(PB, Gd.b, False)):
            width = min(x.shape[1], n + 1)
            char[:, :width] += x[:, :width]
        fast = _fast_rows(char)
        roots, top = companion_roots(char[fast]) if np.any(fast) else ([], None)
        quick = iter(zip(roots, [] if top is None else np.abs(top).max(axis=1).tolist(),
                         strict=True))
        for k, ok in zip(idx, fast, strict=True):
            if ok and not suspect[k]:
                poles, max_abs = next(quick)
                reports[k] = z_stability_report(poles, Gd.dt, max_abs=max_abs)
            else:
                reports[k] = closed_loop_stability(Gd, members.unique[k],
                                                   poles=next(quick)[0] if ok else None)
    return members.family(reports)


# ----------------------------------------------------------------------------- grids
def _user_grid(omega, top: float | None) -> np.ndarray:
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    if top is not None:
        if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0) \
                or np.any(w > top):
            raise HydroqftError(f"omega must be frequencies in (0, {top:.6g}] rad/s (up to "
                                "the Nyquist frequency)")
        return np.unique(w)
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise HydroqftError("omega must be a non-empty 1-D array of finite frequencies > 0")
    return w


def _with_ends(spec: Spec, grid: np.ndarray) -> np.ndarray:
    """``grid`` with the spec's finite ``w_lo``/``w_hi`` inside it added."""
    ends = [w for w in (spec.w_lo, spec.w_hi) if np.isfinite(w) and grid[0] <= w <= grid[-1]]
    return np.unique(np.concatenate([grid, ends])) if ends else grid


def _readonly(a):
    if isinstance(a, np.ndarray):
        a.setflags(write=False)
    return a


def _empty_check(name: str, spec: Spec, w: np.ndarray, lower, n_plants: int) -> SpecCheck:
    """The vacuous check of a spec with no frequency in range."""
    empty = np.zeros((0, n_plants))
    return SpecCheck(name=name, kind=spec.kind, satisfied=True, worst_margin_db=np.inf,
                     worst_frequency=np.nan, worst_plant=None, omega=w, magnitude=empty,
                     upper=np.zeros(0), lower=None if lower is None else np.zeros(0),
                     margin_db=empty, required_margin_db=spec.required_margin_db)


def _continuous_check(name: str, spec: Spec, loop: LoopResponse, upper: np.ndarray,
                      lower: np.ndarray | None, informative: np.ndarray) -> SpecCheck:
    """One spec's check of the continuous loop at ``loop.omega``."""
    w = loop.omega
    mag = np.abs(spec.closed_loop(loop))
    margin, side = spec.margin_db(mag, upper, lower)
    i, k = np.unravel_index(int(np.argmin(margin)), margin.shape)
    worst = float(margin[i, k])
    return SpecCheck(name, spec.kind, bool(worst >= 0.0), worst, float(w[i]), int(k), w, mag,
                     upper, lower, margin, side, required_margin_db=spec.required_margin_db,
                     frequency_margin_db=spec.margin_curve_db(mag, upper, lower),
                     informative=informative)


def _w_plane_tracking(spec: Spec) -> bool:
    """A tracking spec of a sampled design's w-plane problem (its ``Tl`` read at the true
    frequency, :class:`~hydroqft.qft.sampled.DewarpedWeight`): checked as the sampled
    loop checks it, ``Tl`` only where ``|Tl| >= TRACKING_FLOOR``.  Its prefilter in the
    w-plane falls to zero as ``nu -> inf`` (the Nyquist frequency), where ``Tl`` does not,
    so a grid that reaches there would otherwise find a lower bound no sampled loop meets
    and the sampled verdict does not check."""
    tl = getattr(spec, "Tl", None)
    return bool(spec.is_tracking and isinstance(tl, TransferFunction)
                and getattr(tl, "sample_rate", None) is not None)


@dataclass(frozen=True, eq=False)
class _Cell:
    """One spec on its grid: what its check needs besides ``G``/``F``."""

    name: str
    spec: Spec
    omega: np.ndarray
    grid: int                          # index of its grid in Verifier._grids
    upper: np.ndarray | None = None
    lower: np.ndarray | None = None
    informative: np.ndarray | None = None
    empty: SpecCheck | None = None
    w_plane: bool = False              # a sampled design's w-plane tracking: floored Tl


def _on_grid(spec: Spec, w: np.ndarray, default: PlantFamily | None) -> Spec:
    """``spec`` with its disturbance family (or ``default`` where it has none) replaced by
    that family's responses at ``w`` (a frequency-data family), where they are finite and
    non-zero (else as it is: the check raises as it did)."""
    p2 = spec.disturbance_plants()
    if p2 is None and default is not None and spec.kind == "input_disturbance":
        spec, p2 = dataclasses.replace(spec, disturbance_plant=default), default
    if not isinstance(p2, PlantFamily):
        return spec
    try:
        resp = p2.templates(w)
    except HydroqftError:
        return spec
    return spec.with_disturbance_plants(PlantFamily.from_frequency_data(w, resp.T))


# ----------------------------------------------------------------------------- verifier
class Verifier:
    """The specs of a family checked for many controllers: ``verify(G, F)``.

    Parameters
    ----------
    problem_or_family : DesignProblem, PlantFamily or sequence of TransferFunction
        A design problem (its family, specs, nominal plant and name; for a sampled loop
        also its delay and realizable band) or the plants.
    specs : sequence of Spec or None
        The specifications (default the design's; required with a family).
    omega : array_like or None, rad/s
        Frequencies; default, continuous: 400 log-spaced from 1e-3 to 1e3 rad/s
        (:func:`~hydroqft.qft.analysis.default_verification_grid`), sampled: 400 from
        1e-3 rad/s to 0.999 x the Nyquist frequency; each spec adds its finite
        ``w_lo``/``w_hi`` inside the default grid.  A given grid is used as it is (a
        sampled one sorted, and up to the Nyquist frequency).
    sample_rate : float or None, Hz
        ``None``: the continuous loop :func:`~hydroqft.qft.analysis.verify` checks (also
        for a sampled design); a rate: the sampled loop
        :func:`~hydroqft.qft.sampled.verify_sampled` checks.
    delay : float or None, s
        Computation delay of the sampled loop (default the design's, else 0).
    check_stability : bool
        Continuous loop: attach the family's closed-loop stability (transfer-function
        families only).

    Notes
    -----
    A continuous verifier of a design also records the nominal loop's stability, the
    design's name and the ``source`` (what :func:`~hydroqft.qft.design.analyze` reports);
    of a family it records neither nominal nor name (what
    :func:`~hydroqft.qft.analysis.verify` reports).
    """

    def __init__(self, problem_or_family, specs: Sequence | None = None, omega=None, *,
                 sample_rate: float | None = None, delay: float | None = None,
                 check_stability: bool = True):
        x = problem_or_family
        # a design problem is what has a family and specs (no import of it here: the
        # problem's own verification calls this module)
        problem = x if hasattr(x, "family") and hasattr(x, "specs") else None
        if problem is not None:
            family, specs = problem.family, problem.specs if specs is None else specs
        else:
            family = x if isinstance(x, PlantFamily) else \
                PlantFamily.from_transfer_functions(family_transfer_functions(x))
        self.problem, self.family = problem, family
        self.specs = tuple(() if specs is None else specs)
        if not self.specs:
            raise HydroqftError("no specifications given; pass at least one spec")
        if delay is None:
            delay = problem.delay if problem is not None and sample_rate is not None else 0.0
        self.sample_rate, self.delay = check_loop(sample_rate, delay)
        self.check_stability = bool(check_stability)
        self.user_grid = omega is not None
        self.unavailable: str | None = None
        self.members: _Members | None = None
        self.nominal = None
        self.band: float | None = None
        self.notes: list[str] = []
        self.intersample_db, self.intersample_frequency = 0.0, math.nan
        #: the lattice of the grid and the range (rad/s) and lattice indices every
        #: controller's grid starts from (``None``: a given grid, used as it is)
        self.lattice: Lattice | None = None
        self._base_range: tuple[float, float] | None = None
        self._base_key: tuple[int, int] | None = None
        self._respond, self._n_plants, self._default_p2 = None, 0, None
        self._plant_max: dict[float, float] = {}
        self._cache: dict = {}
        if self.sample_rate is None:
            self._continuous(omega)
        else:
            self._sampled(omega)

    # ---------------------------------------------------------------- set-up
    @property
    def sampled(self) -> bool:
        """Whether this verifier checks the sampled loop."""
        return self.sample_rate is not None

    @property
    def name(self) -> str | None:
        """The design's name (``None`` for a family)."""
        return None if self.problem is None else self.problem.name

    def _add(self, grids: list, cells: list, name: str, spec: Spec, w_all: np.ndarray,
             respond, n_plants: int, default_p2: PlantFamily | None = None) -> None:
        """Cache one spec: its grid (shared with specs on the same one), the members'
        responses there (``respond(w)``), its weights."""
        sel = spec.active(w_all)
        w = w_all[sel]
        lower = spec.lower_weight(w_all, sel)
        if w.size == 0:
            cells.append(_Cell(name, spec, w, -1,
                               empty=_empty_check(name, spec, w, lower, n_plants)))
            return
        key = next((g for g, (wg, _) in enumerate(grids)
                    if wg.shape == w.shape and np.array_equal(wg, w)), None)
        if key is None:
            key = len(grids)
            grids.append((_readonly(w), _readonly(respond(w))))
        w = grids[key][0]
        cells.append(_Cell(name, _on_grid(spec, w, default_p2), w, key,
                           _readonly(spec.weight(w_all, sel)), _readonly(lower),
                           _readonly(spec.informative(w_all, sel)),
                           w_plane=_w_plane_tracking(spec)))

    def _build(self, grid: np.ndarray) -> tuple[list, list]:
        """The grids and cells of every spec on ``grid`` (each spec's ends added)."""
        grids: list = []
        cells: list = []
        for spec, name in zip(self.specs, spec_names(self.specs), strict=True):
            w_all = grid if self.user_grid else _with_ends(spec, grid)
            self._add(grids, cells, name, spec, w_all, self._respond, self._n_plants,
                      self._default_p2)
        return grids, cells

    def _prepared(self, key: tuple[int, int] | None) -> tuple[list, list]:
        """The grids and cells of the lattice range ``key`` (built once, a few kept)."""
        if key not in self._cache:
            if len(self._cache) >= 4:
                self._cache.pop(next(k for k in self._cache if k != self._base_key))
            grid = self.grid if key is None else self.lattice.points(*key)
            self._cache[key] = self._build(grid)
        return self._cache[key]

    def _range_key(self, G: TransferFunction, F: TransferFunction | None
                   ) -> tuple[int, int] | None:
        """The lattice range the loop with ``G``/``F`` needs (module
        :mod:`~hydroqft.qft.verify_grid`), in whole decades; ``None`` on a given grid."""
        if self._base_key is None:
            return None
        lo, hi = spec_range((), corner_magnitudes([G] if F is None else [G, F]),
                            *self._base_range)
        if not self.sampled:
            hi = loop_top(self._plant_max, G, hi)
        lo, hi = decades_out(lo, hi)
        k_lo = min(self.lattice.below(lo), self._base_key[0])
        if self.sampled:
            return k_lo, self._base_key[1]
        return k_lo, max(self.lattice.above(hi), self._base_key[1])

    def _extended(self, checks: Sequence[SpecCheck], key: tuple[int, int] | None
                  ) -> tuple[int, int] | None:
        """``key`` with an end moved two decades out where a spec's worst margin sits at
        that end of the grid, still falls there (by more than :data:`END_FALL_DB` over
        the last decade) and is not yet negative; ``key`` itself when none does.  Beyond
        the grid a margin is a straight line in ``log omega``
        (:mod:`~hydroqft.qft.verify_grid`): one that is negative and falls there falls
        without limit, so the spec fails (its required margin too) and looking further
        would only move the number.  The sampled loop's top (the Nyquist frequency) never moves."""
        if key is None:
            return None
        lat = self.lattice
        decade = max(1, round(1.0 / lat.step))
        w_lo, w_hi = lat.at(key[0]), lat.at(key[1])
        move_lo = move_hi = False
        for c in checks:
            if c.omega.size <= decade or not np.isfinite(c.worst_margin_db):
                continue
            m = np.min(c.margin_db, axis=1)
            i = int(np.argmin(m))
            if m[i] < 0.0:
                continue
            if i == m.size - 1 and c.omega[-1] >= w_hi and not self.sampled:
                move_hi |= bool(m[-1 - decade] - m[-1] > END_FALL_DB)
            if i == 0 and c.omega[0] <= w_lo:
                move_lo |= bool(m[decade] - m[0] > END_FALL_DB)
        k_lo = min(key[0], max(lat.index(W_FLOOR, up=True), key[0] - 2 * decade)) \
            if move_lo else key[0]
        k_hi = max(key[1], min(lat.index(W_CEIL, up=False), key[1] + 2 * decade)) \
            if move_hi else key[1]
        return k_lo, k_hi

    def _ranged(self, lattice: Lattice, tfs: list | None, top: bool) -> None:
        """Set the lattice and the range every controller's grid starts from: past the
        corners of the members and of the specs' rational functions, over every spec's
        own range, in whole decades (``top`` False: the top stays the base grid's);
        continuous, also ``max_k |P_k|`` at the decade points above it."""
        if self.user_grid or tfs is None:
            return
        spec_tfs = [tf for s in self.specs for tf in spec_transfer_functions(s)]
        lo, hi = spec_range(self.specs, corner_magnitudes([*tfs, *spec_tfs]),
                            lattice.lo, lattice.hi)
        self.lattice = lattice
        self._base_range = (lo, hi if top else lattice.hi)
        lo, hi = decades_out(lo, hi)
        self._base_key = (lattice.below(lo), lattice.above(hi) if top else lattice.n - 1)
        if top:
            w = probe_frequencies(self._base_range[1])
            self._plant_max = dict(zip(w.tolist(), np.max(np.abs(self._respond(w)),
                                                          axis=1).tolist(), strict=True))

    def _continuous(self, omega) -> None:
        # a given grid is used as it is; the default one sorted
        grid = np.unique(default_verification_grid()) if omega is None else \
            _user_grid(omega, None)
        self.grid = grid
        for spec in self.specs:
            if not isinstance(spec, Spec):
                raise HydroqftError(f"unsupported spec type {type(spec).__name__}; a spec "
                                    "derives from hydroqft.qft.specs.Spec")
            if spec.frequency_aligned and not self.user_grid:
                raise HydroqftError(f"{spec.kind} has a weight array over frequency; pass "
                                    "omega= with one frequency per value to verify it")
        tfs = family_transfer_functions(self.family)
        self._respond, self._n_plants = self.family.templates, len(self.family)
        self._ranged(Lattice(float(grid[0]), float(grid[-1]), grid.size), tfs, top=True)
        self._prepared(self._base_key)
        self.members = None if not self.check_stability or tfs is None else \
            _Members(tfs, continuous=True)
        self.nominal = None if self.problem is None else self.problem.nominal

    def _sampled(self, omega) -> None:
        fs = self.sample_rate
        T, wn = 1.0 / fs, nyquist_frequency(fs)
        self.band = None if self.problem is None else realizable_band(self.problem, fs)
        grid = np.geomspace(1e-3, GRID_TOP * wn, GRID_POINTS) if omega is None else \
            _user_grid(omega, wn)
        self.grid = grid
        try:
            tfs = member_transfer_functions(self.family)
        except HydroqftError as exc:
            self.unavailable = str(exc)           # raised by verify(), after G/F
            return
        discrete: dict[int, DiscreteTransferFunction] = {}

        def disc(P: TransferFunction) -> DiscreteTransferFunction:
            if id(P) not in discrete:
                discrete[id(P)] = discretize(P, fs, "zoh", delay=self.delay)
            return discrete[id(P)]

        pds = [disc(P) for P in tfs]
        self.members = _Members(pds, continuous=False)

        def respond(w: np.ndarray) -> np.ndarray:
            unique = [Pd.freqresp(w) for Pd in self.members.unique]
            return np.column_stack([unique[i] for i in self.members.index])

        self._respond, self._n_plants = respond, len(pds)
        self._default_p2 = PlantFamily.from_transfer_functions(tfs)
        self._ranged(Lattice(1e-3, GRID_TOP * wn, GRID_POINTS), tfs, top=False)
        self._prepared(self._base_key)
        nominal = self.family.nominal_plant if self.problem is None else self.problem.nominal
        self.nominal = disc(nominal)
        h = np.abs((1.0 - np.exp(-1j * grid * T)) / (1j * grid * T))
        ratio = np.column_stack([np.abs(P.freqresp(grid)) * h / np.abs(Pd.freqresp(grid))
                                 for P, Pd in zip(tfs, pds, strict=True)])
        if self.band is not None:
            ratio = np.where((grid <= self.band)[:, None], ratio, 0.0)
        i = int(np.argmax(np.max(ratio, axis=1)))
        self.intersample_db = float(20.0 * np.log10(np.max(ratio[i])))
        self.intersample_frequency = float(grid[i])
        if any(s.is_tracking for s in self.specs):
            self.notes.append(f"tracking: the lower bound Tl is checked where |Tl| >= "
                              f"{20 * math.log10(TRACKING_FLOOR):g} dB (a Tustin prefilter "
                              "is zero at the Nyquist frequency)")
        top = max((s.w_hi for s in self.specs), default=0.0)
        if top > wn:
            self.notes.append(f"specs reach {top:g} rad/s: checked up to the Nyquist "
                              f"frequency {wn:.4g} rad/s of the {fs:g} Hz loop")

    # ---------------------------------------------------------------- checks
    def _checks(self, prepared: tuple[list, list], controller, prefilter, check
                ) -> tuple[SpecCheck, ...]:
        """Every spec's check, one :class:`LoopResponse` per grid (``controller(w)``,
        ``prefilter(w)`` the controller's and prefilter's responses there)."""
        grids, cells = prepared
        loops: dict[int, LoopResponse] = {}
        out = []
        for c in cells:
            if c.empty is not None:
                out.append(c.empty)
                continue
            if c.grid not in loops:
                w, plants = grids[c.grid]
                loops[c.grid] = LoopResponse(w, plants, controller(w), prefilter(w))
            out.append((sampled_check if c.w_plane else check)(
                c.name, c.spec, loops[c.grid], c.upper, c.lower, c.informative))
        return tuple(out)

    def _looked(self, G: TransferFunction, F: TransferFunction | None, controller,
                prefilter, check) -> tuple[SpecCheck, ...]:
        """The checks on the grid the loop with ``G``/``F`` needs, its ends moved out
        while a spec's worst margin still falls at one (at most three times)."""
        key = self._range_key(G, F)
        checks = self._checks(self._prepared(key), controller, prefilter, check)
        for _ in range(3):
            new = self._extended(checks, key)
            if new == key:
                break
            key = new
            checks = self._checks(self._prepared(key), controller, prefilter, check)
        return checks

    def stability(self, G: TransferFunction) -> FamilyStability | None:
        """The family's closed-loop stability with ``G`` (``None`` without transfer
        functions, or when not checked).

        Parameters
        ----------
        G : TransferFunction
            The controller (a sampled verifier checks its Tustin implementation, poles
            in z).

        Returns
        -------
        FamilyStability or None
            One :class:`~hydroqft.qft.analysis.StabilityReport` per member.
        """
        if self.members is None:
            return None
        if self.sampled:
            return sampled_stability(self.members, implementation(G, self.sample_rate,
                                                                  what="controller"))
        return continuous_stability(self.members, as_transfer_function(G, "G"))

    def verify(self, G: TransferFunction, F: TransferFunction | None = None, *,
               source: str | None = None) -> VerificationResult:
        """The specs checked with controller ``G`` and prefilter ``F``.

        Parameters
        ----------
        G : TransferFunction
            The controller.
        F : TransferFunction or None
            The prefilter (``None``: 1).
        source : str or None
            Where ``G``/``F`` come from (recorded in the result).

        Returns
        -------
        VerificationResult
            Continuous: :func:`~hydroqft.qft.analysis.verify`'s result (with ``nominal``
            and ``design`` for a design); sampled: a
            :class:`~hydroqft.qft.sampled.SampledVerification`.

        Raises
        ------
        HydroqftError
            Sampled: a pole of ``G``/``F`` at or above the Nyquist frequency, or a family
            without transfer functions.
        """
        G = as_transfer_function(G, "G")
        F = None if F is None else as_transfer_function(F, "F")
        if self.sampled:
            return self._verify_sampled(G, F, source)
        one = TransferFunction([1.0], [1.0]) if F is None else F
        checks = self._looked(G, F, G.freqresp, one.freqresp, _continuous_check)
        stab = None if self.members is None else continuous_stability(self.members, G)
        nominal = None if self.nominal is None else nominal_stability(self.nominal, G)
        return VerificationResult(checks, stab, controller=G, prefilter=F, nominal=nominal,
                                  design=self.name, source=source)

    def _verify_sampled(self, G: TransferFunction, F: TransferFunction | None,
                        source: str | None) -> SampledVerification:
        fs = self.sample_rate
        Gd = implementation(G, fs, what="controller")
        Fd = None if F is None else implementation(F, fs, what="prefilter")
        if self.unavailable is not None:
            raise HydroqftError(self.unavailable)
        res = tracking_resolution_db(Fd)
        checks = self._looked(G, F, Gd.freqresp,
                              (lambda w: None) if Fd is None else Fd.freqresp,
                              functools.partial(sampled_check, resolution_db=res))
        notes = corner_notes(G, self.band, "controller")
        resolved = [f"{c.name}: outside the band by {-c.worst_margin_db:.2g} dB at "
                    f"{c.worst_frequency:.3g} rad/s, within the realized prefilter's "
                    f"resolution {res:.2g} dB there (its coefficients fix its DC gain no "
                    "closer): counted as met" for c in checks
                    if c.satisfied and c.worst_margin_db < 0.0]
        return SampledVerification(
            checks, sampled_stability(self.members, Gd), controller=G, prefilter=F,
            nominal=closed_loop_stability(Gd, self.nominal), design=self.name, source=source,
            sample_rate=fs, delay=self.delay, controller_d=Gd, prefilter_d=Fd, band=self.band,
            notes=tuple(notes + resolved + self.notes), in_band=not notes,
            intersample_db=self.intersample_db,
            intersample_frequency=self.intersample_frequency)
