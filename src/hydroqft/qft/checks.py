"""The records of a verification and the closed loops' stability (QFT steps 3-4).

:class:`SpecCheck` (one spec over frequency and plants, margins in dB), its
:class:`VerificationResult` (the verdict rules are in :mod:`hydroqft.qft.analysis`), and
the closed-loop stability of ``1 + P G`` (:func:`nominal_stability`,
:func:`family_stability`: conditions (a) and (b) of the QFT stability theorem, from the
characteristic polynomial ``den_P den_G + num_P num_G`` and closed right-half-plane
pole-zero cancellations in ``P G``).  :class:`~hydroqft.qft.verify.Verifier` fills them;
:mod:`hydroqft.qft.analysis` re-exports every name.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydroqft._display import html_table, short_repr
from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.templates import PlantFamily

__all__ = ["CANCEL_RTOL", "FamilyStability", "SpecCheck", "StabilityReport",
           "VerificationResult", "default_verification_grid", "family_stability",
           "family_transfer_functions", "nominal_stability"]


#: relative distance below which a pole and a zero of ``P G`` count as cancelling
CANCEL_RTOL = 1e-6


def default_verification_grid(n: int = 400, w_min: float = 1e-3, w_max: float = 1e3):
    """Dense log grid used by :func:`verify` (default 400 points, 1e-3..1e3 rad/s).

    Parameters
    ----------
    n : int
        Number of points.
    w_min, w_max : float, rad/s
        First and last frequency.

    Returns
    -------
    numpy.ndarray, rad/s
        ``n`` log-spaced frequencies.
    """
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

    Parameters
    ----------
    stable : bool
        All closed-loop poles have negative real part.
    poles : numpy.ndarray, complex, rad/s
        Closed-loop poles (roots of ``den_P den_G + num_P num_G``).
    max_real_part : float, 1/s
        Largest real part of the poles (``-inf`` without poles).
    rhp_cancellations : tuple of complex, rad/s
        Closed-RHP poles cancelled by a zero.
    """

    stable: bool
    poles: np.ndarray
    max_real_part: float
    rhp_cancellations: tuple[complex, ...] = ()

    @classmethod
    def of_poles(cls, poles: np.ndarray, max_real_part: float | None = None,
                 rhp_cancellations=()) -> StabilityReport:
        """The report of closed-loop poles in s.

        Parameters
        ----------
        poles : numpy.ndarray, complex, rad/s
            The closed-loop poles.
        max_real_part : float or None, 1/s
            Their largest real part when the caller has it (default computed here).
        rhp_cancellations : sequence of complex, rad/s
            Closed-RHP poles cancelled by a zero.

        Returns
        -------
        StabilityReport
        """
        if max_real_part is None:
            max_real_part = float(np.max(poles.real)) if poles.size else -np.inf
        return cls(bool(max_real_part < 0), poles, max_real_part, tuple(rhp_cancellations))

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
                      cancel_rtol: float = CANCEL_RTOL, poles: np.ndarray | None = None,
                      cancellations: bool = True) -> StabilityReport:
    """Closed-loop poles of ``1 + P0 G``: roots of ``den_P den_G + num_P num_G``.

    Parameters
    ----------
    P0 : TransferFunction
        The plant (e.g. m/V; a python-control system is accepted).
    G : TransferFunction
        The controller (e.g. V/m or V/N).
    cancel_rtol : float
        Relative distance below which a pole and a zero count as cancelling.
    poles : numpy.ndarray or None, rad/s
        The roots of the characteristic polynomial when the caller has them (e.g. from
        a batched eigenvalue call, :class:`~hydroqft.qft.verify.Verifier`); default
        computed here.
    cancellations : bool
        Look for closed-RHP cancellations (``False``: the caller knows there are none).

    Returns
    -------
    StabilityReport
        Closed-loop poles, stability and closed-RHP cancellations.
    """
    P0 = _as_tf(P0, "P0")
    G = _as_tf(G, "G")
    if poles is None:
        char = np.polyadd(np.convolve(P0.den_coeffs, G.den_coeffs),
                          np.convolve(P0.num_coeffs, G.num_coeffs))
        nz = np.flatnonzero(char)
        if nz.size == 0:
            raise HydroqftError("characteristic polynomial 1 + P G is identically zero")
        char = char[nz[0]:]
        poles = np.roots(char) if char.size > 1 else np.array([], dtype=complex)
    canc = [] if not cancellations else (
        _cancellations(P0.poles(), G.zeros(), cancel_rtol)
        + _cancellations(G.poles(), P0.zeros(), cancel_rtol))
    return StabilityReport.of_poles(poles, rhp_cancellations=canc)


@dataclass(frozen=True)
class FamilyStability:
    """Per-plant :class:`StabilityReport` s; ``unstable``: indices failing ``ok``.

    Parameters
    ----------
    reports : tuple of StabilityReport
        One report per plant, in family order.
    """

    reports: tuple[StabilityReport, ...]

    @functools.cached_property
    def _unstable(self) -> tuple[int, ...]:
        return tuple(k for k, r in enumerate(self.reports) if not r.ok)

    @property
    def unstable(self) -> list[int]:
        """Indices of the members failing ``ok`` (found once; a new list each time)."""
        return list(self._unstable)

    @property
    def stable(self) -> bool:
        return not self._unstable

    @property
    def max_real_part(self) -> float:
        return max(r.max_real_part for r in self.reports)


def family_transfer_functions(family) -> list[TransferFunction] | None:
    """The plants of ``family`` as transfer functions.

    Parameters
    ----------
    family : PlantFamily, TransferFunction or sequence of TransferFunction
        The plants.

    Returns
    -------
    list of TransferFunction or None
        ``None`` for a family of measured frequency responses.

    Raises
    ------
    HydroqftError
        A member that is not a :class:`TransferFunction`.
    """
    if isinstance(family, PlantFamily):
        return family.transfer_functions
    if isinstance(family, TransferFunction):
        return [family]
    tfs = list(family)
    for k, tf in enumerate(tfs):
        if not isinstance(tf, TransferFunction):
            raise HydroqftError(f"plant {k} is a {type(tf).__name__}, not a TransferFunction")
    return tfs


def family_stability(family_tfs, G: TransferFunction) -> FamilyStability:
    """:func:`nominal_stability` for every plant.

    Parameters
    ----------
    family_tfs : PlantFamily, TransferFunction or sequence of TransferFunction
        The plants (a family built from transfer functions, not measured data).
    G : TransferFunction
        The controller.

    Returns
    -------
    FamilyStability
        One :class:`StabilityReport` per plant.
    """
    tfs = family_transfer_functions(family_tfs)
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

    Parameters
    ----------
    name : str
        Name of the spec (see :func:`~hydroqft.qft.specs.spec_names`).
    kind : str
        The spec's ``kind``.
    satisfied : bool
        No margin is negative and no known closed loop is unstable (see the module
        docstring).
    worst_margin_db : float, dB
        Least margin over frequency and plants.
    worst_frequency : float, rad/s
        Frequency of the least margin (the binding frequency).
    worst_plant : int or None
        Index of the plant with the least margin.
    omega : numpy.ndarray, rad/s
        ``(n,)`` frequencies checked.
    magnitude : numpy.ndarray
        ``(n, n_plants)`` checked ``|f|`` (linear, in the weight's unit).
    upper : numpy.ndarray
        ``(n,)`` upper bound (linear).
    lower : numpy.ndarray or None
        ``(n,)`` lower bound (linear; tracking only).
    margin_db : numpy.ndarray, dB
        ``(n, n_plants)`` margins (negative = violated).
    worst_side : str or None
        ``"upper"`` or ``"lower"``: the binding side of a band.
    margin_met : bool or None
        No margin is negative (the frequency-domain verdict alone); ``None``: the same
        as ``satisfied``.
    reason : str or None
        Why the spec is not satisfied although its margins are met (unstable closed
        loops); ``None`` otherwise.
    required_margin_db : float, dB
        The margin the spec requires (:attr:`~hydroqft.qft.specs.Spec.required_margin_db`).
    frequency_margin_db : numpy.ndarray or None, dB
        ``(n,)`` the margin held against the required one at each frequency
        (:meth:`~hydroqft.qft.specs.Spec.margin_curve_db`: the worst plant's margin; for
        tracking the allowed spread less the closed loops' spread).
    informative : numpy.ndarray of bool or None
        ``(n,)`` where that margin is informative
        (:meth:`~hydroqft.qft.specs.Spec.informative`; for tracking where
        ``|Tu|/|Tl|`` is at least 1 dB, away from the zero-width band at DC).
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
    margin_met: bool | None = None
    reason: str | None = None
    required_margin_db: float = 0.0
    frequency_margin_db: np.ndarray | None = field(default=None, repr=False)
    informative: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        if self.margin_met is None:
            object.__setattr__(self, "margin_met", bool(self.satisfied))

    def _curve(self) -> tuple[np.ndarray, np.ndarray]:
        if self.frequency_margin_db is None:
            return self.omega, self.worst_plant_margin_db
        sel = (np.ones(self.omega.size, bool) if self.informative is None
               else self.informative)
        return self.omega[sel], self.frequency_margin_db[sel]

    @property
    def informative_margin_db(self) -> float:
        """dB: least margin over the informative frequencies (``inf`` where there are none);
        it is the one held against :attr:`required_margin_db`."""
        _, m = self._curve()
        return float(np.min(m)) if m.size else np.inf

    @property
    def binding_frequency(self) -> float:
        """rad/s: where :attr:`informative_margin_db` is least (``nan`` without any)."""
        w, m = self._curve()
        return float(w[int(np.argmin(m))]) if m.size else np.nan

    @property
    def required_met(self) -> bool:
        """Satisfied, and with :attr:`required_margin_db` to spare at every informative
        frequency."""
        return bool(self.satisfied) and self.informative_margin_db >= self.required_margin_db

    def to_pandas(self):
        """The margins over frequency, one row per checked frequency (for plots).

        Returns
        -------
        pandas.DataFrame
            Columns ``omega`` (rad/s), ``worst_plant_margin_db`` (dB, the spec's own
            margin), ``frequency_margin_db`` (dB, the one held against the required
            margin), ``informative`` and, for a band, ``allowed_spread_db`` and
            ``spread_db`` (dB, ``|Tu|/|Tl|`` and ``max_k |F T_k| / min_k |F T_k|``).
        """
        import pandas as pd

        n = self.omega.size
        df = pd.DataFrame({"omega": self.omega,
                           "worst_plant_margin_db": self.worst_plant_margin_db,
                           "frequency_margin_db": (self.worst_plant_margin_db
                                                   if self.frequency_margin_db is None
                                                   else self.frequency_margin_db),
                           "informative": (np.ones(n, bool) if self.informative is None
                                           else self.informative)})
        if self.lower is not None and n:
            with np.errstate(divide="ignore", invalid="ignore"):
                db = 20.0 * np.log10(self.magnitude)
                df["allowed_spread_db"] = 20.0 * np.log10(self.upper / self.lower)
                df["spread_db"] = db.max(axis=1) - db.min(axis=1)
        return df

    @property
    def n_points(self) -> int:
        return int(self.omega.size)

    @property
    def worst_plant_margin_db(self) -> np.ndarray:
        """``(n,)`` dB: the worst plant's margin at each checked frequency (rad/s in
        :attr:`omega`); ``worst_frequency`` is the binding frequency, where it is least."""
        if self.margin_db is None or self.margin_db.size == 0:
            return np.zeros(0)
        return np.min(self.margin_db, axis=1)

    def to_json(self) -> dict:
        """The check as JSON-ready data.

        Returns
        -------
        dict
            ``{name, satisfied, worst_margin_db (dB), worst_frequency (rad/s),
            required_margin_db (dB), informative_margin_db (dB), binding_frequency
            (rad/s), required_margin_met}``; infinite or undefined values become
            ``None``; ``reason`` is added when the spec is not satisfied although its
            margins are met.
        """
        out = {"name": self.name, "satisfied": bool(self.satisfied),
               "worst_margin_db": _num(self.worst_margin_db),
               "worst_frequency": _num(self.worst_frequency),
               "required_margin_db": float(self.required_margin_db),
               "informative_margin_db": _num(self.informative_margin_db),
               "binding_frequency": _num(self.binding_frequency),
               "required_margin_met": self.required_met}
        if self.reason is not None:
            out["reason"] = self.reason
        return out

    @property
    def violated_frequencies(self) -> np.ndarray:
        """Frequencies at which at least one plant violates the spec."""
        if self.margin_db is None or self.margin_db.size == 0:
            return np.array([])
        return self.omega[np.any(self.margin_db < 0, axis=1)]


def _num(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


@dataclass(frozen=True, eq=False)
class VerificationResult:
    """Result of :func:`verify` (and of :func:`~hydroqft.qft.design.analyze`).

    Parameters
    ----------
    checks : tuple of SpecCheck
        One dense-grid check per spec (margins over frequency and plants, dB).
    stability : FamilyStability or None
        Closed-loop stability of every plant (``None``: not checked).
    controller, prefilter : TransferFunction or None
        The verified ``G`` and ``F`` (``F`` ``None``: none given, ``F = 1``).
    nominal : StabilityReport or None
        Stability of the nominal loop ``1 + P0 G`` where known.
    design : str or None
        Name of the design problem.
    source : str or None
        Where ``G``/``F`` come from: ``"thesis"``, ``"given"`` or ``"design"``.
    """

    checks: tuple[SpecCheck, ...]
    stability: FamilyStability | None = None
    controller: TransferFunction | None = None
    prefilter: TransferFunction | None = None
    nominal: StabilityReport | None = None
    design: str | None = None
    source: str | None = None

    def __post_init__(self):
        why = self.instability
        checks = tuple(dataclasses.replace(c, satisfied=bool(c.margin_met) and why is None,
                                           reason=None if why is None or not c.margin_met
                                           else why) for c in self.checks)
        object.__setattr__(self, "checks", checks)

    @property
    def instability(self) -> str | None:
        """Which known closed loops are unstable (``None``: none known to be).

        Returns
        -------
        str or None
            E.g. ``"closed loop unstable for 32 of 100 plants (first: [0, 3, 4])"``.
        """
        why = []
        if self.nominal is not None and not self.nominal.ok:
            why.append("nominal closed loop 1 + P0 G unstable")
        if self.stability is not None and not self.stability.stable:
            u = self.stability.unstable
            first = ", ".join(str(k) for k in u[:10]) + (", ..." if len(u) > 10 else "")
            why.append(f"closed loop unstable for {len(u)} of {len(self.stability.reports)} "
                       f"plants ([{first}])")
        if not why:
            return None
        return "; ".join(why) + ": its frequency-domain margins do not apply"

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
        """All specs satisfied: False as well when a known closed loop is unstable."""
        return all(c.satisfied for c in self.checks) and self.instability is None

    @property
    def ok(self) -> bool:
        """All specs satisfied and (where known) every closed loop stable."""
        return self.satisfied and (self.stability is None or self.stability.stable)

    @property
    def violated(self) -> list[str]:
        return [c.name for c in self.checks if not c.satisfied]

    @property
    def verdict(self) -> bool:
        """All specs met: every spec satisfied, the nominal loop known stable and every
        member of the family stable where checked (``qft.report.verdict`` of
        :meth:`to_json`)."""
        return bool(self.satisfied and self.nominal_stable
                    and (self.stability is None or self.stability.stable))

    @property
    def margins_met(self) -> bool:
        """:attr:`ok`, and every spec keeps its required margin
        (:attr:`SpecCheck.required_met`)."""
        return self.ok and all(c.required_met for c in self.checks)

    @property
    def short_of_margin(self) -> list[str]:
        """Specs that do not keep their required margin."""
        return [c.name for c in self.checks if not c.required_met]

    def to_pandas(self):
        """One row per spec.

        Returns
        -------
        pandas.DataFrame
            Columns name, kind, satisfied, worst_margin_db (dB), worst_frequency (rad/s),
            worst_plant, worst_side, n_points, required_margin_db (dB),
            informative_margin_db (dB), binding_frequency (rad/s), required_margin_met;
            :meth:`SpecCheck.to_pandas` gives one spec's margins over frequency.
        """
        import pandas as pd

        return pd.DataFrame([{
            "name": c.name, "kind": c.kind, "satisfied": c.satisfied,
            "worst_margin_db": c.worst_margin_db, "worst_frequency": c.worst_frequency,
            "worst_plant": c.worst_plant, "worst_side": c.worst_side,
            "n_points": c.n_points, "required_margin_db": c.required_margin_db,
            "informative_margin_db": c.informative_margin_db,
            "binding_frequency": c.binding_frequency,
            "required_margin_met": c.required_met} for c in self.checks])

    @property
    def nominal_stable(self) -> bool | None:
        """Nominal closed loop stable and free of RHP cancellations (``None``: unknown)."""
        return None if self.nominal is None else bool(self.nominal.ok)

    def summary_lines(self) -> list[str]:
        """The text of ``qft analyze``: G, F, the nominal loop, the sampled loop, one line per
        spec, from :meth:`to_json` (the numbers ``--json`` prints).

        Returns
        -------
        list of str
            One line each, margins in dB, frequencies in rad/s.
        """
        payload = self.to_json()
        ctrl = payload.get("controller") or {}
        pre = payload.get("prefilter") or {}
        lines = [f"G(s) = {ctrl.get('normalized', ctrl)}", f"F(s) = {pre.get('normalized', pre)}",
                 f"nominal closed loop stable: {payload.get('nominal_stable')}"]
        sampled = payload.get("sampled") or {}
        sampled_specs = {sp["name"]: sp for sp in sampled.get("specs", [])}
        if sampled.get("loop"):
            lp = sampled["loop"]
            lines.append(f"sampled loop: {lp['sample_rate_hz']:g} Hz, delay {lp['delay_s']:g} s "
                         f"(Tustin G x ZOH plant, up to {lp['nyquist_rad_s']:.4g} rad/s): "
                         f"closed loops stable: {sampled.get('family_stable')}, ok: "
                         f"{sampled.get('ok')}")
        elif sampled.get("error"):
            lines.append(f"sampled loop: not implementable: {sampled['error']}")
        for spec in payload.get("specs", []):
            lines.append(spec_line(spec, sampled_specs.get(spec["name"])))
        return lines

    def to_json(self) -> dict:
        """The verification as JSON-ready data (the CLI's ``--json`` output).

        Returns
        -------
        dict
            ``{design, source, controller, prefilter, nominal_stable, family_stable,
            satisfied, ok, margins_met, specs}``; ``controller``/``prefilter`` are ``{num,
            den, normalized}`` (descending powers), ``specs`` one :meth:`SpecCheck.to_json`
            each.
        """
        return {
            "design": self.design,
            "source": self.source,
            "controller": None if self.controller is None else self.controller.to_json(),
            "prefilter": None if self.prefilter is None else self.prefilter.to_json(),
            "nominal_stable": self.nominal_stable,
            "family_stable": None if self.stability is None else bool(self.stability.stable),
            "satisfied": bool(self.satisfied),
            "ok": bool(self.ok),
            "margins_met": bool(self.margins_met),
            "specs": [c.to_json() for c in self.checks],
        }

    def plot(self, ax=None):
        """Worst-plant margin (dB) of every spec over frequency (rad/s), 0 dB marked.

        Parameters
        ----------
        ax : matplotlib.axes.Axes or None
            Axes to draw into (default: a new figure's).

        Returns
        -------
        matplotlib.figure.Figure
            The figure of ``ax`` (or the new one).
        """
        from hydroqft.plotting.qft import plot_margins

        return plot_margins([(c.name, c.omega, c.worst_plant_margin_db) for c in self.checks],
                            ax=ax).figure

    def __repr__(self) -> str:
        return short_repr(type(self).__name__, verdict_head(self, self.design),
                          margin_items(self))

    def _repr_html_(self) -> str:
        return html_table(self)

    def __str__(self) -> str:
        lines = []
        for c in self.checks:
            flag = "ok  " if c.satisfied else "FAIL"
            lines.append(f"{flag} {c.name}: worst margin {c.worst_margin_db:.4g} dB at "
                         f"{c.worst_frequency:.4g} rad/s (plant {c.worst_plant}); margin "
                         f"{c.informative_margin_db:.4g} dB at {c.binding_frequency:.4g} "
                         f"rad/s, required {c.required_margin_db:g} dB: "
                         + ("met" if c.required_met else "NOT met")
                         + ("" if c.reason is None else f"; {c.reason}"))
        if self.stability is not None:
            u = self.stability.unstable
            lines.append("closed loops stable" if not u else f"UNSTABLE plants: {u}")
        return "\n".join(lines)


def verdict_head(res: VerificationResult, name: str | None) -> str:
    """The first words of a verification's ``repr``: its name and verdict.

    Parameters
    ----------
    res : VerificationResult
        The verification.
    name : str or None
        The design's name.

    Returns
    -------
    str
        E.g. ``"'force': NOT met (3/4 specs satisfied; violated: sensitivity)"``.
    """
    n_ok = sum(bool(c.satisfied) for c in res.checks)
    head = f"{name!r}: " if name else ""
    if res.verdict:
        head += f"all {len(res.checks)} specs met"
    else:
        head += (f"NOT met ({n_ok}/{len(res.checks)} specs satisfied"
                 + (f"; violated: {', '.join(res.violated)}" if res.violated else "")
                 + ("" if res.instability is None else "; unstable closed loops") + ")")
    if res.verdict and not res.margins_met:
        head += f", short of required margin: {', '.join(res.short_of_margin)}"
    return head


def margin_items(res: VerificationResult) -> list[tuple[str, str]]:
    """Key numbers of a verification's ``repr``: G, F and each spec's informative margin.

    Parameters
    ----------
    res : VerificationResult
        The verification.

    Returns
    -------
    list of (str, str)
        ``("G", ...)``, ``("F", ...)`` and one ``(spec, "x dB at w rad/s")`` per spec
        (the informative margin, dB, and its binding frequency, rad/s).
    """
    items = [("G", res.controller), ("F", res.prefilter)]
    items += [(c.name, f"{c.informative_margin_db:.3g} dB at {c.binding_frequency:.3g} rad/s")
              for c in res.checks]
    return items


def spec_line(spec: dict[str, Any], sp: dict[str, Any] | None) -> str:
    """One spec of ``qft analyze``: its worst and required margins (dB), and the sampled
    loop's verdict ``sp`` where there is one.

    Parameters
    ----------
    spec, sp : dict
        The spec's entry of :meth:`VerificationResult.to_json` and of its sampled loop
        (None: no sampled loop).

    Returns
    -------
    str
        The line.
    """
    mark = "ok " if spec["satisfied"] else "VIOLATED"
    margin = spec["worst_margin_db"]
    where = spec.get("worst_frequency")
    req, info = spec.get("required_margin_db"), spec.get("informative_margin_db")
    bind = spec.get("binding_frequency")
    need = ("" if req is None else
            f"; margin {info if info is None else round(info, 2)} dB"
            f"{'' if bind is None else f' at {bind:.3g} rad/s'}, required {req:g} dB: "
            + ("met" if spec.get("required_margin_met") else "NOT met"))
    line = (f"  {mark:8} {spec['name']:<24} worst margin "
            f"{margin if margin is None else round(margin, 2)} dB"
            f"{'' if where is None else f' at {where:.3g} rad/s'}{need}")
    if sp is not None:
        m, w = sp["worst_margin_db"], sp.get("worst_frequency")
        line += (f"; sampled {'ok' if sp['satisfied'] else 'VIOLATED'} "
                 f"{m if m is None else round(m, 2)} dB"
                 f"{'' if w is None else f' at {w:.3g} rad/s'}")
        if sp.get("required_margin_db") is not None:
            line += (", margin " + ("met" if sp.get("required_margin_met") else "NOT met"))
    return line
