"""Closed-loop analysis of a QFT design (QFT steps 3-4 checked after the fact).

:func:`verify` is the authoritative check of a design: it evaluates the
closed-loop functions of *every* plant on a dense frequency grid, independent
of the bounds computed on the design frequencies (bounds only cover the
design frequencies and a phase grid).  The closed-loop functions, with
``L_k = P_k G``, are (Niksefat 2002, eqs. 3.2-3.5)

* ``T = L/(1+L)``       -- :class:`~hydroqft.qft.specs.RobustStability` (``<= M``),
  :class:`~hydroqft.qft.specs.SensorNoise` (``<= W``);
* ``S = 1/(1+L)``       -- :class:`~hydroqft.qft.specs.Sensitivity` (``<= M``);
* ``P2/(1+L)``          -- :class:`~hydroqft.qft.specs.InputDisturbance` (``<= W``);
* ``G/(1+L)``           -- :class:`~hydroqft.qft.specs.ControlEffort` (``<= W``);
* ``|F T|`` in ``[|Tl|, |Tu|]`` -- :class:`~hydroqft.qft.specs.Tracking`.

Margins are ``20 log10(W/|f|)`` dB (negative = violated); for tracking the
smaller of ``20 log10(|Tu|/|F T|)`` and ``20 log10(|F T|/|Tl|)``.  Nothing is
rounded: a spec is satisfied iff its worst margin is ``>= 0``.

:func:`nominal_stability` / :func:`family_stability` check conditions (a) and
(b) of the QFT stability theorem (closed-loop poles from the characteristic
polynomial ``den_P den_G + num_P num_G`` and closed right-half-plane pole-zero
cancellations in ``P G``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.bounds import BoundSet
from hydroqft.qft.specs import (
    ControlEffort,
    InputDisturbance,
    RobustStability,
    Sensitivity,
    SensorNoise,
    Tracking,
    weight_magnitude,
)
from hydroqft.qft.templates import PlantFamily

__all__ = ["FamilyStability", "FamilyStepResponses", "SpecCheck", "StabilityReport",
           "VerificationResult", "default_verification_grid", "family_stability",
           "family_step_responses", "loop_check", "nominal_stability", "verify"]

#: relative distance below which a pole and a zero of ``P G`` count as cancelling
CANCEL_RTOL = 1e-6


def default_verification_grid(n: int = 400, w_min: float = 1e-3, w_max: float = 1e3):
    """Dense log grid used by :func:`verify` (default 400 points, 1e-3..1e3 rad/s)."""
    return np.geomspace(w_min, w_max, int(n))


# --------------------------------------------------------------------------- stability
def _as_tf(x, name: str) -> TransferFunction:
    from hydroqft.lti.transfer import as_transfer_function

    return as_transfer_function(x, name)


def _cancellations(poles: np.ndarray, zeros: np.ndarray, rtol: float) -> list[complex]:
    """Closed-RHP poles (Re >= 0) that coincide with a zero (relative tolerance)."""
    out = []
    used = np.zeros(zeros.size, dtype=bool)
    for p in poles:
        scale = max(1.0, abs(p))
        if p.real < -rtol * scale:
            continue
        d = np.abs(zeros - p)
        d[used] = np.inf
        if d.size and d.min() <= rtol * scale:
            used[int(np.argmin(d))] = True
            out.append(complex(p))
    return out


@dataclass(frozen=True)
class StabilityReport:
    """Closed-loop stability of ``1 + P G`` for one plant.

    ``stable``: all closed-loop poles have negative real part (a cancelled
    closed-RHP factor is kept in the characteristic polynomial, so it shows up
    here as an unstable pole).  ``rhp_cancellations``: closed-RHP poles of
    ``P`` or ``G`` cancelled by a zero of the other (QFT theorem (a)).
    """

    stable: bool
    poles: np.ndarray
    max_real_part: float
    rhp_cancellations: tuple[complex, ...] = ()

    @property
    def ok(self) -> bool:
        """Stable and free of closed-RHP pole-zero cancellations."""
        return self.stable and not self.rhp_cancellations

    def __str__(self) -> str:
        s = "stable" if self.stable else "UNSTABLE"
        s += f" (max Re = {self.max_real_part:.6g})"
        if self.rhp_cancellations:
            s += "; RHP pole-zero cancellation at " + ", ".join(
                f"{c:.6g}" for c in self.rhp_cancellations)
        return s


def nominal_stability(P0: TransferFunction, G: TransferFunction, *,
                      cancel_rtol: float = CANCEL_RTOL) -> StabilityReport:
    """Closed-loop poles of ``1 + P0 G``: roots of ``den_P den_G + num_P num_G``."""
    P0 = _as_tf(P0, "P0")
    G = _as_tf(G, "G")
    char = np.polyadd(np.convolve(P0.den_coeffs, G.den_coeffs),
                      np.convolve(P0.num_coeffs, G.num_coeffs))
    nz = np.flatnonzero(char)
    if nz.size == 0:
        raise HydroqftError("characteristic polynomial 1 + P G is identically zero")
    char = char[nz[0]:]
    poles = np.roots(char) if char.size > 1 else np.array([], dtype=complex)
    max_re = float(np.max(poles.real)) if poles.size else -np.inf
    canc = (_cancellations(P0.poles(), G.zeros(), cancel_rtol)
            + _cancellations(G.poles(), P0.zeros(), cancel_rtol))
    return StabilityReport(bool(max_re < 0), poles, max_re, tuple(canc))


@dataclass(frozen=True)
class FamilyStability:
    """Per-plant :class:`StabilityReport` s; ``unstable``: indices failing ``ok``."""

    reports: tuple[StabilityReport, ...]

    @property
    def unstable(self) -> list[int]:
        return [k for k, r in enumerate(self.reports) if not r.ok]

    @property
    def stable(self) -> bool:
        return not self.unstable

    @property
    def max_real_part(self) -> float:
        return max(r.max_real_part for r in self.reports)


def _family_tfs(family) -> list[TransferFunction] | None:
    if isinstance(family, PlantFamily):
        tfs = getattr(family, "_tfs", None)
        return None if tfs is None else list(tfs)
    if isinstance(family, TransferFunction):
        return [family]
    tfs = list(family)
    for k, tf in enumerate(tfs):
        if not isinstance(tf, TransferFunction):
            raise HydroqftError(f"plant {k} is a {type(tf).__name__}, not a TransferFunction")
    return tfs


def family_stability(family_tfs, G: TransferFunction) -> FamilyStability:
    """:func:`nominal_stability` for every plant (a list of TFs or a TF :class:`PlantFamily`)."""
    tfs = _family_tfs(family_tfs)
    if tfs is None:
        raise HydroqftError("family_stability needs transfer functions; a measured "
                            "frequency-response family has no poles")
    if not tfs:
        raise HydroqftError("plant family is empty; give at least one plant")
    return FamilyStability(tuple(nominal_stability(P, G) for P in tfs))


# --------------------------------------------------------------------------- verification
@dataclass(frozen=True, eq=False)
class SpecCheck:
    """Dense-grid check of one spec.

    ``omega`` ``(n,)`` frequencies checked, ``magnitude`` ``(n, n_plants)`` the
    checked ``|f|`` (``|F T_k|`` for tracking), ``upper`` ``(n,)`` the bound
    (``|Tu|`` for tracking), ``lower`` ``(n,)`` ``|Tl|`` (tracking only, else
    ``None``), ``margin_db`` ``(n, n_plants)``.  ``worst_side`` is ``"upper"``
    or ``"lower"`` for tracking.  With no frequency in range the spec is
    vacuously satisfied (``worst_margin_db = inf``, ``worst_frequency = nan``).
    """

    name: str
    kind: str
    satisfied: bool
    worst_margin_db: float
    worst_frequency: float
    worst_plant: int | None
    omega: np.ndarray
    magnitude: np.ndarray
    upper: np.ndarray
    lower: np.ndarray | None = None
    margin_db: np.ndarray = field(default=None, repr=False)
    worst_side: str | None = None

    @property
    def n_points(self) -> int:
        return int(self.omega.size)

    @property
    def violated_frequencies(self) -> np.ndarray:
        """Frequencies at which at least one plant violates the spec."""
        if self.margin_db is None or self.margin_db.size == 0:
            return np.array([])
        return self.omega[np.any(self.margin_db < 0, axis=1)]


@dataclass(frozen=True, eq=False)
class VerificationResult:
    """Result of :func:`verify`: one :class:`SpecCheck` per spec, plus stability."""

    checks: tuple[SpecCheck, ...]
    stability: FamilyStability | None = None

    def __getitem__(self, name: str) -> SpecCheck:
        for c in self.checks:
            if c.name == name:
                return c
        raise HydroqftError(f"no spec named {name!r}; choose one of "
                            f"{[c.name for c in self.checks]}")

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.checks]

    @property
    def satisfied(self) -> bool:
        """All specs satisfied (stability is reported separately in :attr:`ok`)."""
        return all(c.satisfied for c in self.checks)

    @property
    def ok(self) -> bool:
        """All specs satisfied and (where known) every closed loop stable."""
        return self.satisfied and (self.stability is None or self.stability.stable)

    @property
    def violated(self) -> list[str]:
        return [c.name for c in self.checks if not c.satisfied]

    def table(self):
        """``pandas.DataFrame``: name, kind, satisfied, worst_margin_db, worst_frequency,
        worst_plant, worst_side, n_points."""
        import pandas as pd

        return pd.DataFrame([{
            "name": c.name, "kind": c.kind, "satisfied": c.satisfied,
            "worst_margin_db": c.worst_margin_db, "worst_frequency": c.worst_frequency,
            "worst_plant": c.worst_plant, "worst_side": c.worst_side,
            "n_points": c.n_points} for c in self.checks])

    def to_json(self) -> list[dict]:
        """JSON-ready list of ``{name, satisfied, worst_margin_db, worst_frequency}``.

        Infinite / undefined values become ``None``.
        """
        def num(x):
            x = float(x)
            return x if np.isfinite(x) else None

        return [{"name": c.name, "satisfied": bool(c.satisfied),
                 "worst_margin_db": num(c.worst_margin_db),
                 "worst_frequency": num(c.worst_frequency)} for c in self.checks]

    def __str__(self) -> str:
        lines = []
        for c in self.checks:
            flag = "ok  " if c.satisfied else "FAIL"
            lines.append(f"{flag} {c.name}: worst margin {c.worst_margin_db:.4g} dB at "
                         f"{c.worst_frequency:.4g} rad/s (plant {c.worst_plant})")
        if self.stability is not None:
            u = self.stability.unstable
            lines.append("closed loops stable" if not u else f"UNSTABLE plants: {u}")
        return "\n".join(lines)


def _response_at(x, omega: np.ndarray, name: str) -> np.ndarray:
    if isinstance(x, TransferFunction):
        return x.freqresp(omega)
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        return np.full(omega.shape, complex(x))
    raise HydroqftError(f"{name} must be a TransferFunction or a number")


def _weight(w, omega_all: np.ndarray, sel: np.ndarray, user_grid: bool, name: str):
    """``|W|`` on the selected frequencies; array weights need the user's grid."""
    if isinstance(w, TransferFunction) or np.ndim(w) == 0:
        return weight_magnitude(w, omega_all[sel], name)
    if not user_grid:
        raise HydroqftError(f"{name} is an array over frequency; pass omega= with one "
                            "frequency per value to verify it")
    return weight_magnitude(w, omega_all, name)[sel]


def _p2(spec: InputDisturbance, omega: np.ndarray, plants: np.ndarray) -> np.ndarray:
    d = spec.disturbance_plant
    if d is None:
        return plants
    if isinstance(d, TransferFunction):
        return d.freqresp(omega)[:, None] * np.ones(plants.shape[1])
    if isinstance(d, PlantFamily):
        if len(d) != plants.shape[1]:
            raise HydroqftError(f"disturbance_plant has {len(d)} plants, the family has "
                                f"{plants.shape[1]}; give one P2 per plant")
        return d.templates(omega)
    raise HydroqftError("disturbance_plant must be None, a TransferFunction or a PlantFamily")


def _spec_omega(spec, grid: np.ndarray, user_grid: bool):
    """(omega_all, selection): the grid points in range (+ finite endpoints by default)."""
    if user_grid:
        return grid, spec.active(grid)
    extra = [w for w in (spec.w_lo, spec.w_hi)
             if np.isfinite(w) and grid[0] <= w <= grid[-1]]
    w = np.unique(np.concatenate([grid, extra])) if extra else grid
    return w, spec.active(w)


def _worst(margin: np.ndarray, omega: np.ndarray):
    if margin.size == 0:
        return np.inf, np.nan, None
    i, k = np.unravel_index(int(np.argmin(margin)), margin.shape)
    return float(margin[i, k]), float(omega[i]), int(k)


def verify(family, G: TransferFunction, F: TransferFunction | None = None,
           specs: Sequence = (), omega=None, *, check_stability: bool = True
           ) -> VerificationResult:
    """Check ``specs`` for every plant on a dense grid (see module docstring).

    ``family``: a :class:`PlantFamily` or a list of :class:`TransferFunction`.
    ``omega``: frequencies (rad/s); default :func:`default_verification_grid`
    (400 points, 1e-3..1e3) plus each spec's finite ``w_lo``/``w_hi`` inside it.
    Each spec uses the points within its ``[w_lo, w_hi]``.  ``F`` defaults to 1
    (tracking then checks ``|T_k|`` itself).  With ``check_stability`` and a
    transfer-function family, :func:`family_stability` is attached.
    """
    if not isinstance(family, PlantFamily):
        family = PlantFamily.from_transfer_functions(_family_tfs(family))
    G = _as_tf(G, "G")
    F = TransferFunction([1.0], [1.0]) if F is None else _as_tf(F, "F")
    specs = list(specs)
    if not specs:
        raise HydroqftError("no specifications given; pass at least one spec")
    user_grid = omega is not None
    grid = default_verification_grid() if omega is None else np.atleast_1d(
        np.asarray(omega, dtype=float))
    if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(grid <= 0):
        raise HydroqftError("omega must be a non-empty 1-D array of finite frequencies > 0")
    if not user_grid or np.any(np.diff(grid) <= 0):
        grid = np.unique(grid) if not user_grid else grid
    checks: list[SpecCheck] = []
    names: set[str] = set()
    for spec in specs:
        w_all, sel = _spec_omega(spec, grid, user_grid)
        w = w_all[sel]
        name = spec.kind
        i = 2
        while name in names:
            name = f"{spec.kind}_{i}"
            i += 1
        names.add(name)
        n_p = len(family)
        if w.size == 0:
            empty = np.zeros((0, n_p))
            checks.append(SpecCheck(name, spec.kind, True, np.inf, np.nan, None, w, empty,
                                    np.zeros(0), np.zeros(0) if isinstance(spec, Tracking)
                                    else None, empty))
            continue
        plants = family.templates(w)
        g = G.freqresp(w)
        L = plants * g[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            S = 1.0 / (1.0 + L)
        lower = None
        side = None
        if isinstance(spec, (RobustStability, SensorNoise)):
            mag = np.abs(L * S)
            wt = spec.M if isinstance(spec, RobustStability) else spec.W
            upper = _weight(wt, w_all, sel, user_grid, spec.kind)
        elif isinstance(spec, Sensitivity):
            mag = np.abs(S)
            upper = _weight(spec.M, w_all, sel, user_grid, spec.kind)
        elif isinstance(spec, InputDisturbance):
            mag = np.abs(_p2(spec, w, plants) * S)
            upper = _weight(spec.W, w_all, sel, user_grid, spec.kind)
        elif isinstance(spec, ControlEffort):
            mag = np.abs(g[:, None] * S)
            upper = _weight(spec.W, w_all, sel, user_grid, spec.kind)
        elif isinstance(spec, Tracking):
            mag = np.abs(F.freqresp(w)[:, None] * L * S)
            upper = _weight(spec.Tu, w_all, sel, user_grid, "Tracking.Tu")
            lower = _weight(spec.Tl, w_all, sel, user_grid, "Tracking.Tl")
        else:
            raise HydroqftError(f"unsupported spec type {type(spec).__name__}")
        with np.errstate(divide="ignore", invalid="ignore"):
            margin = 20.0 * np.log10(upper[:, None] / mag)
            if lower is not None:
                m_lo = 20.0 * np.log10(mag / lower[:, None])
        # a non-finite closed loop (|1+L| = 0) is a violation, never a pass
        margin = np.where(np.isnan(margin), -np.inf, margin)
        if lower is not None:
            m_lo = np.where(np.isnan(m_lo), -np.inf, m_lo)
            wu = _worst(margin, w)
            wl = _worst(m_lo, w)
            side = "upper" if wu[0] <= wl[0] else "lower"
            margin = np.minimum(margin, m_lo)
        worst, wf, wk = _worst(margin, w)
        checks.append(SpecCheck(name, spec.kind, bool(worst >= 0.0), worst, wf, wk, w, mag,
                                upper, lower, margin, side))
    stab = None
    if check_stability:
        tfs = _family_tfs(family)
        if tfs is not None:
            stab = family_stability(tfs, G)
    return VerificationResult(tuple(checks), stab)


# --------------------------------------------------------------------------- time responses
@dataclass(frozen=True, eq=False)
class FamilyStepResponses:
    """``t`` ``(n_t,)``; ``reference`` ``(n_plants, n_t)`` unit-step responses of ``F T_k``;
    ``disturbance`` ``(n_plants, n_t)`` unit-step responses of ``P2_k/(1+L_k)``."""

    t: np.ndarray
    reference: np.ndarray
    disturbance: np.ndarray


def family_step_responses(family_tfs, G: TransferFunction, F: TransferFunction | None, t,
                          disturbance_plants=None) -> FamilyStepResponses:
    """Closed-loop step responses of every plant (thesis Figs. 4.4 and 4.17-4.19).

    ``disturbance_plants``: ``None`` (``P2 = P_k``), one TF, or one TF per plant.
    Responses are to unit steps; scale by the step size (e.g. 1000 N).
    """
    tfs = _family_tfs(family_tfs)
    if not tfs:
        raise HydroqftError("family_step_responses needs transfer functions")
    G = _as_tf(G, "G")
    F = TransferFunction([1.0], [1.0]) if F is None else _as_tf(F, "F")
    t = np.asarray(t, dtype=float)
    if disturbance_plants is None:
        p2s = tfs
    elif isinstance(disturbance_plants, TransferFunction):
        p2s = [disturbance_plants] * len(tfs)
    else:
        p2s = list(disturbance_plants)
        if len(p2s) != len(tfs):
            raise HydroqftError(f"{len(p2s)} disturbance plants for {len(tfs)} plants; "
                                "give one P2 per plant")
    ref = np.empty((len(tfs), t.size))
    dist = np.empty((len(tfs), t.size))
    for k, (P, P2) in enumerate(zip(tfs, p2s, strict=True)):
        L = P * G
        T = L.feedback(1)
        ref[k] = (F * T).step(t)
        char = np.polyadd(L.den_coeffs, L.num_coeffs)  # den_P den_G + num_P num_G
        if P2.den_coeffs.size == P.den_coeffs.size and np.allclose(
                P2.den_coeffs * P.den_coeffs[0], P.den_coeffs * P2.den_coeffs[0],
                rtol=1e-12, atol=0.0):
            # P2 shares P's denominator: P2/(1+L) = num_P2 den_G / char (no cancelled poles)
            Td = TransferFunction(np.polymul(P2.num_coeffs, G.den_coeffs)
                                  * (P.den_coeffs[0] / P2.den_coeffs[0]), char)
        else:
            Td = TransferFunction(np.polymul(P2.num_coeffs, L.den_coeffs),
                                  np.polymul(P2.den_coeffs, char))
        dist[k] = Td.step(t)
    return FamilyStepResponses(t, ref, dist)


# --------------------------------------------------------------------------- bounds check
def loop_check(bounds: BoundSet, L0_at_design_freqs, spec: str | None = None) -> np.ndarray:
    """Margin (dB, + inside) of ``L0`` against the composite (or named) bound per frequency.

    ``L0_at_design_freqs``: complex values aligned with ``bounds.omega`` or a
    :class:`TransferFunction` (evaluated there).  Uses :meth:`BoundSet.margin_db`.
    """
    if isinstance(L0_at_design_freqs, TransferFunction):
        vals = L0_at_design_freqs.freqresp(bounds.omega)
    else:
        vals = np.atleast_1d(np.asarray(L0_at_design_freqs, dtype=complex))
    if vals.shape != bounds.omega.shape:
        raise HydroqftError(f"L0 has {vals.size} values but the bounds have "
                            f"{bounds.omega.size} design frequencies; give one per frequency")
    return np.array([bounds.margin_db(f, v, spec) for f, v in enumerate(vals)])
