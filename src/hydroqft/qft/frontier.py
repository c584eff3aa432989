"""The performance frontier of a sampled QFT problem: what design() reaches, what no
controller can, and how much a spec must give.

:func:`frontier` runs :func:`~hydroqft.qft.design.design` at each sample rate (the
problem's delay kept) with each controller structure, and beside it the limit of
:func:`~hydroqft.qft.frontier_limit.margin_limit`, which holds for any controller
(docs/qft.md, "Frontier"); :func:`smallest_relaxation` bisects on one spec's bound (dB)
for the least relaxation with which design() keeps every required margin.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

from hydroqft._display import html_table, short_repr
from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction, as_transfer_function
from hydroqft.qft.design import design
from hydroqft.qft.design_file import as_design
from hydroqft.qft.frontier_limit import CellSettings, MarginLimit, margin_limit
from hydroqft.qft.loopshaping import ControllerStructure
from hydroqft.qft.refine import reuse_bounds
from hydroqft.qft.specs import spec_names

__all__ = ["FrontierPoint", "FrontierResult", "Relaxation", "at_rate", "frontier",
           "parse_rates", "parse_structure", "relax_names", "relaxed", "smallest_relaxation"]

#: slack of the limit checks against achieved margins (dB; the grids are the same)
LIMIT_TOL_DB = 1e-6
_FIELDS = ("integrators", "real_zeros", "real_poles", "complex_poles")


# ----------------------------------------------------------------------- parsing
def parse_rates(text: str) -> tuple[float, ...]:
    """Sample rates from ``"200,500,1000"`` (Hz).

    Parameters
    ----------
    text : str
        Comma-separated positive numbers, Hz.

    Returns
    -------
    tuple of float, Hz

    Raises
    ------
    HydroqftError
        An empty list, a value that is not a number, or one outside (0, 100000] Hz.
    """
    parts = [p.strip().removesuffix("Hz").strip() for p in str(text).split(",")]
    try:
        rates = tuple(float(p) for p in parts if p)
    except ValueError:
        raise HydroqftError(f"--rates {text!r}: give sample rates in Hz separated by commas, "
                            "e.g. 200,500,1000") from None
    if not rates or not all(math.isfinite(r) and 0 < r <= 1e5 for r in rates):
        raise HydroqftError(f"--rates {text!r}: every rate must be in (0, 100000] Hz, "
                            "e.g. 200,500,1000")
    return rates


def parse_structure(text: str, base: ControllerStructure) -> ControllerStructure:
    """A controller structure from ``"I/Z/P/C"`` (integrators, real zeros, real poles,
    complex pole pairs), ranges as ``base``'s.

    Parameters
    ----------
    text : str
        E.g. ``"1/2/1/0"``; ``"file"`` is ``base`` itself.
    base : ControllerStructure
        The design file's structure (corner and damping ranges are kept).

    Returns
    -------
    ControllerStructure

    Raises
    ------
    HydroqftError
        Not four integers >= 0 separated by ``/``.
    """
    if text.strip() == "file":
        return base
    parts = text.strip().split("/")
    if len(parts) != 4 or not all(p.strip().isdigit() for p in parts):
        raise HydroqftError(f"structure {text!r} unknown; give integrators/real zeros/real "
                            "poles/complex pairs, e.g. 1/2/1/0, or 'file'")
    kw = dict(zip(_FIELDS, (int(p) for p in parts), strict=True))
    return dataclasses.replace(base, **kw)


def _label(st: ControllerStructure) -> str:
    return "/".join(str(getattr(st, f)) for f in _FIELDS)


def default_structures(base: ControllerStructure) -> tuple[ControllerStructure, ...]:
    """The file's structure, a poorer one (one real zero and one real pole fewer, or a
    complex pair dropped, with as many zeros fewer as keep it proper) and a richer one
    (one real zero and one real pole more).

    Parameters
    ----------
    base : ControllerStructure

    Returns
    -------
    tuple of ControllerStructure
    """
    out = [base]
    if base.real_zeros and base.real_poles:
        out.append(dataclasses.replace(base, real_zeros=base.real_zeros - 1,
                                       real_poles=base.real_poles - 1))
    elif base.complex_poles:
        pairs = base.complex_poles - 1
        out.append(dataclasses.replace(base, complex_poles=pairs, real_zeros=min(
            base.real_zeros, base.integrators + base.real_poles + 2 * pairs)))
    out.append(dataclasses.replace(base, real_zeros=base.real_zeros + 1,
                                   real_poles=base.real_poles + 1))
    return tuple(dict.fromkeys(out))


def at_rate(problem, sample_rate: float, structure: ControllerStructure | None = None):
    """``problem`` on a loop sampled at ``sample_rate`` (its delay kept), the controller's
    upper frequency that loop's Nyquist frequency.

    Parameters
    ----------
    problem : DesignProblem
    sample_rate : float, Hz
    structure : ControllerStructure, optional
        Default the problem's.

    Returns
    -------
    DesignProblem
    """
    st = problem.structure if structure is None else structure
    st = dataclasses.replace(st, upper_frequency=None)
    return dataclasses.replace(problem, sample_rate=float(sample_rate), structure=st)


def relax_names(name) -> list[str]:
    """The specs of a ``--relax`` value: one name, comma-separated names or a sequence.

    Parameters
    ----------
    name : str or sequence of str

    Returns
    -------
    list of str
    """
    names = [n.strip() for n in name.split(",")] if isinstance(name, str) else list(name)
    if not names or any(not n for n in names) or len(set(names)) != len(names):
        raise HydroqftError(f"--relax {name!r}: give spec names, comma-separated, each "
                            "once (e.g. sensitivity,input_disturbance)")
    return names


def relaxed(problem, name, relax_db: float):
    """``problem`` with the bound of spec ``name`` (or of each of several) raised by
    ``relax_db``, the required margin kept: a ``|f| <= W`` spec's weight x
    ``10^(relax_db/20)``; a tracking band widened by ``relax_db`` (``Tu`` x and ``Tl`` /
    ``10^(relax_db/40)``), so that either spec's margin grows by ``relax_db`` for any loop.

    Parameters
    ----------
    problem : DesignProblem
    name : str or sequence of str
        A spec name (:func:`~hydroqft.qft.specs.spec_names`), e.g. ``"sensitivity"``, or
        several (``"sensitivity,input_disturbance"``), relaxed together.
    relax_db : float, dB
        >= 0.

    Returns
    -------
    DesignProblem

    Raises
    ------
    HydroqftError
        An unknown spec or a weight given per design frequency.
    """
    names = spec_names(problem.specs)
    specs = list(problem.specs)
    k = 10.0 ** (relax_db / 20.0)
    for one in relax_names(name):
        if one not in names:
            raise HydroqftError(f"--relax {one!r}: no such spec; use one of "
                                f"{', '.join(names)}")
        j = names.index(one)
        spec = specs[j]
        fld = getattr(spec, "weight_field", None)
        if (fld is None and not spec.is_tracking) or spec.frequency_aligned:
            raise HydroqftError(f"--relax {one!r}: only a tracking band or a |f| <= W spec "
                                "with a scalar or transfer-function weight can be relaxed; "
                                "pick another spec")
        if spec.is_tracking:
            half = math.sqrt(k)
            specs[j] = dataclasses.replace(spec, Tu=_scaled(spec.Tu, half, "Tu"),
                                           Tl=_scaled(spec.Tl, 1.0 / half, "Tl"))
        else:
            specs[j] = dataclasses.replace(spec, **{fld: _scaled(getattr(spec, fld), k, fld)})
    return dataclasses.replace(problem, specs=tuple(specs))


def _scaled(weight, k: float, name: str):
    """A scalar or transfer-function weight times ``k``."""
    return as_transfer_function(weight * k, name) if isinstance(weight, TransferFunction) \
        else weight * k


# ------------------------------------------------------------------------- results
@dataclass(frozen=True)
class FrontierPoint:
    """One design() run of the frontier.

    Attributes
    ----------
    sample_rate : float, Hz
    structure : str
        ``integrators/real zeros/real poles/complex pairs``.
    margins_db : dict
        Per spec, the informative margin on the sampled loop (dB).
    required_db : dict
        Per spec, the required margin (dB).
    margins_met : bool
        Every spec keeps its required margin (and the loops are stable).
    seconds : float, s
        Wall time of the design.
    controller : TransferFunction
    """

    sample_rate: float
    structure: str
    margins_db: dict
    required_db: dict
    margins_met: bool
    seconds: float
    controller: object = None

    @property
    def over_required_db(self) -> float:
        """Least margin over the required one, over the specs (dB)."""
        return min(self.margins_db[k] - self.required_db[k] for k in self.margins_db)


@dataclass(frozen=True)
class Relaxation:
    """The least relaxation of one spec that design() needs at one rate.

    Attributes
    ----------
    spec : str
    sample_rate : float, Hz
    relax_db : float, dB
        With this relaxation design() keeps every required margin (``inf``: not within
        ``max_db``).
    failed_db : float, dB
        The largest relaxation tried with which it did not (``nan``: none failed).
    limit_db : float, dB
        The least relaxation any controller needs (the limit; <= ``relax_db``).
    designs : int
        design() runs.
    """

    spec: str
    sample_rate: float
    relax_db: float
    failed_db: float
    limit_db: float
    designs: int

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class FrontierResult:
    """The frontier of one problem: design() per rate and structure, and the limit.

    Attributes
    ----------
    name : str
    points : tuple of FrontierPoint
    limits : tuple of MarginLimit
        One per rate.
    relaxations : tuple of Relaxation
    seconds : float, s
    """

    name: str
    points: tuple
    limits: tuple
    relaxations: tuple = ()
    seconds: float = 0.0
    notes: tuple = field(default=())

    def limit_at(self, rate: float) -> MarginLimit:
        return next(m for m in self.limits if m.sample_rate == rate)

    @property
    def violations(self) -> list[str]:
        """Where an achieved margin lies above the limit (must be empty: the limit holds
        for any controller)."""
        bad = []
        for p in self.points:
            lim = self.limit_at(p.sample_rate)
            if p.over_required_db > lim.uniform_db + LIMIT_TOL_DB:
                bad.append(f"{p.structure} @ {p.sample_rate:g} Hz: least margin over "
                           f"required {p.over_required_db:.3f} > {lim.uniform_db:.3f} dB")
            for name, m in p.margins_db.items():
                others = all(p.margins_db[o] >= p.required_db[o] for o in p.margins_db
                             if o != name)
                if others and m > lim.spec_db.get(name, math.inf) + LIMIT_TOL_DB:
                    bad.append(f"{p.structure} @ {p.sample_rate:g} Hz: {name} {m:.3f} > "
                               f"{lim.spec_db[name]:.3f} dB")
        return bad

    def to_pandas(self):
        """One row per rate and structure (margins per spec, dB), then one ``limit`` row
        per rate (``structure = "any (limit)"``)."""
        import pandas as pd

        rows = []
        for p in self.points:
            rows.append({"sample_rate_hz": p.sample_rate, "structure": p.structure,
                         **{f"{k}_db": v for k, v in p.margins_db.items()},
                         "over_required_db": p.over_required_db,
                         "margins_met": p.margins_met, "seconds": p.seconds})
        for m in self.limits:
            rows.append({"sample_rate_hz": m.sample_rate, "structure": "any (limit)",
                         **{f"{k}_db": v for k, v in m.spec_db.items()},
                         "over_required_db": m.uniform_db, "margins_met": None,
                         "seconds": None})
        return pd.DataFrame(rows)

    def to_json(self) -> dict:
        return {"design": self.name, "seconds": self.seconds,
                "points": [{**{k: v for k, v in dataclasses.asdict(p).items()
                               if k != "controller"}, "over_required_db": p.over_required_db,
                            "controller": str(p.controller)} for p in self.points],
                "limits": [dataclasses.asdict(m) for m in self.limits],
                "relaxations": [r.to_json() for r in self.relaxations],
                "violations": self.violations}

    def table(self) -> str:
        """The frontier as a Markdown table (dB)."""
        df = self.to_pandas()
        cols = [c for c in df.columns if c.endswith("_db")]
        head = "| rate Hz | structure | " + " | ".join(c[:-3] for c in cols) + \
            " | margins met | s |"
        lines = [head, "|" + "---|" * (len(cols) + 4)]
        for _, r in df.sort_values(["sample_rate_hz", "structure"]).iterrows():
            vals = " | ".join(f"{r[c]:+.2f}" if isinstance(r[c], float) and
                              math.isfinite(r[c]) else str(r[c]) for c in cols)
            met = "" if r["margins_met"] is None else ("yes" if r["margins_met"] else "no")
            sec = "" if r["seconds"] is None or r["seconds"] != r["seconds"] \
                else f"{r['seconds']:.1f}"
            lines.append(f"| {r['sample_rate_hz']:g} | {r['structure']} | {vals} | {met} "
                         f"| {sec} |")
        return "\n".join(lines)

    def plot(self, ax=None):
        """Least margin over the required one against rate, one line per structure, the
        region above the limit shaded.

        Parameters
        ----------
        ax : matplotlib.axes.Axes or None
            Default: a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from hydroqft.plotting.frontier import plot_frontier

        return plot_frontier(self, ax=ax)

    def __repr__(self) -> str:
        met = [p for p in self.points if p.margins_met]
        head = f"{self.name}: {len(met)}/{len(self.points)} designs keep every margin"
        lims = [(f"limit@{m.sample_rate:g}Hz", m.uniform_db) for m in self.limits]
        return short_repr("FrontierResult", head, lims)

    def _repr_html_(self) -> str:
        return html_table(self)


# -------------------------------------------------------------------------- running
def _at_one_rate(d, fs: float, sts: tuple, seed, cells) -> tuple:
    """The limit and the designs of every structure at one rate (bounds reused across
    the structures: they do not depend on the controller)."""
    limit = margin_limit(at_rate(d, fs), cells=cells)
    with reuse_bounds():
        points = tuple(_point(d, fs, st, seed) for st in sts)
    return limit, points


def _init_worker(parent_pid: int) -> None:
    """A frontier worker: :func:`~hydroqft._safety.start_child` (dies with the parent,
    leaves Ctrl-C to it, numba's lock of its own)."""
    from hydroqft._safety import start_child

    start_child(parent_pid)


def _per_rate(d, rates: tuple, sts: tuple, seed, cells, workers: int) -> list:
    """:func:`_at_one_rate` of every rate, in ``workers`` processes when more than one
    (fork on Linux with no other thread, else spawn); the results in the rates' order."""
    workers = min(int(workers), len(rates))
    if workers <= 1:
        return [_at_one_rate(d, fs, sts, seed, cells) for fs in rates]
    import multiprocessing
    import os
    import sys
    import threading
    from concurrent.futures import ProcessPoolExecutor

    method = "fork" if sys.platform == "linux" and threading.active_count() == 1 else "spawn"
    with ProcessPoolExecutor(max_workers=workers,
                             mp_context=multiprocessing.get_context(method),
                             initializer=_init_worker, initargs=(os.getpid(),)) as pool:
        # the lowest rate first: its designs take longest
        order = sorted(range(len(rates)), key=lambda i: rates[i])
        futures = {i: pool.submit(_at_one_rate, d, rates[i], sts, seed, cells)
                   for i in order}
        return [futures[i].result() for i in range(len(rates))]


def _point(problem, fs: float, st: ControllerStructure, seed) -> FrontierPoint:
    t0 = time.perf_counter()
    res = design(at_rate(problem, fs, st), seed=seed)
    ver = res.verification
    names = spec_names(problem.specs)
    margins = {n: float(c.informative_margin_db) for n, c in zip(names, ver.checks,
                                                                 strict=True)}
    req = {n: float(s.required_margin_db) for n, s in zip(names, problem.specs, strict=True)}
    return FrontierPoint(sample_rate=float(fs), structure=_label(st), margins_db=margins,
                         required_db=req, margins_met=bool(ver.margins_met),
                         seconds=time.perf_counter() - t0, controller=res.controller)


def frontier(problem, rates=(200.0, 500.0, 1000.0), structures=None, *, relax=None,
             relax_rate: float | None = None, seed: int | None = None,
             cells: CellSettings | None = None, workers: int = 1) -> FrontierResult:
    """design() per rate and structure, the limit per rate, optionally a relaxation.

    Parameters
    ----------
    problem : DesignProblem, str or path-like
        A design problem (its delay is kept at every rate).
    rates : sequence of float, Hz
    structures : sequence of ControllerStructure or str, optional
        Default :func:`default_structures` of the file's; strings as
        :func:`parse_structure`.
    relax : str, optional
        A spec name, or several comma-separated (relaxed together): also
        :func:`smallest_relaxation` at ``relax_rate``, with the first of ``structures``
        (the file's by default).
    relax_rate : float, Hz, optional
        Default the first rate.
    seed : int, optional
        design()'s seed (default the problem's).
    cells : CellSettings, optional
        The limit's cover.
    workers : int
        Processes the rates are shared among (each rate's designs in one process, its
        bounds reused across the structures); 1: all here.  The results do not depend on
        it (design() is deterministic).

    Returns
    -------
    FrontierResult
    """
    t0 = time.perf_counter()
    d = as_design(problem)
    rates = tuple(float(r) for r in rates)
    if not rates:
        raise HydroqftError("frontier: give at least one sample rate")
    sts = default_structures(d.structure) if structures is None else tuple(
        parse_structure(s, d.structure) if isinstance(s, str) else s for s in structures)
    if relax is not None:
        relaxed(d, relax, 0.0)                  # one-line error before any design
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise HydroqftError(f"frontier: workers must be an integer >= 1, got {workers!r}")
    per_rate = _per_rate(d, rates, sts, seed, cells, workers)
    limits = tuple(lim for lim, _ in per_rate)
    points = tuple(p for _, pts in per_rate for p in pts)
    rel = ()
    if relax is not None:
        rate = rates[0] if relax_rate is None else float(relax_rate)
        first = dataclasses.replace(d, structure=sts[0])
        rel = (smallest_relaxation(first, relax, rate, seed=seed, cells=cells),)
    return FrontierResult(name=d.name, points=points, limits=limits, relaxations=rel,
                          seconds=time.perf_counter() - t0)


def smallest_relaxation(problem, spec: str, rate: float, *, tol_db: float = 0.25,
                        max_db: float = 12.0, seed: int | None = None,
                        maxiter: int | None = None, cells: CellSettings | None = None
                        ) -> Relaxation:
    """The least relaxation of ``spec`` (dB, to ``tol_db``) with which design() keeps
    every required margin at ``rate``, by bisection; beside it the limit's lower bound.

    Parameters
    ----------
    problem : DesignProblem, str or path-like
    spec : str
        The spec to relax (:func:`relaxed`), or several comma-separated, relaxed by the
        same dB; the limit's lower bound is then the largest joint relaxation that
        :func:`margin_limit` proves out of reach (to ``tol_db``).
    rate : float, Hz
    tol_db : float, dB
        Width of the final bracket.
    max_db : float, dB
        Largest relaxation tried.
    seed, maxiter : int, optional
        design()'s seed and iterations (default the problem's).
    cells : CellSettings, optional

    Returns
    -------
    Relaxation
    """
    d = at_rate(as_design(problem), rate)
    relaxed(d, spec, 0.0)
    names = relax_names(spec)
    spec = ",".join(names)
    if len(names) == 1:
        req = d.specs[spec_names(d.specs).index(spec)].required_margin_db
        limit = margin_limit(d, cells=cells).relaxation_db(spec, req)
    else:
        limit = _joint_limit(d, names, tol_db, max_db, cells)
    n = 0

    def ok(x: float) -> bool:
        nonlocal n
        n += 1
        return bool(design(relaxed(d, spec, x), seed=seed,
                           maxiter=maxiter).verification.margins_met)

    lo = max(0.0, limit) if math.isfinite(limit) else max_db
    if ok(lo):
        return Relaxation(spec, float(rate), lo, math.nan, limit, n)
    hi = lo + 1.0
    while not ok(hi):
        lo = hi
        if hi >= max_db:
            return Relaxation(spec, float(rate), math.inf, lo, limit, n)
        hi = min(max_db, 2.0 * hi)
    while hi - lo > tol_db:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return Relaxation(spec, float(rate), hi, lo, limit, n)


def _joint_limit(d, names: list[str], tol_db: float, max_db: float,
                 cells: CellSettings | None) -> float:
    """The least relaxation of the specs ``names`` together that the limit allows: the
    largest relaxation (to ``tol_db``) at which :func:`margin_limit` of the relaxed
    problem still proves the margins out of reach (relaxing more only helps, so a
    relaxation below it is out of reach for any controller); 0 when none is proved."""
    def out_of_reach(x: float) -> bool:
        return margin_limit(relaxed(d, names, x), cells=cells).uniform_db < 0.0

    if not out_of_reach(0.0):
        return 0.0
    if out_of_reach(max_db):
        return float(max_db)
    lo, hi = 0.0, float(max_db)
    while hi - lo > tol_db:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if out_of_reach(mid) else (lo, mid)
    return lo
