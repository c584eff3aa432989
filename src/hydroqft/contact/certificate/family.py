"""The dwell-time certificate over both design families (every member pair).

No common quadratic Lyapunov function exists for the thesis families
(:func:`hydroqft.contact.certificate.modes.common_lyapunov` proves the LMI infeasible), so
each pair (position member i, force member j) — one fixed, unknown plant per mode —
gets its own Lyapunov pair, and the family's dwell is the largest pair's. Per member
several Lyapunov functions are tried (discrete Lyapunov equation at decay margins
:data:`~hydroqft.contact.certificate.dwell.MARGINS`), every environment stiffness of
``stiffness`` is certified, and two bounds are computed for every pair:

* ``rate_jump``: the classical multiple-Lyapunov bound from the contraction factors
  and the jump ratios (:func:`~hydroqft.contact.certificate.dwell.required_dwell`);
* ``tau_step``: the same Lyapunov functions with the tau-sample force-mode map instead
  of its bound ``rho^tau``: ``mu_pf * max V_p(M_fp A_f^(tau-1) xi) / V_f(xi) < 1``
  (valid for longer dwells because V_f does not increase in force mode). Never
  larger than ``rate_jump``; the certified dwell.

Jump ratios are squared spectral norms ``||R_to M R_from^-1||^2`` with ``P = R^T R``
(Cholesky), batched over all pairs. The pair that sets the bound is then re-certified
by the tau-step LMI of :func:`~hydroqft.contact.certificate.dwell.refine_pair_dwell`
(how conservative the family bound is for that pair) and searched by brute force for
divergent periodic switching (how far below the bound instability really starts).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydroqft._deprecated import renamed_attribute
from hydroqft._display import fmt, html_table, short_repr
from hydroqft.contact.certificate.dwell import (
    MARGINS,
    MAX_DWELL,
    jump_ratio,
    periodic_divergence,
    refine_pair_dwell,
    required_dwell,
    switch_matrix,
)
from hydroqft.contact.certificate.modes import (
    ModeCertificate,
    contraction_factor,
    member_lyapunov,
    scaling,
)
from hydroqft.errors import HydroqftError

__all__ = ["DwellCertificate", "certify_dwell", "configured_dwell_samples"]


def configured_dwell_samples(min_dwell: float, fs: float) -> int:
    """Force-mode samples the switching logic guarantees (``t - t_switch >= min_dwell``
    checked every sample, so at least one).

    Parameters
    ----------
    min_dwell : float, s
        The configured minimum force-mode time.
    fs : float, Hz
        Sampling rate.

    Returns
    -------
    int
        Samples (>= 1).
    """
    return max(1, int(math.ceil(min_dwell * fs - 1e-9)))


@dataclass(frozen=True)
class DwellCertificate:
    """Dwell certificate of the contact task over both families.

    ``dwell_samples``: force-mode samples (position mode: one sample, as the switching
    logic allows) that make every contact sequence stable for every member pair and
    every k_e of ``stiffness``; None when not certifiable. ``rate_jump_samples``,
    ``symmetric_samples`` (same dwell in both modes) and ``common_samples`` (common P
    per mode, when both exist) are the other bounds. ``worst``: the pair that sets
    the bound, with its rates and balanced jump ratio; ``refined_samples`` its dwell by
    the tau-step LMI; ``brute_force`` its periodic switching below the bound that
    diverges. ``configured_samples``: the switching logic's force-mode minimum;
    ``covered``: whether it reaches the certified dwell.

    Attributes
    ----------
    bumpless : bool
        Bumpless switching (else the controller states are reset at a switch).
    stiffness : tuple of float, N/m
        Environment stiffnesses k_e of the jump maps.
    sample_rate : float, Hz
        Controller sampling rate.
    dwell_samples : int or None
        The certified force-mode dwell, samples (``None``: not certifiable).
    rate_jump_samples, symmetric_samples, common_samples : int or None
        The other bounds, samples.
    worst : dict
        The pair that sets the bound, with its rates and balanced jump ratio.
    refined_samples : int or None
        The worst pair's dwell by the tau-step LMI, samples.
    brute_force : dict
        The worst pair's periodic switching search below the bound.
    configured_samples : int
        The switching logic's force-mode minimum dwell, samples.
    hysteresis : float, N
        The configured hysteresis (reported only).
    reason : str
        Why no dwell was certified (``""`` otherwise).
    """

    bumpless: bool
    stiffness: tuple[float, ...]
    sample_rate: float
    dwell_samples: int | None
    rate_jump_samples: int | None
    symmetric_samples: int | None
    common_samples: int | None
    worst: dict[str, Any]
    refined_samples: int | None
    brute_force: dict[str, Any]
    configured_samples: int
    hysteresis: float
    reason: str = ""


    fs = renamed_attribute("sample_rate", "fs")
    @property
    def covered(self) -> bool:
        return self.dwell_samples is not None and self.configured_samples >= self.dwell_samples

    def to_json(self) -> dict[str, Any]:
        """The certificate as JSON-ready data.

        Returns
        -------
        dict
            ``{switch, stiffness (N/m), dwell_samples, dwell_seconds (s),
            rate_jump_dwell_samples, symmetric_dwell_samples, common_p_dwell_samples,
            worst_pair, worst_pair_lmi_dwell_samples, brute_force, configured_samples,
            configured_hysteresis (N), covered, reason}``.
        """
        return {"switch": "bumpless" if self.bumpless else "reset",
                "stiffness": list(self.stiffness), "dwell_samples": self.dwell_samples,
                "dwell_seconds": (None if self.dwell_samples is None
                                  else self.dwell_samples / self.sample_rate),
                "rate_jump_dwell_samples": self.rate_jump_samples,
                "symmetric_dwell_samples": self.symmetric_samples,
                "common_p_dwell_samples": self.common_samples,
                "worst_pair": self.worst,
                "worst_pair_lmi_dwell_samples": self.refined_samples,
                "brute_force": self.brute_force,
                "configured_samples": self.configured_samples,
                "configured_hysteresis": self.hysteresis, "covered": self.covered,
                "reason": self.reason}

    def __repr__(self) -> str:
        head = (f"{'bumpless' if self.bumpless else 'reset'} switching at "
                f"{self.sample_rate:g} Hz: " + ("not certifiable" if self.dwell_samples is None
                                                else f"dwell {self.dwell_samples} samples"))
        return short_repr(type(self).__name__, head, [
            ("configured", f"{self.configured_samples} samples"), ("covered", self.covered),
            ("stiffness", "[" + ", ".join(fmt(k) for k in self.stiffness) + "] N/m")]
            + ([("reason", self.reason)] if self.reason else []))

    def _repr_html_(self) -> str:
        return html_table(self)

    def to_pandas(self) -> Any:
        """The dwell bounds, one row each.

        Returns
        -------
        pandas.DataFrame
            Indexed by ``bound`` (``certified``, ``rate_jump``, ``symmetric``,
            ``common_p``, ``worst_pair_lmi``, ``configured``): ``samples`` (NaN where
            none) and ``seconds`` (s, at the sample rate).
        """
        import pandas as pd

        bounds = {"certified": self.dwell_samples, "rate_jump": self.rate_jump_samples,
                  "symmetric": self.symmetric_samples, "common_p": self.common_samples,
                  "worst_pair_lmi": self.refined_samples,
                  "configured": self.configured_samples}
        n = [math.nan if v is None else float(v) for v in bounds.values()]
        df = pd.DataFrame({"samples": n, "seconds": [v / self.sample_rate for v in n]},
                          index=pd.Index(list(bounds), name="bound"))
        return df


def _factors(cert: ModeCertificate,
             margins: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per member and margin: rho, R (P = R^T R) and R^-1, as stacked arrays."""
    mode = cert.mode
    T = scaling(mode.members[mode.nominal].A)
    Ti = np.linalg.inv(T)
    n = mode.n_states
    rho = np.zeros((len(mode.members), len(margins)))
    R = np.zeros((len(mode.members), len(margins), n, n))
    for i, m in enumerate(mode.members):
        r = m.spectral_radius
        if r >= 1.0:
            raise HydroqftError(f"{mode.name} member {i} is not stable (spectral radius "
                                f"{r:.6f}); no dwell time can make the switching stable")
        for c, mg in enumerate(margins):
            # in the well-conditioned coordinates T xi: P = T^T P_T T = R^T R
            S = T @ m.A @ Ti
            PT = member_lyapunov(S, r + mg * (1.0 - r))
            R[i, c] = np.linalg.cholesky(PT).T @ T
            rho[i, c] = contraction_factor(S, PT)
    return rho, R, np.linalg.inv(R)


def _sq_norms(X: np.ndarray) -> np.ndarray:
    """Squared spectral norms of a stack of matrices (last two axes)."""
    return np.linalg.eigvalsh(np.swapaxes(X, -1, -2) @ X)[..., -1]


def _dwell_from(x: np.ndarray) -> np.ndarray:
    """tau = 1 where x < 0, else floor(x) + 2 (inf beyond MAX_DWELL or for nan)."""
    out = np.where(x < 0, 1.0, np.floor(x) + 2.0)
    return np.where(np.isfinite(out) & (out <= MAX_DWELL), out, np.inf)


@dataclass(frozen=True, eq=False)
class _PairTensors:
    """Every member pair's Lyapunov factors and switch matrices, batched.

    Axes: i position member, c its margin, j force member, d its margin, k stiffness.

    Attributes
    ----------
    rho_a, rho_b : ndarray
        (I, C) and (J, D) contraction factors per sample of the position and force
        members' Lyapunov functions.
    Ra : ndarray
        (I, C, na, na) position factors ``R`` of ``P = R^T R``.
    Rib : ndarray
        (J, D, nb, nb) inverse force factors ``R^-1``.
    Mpf, Mfp : ndarray
        (I, K, nb, na) position-to-force and (J, K, na, nb) force-to-position switch
        matrices.
    Ab : ndarray
        (J, nb, nb) force members' state matrices.
    mu_ab : ndarray
        (I, C, J, D, K) jump ratios ``||Rb[j,d] Mpf[i,k] Ria[i,c]||^2`` into force mode.
    """

    rho_a: np.ndarray
    rho_b: np.ndarray
    Ra: np.ndarray
    Rib: np.ndarray
    Mpf: np.ndarray
    Mfp: np.ndarray
    Ab: np.ndarray
    mu_ab: np.ndarray

    def nu(self, tau: int) -> np.ndarray:
        """(I, C, J, D, K) ratios ``||Ra[i,c] Mfp[j,k] A_f[j]^(tau-1) Rib[j,d]||^2`` of
        tau samples in force mode and the switch back."""
        Apow = np.array([np.linalg.matrix_power(A, tau - 1) for A in self.Ab])
        Z = np.einsum("jkpq,jqr->jkpr", self.Mfp, Apow)
        W = np.einsum("jkpr,jdrs->jdkps", Z, self.Rib)
        return _sq_norms(np.einsum("icup,jdkps->icjdkus", self.Ra, W))

    def cycle_growth(self, tau: int) -> np.ndarray:
        """(I, C, J, D) worst-stiffness growth of V_p over a cycle with tau force samples."""
        return np.max(self.mu_ab * self.nu(tau), axis=-1)

    def passes(self, tau: int) -> np.ndarray:
        """(I, J) whether some Lyapunov choice certifies the pair at tau force samples."""
        return np.any(self.cycle_growth(tau) < 1.0, axis=(1, 3))


def _stiffnesses(stiffness: Sequence[float]) -> list[float]:
    """The environment stiffnesses as floats, refused unless all positive (N/m)."""
    ks = [float(k) for k in stiffness]
    if not ks or min(ks) <= 0:
        raise HydroqftError("stiffness: give positive environment stiffnesses k_e (N/m)")
    return ks


def _pair_tensors(position: ModeCertificate, force: ModeCertificate, ks: list[float], *,
                  bumpless: bool, margins: Sequence[float]) -> _PairTensors:
    """Lyapunov factors of every member and switch matrices of every pair and k_e."""
    pm, fm = position.mode, force.mode
    rho_a, Ra, Ria = _factors(position, margins)
    rho_b, Rb, Rib = _factors(force, margins)
    Mpf = np.array([[switch_matrix(pm, i, fm, k, bumpless=bumpless) for k in ks]
                    for i in range(len(pm.members))])          # (I, K, nb, na)
    Mfp = np.array([[switch_matrix(fm, j, pm, 1.0 / k, bumpless=bumpless) for k in ks]
                    for j in range(len(fm.members))])          # (J, K, na, nb)
    # mu_ab[i, c, j, d, k] = || Rb[j,d] Mpf[i,k] Ria[i,c] ||^2
    X = np.einsum("ikpq,icqr->ickpr", Mpf, Ria)
    mu_ab = _sq_norms(np.einsum("jdsp,ickpr->icjdksr", Rb, X))
    Ab = np.array([m.A for m in fm.members])
    return _PairTensors(rho_a, rho_b, Ra, Rib, Mpf, Mfp, Ab, mu_ab)


@dataclass(frozen=True, eq=False)
class _RateJump:
    """The rate/jump-ratio bounds of every pair and Lyapunov choice.

    Attributes
    ----------
    product : ndarray
        (I, C, J, D) ``max over k_e of mu_ab nu(1)``: the balanced jump ratio squared.
    dwell : ndarray
        (I, C, J, D) force-mode dwell by :func:`required_dwell`'s formula, samples
        (inf: none).
    symmetric : ndarray
        (I, C, J, D) the same dwell in both modes, samples (inf: none).
    """

    product: np.ndarray
    dwell: np.ndarray
    symmetric: np.ndarray

    @property
    def per_pair(self) -> np.ndarray:
        """(I, J) best Lyapunov choice's dwell per pair, samples."""
        return self.dwell.min(axis=(1, 3))

    @property
    def bound(self) -> float:
        """The family's rate/jump dwell (the worst pair's), samples."""
        return float(self.per_pair.max())

    @property
    def symmetric_bound(self) -> float:
        """The family's symmetric dwell, samples."""
        return float(self.symmetric.min(axis=(1, 3)).max())


def _rate_jump(t: _PairTensors) -> _RateJump:
    """The classical multiple-Lyapunov bounds from the rates and jump ratios."""
    prod = np.max(t.mu_ab * t.nu(1), axis=-1)                    # (I, C, J, D)
    lb = np.log(t.rho_b)[None, None, :, :]
    la = np.log(t.rho_a)[:, :, None, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        rj = _dwell_from(np.log(prod) / (-2.0 * lb))
        sym = _dwell_from(np.log(prod) / (-2.0 * (la + lb)))
    return _RateJump(prod, rj, sym)


def _tau_step_dwell(t: _PairTensors, rate_jump: float) -> float:
    """Smallest force-mode dwell that passes every pair by the tau-step map, samples
    (bisection below the rate/jump bound, which passes; inf when that is inf)."""
    if not math.isfinite(rate_jump):
        return math.inf
    hi = int(rate_jump)
    if t.passes(1).all():
        return 1.0
    lo = 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if t.passes(mid).all():
            hi = mid
        else:
            lo = mid
    return float(hi)


def _bound_pair(t: _PairTensors, rate: _RateJump, tau_step: float) -> tuple[int, int]:
    """(position member, force member) that sets the bound: the pair failing one sample
    below it with the largest growth, or the rate/jump bound's worst pair."""
    if math.isfinite(tau_step) and tau_step > 1:
        growth = t.cycle_growth(int(tau_step) - 1)
        fail = ~np.any(growth < 1.0, axis=(1, 3))
        s = growth.min(axis=(1, 3))
        i, j = np.unravel_index(np.argmax(np.where(fail, s, -np.inf)), s.shape)
    else:
        rj_pair = rate.per_pair
        i, j = np.unravel_index(np.argmax(rj_pair), rj_pair.shape)
    return int(i), int(j)


def _worst_pair(t: _PairTensors, rate: _RateJump, i: int, j: int) -> dict[str, Any]:
    """The pair's best Lyapunov choice: rates, balanced jump ratio, rate/jump dwell."""
    rj = rate.dwell[i, :, j, :]
    c, d = np.unravel_index(np.argmin(rj), rj.shape)
    p = float(rate.product[i, c, j, d])
    pair_dwell = rate.per_pair[i, j]
    return {"position_member": i, "force_member": j, "rho_position": float(t.rho_a[i, c]),
            "rho_force": float(t.rho_b[j, d]), "mu_balanced": math.sqrt(p),
            "rate_jump_dwell_samples": _samples(pair_dwell)}


def _common_dwell(position: ModeCertificate, force: ModeCertificate,
                  t: _PairTensors) -> int | None:
    """Dwell from the common P of each mode (None unless both exist)."""
    if not (position.common.feasible and force.common.feasible):
        return None
    Pp, Pf = position.common.P, force.common.P
    mab = max(jump_ratio(M, Pp, Pf) for row in t.Mpf for M in row)
    mba = max(jump_ratio(M, Pf, Pp) for row in t.Mfp for M in row)
    return required_dwell(position.common.rho, force.common.rho, mab, mba)


def _brute_force(position: ModeCertificate, force: ModeCertificate, t: _PairTensors,
                 i: int, j: int, dwell: int | None, brute_max: int) -> dict[str, Any]:
    """Periodic switching of pair (i, j) up to ``brute_max`` position samples and past
    the dwell in force mode: how far below the bound divergence starts."""
    brute: dict[str, Any] = {"position_member": i, "force_member": j}
    if dwell is None:
        return brute
    A_p, A_f = position.mode.members[i].A, force.mode.members[j].A
    nb = max(brute_max, dwell + 5)
    grid = np.max([periodic_divergence(A_p, A_f, t.Mpf[i, k], t.Mfp[j, k], max_a=brute_max,
                                       max_b=nb)
                   for k in range(t.Mpf.shape[1])], axis=0)
    div = np.argwhere(grid > 1.0)
    brute.update({
        "max_position_samples": brute_max, "max_force_samples": nb,
        "max_cycle_spectral_radius_at_or_above_dwell": float(np.max(grid[:, dwell - 1:])),
        "divergent_cycles": int(div.shape[0]),
        "longest_divergent_force_samples": (int(div[:, 1].max()) + 1 if div.size
                                            else None)})
    return brute


def _samples(x: float) -> int | None:
    """A dwell in samples as int, None when infinite."""
    return None if not math.isfinite(x) else int(x)


def certify_dwell(position: ModeCertificate, force: ModeCertificate, *,
                  stiffness: Sequence[float], bumpless: bool, min_dwell: float = 0.0,
                  hysteresis: float = 0.0, margins: Sequence[float] = MARGINS,
                  brute_max: int = 40, refine: bool = True) -> DwellCertificate:
    """Minimum force-mode dwell for every contact sequence over both families.

    Parameters
    ----------
    position, force : ModeCertificate
        From :func:`hydroqft.contact.certificate.modes.certify_mode`.
    stiffness : sequence of float, N/m
        Environment stiffnesses k_e of the jump maps (box extremes, the rig's value).
    bumpless : bool
        Switch with bumpless transfer (True) or controller reset (False).
    min_dwell : float, s
        Configured force-mode dwell, compared with the certificate.
    hysteresis : float, N
        Configured hysteresis (reported; it does not bound the dwell here).
    margins : sequence of float
        Decay margins of the per-member Lyapunov functions tried.
    brute_max : int
        Largest position-mode segment of the brute-force periodic search.
    refine : bool
        Re-certify the pair that sets the bound by the tau-step LMI.

    Returns
    -------
    DwellCertificate
        Dwell, bounds, worst pair, brute force and the comparison with the configuration.
    """
    ks = _stiffnesses(stiffness)
    t = _pair_tensors(position, force, ks, bumpless=bumpless, margins=margins)
    rate = _rate_jump(t)
    tau_step = _tau_step_dwell(t, rate.bound)
    i, j = _bound_pair(t, rate, tau_step)
    common = _common_dwell(position, force, t)
    dwell = _samples(tau_step)
    if common is not None and (dwell is None or common < dwell):
        dwell = common
    refined = None
    if refine and dwell is not None:
        refined = refine_pair_dwell(position.mode.members[i].A, force.mode.members[j].A,
                                    list(t.Mpf[i]), list(t.Mfp[j]), upper=dwell)
    fs = position.mode.sample_rate
    return DwellCertificate(
        bumpless=bumpless, stiffness=tuple(ks), sample_rate=fs, dwell_samples=dwell,
        rate_jump_samples=_samples(rate.bound), symmetric_samples=_samples(rate.symmetric_bound),
        common_samples=common, worst=_worst_pair(t, rate, i, j), refined_samples=refined,
        brute_force=_brute_force(position, force, t, i, j, dwell, brute_max),
        configured_samples=configured_dwell_samples(min_dwell, fs),
        hysteresis=float(hysteresis),
        reason="" if dwell is not None else "no finite dwell certifies every member pair")
