"""The refinement behind :func:`~hydroqft.qft.design.design`, for a continuous problem.

Bounds -> loop shaping -> prefilter fit -> dense-grid verification, round after round
(see :func:`~hydroqft.qft.design.design` for what each round adds).  How the rounds
proceed is one small frozen object, :class:`RefinementSettings` (the pattern of
diffrax's step-size controllers): its defaults are the values the design has always
used; :func:`refine` runs the rounds for a :class:`~hydroqft.qft.problem.DesignProblem`
without a sample rate, and :func:`hydroqft.qft.sampled.design_sampled` calls it on the
w-plane problem of a sampled one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import VerificationResult, default_verification_grid
from hydroqft.qft.bounds import BoundSet, compute_bounds
from hydroqft.qft.loopshaping import DirectChecks, LoopShapingResult, shape_loop
from hydroqft.qft.prefilter import (
    STRUCTURES,
    PrefilterBand,
    PrefilterFit,
    fit_prefilter,
    prefilter_band,
)
from hydroqft.qft.problem import DesignProblem
from hydroqft.qft.result import DesignResult, DesignRound, Infeasibility, OptimizerInfo
from hydroqft.qft.templates import PlantFamily

__all__ = ["RefinementSettings", "refine", "reuse_bounds"]


@dataclass(frozen=True)
class RefinementSettings:
    """How :func:`~hydroqft.qft.design.design` refines a design (the defaults are its own).

    Parameters
    ----------
    refine_rounds : int
        Most refinement rounds after the first (template refinements and the fall-back
        to the specs as given come on top).
    seed, maxiter : int or None
        Seed and iterations of the loop shaper's global search (``None``: the problem's).
    tracking_slack_step_db : float, dB
        Step by which the tracking band is narrowed per round when no prefilter fits.
    tracking_safety_db : float, dB
        Tracking spread left unused from the start (``Tracking.slack_db``, bounds only;
        at most half the allowed spread): room for the prefilter between grid points.
    research_db : float, dB
        A polished loop costlier than the best one so far by more than this is searched
        for again globally (seeded with it) after checks were added.
    template_gap_db : float, dB
        A spec's worst margin that drops by more than this from the template to the
        twice denser one shows the template too sparse (the design continues on the
        denser one).
    max_adequacy_plants : int
        Most plants of the denser template a result is verified on; a grid family of
        more plants is designed on about half its points per axis
        (:meth:`~hydroqft.qft.templates.PlantFamily.coarsened`) and verified on itself.
    max_template_refinements : int
        Most template refinements (``n -> 2n - 1`` per axis).
    prefilter_fallback : tuple of str
        Prefilter structures (keys of ``STRUCTURES``) tried after the problem's own,
        simplest first.
    prefilter_band_points : int
        Points of the log grid (1e-3 .. 1e3 rad/s) on which the prefilter band is fitted.
    """

    refine_rounds: int = 5
    seed: int | None = None
    maxiter: int | None = None
    tracking_slack_step_db: float = 0.25
    tracking_safety_db: float = 0.05
    research_db: float = 0.1
    template_gap_db: float = 0.02
    max_adequacy_plants: int = 5000
    max_template_refinements: int = 3
    prefilter_fallback: tuple[str, ...] = ("2 real poles", "1 zero 2 poles", "3 real poles",
                                           "1 zero 3 poles", "complex poles",
                                           "1 pole complex poles")
    prefilter_band_points: int = 800

    def __post_init__(self) -> None:
        counts = {"refine_rounds": 0, "max_adequacy_plants": 1,
                  "max_template_refinements": 0, "prefilter_band_points": 2}
        for name, low in counts.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise HydroqftError(f"RefinementSettings.{name} must be an integer >= {low}, "
                                    f"got {v!r}")
        for name in ("seed", "maxiter"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer))
                                  or v < (1 if name == "maxiter" else 0)):
                raise HydroqftError(f"RefinementSettings.{name} must be None or an integer "
                                    f">= {1 if name == 'maxiter' else 0}, got {v!r}")
        for name in ("tracking_slack_step_db", "tracking_safety_db", "research_db",
                     "template_gap_db"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) \
                    or not (np.isfinite(v) and v >= 0):
                raise HydroqftError(f"RefinementSettings.{name} must be a finite number "
                                    f">= 0 (dB), got {v!r}")
        object.__setattr__(self, "prefilter_fallback", tuple(self.prefilter_fallback))
        unknown = [s for s in self.prefilter_fallback if s not in STRUCTURES]
        if unknown:
            raise HydroqftError(f"RefinementSettings.prefilter_fallback: unknown prefilter "
                                f"structure {unknown[0]!r}; use keys of {list(STRUCTURES)}")


# ----------------------------------------------------------------- bounds reuse
#: the bounds of the :func:`reuse_bounds` block in force (``None``: none is)
_MEMO: OrderedDict | None = None
_MEMO_SIZE = 8


def _fingerprint(obj, w: np.ndarray, h) -> bool:
    """Feed what ``obj`` contributes to bounds at ``w`` into the hash ``h`` (False: an
    object this does not know, so no reuse)."""
    if obj is None or isinstance(obj, (bool, int, float, str)):
        h.update(repr(obj).encode())
    elif isinstance(obj, np.ndarray):
        h.update(np.ascontiguousarray(obj).tobytes())
    elif isinstance(obj, (tuple, list)):
        h.update(b"(")
        return all(_fingerprint(x, w, h) for x in obj)
    elif isinstance(obj, TransferFunction):
        h.update(type(obj).__name__.encode())
        h.update(np.ascontiguousarray(obj.freqresp(w)).tobytes())
    elif isinstance(obj, PlantFamily):
        h.update(np.ascontiguousarray(obj.templates(w)).tobytes())
        h.update(np.ascontiguousarray(obj.nominal_response(w)).tobytes())
    elif dataclasses.is_dataclass(obj):
        h.update(type(obj).__qualname__.encode())
        return all(_fingerprint(getattr(obj, f.name), w, h) for f in dataclasses.fields(obj))
    else:
        return False
    return True


def _bounds(family: PlantFamily, specs: list, w: np.ndarray) -> BoundSet:
    """:func:`compute_bounds`, reused inside :func:`reuse_bounds` when a family with the
    same responses at ``w`` and equal specs had them computed."""
    if _MEMO is None:
        return compute_bounds(family, specs, w)
    h = hashlib.sha256(np.ascontiguousarray(w, dtype=float).tobytes())
    key = h.hexdigest() if _fingerprint([family, list(specs)], w, h) else None
    if key is not None and key in _MEMO:
        _MEMO.move_to_end(key)
        return _MEMO[key]
    out = compute_bounds(family, specs, w)
    if key is not None:
        _MEMO[key] = out
        while len(_MEMO) > _MEMO_SIZE:
            _MEMO.popitem(last=False)
    return out


@contextlib.contextmanager
def reuse_bounds() -> Iterator[None]:
    """Inside the block, :func:`refine` (so :func:`~hydroqft.qft.design.design`) reuses
    bounds across designs of one family, specs and frequencies (e.g. other controller
    structures at one sample rate): the bounds do not depend on the controller.

    Two problems share bounds when the members' and the nominal's responses, every
    spec's fields (weights and disturbance paths by their responses) and the bound
    frequencies are equal bit for bit, so a reused bound is the one
    :func:`~hydroqft.qft.bounds.compute_bounds` would return.  The last 8 are kept;
    nested blocks share the outer one's.

    Yields
    ------
    None
    """
    global _MEMO
    if _MEMO is not None:
        yield
        return
    _MEMO = OrderedDict()
    try:
        yield
    finally:
        _MEMO = None


# --------------------------------------------------------------------------- helpers
def _tightened(specs, slack_db: float):
    """Tracking specs whose bounds ask for ``slack_db`` less spread (see ``Tracking``)."""
    if slack_db <= 0:
        return list(specs)
    return [s.with_tracking_slack(slack_db) for s in specs]


def _local_minima(w: np.ndarray, m: np.ndarray, below: float = 0.0,
                  limit: int = 4) -> list[float]:
    """Up to ``limit`` frequencies of the deepest local minima of ``m`` below ``below``."""
    idx = [i for i in range(m.size) if m[i] < below
           and (i == 0 or m[i] <= m[i - 1]) and (i == m.size - 1 or m[i] <= m[i + 1])]
    idx.sort(key=lambda i: m[i])
    return [float(w[i]) for i in idx[:limit]]


def _denser(family: PlantFamily, max_plants: int) -> PlantFamily | None:
    """The twice denser template of a grid family (``None``: none, or too many plants)."""
    counts = family.grid_counts
    if counts is None or int(np.prod([2 * k - 1 if k > 1 else 1 for k in counts.values()])
                             ) > max_plants:
        return None
    return family.refined()


def _gap(sparse: VerificationResult, dense: VerificationResult) -> float:
    """dB: most a spec's worst margin drops from a template to its denser one, over the
    specs short of their required margin on the denser one (0 when none is)."""
    gaps = [a.worst_margin_db - b.worst_margin_db
            for a, b in zip(sparse.checks, dense.checks, strict=True)
            if b.worst_margin_db < b.required_margin_db and np.isfinite(a.worst_margin_db)
            and np.isfinite(b.worst_margin_db)]
    return max(gaps, default=0.0)


def _target(v: VerificationResult, tightened: bool) -> bool:
    """What a round aims at: every required margin with tightened bounds, else the specs."""
    return bool(v.margins_met if tightened else v.ok)


def _shortfalls(v: VerificationResult, checks=None) -> np.ndarray:
    """rad/s: the deepest local minima of each met spec's margin below its required one
    (over the frequencies where the margin is informative)."""
    add: list[float] = []
    for c in v.checks if checks is None else checks:
        if not c.margin_met or c.required_met:
            continue
        m = c.worst_plant_margin_db if c.frequency_margin_db is None else c.frequency_margin_db
        inf = np.ones(c.omega.size, bool) if c.informative is None else c.informative
        add.extend(_local_minima(c.omega[inf], m[inf], c.required_margin_db))
    return np.asarray(add, dtype=float)


def _short_band(v: VerificationResult) -> np.ndarray:
    """rad/s: every other verification frequency where a spec met short of its required
    margin is informative, the deepest shortfalls included (exact checks for them)."""
    short = [c for c in v.checks if c.margin_met and not c.required_met]
    w = [c.omega if c.informative is None else c.omega[c.informative] for c in short]
    if not w:
        return np.empty(0)
    grid = np.unique(np.concatenate(w))
    return np.unique(np.concatenate([grid[::2], _shortfalls(v, short)]))


def _density(family: PlantFamily | None) -> dict | None:
    return None if family is None else {"n_plants": len(family),
                                        "n_per_axis": family.grid_counts}


def _quality(res: VerificationResult) -> tuple[bool, bool, float]:
    """How good a round's verdict is: specs met, margins met, then the margin kept."""
    hard = min((c.worst_margin_db for c in res.checks), default=np.inf)
    soft = min((c.informative_margin_db - c.required_margin_db for c in res.checks),
               default=np.inf)
    return (bool(res.ok), bool(res.margins_met), float(soft if res.ok else hard))


def _bound_frequencies(d: DesignProblem) -> np.ndarray:
    """rad/s: the design and extra frequencies, and the dense geometric grid if any."""
    w_dense = np.empty(0)
    if d.dense_ratio > 0:
        wmax = float(d.omega.max())
        n = int(np.ceil(np.log(1000.0) / np.log(d.dense_ratio))) + 1
        w_dense = np.geomspace(wmax / 100.0, 10.0 * wmax, n)
    return np.unique(np.concatenate([d.omega, d.extra_omega, w_dense]))


def _fit_prefilter(d: DesignProblem, G: TransferFunction, w_band: np.ndarray,
                   family: PlantFamily, fallback: tuple[str, ...]):
    """The prefilter band of ``G`` over ``family`` and the first structure that fits it
    (the problem's, then ``fallback``), else the best fit found."""
    w_band = w_band[d.tracking.active(w_band)]      # the band exists where tracking applies
    band = prefilter_band(family, G, d.tracking.Tu, d.tracking.Tl, w_band)
    order = [d.prefilter_structure] + [s for s in fallback if s != d.prefilter_structure]
    corners = None
    if d.structure.upper_frequency is not None:
        # a sampled controller's band holds the prefilter's corners too (it runs at fs)
        corners = (float(w_band.min()) / 10.0,
                   min(float(w_band.max()) * 10.0, d.structure.corner_limits(d.omega)[1]))
    best = None
    for st in order:
        fit = fit_prefilter(band, structure=st, corner_range=corners)
        if fit.feasible:
            return band, fit
        if best is None or fit.worst_margin_db > best.worst_margin_db:
            best = fit
    return band, best


class _Best(NamedTuple):
    """The best round so far: its quality, loop, verdict, fit, bounds and templates."""

    quality: tuple
    shaped: LoopShapingResult
    verdict: VerificationResult
    fit: PrefilterFit | None
    bounds: BoundSet
    family: PlantFamily
    verified_on: PlantFamily


#: what a round tells the loop: stop, go on, or go on with one more round allowed
_STOP, _NEXT, _EXTRA = "stop", "next", "extra"


# --------------------------------------------------------------------------- the rounds
class _Refinement:
    """The state of one :func:`refine` run (every field is what a round changes)."""

    def __init__(self, d: DesignProblem, settings: RefinementSettings) -> None:
        s = settings
        self.d, self.s = d, s
        self.seed = d.seed if s.seed is None else s.seed
        self.maxiter = d.maxiter if s.maxiter is None else s.maxiter
        self.w_bounds = _bound_frequencies(d)
        self.given = [sp if lo is None else dataclasses.replace(sp, w_lo=max(sp.w_lo, lo))
                      for sp, lo in zip(d.specs, d.bounds_w_lo, strict=True)]
        self.specs0 = [sp.tightened() for sp in self.given]
        self.tightened = any(sp.required_margin_db > 0 for sp in self.given)
        self.w_band = default_verification_grid(s.prefilter_band_points)
        self.slack = max(s.tracking_safety_db, 0.0 if d.tracking is None
                         else d.tracking.required_margin_db)
        self.tight = _tightened(self.specs0, self.slack)  # exact checks keeping the margins
        self.margin_polish = False  # this round polishes a loop against the required margins
        self.fam = d.family
        self.denser = _denser(self.fam, s.max_adequacy_plants)
        # a grid too large for a denser adequacy template is designed on about half its
        # points per axis and every round verified on the family itself (the verdict),
        # continued on it where the half grid proves too sparse
        half = d.family.coarsened() if len(d.family) > s.max_adequacy_plants else None
        self.coarse = half is not None
        if half is not None:
            self.fam, self.denser = half, d.family
        self.refinements = 0
        self.x0 = None
        self.rounds: list[DesignRound] = []
        self.w_direct = np.empty(0)
        self.F_direct = None
        self.bounds = None
        self.best: _Best | None = None
        self.used = 0               # refinement rounds spent on frequencies and slack

    def total_rounds(self) -> int:
        """Rounds the loop may run (refinement, template refinements, the fall-back)."""
        s = self.s
        return (s.refine_rounds + 1 + (s.max_template_refinements if self.denser is not None
                                       else 0) + int(self.tightened))

    def shape(self) -> LoopShapingResult:
        """This round's loop: bounds (recomputed when the template or slack changed), exact
        checks, a polish of the last optimum or a global search."""
        d = self.d
        specs_r = _tightened(self.specs0, self.slack)
        if self.bounds is None or self.rounds[-1].tracking_slack_db != self.slack:
            self.bounds = _bounds(self.fam, specs_r, self.w_bounds)
        direct = None
        if self.w_direct.size:
            direct = DirectChecks(self.fam, self.tight if self.margin_polish else specs_r,
                                  self.w_direct, F=self.F_direct)
        kw = dict(seed=self.seed, maxiter=self.maxiter, direct=direct,
                  upper_frequency=d.structure.upper(d.omega))
        x0 = self.x0
        # tightened bounds one global search cannot meet: fall back rather than restart
        shaped = shape_loop(self.bounds, d.nominal, d.structure, x0=x0,
                            polish_only=x0 is not None,
                            restarts=0 if self.tightened and x0 is None else 2, **kw)
        if x0 is not None and not self.margin_polish and (
                not shaped.feasible
                or shaped.hf_gain_db > self.best.shaped.hf_gain_db + self.s.research_db):
            # the polished optimum misses the bounds once checks were added, or costs more
            # than the last one: a global search seeded with it, and the cheaper controller
            # meeting the bounds
            again = shape_loop(self.bounds, d.nominal, d.structure, x0=x0, **kw)
            if (again.feasible, -again.cost) > (shaped.feasible, -shaped.cost):
                shaped = again
        return shaped

    def advance(self, shaped: LoopShapingResult, res: VerificationResult,
                on_denser: VerificationResult | None, verdict: VerificationResult,
                band: PrefilterBand | None, F: TransferFunction | None) -> str:
        """What the round's verdict asks for next (:data:`_STOP`, :data:`_NEXT` or
        :data:`_EXTRA`), with the state changed for the next round."""
        if _target(verdict, self.tightened):
            return _STOP
        if on_denser is not None and self._template_too_sparse(res, on_denser):
            # met on its template, not on the twice denser one, or that one finds a margin
            # the template does not see: the template is too sparse
            if self.refinements == self.s.max_template_refinements:
                return _STOP
            self.fam, self.bounds = self.denser, None
            self.denser = _denser(self.denser, self.s.max_adequacy_plants)
            self.refinements += 1
            self.x0 = shaped.x
            return _EXTRA
        if not shaped.feasible and self.F_direct is None and self.tightened:
            self._fall_back(shaped, verdict)
            return _EXTRA
        self.margin_polish = False
        if self.used == self.s.refine_rounds:
            return _STOP
        self.used += 1
        if not shaped.feasible:
            if self.F_direct is None:
                return _STOP  # the bounds themselves cannot be met: more frequencies won't help
            # the loop cannot follow that fixed prefilter: back to spread checks + slack
            self.F_direct = None
            self.slack += self.s.tracking_slack_step_db
            self.x0 = self.best.shaped.x
            return _NEXT
        new = np.setdiff1d(np.asarray(self._checks_to_add(verdict, band, F), dtype=float),
                           self.w_direct)
        if new.size == 0 and self.rounds[-1].tracking_slack_db == self.slack:
            return _STOP
        self.w_direct = np.unique(np.concatenate([self.w_direct, new]))
        self.x0 = shaped.x
        return _NEXT

    def _template_too_sparse(self, res: VerificationResult,
                             on_denser: VerificationResult) -> bool:
        tightened = self.tightened
        return ((_target(res, tightened) and not _target(on_denser, tightened))
                or (res.ok and not on_denser.ok)
                or _gap(res, on_denser) > self.s.template_gap_db)

    def _fall_back(self, shaped: LoopShapingResult, verdict: VerificationResult) -> None:
        """No loop meets the bounds tightened by the required margins everywhere (the
        bounds are interpolated between phases, off by a few hundredths of a dB, and err
        either way): bounds from the specs as given, the required margins kept as exact
        checks where this loop falls short of them."""
        self.specs0, self.tightened = self.given, False
        self.slack, self.bounds, self.x0 = self.s.tracking_safety_db, None, None
        if verdict.ok:          # a polish of this loop against them
            self.w_direct = np.unique(np.concatenate([self.w_direct, _short_band(verdict)]))
            self.x0, self.margin_polish = shaped.x, True

    def _checks_to_add(self, verdict: VerificationResult, band: PrefilterBand | None,
                       F: TransferFunction | None) -> list[float]:
        """rad/s: exact-check frequencies where the round's verdict falls short (and, when
        no prefilter fits the band's shape, the prefilter fixed and the slack widened)."""
        add: list[float] = []
        for spec, c in zip(self.d.specs, verdict.checks, strict=True):
            if c.required_met or (c.satisfied and not self.tightened):
                continue
            if c.margin_met:            # met, short of its required margin
                add.extend(_shortfalls(verdict, [c]))
            elif spec.is_tracking and band is not None:
                bad = band.infeasible_frequencies
                if bad.size:        # the loop lets the closed loops spread too much there
                    add.extend(float(w) for w in bad[np.argsort(band.width_db[~band.feasible])]
                               [:4])
                else:               # no prefilter of the structures fits the band's shape:
                    self.F_direct = F   # let the loop adapt its shape to the best F found
                    add.extend(_local_minima(c.omega, c.worst_plant_margin_db))
                    if self.used >= 3:
                        self.slack += self.s.tracking_slack_step_db
            else:
                add.extend(_local_minima(c.omega, c.worst_plant_margin_db))
        return add

    def result(self) -> DesignResult:
        """The best round as a :class:`~hydroqft.qft.result.DesignResult`."""
        best = self.best
        fam, vfam, res = best.family, best.verified_on, best.verdict
        adequacy = {"refinable": self.d.family.grid_counts is not None,
                    "designed_on": _density(fam), "verified_on": _density(vfam),
                    "refinements": self.refinements,
                    "adequate": bool(vfam is not fam and res.ok)}
        return DesignResult(problem=self.d, verification=res, bounds=best.bounds,
                            optimizer=OptimizerInfo(loop=best.shaped, prefilter_fit=best.fit,
                                                    rounds=tuple(self.rounds)),
                            infeasibility=Infeasibility.of(best.shaped, best.bounds,
                                                           best.fit, res),
                            adequacy=adequacy)


def refine(problem: DesignProblem, settings: RefinementSettings | None = None, *,
           progress: bool = False) -> DesignResult:
    """The rounds of :func:`~hydroqft.qft.design.design` for a continuous problem.

    Parameters
    ----------
    problem : DesignProblem
        The design problem (its sample rate is not looked at: a sampled problem is
        designed on its w-plane problem by :func:`hydroqft.qft.sampled.design_sampled`).
    settings : RefinementSettings, optional
        How the rounds proceed (default: :class:`RefinementSettings` ()).
    progress : bool
        Report the rounds on stderr (:func:`hydroqft.progress.progress_bar`).

    Returns
    -------
    DesignResult
        The best round's loop, prefilter, bounds and verdict, and every round.
    """
    from hydroqft.progress import progress_bar

    d = problem
    r = _Refinement(d, RefinementSettings() if settings is None else settings)
    bar = progress_bar(total=r.s.refine_rounds + 1, desc=f"design {d.name}", unit="round",
                       enabled=progress, leave=False)     # one more per extra round
    for rnd in range(r.total_rounds()):
        shaped = r.shape()
        G, F, fit, band = shaped.G, None, None, None
        if d.tracking is not None:
            band, fit = _fit_prefilter(d, G, r.w_band, r.fam, r.s.prefilter_fallback)
            F = fit.F
        res = d.verify(G, F, source="design", family=r.fam)
        on_denser = None
        if r.denser is not None and (res.ok or shaped.feasible
                                     or (r.coarse and r.denser is d.family)):
            on_denser = d.verify(G, F, source="design", family=r.denser)
        verdict = res if on_denser is None else on_denser
        r.rounds.append(DesignRound(rnd, int(r.w_bounds.size), int(r.w_direct.size),
                                    r.F_direct is not None, r.slack, bool(shaped.feasible),
                                    tuple(verdict.violated), len(r.fam),
                                    tuple(verdict.short_of_margin), r.tightened))
        bar.update(1)
        if r.best is None or _quality(verdict) > r.best.quality:
            r.best = _Best(_quality(verdict), shaped, verdict, fit, r.bounds, r.fam,
                           r.fam if on_denser is None else r.denser)
        step = r.advance(shaped, res, on_denser, verdict, band, F)
        if step == _STOP:
            break
        if step == _EXTRA:
            bar.total += 1
    bar.close()
    return r.result()
