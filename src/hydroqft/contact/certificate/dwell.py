"""Dwell time that makes any contact sequence safe (multiple Lyapunov functions).

The contact task alternates between the position mode (a) and the force mode (b).
With a Lyapunov function ``V_i = xi^T P_i xi`` per mode, contraction ``rho_i`` per
sample in its mode, and jump ratios ``mu_ab = max V_b(after) / V_a(before)`` over
the switch a -> b (and ``mu_ba``), a cycle a -> b -> a with ``tau_a`` samples in a and
``tau_b`` in b changes V by at most::

    c = mu_ab mu_ba rho_a^(2 (tau_a - 1)) rho_b^(2 (tau_b - 1))

so ``c < 1`` for every admissible cycle makes the switched linear system globally
uniformly exponentially stable for every switching sequence that respects the dwell
times. (Two modes alternate, so the cycle bound is exact bookkeeping, not an extra
assumption.) The mode the switch leaves runs its last sample in the jump: the
bumpless map reads the last output, so the switch matrix ``M_ab`` maps the state at
the last sample in a to the state at the first sample in b and ``mu_ab`` is its
generalized eigenvalue ``lambda_max(M_ab^T P_b M_ab, P_a)``; the ratio
``lambda_max(P_a) / lambda_min(P_b)`` of the issue is its bound for ``M = I``.

The switching logic of the rig (:mod:`hydroqft.sim.loop`) enforces a dwell only in
force mode (``min_dwell``); position mode can last one sample. The certified dwell
is therefore the force-mode dwell with one sample of position mode
(:func:`required_dwell`), beside the symmetric dwell for both modes
(:func:`symmetric_dwell`).

Jump maps of the rig (:func:`switch_matrix`): the plant state is physical, so the
output-derivative coordinates map by the environment stiffness (``f = k_e (x - x*)``:
``(f, f') = k_e (x, x')``, and back by 1/k_e); the incoming controller is reset
(linear part zero) or bumpless (holds the last output: ``z = hold_state * u``); the
incoming prefilter starts at its steady state on the current measurement. Set-point
and equilibrium offsets make the real jump affine; the certificate covers its linear
part (bounded offsets then give a bounded state, and convergence once switching
stops).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import eigh

from hydroqft.contact.certificate.modes import (
    ModeLoops,
    contraction_factor,
    scaled_member_lyapunov,
    scaling,
)
from hydroqft.errors import HydroqftError

__all__ = [
    "PairDwell",
    "adversarial_growth",
    "cycle_matrix",
    "jump_ratio",
    "pair_dwell",
    "periodic_divergence",
    "refine_pair_dwell",
    "required_dwell",
    "switch_matrix",
    "symmetric_dwell",
]

#: fractions of the gap between a member's spectral radius and 1 tried as its
#: certified contraction (a faster decay costs a larger jump ratio; the dwell takes the best)
MARGINS = (0.05, 0.15, 0.35, 0.6, 0.85)
#: samples beyond which a dwell is reported as not certifiable
MAX_DWELL = 100_000
#: strict decrease per cycle required by :func:`refine_pair_dwell`
GC_MARGIN = 1e-6
#: accepted violation of its LMIs by the returned P (relative to max |P|)
GC_TOLERANCE = 1e-9


def jump_ratio(M: np.ndarray, P_from: np.ndarray, P_to: np.ndarray) -> float:
    """``max over xi of V_to(M xi) / V_from(xi)``: the largest generalized eigenvalue of
    ``(M^T P_to M, P_from)``.

    Parameters
    ----------
    M : ndarray
        (n_to, n_from) switch matrix.
    P_from, P_to : ndarray
        Positive definite Lyapunov matrices of the two modes.

    Returns
    -------
    float
        mu (dimensionless, V is quadratic).
    """
    S = M.T @ P_to @ M
    lam = eigh(0.5 * (S + S.T), 0.5 * (P_from + P_from.T), eigvals_only=True)
    return float(max(lam[-1], 0.0))


def required_dwell(rho_a: float, rho_b: float, mu_ab: float, mu_ba: float,
                   dwell_a: int = 1) -> int | None:
    """Smallest samples in mode b that make every a -> b -> a cycle contract, given at
    least ``dwell_a`` samples in mode a.

    Parameters
    ----------
    rho_a, rho_b : float
        Contraction factors per sample (< 1).
    mu_ab, mu_ba : float
        Jump ratios of the two switches.
    dwell_a : int
        Minimum samples in mode a (1: no dwell there).

    Returns
    -------
    int or None
        tau_b >= 1 with ``mu_ab mu_ba rho_a^(2(tau_a-1)) rho_b^(2(tau_b-1)) < 1``; None
        when no finite dwell below :data:`MAX_DWELL` does it.
    """
    if not (rho_a < 1.0 and rho_b < 1.0) or mu_ab <= 0 or mu_ba <= 0:
        return None
    x = (math.log(mu_ab * mu_ba) + 2 * (dwell_a - 1) * math.log(rho_a)) / (
        -2.0 * math.log(rho_b))
    if x < 0:
        return 1
    tau = int(math.floor(x)) + 2
    return tau if tau <= MAX_DWELL else None


def symmetric_dwell(rho_a: float, rho_b: float, mu_ab: float, mu_ba: float) -> int | None:
    """Smallest tau with ``mu_ab mu_ba (rho_a rho_b)^(2 (tau - 1)) < 1``: the dwell in
    samples, the same in both modes, that makes every switching sequence stable.

    Parameters
    ----------
    rho_a, rho_b : float
        Contraction factors per sample (< 1).
    mu_ab, mu_ba : float
        Jump ratios.

    Returns
    -------
    int or None
        The dwell in samples; None when not certifiable.
    """
    if not (rho_a < 1.0 and rho_b < 1.0) or mu_ab <= 0 or mu_ba <= 0:
        return None
    x = math.log(mu_ab * mu_ba) / (-2.0 * math.log(rho_a * rho_b))
    if x < 0:
        return 1
    tau = int(math.floor(x)) + 2
    return tau if tau <= MAX_DWELL else None


def switch_matrix(src: ModeLoops, member: int, dst: ModeLoops, gain: float, *,
                  bumpless: bool) -> np.ndarray:
    """Linear part of the switch from mode ``src`` to mode ``dst``.

    Maps the state at the last sample in ``src`` (its ``member``'s loop runs that
    sample) to the state at the first sample in ``dst``.

    Parameters
    ----------
    src, dst : ModeLoops
        The two modes (plants of one order).
    member : int
        Index of the ``src`` member whose plant runs the last sample.
    gain : float
        Output map between the plant coordinates: ``k_e`` (N/m) from position to force,
        ``1/k_e`` back.
    bumpless : bool
        True: the incoming controller holds the last output; False: it is reset.

    Returns
    -------
    ndarray
        (dst.n_states, src.n_states).
    """
    if src.n_plant != dst.n_plant:
        raise HydroqftError(f"the {src.name} and {dst.name} plants have different orders "
                            f"({src.n_plant}, {dst.n_plant}); no physical jump map")
    m = src.members[member]
    n_p = src.n_plant
    R = np.zeros((n_p, src.n_states))
    R[:, :n_p] = m.Phi
    R += np.outer(m.Gamma, m.K_u)
    plant = gain * R
    ctrl = (np.outer(dst.hold_state, m.K_u) if bumpless
            else np.zeros((dst.n_controller, src.n_states)))
    pref = np.outer(dst.prefilter_state, plant[0])
    return np.vstack([plant, ctrl, pref])


def cycle_matrix(A_a: np.ndarray, A_b: np.ndarray, M_ab: np.ndarray, M_ba: np.ndarray,
                 tau_a: int, tau_b: int) -> np.ndarray:
    """State map of one cycle: ``M_ba A_b^(tau_b - 1) M_ab A_a^(tau_a - 1)``.

    Parameters
    ----------
    A_a, A_b : ndarray
        Mode state matrices.
    M_ab, M_ba : ndarray
        Switch matrices (each includes the last sample of the mode it leaves).
    tau_a, tau_b : int
        Samples in each mode (>= 1).

    Returns
    -------
    ndarray
        (n_a, n_a).
    """
    return (M_ba @ np.linalg.matrix_power(A_b, tau_b - 1) @ M_ab
            @ np.linalg.matrix_power(A_a, tau_a - 1))


def periodic_divergence(A_a: np.ndarray, A_b: np.ndarray, M_ab: np.ndarray,
                        M_ba: np.ndarray, *, max_a: int, max_b: int) -> np.ndarray:
    """Spectral radius of the cycle matrix for every periodic sequence (tau_a, tau_b).

    A value above 1 means that periodic switching diverges (a brute-force lower bound
    on any dwell certificate).

    Parameters
    ----------
    A_a, A_b, M_ab, M_ba : ndarray
        As :func:`cycle_matrix`.
    max_a, max_b : int
        Largest samples per mode tried.

    Returns
    -------
    ndarray
        (max_a, max_b) array, entry [tau_a - 1, tau_b - 1].
    """
    out = np.zeros((max_a, max_b))
    Pa = np.stack([np.linalg.matrix_power(A_a, k) for k in range(max_a)])
    Pb = np.eye(A_b.shape[0])
    for jb in range(max_b):
        left = M_ba @ Pb @ M_ab
        # every tau_a at once: the stacked products and eigenvalues are those of one matrix
        # at a time (the same BLAS and LAPACK calls per matrix), 2-5x faster
        out[:, jb] = np.max(np.abs(np.linalg.eigvals(left @ Pa)), axis=-1)
        Pb = A_b @ Pb
    return out


def adversarial_growth(A_a: np.ndarray, A_b: np.ndarray, M_ab: np.ndarray, M_ba: np.ndarray,
                       *, dwell_a: int, dwell_b: int, cycles: int = 200, sequences: int = 50,
                       spread: int = 3, seed: int = 0) -> float:
    """Largest ``||xi_end|| / ||xi_0||`` over random switching sequences that respect
    the dwell times (each segment ``dwell + U{0..spread}`` samples; the first sequence
    is the periodic one at exactly the dwell times), started from the worst direction
    of the periodic cycle (its dominant singular vector) and from random ones.

    Parameters
    ----------
    A_a, A_b, M_ab, M_ba : ndarray
        As :func:`cycle_matrix`.
    dwell_a, dwell_b : int
        Minimum samples in each mode.
    cycles : int
        Cycles per sequence.
    sequences : int
        Number of sequences.
    spread : int
        Largest extra samples per segment.
    seed : int
        Random seed.

    Returns
    -------
    float
        The growth (below 1: every tried sequence converged).
    """
    rng = np.random.default_rng(seed)
    C0 = cycle_matrix(A_a, A_b, M_ab, M_ba, dwell_a, dwell_b)
    x0 = np.linalg.svd(C0)[2][0]
    worst = 0.0
    for s in range(sequences):
        x = x0.copy() if s % 2 == 0 else rng.standard_normal(A_a.shape[0])
        x /= np.linalg.norm(x)
        for _ in range(cycles):
            ta = dwell_a + (0 if s == 0 else int(rng.integers(0, spread + 1)))
            tb = dwell_b + (0 if s == 0 else int(rng.integers(0, spread + 1)))
            x = cycle_matrix(A_a, A_b, M_ab, M_ba, ta, tb) @ x
            nx = np.linalg.norm(x)
            if not np.isfinite(nx) or nx > 1e12:
                return math.inf
        worst = max(worst, float(np.linalg.norm(x)))
    return worst


@dataclass(frozen=True)
class PairDwell:
    """Dwell certificate of one pair of mode matrices (one plant per mode).

    ``dwell_b``: samples in mode b (force) with one sample of mode a (position);
    ``symmetric``: the same dwell in both modes; the contraction factors and jump
    ratios of the Lyapunov pair that gave the smallest ``dwell_b``. The jump ratios are
    balanced (P_b scaled so that ``mu_ab = mu_ba``): only their product is invariant.

    Attributes
    ----------
    rho_a, rho_b : float
        Contraction factors per sample of the position (a) and force (b) modes.
    mu_ab, mu_ba : float
        Jump ratios of the Lyapunov functions at a switch a to b and b to a.
    dwell_b : int or None
        Force-mode dwell (samples) that certifies the pair; ``None``: none does.
    symmetric : int or None
        The dwell (samples) that certifies the pair when both modes dwell as long.
    """

    rho_a: float
    rho_b: float
    mu_ab: float
    mu_ba: float
    dwell_b: int | None
    symmetric: int | None

    def to_json(self) -> dict[str, Any]:
        """The pair's certificate as JSON-ready data.

        Returns
        -------
        dict
            ``{rho_position, rho_force, mu_position_to_force, mu_force_to_position,
            dwell_force_samples, symmetric_dwell_samples}``.
        """
        return {"rho_position": self.rho_a, "rho_force": self.rho_b,
                "mu_position_to_force": self.mu_ab, "mu_force_to_position": self.mu_ba,
                "dwell_force_samples": self.dwell_b, "symmetric_dwell_samples": self.symmetric}


def _lyapunov_choices(A: np.ndarray, T: np.ndarray,
                      margins: Sequence[float]) -> list[tuple[float, np.ndarray]]:
    r = float(np.max(np.abs(np.linalg.eigvals(A))))
    if r >= 1.0:
        return []
    out = []
    for m in margins:
        P = scaled_member_lyapunov(A, T, r + m * (1.0 - r))
        out.append((contraction_factor(A, P), P))
    return out


def _best(choices_a, choices_b, Ms_ab, Ms_ba) -> PairDwell:
    """Best dwell over Lyapunov choices; Ms_* are lists of switch matrices (one per k_e
    value), taken with the same k_e in both directions."""
    best: PairDwell | None = None
    for ra, Pa in choices_a:
        for rb, Pb in choices_b:
            mus = [(jump_ratio(Mab, Pa, Pb), jump_ratio(Mba, Pb, Pa))
                   for Mab, Mba in zip(Ms_ab, Ms_ba, strict=True)]
            mab, mba = max(mus, key=lambda m: m[0] * m[1])
            # only the product is coordinate-free (scaling P_b scales the two ratios
            # inversely): report the balanced pair sqrt(mu_ab mu_ba) for both
            mab = mba = math.sqrt(mab * mba)
            d = required_dwell(ra, rb, mab, mba)
            cand = PairDwell(ra, rb, mab, mba, d, symmetric_dwell(ra, rb, mab, mba))
            key = math.inf if d is None else d
            if best is None or key < (math.inf if best.dwell_b is None else best.dwell_b):
                best = cand
    if best is None:
        return PairDwell(math.inf, math.inf, math.inf, math.inf, None, None)
    return best


def pair_dwell(A_a: np.ndarray, A_b: np.ndarray, M_ab: np.ndarray | Sequence[np.ndarray],
               M_ba: np.ndarray | Sequence[np.ndarray], *,
               margins: Sequence[float] = MARGINS) -> PairDwell:
    """Dwell certificate of a two-mode switched linear system.

    Lyapunov functions per mode from the discrete Lyapunov equation at several
    certified decay rates (``margins`` of the gap to 1); the pair with the smallest
    mode-b dwell is returned.

    Parameters
    ----------
    A_a, A_b : ndarray
        Mode state matrices (Schur stable).
    M_ab, M_ba : ndarray or sequence of ndarray
        Switch matrices (each including the last sample of the mode left); a sequence
        gives alternatives (e.g. per environment stiffness), all certified.
    margins : sequence of float
        Fractions of ``1 - spectral radius`` tried.

    Returns
    -------
    PairDwell
        The certificate.
    """
    Ms_ab = [M_ab] if isinstance(M_ab, np.ndarray) else list(M_ab)
    Ms_ba = [M_ba] if isinstance(M_ba, np.ndarray) else list(M_ba)
    ca = _lyapunov_choices(A_a, scaling(A_a), margins)
    cb = _lyapunov_choices(A_b, scaling(A_b), margins)
    return _best(ca, cb, Ms_ab, Ms_ba)


def _gc_feasible(A_a: np.ndarray, A_b: np.ndarray, Ms_ab: list[np.ndarray],
                 Ms_ba: list[np.ndarray], tau: int, solver: str) -> bool:
    import cvxpy as cp

    n_a, n_b = A_a.shape[0], A_b.shape[0]
    Pa = cp.Variable((n_a, n_a), symmetric=True)
    Pb = cp.Variable((n_b, n_b), symmetric=True)
    Ak = np.linalg.matrix_power(A_b, tau - 1)

    def sym(X: Any) -> Any:
        return 0.5 * (X + X.T)

    cons = [Pa >> np.eye(n_a), Pb >> np.eye(n_b), sym(Pa - A_a.T @ Pa @ A_a) >> 0,
            sym(Pb - A_b.T @ Pb @ A_b) >> 0]
    cons += [sym(Pa - M.T @ Pb @ M) >> 0 for M in Ms_ab]
    cons += [sym((1.0 - GC_MARGIN) * Pb - (M @ Ak).T @ Pa @ (M @ Ak)) >> 0 for M in Ms_ba]
    prob = cp.Problem(cp.Minimize(0), cons)
    try:
        with warnings.catch_warnings():
            # "Solution may be inaccurate" (status optimal_inaccurate): refused below, and
            # an optimal answer is checked a posteriori, so the solver's warning adds nothing
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
    except cp.error.SolverError:
        return False
    if prob.status != "optimal" or Pa.value is None or Pb.value is None:
        return False
    # a posteriori check of the returned matrices (not the solver's word)
    Va, Vb = np.asarray(Pa.value), np.asarray(Pb.value)
    scale = max(np.abs(Va).max(), np.abs(Vb).max())
    checks = [Va - A_a.T @ Va @ A_a, Vb - A_b.T @ Vb @ A_b]
    checks += [Va - M.T @ Vb @ M for M in Ms_ab]
    checks += [Vb - (M @ Ak).T @ Va @ (M @ Ak) for M in Ms_ba]
    return (min(np.linalg.eigvalsh(Va)[0], np.linalg.eigvalsh(Vb)[0]) > 0 and
            all(np.linalg.eigvalsh(0.5 * (C + C.T))[0] >= -GC_TOLERANCE * scale
                for C in checks))


def refine_pair_dwell(A_a: np.ndarray, A_b: np.ndarray, M_ab: np.ndarray | Sequence[np.ndarray],
                      M_ba: np.ndarray | Sequence[np.ndarray], *, upper: int,
                      solver: str | None = None) -> int | None:
    """Dwell of a two-mode pair by the tau-step LMI of Geromel and Colaneri (2006).

    Finds P_a, P_b with ``A_i^T P_i A_i <= P_i`` (V non-increasing in each mode),
    ``M_ab^T P_b M_ab <= P_a`` (the switch into b does not raise V) and
    ``(M_ba A_b^(tau-1))^T P_a (M_ba A_b^(tau-1)) < P_b`` (after tau samples in b the
    switch back lands below where b started), so every cycle with at least one sample
    in a and tau in b contracts. Less conservative than the rate/jump-ratio bound of
    :func:`required_dwell` (it uses the tau-step map, not its bound rho^tau), one LMI
    per tried tau; bisection (feasibility is monotone in tau).

    Parameters
    ----------
    A_a, A_b : ndarray
        Mode state matrices.
    M_ab, M_ba : ndarray or sequence of ndarray
        Switch matrices (alternatives, all certified).
    upper : int
        A dwell known to be certifiable (e.g. :func:`pair_dwell`'s), the bisection's top.
    solver : str, optional
        cvxpy solver (default Clarabel, else SCS).

    Returns
    -------
    int or None
        The smallest certified dwell in samples of mode b, None if ``upper`` fails too.
    """
    import cvxpy as cp

    solver = solver or ("CLARABEL" if "CLARABEL" in cp.installed_solvers() else "SCS")
    Ms_ab = [M_ab] if isinstance(M_ab, np.ndarray) else list(M_ab)
    Ms_ba = [M_ba] if isinstance(M_ba, np.ndarray) else list(M_ba)
    Ta, Tb = scaling(A_a), scaling(A_b)
    Tai, Tbi = np.linalg.inv(Ta), np.linalg.inv(Tb)
    Sa, Sb = Ta @ A_a @ Tai, Tb @ A_b @ Tbi
    Sab = [Tb @ M @ Tai for M in Ms_ab]
    Sba = [Ta @ M @ Tbi for M in Ms_ba]
    # balance the two modes' units (e.g. m against N): scale b's coordinates so that the
    # switch matrices have comparable norms; without it the LMI is badly conditioned
    c = math.sqrt(max(np.linalg.norm(M, 2) for M in Sba)
                  / max(max(np.linalg.norm(M, 2) for M in Sab), 1e-300))
    Sab = [c * M for M in Sab]
    Sba = [M / c for M in Sba]
    if not _gc_feasible(Sa, Sb, Sab, Sba, upper, solver):
        return None
    if _gc_feasible(Sa, Sb, Sab, Sba, 1, solver):
        return 1
    lo, hi = 1, upper
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if _gc_feasible(Sa, Sb, Sab, Sba, mid, solver):
            hi = mid
        else:
            lo = mid
    return hi
