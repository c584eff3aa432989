"""Fast re-verification of one design after each edit of ``G``/``F``.

:class:`FastVerifier` runs the very :func:`hydroqft.qft.analysis.verify` that
``qft analyze`` runs, on the same grid and specs, so its margins are the same
numbers; only what does not depend on the controller is computed once per
design: the plants' (and disturbance paths') frequency responses are memoized
per frequency grid (:class:`CachedFamily`), and the closed-loop poles of the
whole family are found in one batched eigenvalue call instead of one
``numpy.roots`` per plant (RHP pole-zero cancellations are checked per plant
with :func:`~hydroqft.qft.analysis.nominal_stability` wherever one is possible).

For a sampled design (:attr:`~hydroqft.qft.design.Design.sampled`) the result is, as
``analyze()``'s, an :class:`~hydroqft.qft.sampled.AnalysisResult` whose ``sampled`` part
is :func:`~hydroqft.qft.sampled.verify_sampled`'s check of the implemented loop
(:class:`SampledVerifier`): the ZOH equivalents of the members, their responses on the
sampled grid, their discrete denominators and numerators (for the closed-loop
polynomials in z) and the intersample ratio are computed once per design; an edit only
discretizes ``G``/``F`` (Tustin, :func:`hydroqft.lti.implementation`) and combines.
"""

from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti import DiscreteTransferFunction, implementation, nyquist_frequency, zoh
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import (
    CANCEL_RTOL,
    FamilyStability,
    SpecCheck,
    StabilityReport,
    VerificationResult,
    nominal_stability,
    verify,
)
from hydroqft.qft.design import Design
from hydroqft.qft.sampled import CANCEL_RTOL as Z_CANCEL_RTOL
from hydroqft.qft.sampled import (
    GRID_POINTS,
    GRID_TOP,
    TRACKING_FLOOR,
    AnalysisResult,
    SampledVerification,
    closed_loop_stability,
    corner_notes,
    realizable_band,
    sampled_check,
    verify_sampled,
)
from hydroqft.qft.specs import LoopResponse, spec_names
from hydroqft.qft.templates import PlantFamily

__all__ = ["CachedFamily", "FastVerifier", "SampledVerifier", "step_responses"]


class CachedFamily(PlantFamily):
    """A :class:`PlantFamily` whose :meth:`templates` are computed once per grid.

    Parameters
    ----------
    base : PlantFamily
        The family to wrap (its plants, nominal and parameters are shared).
    """

    def __init__(self, base: PlantFamily):
        self.__dict__.update(base.__dict__)
        self._memo: dict[bytes, np.ndarray] = {}

    def templates(self, omega) -> np.ndarray:
        """The templates ``P_k(j omega)``, memoized by the grid's bytes (read-only).

        Parameters
        ----------
        omega : array_like, rad/s
            Frequencies.

        Returns
        -------
        numpy.ndarray, complex
            ``(n_freq, n_plants)`` responses.
        """
        w = np.ascontiguousarray(np.atleast_1d(np.asarray(omega, dtype=float)))
        key = w.tobytes()
        out = self._memo.get(key)
        if out is None:
            out = super().templates(w)
            out.setflags(write=False)
            self._memo[key] = out
        return out


def _companion_roots(char: np.ndarray) -> np.ndarray:
    """Roots of each row of ``char`` ``(m, n+1)`` (leading coefficients non-zero)."""
    m, n1 = char.shape
    n = n1 - 1
    if n == 0:
        return np.zeros((m, 0), dtype=complex)
    A = np.zeros((m, n, n))
    A[:, 0, :] = -char[:, 1:] / char[:, :1]
    if n > 1:
        idx = np.arange(n - 1)
        A[:, idx + 1, idx] = 1.0
    return np.linalg.eigvals(A).astype(complex)


def _rowconv(X: np.ndarray, g: np.ndarray) -> np.ndarray:
    m, a = X.shape
    out = np.zeros((m, a + g.size - 1))
    for j, gj in enumerate(g):
        out[:, j:j + a] += X * gj
    return out


def _padded(arrays: list[np.ndarray]) -> np.ndarray:
    width = max((a.size for a in arrays), default=0)
    out = np.full((len(arrays), max(width, 1)), np.nan + 0j)
    for k, a in enumerate(arrays):
        out[k, :a.size] = a
    return out


def _near(a: np.ndarray, b: np.ndarray, rtol: float) -> np.ndarray:
    """Rows of ``a`` ``(m, i)`` with an entry within ``rtol`` (relative) of an entry of
    ``b`` ``(m, j)`` or ``(j,)``; NaN entries never match."""
    if b.ndim == 1:
        b = np.broadcast_to(b, (a.shape[0], b.size))
    if a.shape[1] == 0 or b.shape[1] == 0:
        return np.zeros(a.shape[0], dtype=bool)
    d = np.abs(a[:, :, None] - b[:, None, :])
    scale = np.maximum(1.0, np.abs(a))[:, :, None]
    return np.any(d <= 10.0 * rtol * scale, axis=(1, 2))


def _z_suspect(poles: np.ndarray, zeros: np.ndarray) -> np.ndarray:
    """Rows with a pole ``|p| >= 1`` of ``poles`` ``(m, i)`` within the cancellation
    tolerance of a zero in ``zeros`` ``(m, j)`` or ``(j,)`` (NaN never matches)."""
    if zeros.ndim == 1:
        zeros = np.broadcast_to(zeros, (poles.shape[0], zeros.size))
    if poles.shape[1] == 0 or zeros.shape[1] == 0:
        return np.zeros(poles.shape[0], dtype=bool)
    with np.errstate(invalid="ignore"):
        outside = np.abs(poles) >= 1.0
        d = np.abs(poles[:, :, None] - zeros[:, None, :])
        tol = Z_CANCEL_RTOL * np.maximum(1.0, np.abs(poles))[:, :, None]
        return np.any((d <= tol) & outside[:, :, None], axis=(1, 2))


class SampledVerifier:
    """:func:`~hydroqft.qft.sampled.verify_sampled` of one sampled design for many
    controllers, on its default grid.

    Everything that does not depend on ``G``/``F`` is computed once: the ZOH equivalent
    ``P_d = zoh(P, T, delay)`` of every member, its response at ``e^{j omega T}`` on
    each spec's grid, the weights, the members' discrete ``A_P``/``B_P`` (grouped by
    order, for the closed-loop polynomials ``A_G A_P + B_G B_P``), their poles outside
    and zeros (cancellation checks) and the intersample ratio.

    Parameters
    ----------
    design : Design
        A sampled design problem (:attr:`~hydroqft.qft.design.Design.sampled`).
    """

    def __init__(self, design: Design):
        if design.sample_rate is None:
            raise HydroqftError("SampledVerifier needs a sampled design; set a sample rate")
        self.design = design
        self.fs, self.delay = float(design.sample_rate), float(design.delay)
        T, wn = 1.0 / self.fs, nyquist_frequency(self.fs)
        self.band = realizable_band(design)
        self.unavailable: str | None = None
        tfs = design.family.transfer_functions
        if tfs is None:
            try:
                verify_sampled(design, TransferFunction([1.0], [1.0]))
            except HydroqftError as exc:
                self.unavailable = str(exc)
            return
        tfs = list(tfs)
        memo: dict[int, DiscreteTransferFunction] = {}

        def disc(P: TransferFunction) -> DiscreteTransferFunction:
            if id(P) not in memo:
                memo[id(P)] = zoh(P, T, self.delay)
            return memo[id(P)]

        self.pds = [disc(P) for P in tfs]
        self.nominal_d = disc(design.nominal)
        grid = np.geomspace(1e-3, GRID_TOP * wn, GRID_POINTS)
        ends = [w for s in design.specs for w in (s.w_lo, s.w_hi)
                if np.isfinite(w) and grid[0] <= w <= grid[-1]]
        self.omega = np.unique(np.concatenate([grid, ends])) if ends else grid
        self._plants = np.column_stack([Pd.freqresp(self.omega) for Pd in self.pds])
        self._plants.setflags(write=False)
        cont = CachedFamily(PlantFamily.from_transfer_functions(tfs))
        self._specs = []
        for spec, name in zip(design.specs, spec_names(design.specs), strict=True):
            if spec.kind == "input_disturbance" and spec.disturbance_plants() is None:
                spec = dataclasses.replace(spec, disturbance_plant=cont)
            else:
                p2 = spec.disturbance_plants()
                if isinstance(p2, PlantFamily):
                    spec = spec.with_disturbance_plants(CachedFamily(p2))
            ends = [w for w in (spec.w_lo, spec.w_hi) if np.isfinite(w)
                    and grid[0] <= w <= grid[-1]]
            w_all = np.unique(np.concatenate([grid, ends])) if ends else grid
            sel = spec.active(w_all)
            w = w_all[sel]
            lower = spec.lower_weight(w_all, sel)
            if w.size == 0:
                empty = np.zeros((0, len(self.pds)))
                check = SpecCheck(name=name, kind=spec.kind, satisfied=True,
                                  worst_margin_db=np.inf, worst_frequency=np.nan,
                                  worst_plant=None, omega=w, magnitude=empty,
                                  upper=np.zeros(0),
                                  lower=None if lower is None else np.zeros(0),
                                  margin_db=empty, required_margin_db=spec.required_margin_db)
                self._specs.append((name, spec, w, None, None, None, None, check))
                continue
            at = np.searchsorted(self.omega, w)
            at = slice(int(at[0]), int(at[-1]) + 1) if at[-1] - at[0] + 1 == at.size else at
            self._specs.append((name, spec, w, at, spec.weight(w_all, sel), lower,
                                spec.informative(w_all, sel), None))
        self._groups = []
        by_order: dict[int, list[int]] = {}
        for k, Pd in enumerate(self.pds):
            by_order.setdefault(Pd.order, []).append(k)
        for idx in by_order.values():
            self._groups.append((np.array(idx), np.stack([self.pds[k].a for k in idx]),
                                 np.stack([self.pds[k].b for k in idx])))
        self._p_poles = _padded([Pd.poles() for Pd in self.pds])
        self._p_zeros = _padded([Pd.zeros() for Pd in self.pds])
        h = np.abs((1.0 - np.exp(-1j * grid * T)) / (1j * grid * T))
        ratio = np.column_stack([np.abs(P.freqresp(grid)) * h / np.abs(Pd.freqresp(grid))
                                 for P, Pd in zip(tfs, self.pds, strict=True)])
        ratio = np.where((grid <= self.band)[:, None], ratio, 0.0)
        i = int(np.argmax(np.max(ratio, axis=1)))
        self.intersample_db = float(20.0 * np.log10(np.max(ratio[i])))
        self.intersample_frequency = float(grid[i])
        self._static_notes = []
        if any(s.is_tracking for s in design.specs):
            self._static_notes.append(
                f"tracking: the lower bound Tl is checked where |Tl| >= "
                f"{20 * math.log10(TRACKING_FLOOR):g} dB (a Tustin prefilter is zero "
                "at the Nyquist frequency)")
        top = max((s.w_hi for s in design.specs), default=0.0)
        if top > wn:
            self._static_notes.append(
                f"specs reach {top:g} rad/s: checked up to the Nyquist frequency "
                f"{wn:.4g} rad/s of the {self.fs:g} Hz loop")

    def stability(self, Gd: DiscreteTransferFunction) -> FamilyStability:
        """Closed-loop stability in z of every member with the discrete controller.

        Parameters
        ----------
        Gd : DiscreteTransferFunction
            The implemented controller (``implementation(G, fs)``).

        Returns
        -------
        FamilyStability
            One :class:`StabilityReport` per member (poles in z).
        """
        reports: list[StabilityReport | None] = [None] * len(self.pds)
        for idx, PA, PB in self._groups:
            char = _rowconv(PA, Gd.a) + _rowconv(PB, Gd.b)
            fast = (char[:, 0] != 0) & (char[:, -1] != 0)
            roots = _companion_roots(char[fast]) if np.any(fast) else None
            rmax = np.max(np.abs(roots), axis=1).tolist() if roots is not None and \
                roots.shape[1] else [0.0] * int(np.count_nonzero(fast))
            j = 0
            for row, k in enumerate(idx):
                if not fast[row]:
                    reports[k] = closed_loop_stability(Gd, self.pds[k], char=char[row])
                    continue
                r = rmax[j]
                reports[k] = StabilityReport(r < 1.0, roots[j],
                                             math.log(r) / Gd.dt if r > 0 else -math.inf, ())
                j += 1
        gz, gp = Gd.zeros(), Gd.poles()
        suspect = _z_suspect(self._p_poles, gz)
        if np.any(np.abs(gp) >= 1.0):
            suspect |= _z_suspect(np.broadcast_to(gp, (len(self.pds), gp.size)), self._p_zeros)
        for k in np.flatnonzero(suspect):
            reports[k] = closed_loop_stability(Gd, self.pds[k], poles=reports[k].poles)
        return FamilyStability(tuple(reports))

    def verify(self, G: TransferFunction, F: TransferFunction | None,
               source: str | None = None) -> SampledVerification:
        """:func:`~hydroqft.qft.sampled.verify_sampled` ``(design, G, F)``.

        Parameters
        ----------
        G, F : TransferFunction
            Continuous controller and prefilter (``F`` ``None``: 1).
        source : str or None
            Recorded as the result's ``source``.

        Returns
        -------
        SampledVerification

        Raises
        ------
        HydroqftError
            A pole of ``G``/``F`` at or above the Nyquist frequency
            (:func:`hydroqft.lti.implementation`), or a family without transfer functions.
        """
        d = self.design
        Gd = implementation(G, self.fs, what="controller")
        Fd = None if F is None else implementation(F, self.fs, what="prefilter")
        if self.unavailable is not None:
            raise HydroqftError(self.unavailable)
        ctrl = Gd.freqresp(self.omega)
        pref = None if Fd is None else Fd.freqresp(self.omega)
        forward = self._plants * ctrl[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            sens = 1.0 / (1.0 + forward)
        checks = []
        for name, spec, w, at, upper, lower, informative, empty in self._specs:
            if empty is not None:
                checks.append(empty)
                continue
            loop = LoopResponse(w, self._plants[at], ctrl[at], None if pref is None
                                else pref[at])
            # LoopResponse's cached products, elementwise the same on the common grid
            vars(loop).update(forward=forward[at], loop=forward[at], sensitivity=sens[at])
            checks.append(sampled_check(name, spec, loop, upper, lower, informative))
        notes = corner_notes(G, self.band)
        in_band = not notes
        return SampledVerification(
            tuple(checks), self.stability(Gd), controller=G, prefilter=F,
            nominal=closed_loop_stability(Gd, self.nominal_d), design=d.name, source=source,
            sample_rate=self.fs, delay=self.delay, controller_d=Gd, prefilter_d=Fd,
            band=self.band, notes=tuple(notes + self._static_notes), in_band=in_band,
            intersample_db=self.intersample_db,
            intersample_frequency=self.intersample_frequency)


class FastVerifier:
    """:func:`~hydroqft.qft.design.analyze` of one design for many controllers.

    Parameters
    ----------
    design : Design
        The design problem.
    """

    def __init__(self, design: Design):
        self.design = design
        self.family = CachedFamily(design.family)
        specs = []
        for s in design.specs:
            p2 = s.disturbance_plants()
            specs.append(s.with_disturbance_plants(CachedFamily(p2))
                         if isinstance(p2, PlantFamily) else s)
        self.specs = tuple(specs)
        self.tfs = design.family.transfer_functions or []
        self._groups = []
        by_shape: dict[tuple[int, int], list[int]] = {}
        for k, P in enumerate(self.tfs):
            by_shape.setdefault((P.num_coeffs.size, P.den_coeffs.size), []).append(k)
        for idx in by_shape.values():
            self._groups.append((np.array(idx), np.stack([self.tfs[k].num_coeffs for k in idx]),
                                 np.stack([self.tfs[k].den_coeffs for k in idx])))
        poles = [P.poles() for P in self.tfs]
        self._rhp_poles = _padded([p[p.real >= -CANCEL_RTOL * np.maximum(1.0, np.abs(p))]
                                   for p in poles])
        self._zeros = _padded([P.zeros() for P in self.tfs])
        one = TransferFunction([1.0], [1.0])
        verify(self.family, one, None, self.specs, check_stability=False)   # fill the memo
        self._sampled: SampledVerifier | None = None
        self._sampled_lock = threading.Lock()

    @property
    def sampled(self) -> SampledVerifier | None:
        """The sampled loop's verifier of a sampled design (``None`` for a continuous
        one), built on first use (the ZOH equivalents of a 648-member family take a
        second or two; :meth:`prepare` builds it in the background)."""
        if not self.design.sampled:
            return None
        with self._sampled_lock:
            if self._sampled is None:
                self._sampled = SampledVerifier(self.design)
            return self._sampled

    def prepare(self) -> threading.Thread:
        """Build :attr:`sampled` in a background thread (a failure is raised again by
        the first :meth:`verify`, which waits for the build).

        Returns
        -------
        threading.Thread
            The started daemon thread.
        """
        def build() -> None:
            try:
                self.sampled  # noqa: B018 - the property builds the cache
            except Exception:  # noqa: BLE001, S110 - verify() raises it again
                pass

        t = threading.Thread(target=build, name="hydroqft-sampled-cache", daemon=True)
        t.start()
        return t

    def stability(self, G: TransferFunction) -> FamilyStability:
        """:func:`~hydroqft.qft.analysis.family_stability` of the family with ``G``.

        Parameters
        ----------
        G : TransferFunction
            The controller.

        Returns
        -------
        FamilyStability
            One :class:`StabilityReport` per plant.
        """
        gn, gd = G.num_coeffs, G.den_coeffs
        reports: list[StabilityReport | None] = [None] * len(self.tfs)
        for idx, NP, DP in self._groups:
            a, b = _rowconv(DP, gd), _rowconv(NP, gn)
            width = max(a.shape[1], b.shape[1])
            char = np.zeros((idx.size, width))
            char[:, width - a.shape[1]:] += a
            char[:, width - b.shape[1]:] += b
            nz = np.flatnonzero(np.any(char != 0, axis=0))
            char = char[:, nz[0]:] if nz.size else char
            fast = (char[:, 0] != 0) & (char[:, -1] != 0)
            roots = _companion_roots(char[fast]) if np.any(fast) else None
            j = 0
            for row, k in enumerate(idx):
                if not fast[row]:
                    reports[k] = nominal_stability(self.tfs[k], G)
                    continue
                p = roots[j]
                j += 1
                max_re = float(np.max(p.real)) if p.size else -np.inf
                reports[k] = StabilityReport(bool(max_re < 0), p, max_re, ())
        gz, gp = G.zeros(), G.poles()
        g_rhp = gp[gp.real >= -CANCEL_RTOL * np.maximum(1.0, np.abs(gp))]
        suspect = _near(self._rhp_poles, gz, CANCEL_RTOL)
        if g_rhp.size:
            suspect |= _near(self._zeros, g_rhp, CANCEL_RTOL)
        for k in np.flatnonzero(suspect):
            reports[k] = nominal_stability(self.tfs[k], G)
        return FamilyStability(tuple(reports))

    def verify(self, G: TransferFunction, F: TransferFunction | None,
               source: str = "shaper") -> VerificationResult:
        """The verification :func:`~hydroqft.qft.design.analyze` gives for ``G``/``F``.

        For a sampled design, an :class:`~hydroqft.qft.sampled.AnalysisResult`: the
        continuous checks and, in ``sampled``, the implemented loop's
        (:meth:`SampledVerifier.verify`; ``sampled_error`` the one-line refusal where
        ``G``/``F`` cannot be sampled).

        Parameters
        ----------
        G : TransferFunction
            The controller.
        F : TransferFunction or None
            The prefilter (``None``: ``F = 1``).
        source : str
            Recorded as the result's ``source``.

        Returns
        -------
        VerificationResult
            With ``stability``, ``nominal``, ``design`` and ``source`` set.
        """
        d = self.design
        res = verify(self.family, G, F, self.specs, check_stability=False)
        stab = self.stability(G) if self.tfs else None
        res = dataclasses.replace(res, stability=stab, nominal=nominal_stability(d.nominal, G),
                                  design=d.name, source=source)
        if self.sampled is None:
            return res
        base = {f.name: getattr(res, f.name) for f in dataclasses.fields(VerificationResult)}
        try:
            s = self.sampled.verify(G, F, source=source)
        except HydroqftError as exc:
            return AnalysisResult(**base, sampled=None, sampled_error=str(exc))
        return AnalysisResult(**base, sampled=s)


def step_responses(tfs: list[TransferFunction], G: TransferFunction,
                   F: TransferFunction | None, t: np.ndarray, poles: list[np.ndarray]
                   ) -> np.ndarray:
    """Unit-step responses of ``F P_k G / (1 + P_k G)`` by partial fractions, vectorized.

    Parameters
    ----------
    tfs : list of TransferFunction
        The plants ``P_k``.
    G, F : TransferFunction
        Controller and prefilter (``F`` ``None``: 1).
    t : numpy.ndarray, s
        Time points (from 0).
    poles : list of numpy.ndarray, rad/s
        The closed-loop poles of each plant (:meth:`FastVerifier.stability`).

    Returns
    -------
    numpy.ndarray
        ``(n_plants, n_t)`` responses (output per unit reference); a plant whose poles
        repeat (where partial fractions are ill-conditioned) is simulated with
        :meth:`TransferFunction.step` instead.
    """
    F = TransferFunction([1.0], [1.0]) if F is None else F
    fp = F.poles()
    out = np.empty((len(tfs), t.size))
    for k, P in enumerate(tfs):
        lam = np.concatenate([poles[k], fp])
        num = np.polymul(np.polymul(P.num_coeffs, G.num_coeffs), F.num_coeffs)
        char = np.polyadd(np.polymul(P.den_coeffs, G.den_coeffs),
                          np.polymul(P.num_coeffs, G.num_coeffs))
        den = np.polymul(char, F.den_coeffs)
        sep = np.where(np.eye(lam.size, dtype=bool), np.inf,
                       np.abs(lam[:, None] - lam[None, :]))
        if lam.size and (np.min(sep) < 1e-6 * max(1.0, float(np.max(np.abs(lam))))
                         or np.any(np.abs(lam) < 1e-12) or num.size >= den.size):
            out[k] = (F * P * G / (1 + P * G)).step(t) if num.size < den.size else np.nan
            continue
        dden = np.polyder(den)
        r = np.polyval(num, lam) / (lam * np.polyval(dden, lam))
        dc = num[-1] / den[-1]
        with np.errstate(over="ignore", invalid="ignore"):
            y = dc + np.real(np.exp(np.outer(t, lam)) @ r)
        out[k] = y
    return out
