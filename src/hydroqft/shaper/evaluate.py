"""Fast re-verification of one design after each edit of ``G``/``F``.

:class:`FastVerifier` is :func:`hydroqft.qft.design.analyze` for many controllers: the
engine's :class:`~hydroqft.qft.verify.Verifier` of the continuous loop and, for a sampled
design (:attr:`~hydroqft.qft.problem.DesignProblem.sampled`), of the sampled loop that runs
(Tustin ``G``/``F``, ZOH members), each built once per design (the family's responses on
the verification grid, the ZOH equivalents, the members' poles and zeros) and called
after every edit, so the margins are ``qft analyze``'s to the last digit.  The sampled
verifier is built in the background while the page loads (:meth:`FastVerifier.prepare`).
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np

from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import FamilyStability, VerificationResult
from hydroqft.qft.problem import DesignProblem
from hydroqft.qft.sampled import with_sampled
from hydroqft.qft.verify import Verifier

__all__ = ["DELAYED_VERIFIERS", "FastVerifier", "step_responses"]

#: sampled verifiers kept for delays other than the design's own (one per delay value)
DELAYED_VERIFIERS = 4


class FastVerifier:
    """:func:`~hydroqft.qft.design.analyze` of one design for many controllers.

    Parameters
    ----------
    design : DesignProblem
        The design problem.
    """

    def __init__(self, design: DesignProblem):
        self.design = design
        self.continuous = Verifier(design)
        self.tfs = design.family.transfer_functions or []
        self._sampled: Verifier | None = None
        self._sampled_lock = threading.Lock()
        self._delayed: dict[float, Verifier] = {}

    @property
    def sampled(self) -> Verifier | None:
        """The sampled loop's verifier of a sampled design (``None`` for a continuous
        one), built on first use (the ZOH equivalents of a 648-member family take a
        second or two; :meth:`prepare` builds it in the background)."""
        if not self.design.sampled:
            return None
        with self._sampled_lock:
            if self._sampled is None:
                self._sampled = Verifier(self.design, sample_rate=self.design.sample_rate)
            return self._sampled

    def sampled_for(self, delay: float = 0.0) -> Verifier | None:
        """The sampled loop's verifier with an extra loop delay ``delay`` (s) on top of the
        design's own (the ZOH members with ``e^{-s (design.delay + delay)}``, exact for
        any delay); built on first use and kept for :data:`DELAYED_VERIFIERS` values.

        Parameters
        ----------
        delay : float, s
            The page's delay element (0: :attr:`sampled`).

        Returns
        -------
        Verifier or None
            ``None`` for a continuous design.
        """
        if not delay or not self.design.sampled:
            return self.sampled
        with self._sampled_lock:
            v = self._delayed.get(delay)
            if v is None:
                v = Verifier(self.design, sample_rate=self.design.sample_rate,
                             delay=self.design.delay + delay)
                if len(self._delayed) >= DELAYED_VERIFIERS:
                    self._delayed.pop(next(iter(self._delayed)))
                self._delayed[delay] = v
            return v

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

    def stability(self, G: TransferFunction) -> FamilyStability | None:
        """:func:`~hydroqft.qft.analysis.family_stability` of the family with ``G``.

        Parameters
        ----------
        G : TransferFunction
            The controller.

        Returns
        -------
        FamilyStability or None
            One :class:`~hydroqft.qft.analysis.StabilityReport` per plant (``None`` for
            a family of measured responses).
        """
        return self.continuous.stability(G)

    def verify(self, G: TransferFunction, F: TransferFunction | None,
               source: str = "shaper", *, delay: float = 0.0,
               delay_model: TransferFunction | None = None) -> VerificationResult:
        """The verification :func:`~hydroqft.qft.design.analyze` gives for ``G``/``F``.

        For a sampled design, an :class:`~hydroqft.qft.sampled.AnalysisResult`: the
        continuous checks and, in ``sampled``, the implemented loop's (``sampled_error``
        the one-line refusal where ``G``/``F`` cannot be sampled).

        Parameters
        ----------
        G : TransferFunction
            The controller (its rational part).
        F : TransferFunction or None
            The prefilter (``None``: ``F = 1``).
        source : str
            Recorded as the result's ``source``.
        delay : float, s
            A loop delay in series with ``G``: the sampled loop checks it exactly
            (:meth:`sampled_for`).
        delay_model : TransferFunction, optional
            Its rational model in the continuous loop (a Pade approximant; the
            continuous checks run with ``G delay_model``).

        Returns
        -------
        VerificationResult
            With ``stability``, ``nominal``, ``design`` and ``source`` set.
        """
        if not delay:
            res = self.continuous.verify(G, F, source=source)
            sampled = self.sampled
            return res if sampled is None else with_sampled(res, self.design, sampled)
        Gm = G if delay_model is None else G * delay_model
        res = self.continuous.verify(Gm, F, source=source)
        sampled = self.sampled_for(delay)
        if sampled is None:
            return res
        # the sampled loop runs the rational G, the delay is in its ZOH members
        return with_sampled(dataclasses.replace(res, controller=G), self.design, sampled)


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
