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
rounded.  Verdict rules: a spec's margins are met (:attr:`SpecCheck.margin_met`)
iff its worst margin is ``>= 0``; a spec is **satisfied** iff its margins are met
*and* every closed loop whose stability is known (the nominal ``1 + P0 G`` and
every member of the family) is stable: the frequency response of an unstable
loop says nothing about its closed loop, so no row reads "satisfied" then
(:attr:`SpecCheck.reason` says why).  The overall :attr:`VerificationResult.satisfied`
is the conjunction of the rows, hence False for any unstable loop as well.

:func:`nominal_stability` / :func:`family_stability` check conditions (a) and
(b) of the QFT stability theorem (closed-loop poles from the characteristic
polynomial ``den_P den_G + num_P num_G`` and closed right-half-plane pole-zero
cancellations in ``P G``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction, as_transfer_function
from hydroqft.qft.bounds import BoundSet
from hydroqft.qft.checks import CANCEL_RTOL as CANCEL_RTOL
from hydroqft.qft.checks import FamilyStability as FamilyStability
from hydroqft.qft.checks import SpecCheck as SpecCheck
from hydroqft.qft.checks import StabilityReport as StabilityReport
from hydroqft.qft.checks import VerificationResult as VerificationResult
from hydroqft.qft.checks import default_verification_grid as default_verification_grid
from hydroqft.qft.checks import family_stability as family_stability
from hydroqft.qft.checks import family_transfer_functions as family_transfer_functions
from hydroqft.qft.checks import nominal_stability as nominal_stability
from hydroqft.qft.verify import Verifier

# the records and stability functions are hydroqft.qft.checks' (importable from here too)
__all__ = ["FamilyStepResponses", "family_step_responses", "loop_check", "verify"]

def verify(family, G: TransferFunction, F: TransferFunction | None = None,
           specs: Sequence = (), omega=None, *, check_stability: bool = True
           ) -> VerificationResult:
    """Check ``specs`` for every plant on a dense grid (see module docstring).

    Each spec states its closed loop, weights and margin
    (:class:`~hydroqft.qft.specs.Spec`); this function is one call of
    :class:`~hydroqft.qft.verify.Verifier` (build one to verify many controllers with
    the family's responses computed once).

    Parameters
    ----------
    family : PlantFamily or list of TransferFunction
        The plants.
    G : TransferFunction
        The controller.
    F : TransferFunction or None
        The prefilter (default 1: tracking then checks ``|T_k|`` itself).
    specs : sequence of Spec
        The specifications; each uses the grid points within its ``[w_lo, w_hi]``.
    omega : array_like or None, rad/s
        Frequencies; default :func:`default_verification_grid` (400 points, 1e-3..1e3)
        plus each spec's finite ``w_lo``/``w_hi`` inside it.
    check_stability : bool
        Attach :func:`family_stability` (transfer-function families only).

    Returns
    -------
    VerificationResult
        With ``controller`` ``G`` and ``prefilter`` ``F`` (``None`` when not given).
    """
    G = as_transfer_function(G, "G")
    return Verifier(family, specs, omega, check_stability=check_stability).verify(G, F)


# --------------------------------------------------------------------------- time responses
@dataclass(frozen=True, eq=False)
class FamilyStepResponses:
    """Closed-loop unit-step responses of every plant.

    Parameters
    ----------
    t : numpy.ndarray, s
        ``(n_t,)`` time points.
    reference : numpy.ndarray
        ``(n_plants, n_t)`` unit-step responses of ``F T_k`` (output per unit
        reference, e.g. m/m).
    disturbance : numpy.ndarray
        ``(n_plants, n_t)`` unit-step responses of ``P2_k/(1+L_k)`` (output per
        unit disturbance, e.g. N/N or m/N).
    """

    t: np.ndarray
    reference: np.ndarray
    disturbance: np.ndarray


def family_step_responses(family_tfs, G: TransferFunction, F: TransferFunction | None, t,
                          disturbance_plants=None) -> FamilyStepResponses:
    """Closed-loop step responses of every plant (thesis Figs. 4.4 and 4.17-4.19).

    ``disturbance_plants``: ``None`` (``P2 = P_k``), one TF, or one TF per plant.
    Responses are to unit steps; scale by the step size (e.g. 1000 N).

    Parameters
    ----------
    family_tfs : PlantFamily, TransferFunction or sequence of TransferFunction
        The plants ``P_k`` (transfer functions).
    G : TransferFunction
        The controller.
    F : TransferFunction or None
        The prefilter (``None``: ``F = 1``).
    t : array_like, s
        Time points, increasing from 0.
    disturbance_plants : TransferFunction or sequence of TransferFunction, optional
        The disturbance paths ``P2_k`` (e.g. N/N or m/N for a force disturbance).

    Returns
    -------
    FamilyStepResponses
        Reference and disturbance step responses, one row per plant.
    """
    tfs = family_transfer_functions(family_tfs)
    if not tfs:
        raise HydroqftError("family_step_responses needs transfer functions")
    G = as_transfer_function(G, "G")
    F = TransferFunction([1.0], [1.0]) if F is None else as_transfer_function(F, "F")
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

    Uses :meth:`BoundSet.margin_db`.

    Parameters
    ----------
    bounds : BoundSet
        The bounds (frequencies in rad/s).
    L0_at_design_freqs : array_like, complex, or TransferFunction
        ``L0(j omega)`` aligned with ``bounds.omega``, or ``L0`` as a transfer
        function (evaluated there).
    spec : str or None
        Name of one spec; ``None``: the composite bound.

    Returns
    -------
    numpy.ndarray, dB
        One margin per bound frequency: positive inside, negative outside.
    """
    if isinstance(L0_at_design_freqs, TransferFunction):
        vals = L0_at_design_freqs.freqresp(bounds.omega)
    else:
        vals = np.atleast_1d(np.asarray(L0_at_design_freqs, dtype=complex))
    if vals.shape != bounds.omega.shape:
        raise HydroqftError(f"L0 has {vals.size} values but the bounds have "
                            f"{bounds.omega.size} design frequencies; give one per frequency")
    return np.array([bounds.margin_db(f, v, spec) for f, v in enumerate(vals)])
