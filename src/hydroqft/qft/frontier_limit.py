"""What no controller can beat: an upper limit on the margins of a sampled QFT problem.

The limit is a necessary condition that holds for every LTI controller ``G`` (any
structure, any order), computed from the members of the family on the sampled loop
(``P_{d,k}(e^{j omega T})``, the ZOH equivalents the verification uses) and from the
specs alone; docs/qft.md, section "Frontier", states and proves it.  Three parts:

1. **Per frequency** (a cover of the controller's value).  At each frequency of the
   sampled verification grid a controller is one complex number ``g = G_d(e^{j omega T})``.
   The ``g`` plane is covered by polar cells (``cell_db`` x ``cell_deg``), a disc around 0
   and the region beyond the largest magnitude; on each cell and member, ``|1 + g P_k|``
   and ``|g P_k|`` are bounded by the triangle inequality (``|g - g_c| <= rho |g_c|``),
   which bounds ``|S_k|`` and ``|T_k|`` and so every spec's margin from above, on the
   whole cell.  The largest such upper bound over the cells is at least the best margin
   any ``g`` gives at that frequency.  Any subset of members and frequencies gives a
   valid limit (dropping a constraint can only raise it); extreme members are used.
2. **Bode's sensitivity integral** (the sampled loop's waterbed).  For a stable closed loop
   with strictly proper ``L_k = G_d P_{d,k}`` (a ZOH plant is),
   ``int_0^pi ln|S_k(e^{j theta})| d theta = pi sum ln|p|`` over the unstable poles of
   ``L_k``, at least those of ``P_{d,k}``.  Part 1 bounds ``|S_k|`` at each frequency from
   above, given the margins asked for; where the bounded integral is below the right-hand
   side, those margins are out of reach.  The integral is summed by the rectangle rule on
   the grid with the larger endpoint value on each interval (the one approximation).
3. **The gain-spread integral** (:mod:`hydroqft.qft.frontier_green`): the cells that every
   frequency forbids form a region ``W`` round ``-1`` of the nominal loop's plane; a stable
   nominal loop that avoids it has ``mean g_W(L0(e^{j theta})) = g_W(0)`` (``g_W`` its
   Green's function), and the cells allowed at each frequency bound the mean from below.
   It couples the frequencies (a wide gain spread makes ``W`` tall), for the controllers
   whose poles lie in the closed unit disc (every structure the engine builds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti import discretize, nyquist_frequency
from hydroqft.qft.sampled_loop import (
    GRID_POINTS,
    GRID_TOP,
    TRACKING_FLOOR,
    member_transfer_functions,
)
from hydroqft.qft.specs import spec_names

__all__ = ["CellSettings", "MarginLimit", "margin_limit"]

#: how each spec's closed loop reads ``S`` and ``T``: ``(which, extra factor)``
_KINDS = {"sensitivity": "S", "input_disturbance": "P2S", "stability": "T",
          "sensor_noise": "T", "control_effort": "T/P", "tracking": "spread"}
_NEG = -np.inf


@dataclass(frozen=True)
class CellSettings:
    """The cover of the controller's value at one frequency.

    Parameters
    ----------
    lo_db, hi_db : float, dB
        Range of ``|L0| = |g P0|`` covered by polar cells; below it one disc around 0,
        above it the outer region (both bounded in closed form).
    cell_db : float, dB
        Magnitude width of a cell.
    cell_deg : float, deg
        Phase width of a cell.
    members : int
        Most members used (the extremes of ``|P_d|`` and phase; >= 2).
    every : int
        Every ``every``-th frequency of the sampled verification grid.
    margins_db : tuple of float, dB
        ``(low, high, step)`` of the margins above the required ones tried by the
        integral test.
    """

    lo_db: float = -30.0
    hi_db: float = 50.0
    cell_db: float = 0.5
    cell_deg: float = 1.5
    members: int = 10
    every: int = 2
    margins_db: tuple[float, float, float] = (-12.0, 12.0, 0.25)

    def __post_init__(self):
        if not (self.lo_db < self.hi_db and self.cell_db > 0 and 0 < self.cell_deg <= 30
                and self.members >= 2 and self.every >= 1):
            raise HydroqftError("CellSettings: need lo_db < hi_db, cell_db > 0, "
                                "0 < cell_deg <= 30, members >= 2, every >= 1")


@dataclass(frozen=True)
class MarginLimit:
    """Upper limits on the margins any controller keeps at one sample rate.

    Attributes
    ----------
    sample_rate : float, Hz
    uniform_db : float, dB
        No controller keeps every spec at more than its required margin plus this
        (the least over the two parts); below 0: no controller keeps every required
        margin.
    uniform_frequency : float, rad/s
        Where part 1 binds (nan when part 2 or 3 decides).
    pointwise_db, integral_db : float, dB
        The per-frequency and Bode-integral parts of :attr:`uniform_db`.
    spec_db : dict
        Per spec name: no controller that keeps every other spec's required margin keeps
        more than this on it (dB; ``-inf``: the others alone cannot be kept).
    spec_frequency : dict
        Per spec name: where the per-frequency part of :attr:`spec_db` binds (rad/s).
    notes : tuple of str
    spread_db : float, dB
        The gain-spread integral's part of :attr:`uniform_db`
        (:mod:`hydroqft.qft.frontier_green`; ``inf``: it proves nothing below the other
        parts).
    """

    sample_rate: float
    uniform_db: float
    uniform_frequency: float
    pointwise_db: float
    integral_db: float
    spec_db: dict = field(default_factory=dict)
    spec_frequency: dict = field(default_factory=dict)
    notes: tuple = ()
    spread_db: float = math.inf

    def relaxation_db(self, name: str, required_db: float) -> float:
        """Least relaxation of spec ``name`` (dB) any controller needs, the others kept.

        Parameters
        ----------
        name : str
            A spec name.
        required_db : float, dB
            Its required margin.

        Returns
        -------
        float, dB
            ``max(0, required - spec_db[name])`` (``inf`` when the others alone cannot
            be kept).
        """
        return max(0.0, required_db - self.spec_db[name])


# ------------------------------------------------------------------------- members
def _members(problem, omega: np.ndarray, n_keep: int):
    """Unique plants' sampled responses ``(n, K)``, continuous ones, their P2 maxima
    ``{spec index: (n, K)}`` and the unstable-pole sums ``(K,)``."""
    fs, tau = problem.sample_rate, problem.delay
    tfs = member_transfer_functions(problem.family)
    uniq: dict[int, int] = {}
    for i, P in enumerate(tfs):
        uniq.setdefault(id(P), i)
    first = list(uniq.values())
    cont = np.column_stack([tfs[i].freqresp(omega) for i in first])
    pds = [discretize(tfs[i], fs, "zoh", delay=tau) for i in first]
    samp = np.column_stack([Pd.freqresp(omega) for Pd in pds])
    keep = _extremes(samp, n_keep)
    group = np.array([first.index(uniq[id(P)]) for P in tfs])
    p2 = {}
    all_cont = np.column_stack([P.freqresp(omega) for P in tfs]) if any(
        s.kind == "input_disturbance" for s in problem.specs) else None
    for j, s in enumerate(problem.specs):
        if s.kind == "input_disturbance":
            mag = np.abs(s.disturbance_response(omega, all_cont))
            mx = np.zeros((omega.size, len(first)))
            for u in range(len(first)):
                mx[:, u] = mag[:, group == u].max(axis=1)
            p2[j] = mx[:, keep]
    rhs = np.array([math.pi * float(np.sum(np.log(np.abs(p[np.abs(p) > 1.0]))))
                    for p in (pds[i].poles() for i in keep)])
    return samp[:, keep], cont[:, keep], p2, rhs


def _extremes(samp: np.ndarray, n_keep: int) -> np.ndarray:
    """Indices of the members at the extremes of ``|P|`` and phase over the grid."""
    n, K = samp.shape
    if K <= n_keep:
        return np.arange(K)
    picks: list[int] = []
    rows = np.unique(np.linspace(0, n - 1, max(1, n_keep // 4)).astype(int))
    for r in rows:
        mag, ph = np.abs(samp[r]), np.unwrap(np.angle(samp[r]))
        for k in (np.argmax(mag), np.argmin(mag), np.argmax(ph), np.argmin(ph)):
            if int(k) not in picks:
                picks.append(int(k))
    return np.array(sorted(picks[:n_keep]))


# --------------------------------------------------------------------- cell bounds
def _cells(cs: CellSettings):
    """Cell centres' ``|L0|`` (linear) and phase (rad), and the relative radius rho."""
    mags = np.arange(cs.lo_db + cs.cell_db / 2, cs.hi_db, cs.cell_db)
    phs = np.deg2rad(np.arange(cs.cell_deg / 2, 360.0, cs.cell_deg))
    m, p = np.meshgrid(10 ** (mags / 20), phs, indexing="ij")
    h, hp = cs.cell_db / 2, math.radians(cs.cell_deg / 2)
    rho = (10 ** (h / 20) - 1) + 10 ** (h / 20) * 2 * math.sin(hp / 2)
    return (m * np.exp(1j * p)).ravel(), rho


def _st_bounds(L0c: np.ndarray, rho: float, ratio: np.ndarray, cs: CellSettings):
    """Bounds ``(S_lo, S_hi, T_lo, T_hi)`` ``(K, cells + 2)`` of every member.

    ``ratio`` = ``P_k / P0`` ``(K,)``; the last two columns are the disc around 0 and the
    outer region (members first: the reductions over them run on whole rows)."""
    Lc = ratio[:, None] * L0c[None, :]
    d = np.abs(Lc) * rho
    A, B = np.abs(1 + Lc), np.abs(Lc)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_lo, s_hi = 1 / (A + d), 1 / np.maximum(A - d, 0)
        t_lo, t_hi = np.maximum(B - d, 0) / (A + d), (B + d) / np.maximum(A - d, 0)
        r = np.abs(ratio)
        b0 = 10 ** (cs.lo_db / 20) * r          # |L| <= b0 in the disc
        lam = 10 ** (cs.hi_db / 20) * r         # |L| >= lam outside
        disc = (1 / (1 + b0), 1 / np.maximum(1 - b0, 0), np.zeros_like(r),
                b0 / np.maximum(1 - b0, 0))
        outer = (np.zeros_like(r), 1 / np.maximum(lam - 1, 0), 1 / (1 + 1 / lam),
                 1 / np.maximum(1 - 1 / lam, 0))
    rows = [np.hstack([a, b[:, None], c[:, None]])
            for a, b, c in zip((s_lo, s_hi, t_lo, t_hi), disc, outer, strict=True)]
    return rows


def _spec_upper(spec, how: str, i: int, omega_i: float, bounds, p_d: np.ndarray,
                p2: np.ndarray | None) -> np.ndarray:
    """Upper bound of ``spec``'s margin on every cell ``(cells + 2,)``, dB (``bounds``
    ``(K, cells + 2)`` each)."""
    s_lo, s_hi, t_lo, t_hi = bounds
    w = np.array([omega_i])
    with np.errstate(divide="ignore", invalid="ignore"):
        if how == "spread":
            allowed = 20 * np.log10(spec.weight(w)[0] / spec.lower_weight(w)[0])
            spread = np.max(t_lo, axis=0) / np.min(t_hi, axis=0)
            return allowed - 20 * np.log10(np.maximum(spread, 1.0))
        W = spec.weight(w)[0]
        if how == "S":
            f = s_lo
        elif how == "P2S":
            f = s_lo * p2[i][:, None]
        elif how == "T":
            f = t_lo
        else:                                   # T/P: |G S| = |T| / |P|
            f = t_lo / np.abs(p_d)[:, None]
        # the worst member first, then one logarithm per cell (log10 is monotone)
        return 20 * np.log10(W / np.max(f, axis=0))


def _active(problem, omega: np.ndarray) -> tuple[list, list]:
    """Per spec ``(index, kind)`` and its mask of frequencies where its margin counts."""
    use, notes = [], []
    for j, s in enumerate(problem.specs):
        how = _KINDS.get(s.kind)
        if how is None or s.frequency_aligned:
            notes.append(f"{s.kind}: not used by the limit (an unknown spec or a weight "
                         "given per design frequency); the limit holds without it")
            continue
        mask = s.active(omega)
        if s.is_tracking:
            mask &= s.informative(omega)
            mask &= np.abs(s.lower_weight(omega)) >= TRACKING_FLOOR
        use.append((j, how, mask))
    return use, notes


# ------------------------------------------------------------------------ the limit
def _keys(ub: dict, req: dict, active: dict, names: list) -> dict:
    """The per-cell keys: uniform (least margin over the required one) and, per spec,
    its margin where every other active spec keeps its required margin (``+inf`` on
    those cells where the spec itself does not apply, ``-inf`` where the others fail)."""
    on = [j for j in names if active[j]]
    n = next(iter(ub.values())).shape[0]
    keys = {"uniform": np.min(np.vstack([ub[j] - req[j] for j in on]), axis=0) if on
            else np.full(n, np.inf)}
    for j in names:
        others = [b for b in on if b != j]
        ok = np.all(np.vstack([ub[b] >= req[b] for b in others]), axis=0) if others \
            else np.ones(n, bool)
        keys[j] = np.where(ok, ub[j] if active[j] else np.inf, _NEG)
    return keys


def _sigma(key: np.ndarray, s_hi: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """``max |S_k|`` over the cells whose key is at least each threshold ``(X, K)``
    (0 where no cell is); ``s_hi`` ``(K, cells)``."""
    cand = np.flatnonzero(key >= thresholds.min())      # no other cell counts
    order = cand[np.argsort(-key[cand], kind="stable")]
    ks = key[order]
    cm = np.maximum.accumulate(s_hi[:, order], axis=1)
    cnt = np.searchsorted(-ks, -thresholds, side="right")
    out = np.zeros((thresholds.size, s_hi.shape[0]))
    has = cnt > 0
    out[has] = cm[:, cnt[has] - 1].T
    return out


def _integral_fail(theta: np.ndarray, sig: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Per threshold: True where Bode's integral cannot reach ``rhs`` for some member.

    ``sig`` ``(n, X, K)`` the bounds at ``theta`` ``(n,)`` (rad, 0 < theta < pi)."""
    with np.errstate(divide="ignore"):
        ln = np.log(sig)
    edges = np.concatenate([[0.0], theta, [math.pi]])
    width = np.diff(edges)                                  # n + 1 intervals
    upper = np.concatenate([ln[:1], np.maximum(ln[:-1], ln[1:]), ln[-1:]], axis=0)
    total = np.einsum("i,ixk->xk", width, np.where(np.isfinite(upper) | (upper > 0),
                                                   upper, -1e300))
    return np.any(total < rhs[None, :] - 1e-12, axis=1)


def margin_limit(problem, *, cells: CellSettings | None = None) -> MarginLimit:
    """Upper limits on the margins any controller keeps on ``problem``'s sampled loop.

    Parameters
    ----------
    problem : DesignProblem
        A sampled design problem (its ``sample_rate`` and ``delay``).
    cells : CellSettings, optional
        The cover of the controller's value (default :class:`CellSettings` ()).

    Returns
    -------
    MarginLimit
        The limits; see docs/qft.md, "Frontier", for the proof.

    Raises
    ------
    HydroqftError
        A continuous problem (no sample rate).
    """
    if problem.sample_rate is None:
        raise HydroqftError("margin_limit needs a sampled design problem; set a sample rate")
    cs = CellSettings() if cells is None else cells
    fs = problem.sample_rate
    wn = nyquist_frequency(fs)
    omega = np.geomspace(1e-3, GRID_TOP * wn, GRID_POINTS)[::cs.every]
    use, notes = _active(problem, omega)
    p_d, _, p2, rhs = _members(problem, omega, cs.members)
    p0 = discretize(problem.nominal, fs, "zoh", delay=problem.delay).freqresp(omega)
    L0c, rho = _cells(cs)
    req = {j: problem.specs[j].required_margin_db for j, _, _ in use}
    names = [j for j, _, _ in use]
    xs = np.arange(cs.margins_db[0], cs.margins_db[1] + 1e-9, cs.margins_db[2])
    best = {k: np.full(omega.size, np.inf) for k in ["uniform", *names]}
    sig = {k: np.zeros((omega.size, xs.size, p_d.shape[1])) for k in ["uniform", *names]}
    uniform_keys = np.empty((omega.size, L0c.size + 2))
    for i, w in enumerate(omega):
        bounds = _st_bounds(L0c, rho, p_d[i] / p0[i], cs)
        ub = {j: _spec_upper(problem.specs[j], how, i, w, bounds, p_d[i], p2.get(j))
              for j, how, _ in use}
        act = {j: bool(m[i]) for j, _, m in use}
        for k, key in _keys(ub, req, act, names).items():
            if k == "uniform":
                uniform_keys[i] = key
            if k == "uniform" or act[k]:
                best[k][i] = float(np.max(key))
            thr = xs if k == "uniform" else xs + req[k]
            sig[k][i] = _sigma(key, bounds[1], thr)
    theta = omega / fs
    limit = _assemble(problem, fs, omega, theta, xs, req, names, best, sig, rhs, notes)
    return _with_spread(limit, problem, uniform_keys, theta, xs, cs)


def _with_spread(limit: MarginLimit, problem, keys: np.ndarray, theta: np.ndarray,
                 xs: np.ndarray, cs: CellSettings) -> MarginLimit:
    """``limit`` with the gain-spread integral's part: the least ``x`` of the grid ``xs``
    at or below the other parts at which it fails: from there downward in doubling steps,
    then by bisection (any failing ``x`` is a valid limit, so the search needs no
    monotonicity)."""
    from hydroqft.qft.frontier_green import spread_test

    poles = discretize(problem.nominal, problem.sample_rate, "zoh",
                       delay=problem.delay).poles()
    if np.any(np.abs(poles) > 1.0 + 1e-9):
        note = ("gain-spread integral: not used (the sampled nominal plant has poles "
                "outside the unit circle)")
        return replace(limit, notes=(*limit.notes, note))
    mags = np.arange(cs.lo_db + cs.cell_db / 2, cs.hi_db, cs.cell_db)
    mag_db = np.append(mags - cs.cell_db / 2, mags[-1] + cs.cell_db / 2)
    phs = np.arange(cs.cell_deg / 2, 360.0, cs.cell_deg)
    ph_deg = np.append(phs - cs.cell_deg / 2, phs[-1] + cs.cell_deg / 2)
    hi = int(np.searchsorted(xs, min(limit.uniform_db, xs[-1]), side="right")) - 1
    if hi < 0:
        return limit

    def fails(j: int) -> bool:
        return spread_test(keys, theta, float(xs[j]), mag_db, ph_deg).fails

    if not fails(hi):
        return limit
    step = 2                                    # downward in doubling steps, then bisect
    lo = hi - step
    while lo >= 0 and fails(lo):
        hi, step = lo, 2 * step
        lo = hi - step
    lo = max(lo, -1)                            # xs[lo] not proven (or below the grid)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if fails(mid):
            hi = mid
        else:
            lo = mid
    spread = float(xs[hi])
    if spread >= limit.uniform_db:
        return replace(limit, spread_db=spread)
    return replace(limit, spread_db=spread, uniform_db=spread, uniform_frequency=math.nan)


def _assemble(problem, fs, omega, theta, xs, req, names, best, sig, rhs, notes
              ) -> MarginLimit:
    def first_fail(k: str, offset: float) -> float:
        fail = _integral_fail(theta, sig[k], rhs)
        return float(xs[np.argmax(fail)] + offset) if fail.any() else math.inf

    pw = best["uniform"]
    i = int(np.argmin(pw))
    pointwise = float(pw[i])
    integral = first_fail("uniform", 0.0)
    spec_db, spec_f = {}, {}
    spec_names_ = spec_names(problem.specs)
    for j in names:
        b = best[j]
        k = int(np.argmin(b))
        val = float(b[k])
        if math.isfinite(val) or val == _NEG:
            spec_f[spec_names_[j]] = float(omega[k])
        spec_db[spec_names_[j]] = min(val, first_fail(j, req[j]))
    return MarginLimit(sample_rate=float(fs), uniform_db=min(pointwise, integral),
                       uniform_frequency=float(omega[i]) if pointwise <= integral
                       else math.nan, pointwise_db=pointwise, integral_db=integral,
                       spec_db=spec_db, spec_frequency=spec_f, notes=tuple(notes))
