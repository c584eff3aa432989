"""Exact closed-loop checks of the specs at a few frequencies for the loop shaper
(:class:`DirectChecks`, enforced by :func:`hydroqft.qft.loopshaping.shape_loop` like the
bounds)."""

from __future__ import annotations

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.qft.specs import LoopResponse, Spec

__all__ = ["DirectChecks"]

#: most plant responses one stacked evaluation of the exact checks holds (memory bound)
_BATCH_ELEMENTS = 200_000


class DirectChecks:
    """Exact closed-loop checks of the specs at a few frequencies, for :func:`shape_loop`.

    Bounds are exact per phase of their grid but interpolated between phases, which near a
    steep bound (a lightly damped disturbance resonance) can be off by a few hundredths of
    a dB.  At the frequencies given here the margin is instead computed directly from every
    plant's closed loop (``min`` over plants and specs, dB), by each spec's
    :meth:`~hydroqft.qft.specs.Spec.shaping_check`: ``|f| <= W`` specs as in
    :func:`~hydroqft.qft.analysis.verify`; tracking as the spread margin ``delta_dB -
    min(slack, delta_dB/2) - spread_dB`` or, when a prefilter ``F`` is given, as the margin
    of every ``|F T_k|`` inside ``[Tl, Tu]`` (the loop then adapts its closed-loop shape to
    that ``F``).
    :func:`~hydroqft.qft.design.design` adds the frequencies where verification failed.

    Parameters
    ----------
    family : PlantFamily
        The plants.
    specs : sequence of Spec
        The specifications.
    omega : array_like, rad/s
        Frequencies of the checks (> 0; duplicates removed).
    F : TransferFunction, optional
        A fixed prefilter (tracking then checks the band, not the spread).
    """

    def __init__(self, family, specs, omega, F=None):
        w = np.unique(np.asarray(omega, dtype=float))
        if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise HydroqftError("DirectChecks: omega must be frequencies > 0 (rad/s)")
        self.omega = w
        self._P = family.templates(w)                         # (F, K)
        self._f = None if F is None else F.freqresp(w)
        self._specs = []
        for spec in specs:
            if not isinstance(spec, Spec):
                raise HydroqftError(f"unsupported spec type {type(spec).__name__}; a spec "
                                    "derives from hydroqft.qft.specs.Spec")
            if np.any(spec.active(w)):
                self._specs.append(spec)
        self._checks = self._build(1)
        self._tiled: dict = {1: self._checks}

    def _build(self, copies: int):
        """``(omega, plants, [(active, check)])`` for ``copies`` stacked copies of the
        frequencies (``active`` ``None`` where the spec applies at every one; ``None`` when
        a spec cannot be evaluated that way, e.g. a weight given as one value per
        frequency)."""
        w = np.tile(self.omega, copies)
        P = np.tile(self._P, (copies, 1))
        f = None if self._f is None else np.tile(self._f, copies)
        try:
            acts = [spec.active(w) for spec in self._specs]
            return w, P, [(None if np.all(act) else act, spec.shaping_check(w, P, f))
                          for act, spec in zip(acts, self._specs, strict=True)]
        except HydroqftError:
            if copies == 1:
                raise
            return None

    @staticmethod
    def _reduce(built, g: np.ndarray) -> np.ndarray:
        w, P, checks = built
        loop = LoopResponse(w, P, g)
        # a NaN margin counts as -inf; the minimum over the checks active everywhere keeps a
        # NaN (np.minimum propagates it), replaced once at the end: the same numbers as
        # replacing each check's NaNs before its minimum (which starts from inf)
        m, nan_left = None, False
        for act, check in checks:
            v = check(loop)
            if act is None:
                m = v if m is None else np.minimum(m, v)
                nan_left = True
                continue
            v = np.where(np.isnan(v), -np.inf, v)
            if m is None:
                m = np.full(w.size, np.inf)
            elif nan_left:
                m, nan_left = np.where(np.isnan(m), -np.inf, m), False
            m = np.where(act, np.minimum(m, v), m)
        if m is None:
            return np.full(w.size, np.inf)
        return np.where(np.isnan(m), -np.inf, m) if nan_left else m

    def margins(self, g: np.ndarray) -> np.ndarray:
        """Worst margin over plants and specs per frequency.

        Parameters
        ----------
        g : numpy.ndarray, complex
            ``G(j omega)`` at :attr:`omega`, ``(n,)``; or ``(S, n)`` for ``S`` controllers
            at once (evaluated as stacked copies of the frequencies, in chunks).

        Returns
        -------
        numpy.ndarray, dB
            One margin per frequency (``inf`` where no spec applies), ``g``'s shape.
        """
        g = np.asarray(g)
        if g.ndim == 1:
            return self._reduce(self._checks, g)
        S, n = g.shape
        out = np.empty((S, n))
        step = max(1, min(S, _BATCH_ELEMENTS // max(1, n * self._P.shape[1])))
        for a in range(0, S, step):
            b = min(S, a + step)
            if b - a not in self._tiled:
                self._tiled[b - a] = self._build(b - a)
            built = self._tiled[b - a]
            if built is None:
                for c in range(a, b):
                    out[c] = self._reduce(self._checks, g[c])
            else:
                out[a:b] = self._reduce(built, g[a:b].ravel()).reshape(b - a, n)
        return out
