"""Fast re-verification of one design after each edit of ``G``/``F``.

:class:`FastVerifier` runs the very :func:`hydroqft.qft.analysis.verify` that
``qft analyze`` runs, on the same grid and specs, so its margins are the same
numbers; only what does not depend on the controller is computed once per
design: the plants' (and disturbance paths') frequency responses are memoized
per frequency grid (:class:`CachedFamily`), and the closed-loop poles of the
whole family are found in one batched eigenvalue call instead of one
``numpy.roots`` per plant (RHP pole-zero cancellations are checked per plant
with :func:`~hydroqft.qft.analysis.nominal_stability` wherever one is possible).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import (
    CANCEL_RTOL,
    FamilyStability,
    StabilityReport,
    VerificationResult,
    nominal_stability,
    verify,
)
from hydroqft.qft.design import Design
from hydroqft.qft.templates import PlantFamily

__all__ = ["CachedFamily", "FastVerifier", "step_responses"]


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
        return dataclasses.replace(res, stability=stab, nominal=nominal_stability(d.nominal, G),
                                   design=d.name, source=source)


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
