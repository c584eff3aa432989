"""Per-mode Lyapunov certificates of the contact task (Sec. 6.2.3, step 1).

The thesis argues from the converse Lyapunov theorem that each mode of the
switching contact controller has a Lyapunov function (V_p in free space, V_f in
contact). This module computes them for the loops the rig actually runs: the
plant ZOH-sampled at the rig's ``sample_rate``, the controller and prefilter by Tustin
at that rate in the simulator's direct-form-II-transposed (DF2T) state coordinates
(:mod:`hydroqft.lti.realization`, the one realization the rig and the C export run).

State of one mode (error coordinates, relative to the equilibrium of a constant
set-point r)::

    xi = [plant (y - r, y', ..., y^(n-1)) | controller DF2T state - steady state |
          prefilter DF2T state - steady state]

The plant part uses output-derivative (observability) coordinates, so the position
loop's plant state is (x - x_d, x') and the force loop's is (f - f_d, f'): the
physical meaning the jump maps of :mod:`hydroqft.contact.certificate.dwell` need.
The prefilter is outside the loop; its state enters because the switch re-initializes
it. ``xi[k+1] = A xi[k]`` with :func:`sampled_mode`'s matrices; the control applied
at sample k is ``u_ss + K_u xi[k]``.

Certificates: per member ``V = xi^T P xi`` from the discrete Lyapunov equation
(:func:`member_lyapunov`), and one common ``P`` for every member of the family by an
LMI (:func:`common_lyapunov`, cvxpy + Clarabel, SCS as fallback) with the
contraction factor rho it certifies: ``A_i^T P A_i <= rho^2 P`` for all members, so
``V(xi[k]) <= rho^(2k) V(xi[0])``. The certified rho is recomputed exactly from the
returned P (generalized eigenvalues), so it does not rest on the solver tolerance.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.linalg import cholesky, eigh, matrix_balance, solve_discrete_lyapunov

from hydroqft._deprecated import renamed_attribute, renamed_keywords
from hydroqft._display import fmt, html_table, qty, short_repr
from hydroqft.errors import HydroqftError
from hydroqft.lti import TransferFunction, implementation, zoh_matrices
from hydroqft.lti.realization import (
    df2t_bumpless_state,
    df2t_matrices,
    df2t_steady_state,
    filter_has_integrator,
)

__all__ = [
    "CommonLyapunov",
    "ModeCertificate",
    "ModeLoops",
    "SampledLoop",
    "certify_mode",
    "common_lyapunov",
    "contraction_factor",
    "df2t_matrices",
    "df2t_steady_state",
    "member_lyapunov",
    "plant_zoh",
    "sampled_mode",
    "scaled_member_lyapunov",
    "scaling",
]

#: bisection stops when the bracket on rho is this narrow
RHO_TOLERANCE = 1e-4
#: per-member certificates certify rho = r + MEMBER_MARGIN (1 - r), r = spectral radius
MEMBER_MARGIN = 0.5


# --------------------------------------------------------------------------- plants
@renamed_keywords(fs="sample_rate")
def plant_zoh(P: TransferFunction, sample_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH-sampled strictly proper plant in output-derivative coordinates.

    Parameters
    ----------
    P : TransferFunction
        Continuous, strictly proper plant (input: valve voltage).
    sample_rate : float, Hz
        Sampling rate (the rig's ``f_samp``).

    Returns
    -------
    tuple of ndarray
        ``Phi`` (n, n) and ``Gamma`` (n,) with ``x[k+1] = Phi x[k] + Gamma u[k]``,
        ``y = x[0]``; the state is (y, y', ..., y^(n-1)) when P has no zeros.
    """
    num = np.trim_zeros(np.asarray(P.num_coeffs, float), "f")
    den = np.trim_zeros(np.asarray(P.den_coeffs, float), "f")
    n = den.size - 1
    if n < 1 or num.size > n:
        raise HydroqftError("the certificate needs strictly proper plants (no direct "
                            "feedthrough); give the equivalent plants as V -> output models")
    num, den = num / den[0], den / den[0]
    # controllable canonical form, then observability coordinates xi = O x
    Ac = np.zeros((n, n))
    Ac[-1, :] = -den[:0:-1]
    Ac[np.arange(n - 1), np.arange(1, n)] = 1.0
    Bc = np.zeros(n)
    Bc[-1] = 1.0
    Cc = np.zeros(n)
    Cc[: num.size] = num[::-1]
    obs = np.vstack([Cc @ np.linalg.matrix_power(Ac, i) for i in range(n)])
    if np.linalg.cond(obs) > 1e12:
        raise HydroqftError("a plant has a pole-zero cancellation (unobservable); simplify it")
    A = obs @ Ac @ np.linalg.inv(obs)
    B = obs @ Bc
    Phi, Gamma = zoh_matrices(A, B, 1.0 / sample_rate)
    return Phi, Gamma[:, 0]


# --------------------------------------------------------------------------- mode loops
@dataclass(frozen=True, eq=False)
class SampledLoop:
    """One family member's sampled closed loop in error coordinates.

    Attributes
    ----------
    A : ndarray
        (n, n) state matrix, ``xi[k+1] = A xi[k]``.
    K_u : ndarray
        (n,) row, ``u[k] - u_ss = K_u xi[k]`` (V).
    Phi, Gamma : ndarray
        The member's ZOH-sampled plant (output-derivative coordinates).
    u_per_output : float, V per output unit
        Steady input per unit set-point, den(0)/num(0) of the plant (0 with an integrator).
    plant : TransferFunction
        The continuous plant.
    """

    A: np.ndarray
    K_u: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    u_per_output: float
    plant: TransferFunction

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.A))))


@dataclass(frozen=True, eq=False)
class ModeLoops:
    """One mode's discrete controller, prefilter and its members' sampled loops.

    ``controller`` and ``prefilter`` are the DF2T coefficient pairs (b, a) the
    simulator runs; ``hold_state`` is the controller state holding a unit output with
    zero error (the bumpless map: state = hold_state * u_last), ``prefilter_state`` the
    prefilter state at a unit steady output (the switch sets the incoming prefilter to
    ``prefilter_state * measurement``); ``members`` are the distinct plants of the family.

    Attributes
    ----------
    name : str
        Mode name for reports (``"position"``, ``"force"``).
    sample_rate : float, Hz
        Controller sampling rate.
    controller : tuple of ndarray
        ``(b, a)`` DF2T coefficients of the Tustin-discretized controller (ascending
        powers of ``z^-1``).
    prefilter : tuple of ndarray
        ``(b, a)`` of the discretized prefilter (``([1], [1])`` without one).
    n_plant : int
        Number of plant states of every member.
    members : tuple of SampledLoop
        The sampled closed loop of every distinct member.
    nominal : int
        Index of the nominal plant in ``members``.
    hold_state : ndarray
        Controller state per unit held input (zero error), the bumpless map.
    prefilter_state : ndarray
        Prefilter state per unit steady output.
    """

    name: str
    sample_rate: float
    controller: tuple[np.ndarray, np.ndarray]
    prefilter: tuple[np.ndarray, np.ndarray]
    n_plant: int
    members: tuple[SampledLoop, ...]
    nominal: int
    hold_state: np.ndarray
    prefilter_state: np.ndarray


    fs = renamed_attribute("sample_rate", "fs")
    @property
    def n_controller(self) -> int:
        return self.controller[1].size - 1

    @property
    def n_prefilter(self) -> int:
        return self.prefilter[1].size - 1

    @property
    def n_states(self) -> int:
        return self.n_plant + self.n_controller + self.n_prefilter

    @property
    def matrices(self) -> list[np.ndarray]:
        return [m.A for m in self.members]


def _unique_plants(plants: Any) -> tuple[list[TransferFunction], int]:
    tfs = plants if isinstance(plants, Sequence) else getattr(plants, "transfer_functions",
                                                              None)
    if isinstance(plants, TransferFunction):
        tfs = [plants]
    if tfs is None or len(tfs) == 0:
        raise HydroqftError("the certificate needs a non-empty family of transfer functions")
    nominal_tf = getattr(plants, "nominal_plant", None)
    out: list[TransferFunction] = []
    seen: dict[tuple, int] = {}
    nominal = 0
    for tf in tfs:
        if not isinstance(tf, TransferFunction):
            raise HydroqftError(f"family member is a {type(tf).__name__}, not a "
                                "TransferFunction")
        key = (tuple(np.asarray(tf.num_coeffs, float)), tuple(np.asarray(tf.den_coeffs, float)))
        if key not in seen:
            seen[key] = len(out)
            out.append(tf)
        if tf is nominal_tf:
            nominal = seen[key]
    return out, nominal


@renamed_keywords(fs="sample_rate")
def sampled_mode(name: str, G: TransferFunction, F: TransferFunction | None, plants: Any, *,
                 sample_rate: float) -> ModeLoops:
    """Sampled closed loops of one mode (plant x controller x prefilter) over a family.

    Parameters
    ----------
    name : str
        Mode name for reports (``"position"``, ``"force"``).
    G : TransferFunction
        Continuous controller, Tustin-discretized at ``sample_rate`` as the simulator does.
    F : TransferFunction or None
        Prefilter (unit DC gain expected; None: no prefilter).
    plants : PlantFamily, TransferFunction or sequence of TransferFunction
        Plants (V -> output), strictly proper, all of one order; duplicates are dropped.
    sample_rate : float, Hz
        The rig's controller rate (``ActuatorParameters.sample_rate``; ``fs=`` is its
        deprecated name).

    Returns
    -------
    ModeLoops
        The matrices of every distinct member.
    """
    fs = sample_rate
    if not (isinstance(fs, int | float) and math.isfinite(fs) and fs > 0):
        raise HydroqftError(f"sample_rate = {fs!r} must be a positive sampling rate (Hz)")
    tfs, nominal = _unique_plants(plants)
    g = implementation(G, fs, what=f"controller of the {name} mode")
    Ag, Bg, Cg, Dg = df2t_matrices(g.b, g.a)
    if F is None:
        fb, fa = np.ones(1), np.ones(1)
    else:
        f = implementation(F, fs, what=f"prefilter of the {name} mode")
        fb, fa = np.asarray(f.b, float), np.asarray(f.a, float)
    Af, _, Cf, _ = df2t_matrices(fb, fa)
    dc = float(np.sum(fb) / np.sum(fa))
    if not math.isclose(dc, 1.0, rel_tol=1e-6):
        raise HydroqftError(f"prefilter of the {name} mode has DC gain {dc:.6g}; the "
                            "certificate needs unit DC gain (it tracks the set-point)")
    nc, nf = Ag.shape[0], Af.shape[0]
    members = []
    orders = set()
    for P in tfs:
        Phi, Gam = plant_zoh(P, fs)
        n_p = Phi.shape[0]
        orders.add(n_p)
        Co = np.zeros(n_p)
        Co[0] = 1.0
        # e = C_f w - y ; u - u_ss = C_g z + D_g e
        K_e = np.concatenate([-Co, np.zeros(nc), Cf])
        K_u = np.concatenate([-Dg * Co, Cg, Dg * Cf])
        n = n_p + nc + nf
        A = np.zeros((n, n))
        A[:n_p, :n_p] = Phi
        A[:n_p] += np.outer(Gam, K_u)
        A[n_p:n_p + nc] = np.outer(Bg, K_e)
        A[n_p:n_p + nc, n_p:n_p + nc] += Ag
        A[n_p + nc:, n_p + nc:] = Af
        num0 = float(np.asarray(P.num_coeffs, float)[-1])
        den0 = float(np.asarray(P.den_coeffs, float)[-1])
        members.append(SampledLoop(A, K_u, Phi, Gam, den0 / num0 if num0 else 0.0, P))
    if len(orders) > 1:
        raise HydroqftError(f"the {name} family mixes plant orders {sorted(orders)}; the "
                            "certificate needs one order per mode")
    hold = (df2t_bumpless_state(g.b, g.a, 1.0) if filter_has_integrator(g.a, g.order)
            else np.zeros(nc))
    return ModeLoops(name, float(fs), (np.asarray(g.b, float), np.asarray(g.a, float)),
                     (fb, fa), orders.pop(), tuple(members), nominal, hold,
                     df2t_steady_state(fb, fa, 1.0 / dc, 1.0))


# --------------------------------------------------------------------------- Lyapunov
def contraction_factor(A: np.ndarray, P: np.ndarray) -> float:
    """The smallest rho with ``A^T P A <= rho^2 P``: sqrt of the largest generalized
    eigenvalue of (A^T P A, P); inf when P is not positive definite.

    Parameters
    ----------
    A : ndarray
        (n, n) state matrix.
    P : ndarray
        (n, n) symmetric matrix.

    Returns
    -------
    float
        rho per sample.
    """
    P = 0.5 * (P + P.T)
    if np.min(np.linalg.eigvalsh(P)) <= 0:
        return math.inf
    M = A.T @ P @ A
    lam = eigh(0.5 * (M + M.T), P, eigvals_only=True)
    return float(math.sqrt(max(lam[-1], 0.0)))


def member_lyapunov(A: np.ndarray, rho: float | None = None,
                    Q: np.ndarray | None = None) -> np.ndarray:
    """P of the discrete Lyapunov equation ``(A/rho)^T P (A/rho) - P = -Q``.

    With ``rho = None`` (i.e. 1) this is the plain ``A^T P A - P = -Q``. For
    ``rho`` between the spectral radius of A and 1 the solution certifies the decay
    rate: ``A^T P A = rho^2 (P - Q) <= rho^2 P``.

    Parameters
    ----------
    A : ndarray
        (n, n) state matrix with spectral radius below ``rho``.
    rho : float, optional
        Contraction factor per sample to certify (default 1).
    Q : ndarray, optional
        Positive definite weight (identity by default).

    Returns
    -------
    ndarray
        P (symmetric).
    """
    Q = np.eye(A.shape[0]) if Q is None else Q
    r = 1.0 if rho is None else float(rho)
    P = solve_discrete_lyapunov(A.T / r, Q)
    return 0.5 * (P + P.T)


def scaled_member_lyapunov(A: np.ndarray, T: np.ndarray, rho: float) -> np.ndarray:
    """:func:`member_lyapunov` solved in the coordinates ``T xi`` (Q = I there) and
    mapped back: ``P = T^T P_T T``.

    Parameters
    ----------
    A : ndarray
        (n, n) state matrix.
    T : ndarray
        (n, n) invertible change of coordinates.
    rho : float
        Contraction factor to certify, above the spectral radius of A.

    Returns
    -------
    ndarray
        P in the original coordinates.
    """
    Ps = member_lyapunov(T @ A @ np.linalg.inv(T), rho)
    P = T.T @ Ps @ T
    return 0.5 * (P + P.T)


def scaling(A_nominal: np.ndarray) -> np.ndarray:
    """A well-conditioning change of coordinates ``T`` for one mode's Lyapunov problems:
    a diagonal balance ``D`` of the nominal member (output derivatives of a fourth-order
    plant span ten decades), then, when it is stable, the nominal member's Lyapunov
    factor in the balanced coordinates (``T = R D``).

    Parameters
    ----------
    A_nominal : ndarray
        (n, n) state matrix of the nominal member.

    Returns
    -------
    ndarray
        T (n, n), invertible.
    """
    _, (scale, _) = matrix_balance(A_nominal, separate=True, permute=False)
    D = np.diag(1.0 / scale)
    if np.max(np.abs(np.linalg.eigvals(A_nominal))) < 1.0:
        P0 = member_lyapunov(D @ A_nominal @ np.diag(scale))
        try:
            return cholesky(P0 / np.max(np.abs(P0))) @ D
        except np.linalg.LinAlgError:
            pass
    return D


@dataclass(frozen=True, eq=False)
class CommonLyapunov:
    """Result of :func:`common_lyapunov`.

    ``P`` is None when no common quadratic Lyapunov function was found (``reason``
    says why); ``rho`` is then the lower bound max spectral radius, reported as such.
    ``residual`` is max over members of the largest eigenvalue of
    ``A_i^T P A_i - rho^2 P`` relative to ``lambda_max(P)`` (<= 0 up to rounding).

    Attributes
    ----------
    feasible : bool
        A common quadratic Lyapunov function was found.
    P : ndarray or None
        Its (n, n) matrix in the given coordinates.
    rho : float
        Contraction factor per sample: ``V`` shrinks at least by ``rho^2`` each sample.
    rho_lower : float
        The lower bound: the largest spectral radius of the members.
    solver : str
        The cvxpy solver used.
    solves : int
        Number of LMI solves of the bisection.
    residual : float or None
        The relative residual above (``None`` when infeasible).
    reason : str
        Why no P was found (``""`` when feasible).
    """

    feasible: bool
    P: np.ndarray | None
    rho: float
    rho_lower: float
    solver: str
    solves: int
    residual: float | None
    reason: str = ""

    def to_json(self) -> dict[str, Any]:
        """The result as JSON-ready data.

        Returns
        -------
        dict
            ``{feasible, rho, rho_lower, solver, solves, residual, reason,
            condition_number}`` (``condition_number`` of P, ``None`` without one).
        """
        return {"feasible": self.feasible, "rho": self.rho, "rho_lower": self.rho_lower,
                "solver": self.solver, "solves": self.solves, "residual": self.residual,
                "reason": self.reason,
                "condition_number": (None if self.P is None
                                     else float(np.linalg.cond(self.P)))}


def _solve_lmi(As: list[np.ndarray], rho: float, solver: str) -> tuple[np.ndarray | None, str]:
    import cvxpy as cp

    n = As[0].shape[0]
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    cons = [P >> np.eye(n), P << t * np.eye(n)]
    for A in As:
        M = rho ** 2 * P - A.T @ P @ A
        cons.append(0.5 * (M + M.T) >> 0)
    prob = cp.Problem(cp.Minimize(t), cons)
    try:
        with warnings.catch_warnings():
            # "Solution may be inaccurate": the status is returned and P checked by its
            # caller, so the solver's own warning adds nothing but a traceback-like line
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        return None, f"solver error ({exc})"
    if prob.status not in ("optimal", "optimal_inaccurate") or P.value is None:
        return None, str(prob.status)
    return np.asarray(P.value), str(prob.status)


def common_lyapunov(matrices: Sequence[np.ndarray], *, tolerance: float = RHO_TOLERANCE,
                    solver: str | None = None) -> CommonLyapunov:
    """A common quadratic Lyapunov function ``V = xi^T P xi`` of every matrix, with
    the smallest contraction factor rho (bisection on the LMI
    ``A_i^T P A_i <= rho^2 P``, ``I <= P <= t I``, minimizing t for a well-conditioned P).

    Parameters
    ----------
    matrices : sequence of ndarray
        The members' (n, n) state matrices (one coordinate system).
    tolerance : float
        Width of the final bracket on rho.
    solver : str, optional
        cvxpy solver name (default: Clarabel, else SCS).

    Returns
    -------
    CommonLyapunov
        P in the given coordinates and its exactly recomputed rho.
    """
    As = [np.asarray(A, float) for A in matrices]
    if not As:
        raise HydroqftError("common_lyapunov needs at least one matrix")
    import cvxpy as cp

    if solver is None:
        solver = "CLARABEL" if "CLARABEL" in cp.installed_solvers() else "SCS"
    rho_lower = max(float(np.max(np.abs(np.linalg.eigvals(A)))) for A in As)
    if rho_lower >= 1.0:
        return CommonLyapunov(False, None, rho_lower, rho_lower, solver, 0, None,
                              f"a member is not stable (spectral radius {rho_lower:.6f} >= 1); "
                              "no Lyapunov function exists")
    T = scaling(As[0])
    Ti = np.linalg.inv(T)
    Ss = [T @ A @ Ti for A in As]
    lo, hi = rho_lower, 1.0
    best: np.ndarray | None = None
    best_rho = math.inf
    # the first try just below 1 decides existence (feasibility is monotone in rho)
    rho_top = 1.0 - 1e-7
    solves = 1
    Ps, status = _solve_lmi(Ss, rho_top, solver)
    if Ps is not None:
        r = max(contraction_factor(S, Ps) for S in Ss)
        if r < 1.0:
            best, best_rho, hi = Ps, r, min(r, rho_top)
    if best is None:
        why = ("no common quadratic Lyapunov function: the LMI is infeasible for every "
               "rho < 1 - 1e-7 (each member is stable, but one P does not serve them all; "
               "see the per-member certificates)") if status == "infeasible" else (
               f"no common P found: the solver returned '{status}' just below rho = 1; "
               "try another solver (solver='SCS')")
        return CommonLyapunov(False, None, rho_lower, rho_lower, solver, solves, None, why)
    while hi - lo > tolerance:
        mid = 0.5 * (lo + hi)
        solves += 1
        Ps, _ = _solve_lmi(Ss, mid, solver)
        r = math.inf if Ps is None else max(contraction_factor(S, Ps) for S in Ss)
        if r < best_rho:
            best, best_rho = Ps, r
        if r <= mid + 0.25 * tolerance:
            hi = min(mid, r)
        else:
            lo = mid
    P = T.T @ best @ T
    P = 0.5 * (P + P.T)
    try:
        rho, rel = _rho_and_residual(As, P)
    except np.linalg.LinAlgError:
        # the original coordinates can span 1e10 (a stiff plant's scaling): LAPACK's
        # symmetric eigensolver may not converge there; rho (a generalized eigenvalue)
        # is invariant under the congruence P = T^T Ps T, so take both in the
        # well-conditioned coordinates the LMI was solved in
        rho, rel = _rho_and_residual(Ss, 0.5 * (best + best.T))
    return CommonLyapunov(True, P, rho, rho_lower, solver, solves, rel)


def _rho_and_residual(As: Sequence[np.ndarray], P: np.ndarray) -> tuple[float, float]:
    """``max contraction_factor(A, P)`` and the largest eigenvalue of
    ``A^T P A - rho^2 P`` relative to ``lambda_max(P)``."""
    rho = max(contraction_factor(A, P) for A in As)
    lam_max = float(np.max(np.linalg.eigvalsh(P)))
    res = max(float(np.max(np.linalg.eigvalsh(A.T @ P @ A - rho ** 2 * P))) for A in As)
    return rho, res / lam_max


# --------------------------------------------------------------------------- mode result
@dataclass(frozen=True, eq=False)
class ModeCertificate:
    """Lyapunov certificates of one mode over its family.

    ``member_rho`` is, per distinct member, the contraction factor of its own
    discrete-Lyapunov P (:func:`scaled_member_lyapunov` with rho halfway between the
    member's spectral radius and 1, Q = I in the mode's well-conditioned coordinates);
    ``member_P`` those P (original coordinates); ``common`` the LMI result.
    ``rho`` is the contraction factor the dwell-time analysis uses: the common P's
    when it exists, else the worst member's.

    Attributes
    ----------
    mode : ModeLoops
        The mode's sampled loops.
    spectral_radii : ndarray
        Spectral radius of each distinct member's closed loop.
    member_P : tuple of ndarray
        Each member's own Lyapunov matrix (original coordinates).
    member_rho : ndarray
        Contraction factor per sample of each ``member_P``.
    common : CommonLyapunov
        The common Lyapunov function of the mode.
    seconds : float, s
        Wall time of the certificate.
    notes : tuple of str
        Remarks for the report.
    """

    mode: ModeLoops
    spectral_radii: np.ndarray
    member_P: tuple[np.ndarray, ...]
    member_rho: np.ndarray
    common: CommonLyapunov
    seconds: float = 0.0
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def all_stable(self) -> bool:
        return bool(np.all(self.spectral_radii < 1.0))

    @property
    def rho(self) -> float:
        return self.common.rho if self.common.feasible else float(np.max(self.member_rho))

    @property
    def decay_rate(self) -> float:
        """``-ln(rho) fs``, 1/s: ``||xi||_P`` decays at least like ``exp(-decay_rate t)``."""
        return -math.log(self.rho) * self.mode.sample_rate if 0 < self.rho < 1 else 0.0

    def to_json(self) -> dict[str, Any]:
        """The certificate as JSON-ready data.

        Returns
        -------
        dict
            ``{mode, fs (Hz), n_members, states, all_stable, max_spectral_radius,
            member_lyapunov, common, rho, decay_rate (1/s), halving_samples,
            seconds (s), notes}``.
        """
        m = self.mode
        return {"mode": m.name, "sample_rate_hz": m.sample_rate, "n_members": len(m.members),
                "states": {"plant": m.n_plant, "controller": m.n_controller,
                           "prefilter": m.n_prefilter},
                "all_stable": self.all_stable,
                "max_spectral_radius": float(np.max(self.spectral_radii)),
                "member_lyapunov": {"all_positive_definite": bool(np.all(np.isfinite(
                    self.member_rho))), "max_rho": float(np.max(self.member_rho))},
                "common": self.common.to_json(), "rho": self.rho,
                "decay_rate": self.decay_rate,
                "halving_samples": (math.log(0.5) / math.log(self.rho)
                                    if 0 < self.rho < 1 else None),
                "seconds": self.seconds, "notes": list(self.notes)}

    def __repr__(self) -> str:
        m = self.mode
        head = (f"{m.name} mode, {len(m.members)} members at {m.sample_rate:g} Hz: "
                + ("all stable" if self.all_stable else "NOT all stable"))
        return short_repr(type(self).__name__, head, [
            ("max |z|", float(np.max(self.spectral_radii))),
            ("common P", f"rho {fmt(self.common.rho)}" if self.common.feasible else "none"),
            ("rho", self.rho), ("decay_rate", qty(self.decay_rate, "1/s"))])

    def _repr_html_(self) -> str:
        return html_table(self)

    def to_pandas(self) -> Any:
        """One row per distinct member.

        Returns
        -------
        pandas.DataFrame
            ``spectral_radius`` of its sampled closed loop and ``rho`` (its own Lyapunov
            function's contraction factor per sample, inf when not stable).
        """
        import pandas as pd

        return pd.DataFrame({"spectral_radius": np.asarray(self.spectral_radii, float),
                             "rho": np.asarray(self.member_rho, float)})


def certify_mode(mode: ModeLoops, *, solver: str | None = None) -> ModeCertificate:
    """Per-member and common Lyapunov certificates of one mode.

    Parameters
    ----------
    mode : ModeLoops
        From :func:`sampled_mode`.
    solver : str, optional
        cvxpy solver for the common P.

    Returns
    -------
    ModeCertificate
        The certificates; a member that is not stable gets rho = inf.
    """
    import time

    start = time.perf_counter()
    As = mode.matrices
    radii = np.array([float(np.max(np.abs(np.linalg.eigvals(A)))) for A in As])
    T = scaling(As[mode.nominal])
    Ti = np.linalg.inv(T)
    Ps, rhos = [], []
    for A, r in zip(As, radii, strict=True):
        if r < 1.0:
            # solved and checked in the well-conditioned coordinates T xi
            S = T @ A @ Ti
            PT = member_lyapunov(S, r + MEMBER_MARGIN * (1.0 - r))
            P = T.T @ PT @ T
            Ps.append(0.5 * (P + P.T))
            rhos.append(contraction_factor(S, PT))
        else:
            Ps.append(np.full(A.shape, np.nan))
            rhos.append(math.inf)
    common = common_lyapunov([As[mode.nominal]] + [A for i, A in enumerate(As)
                                                   if i != mode.nominal], solver=solver)
    notes = []
    if not common.feasible:
        notes.append(common.reason)
    return ModeCertificate(mode, radii, tuple(Ps), np.array(rhos), common,
                           time.perf_counter() - start, tuple(notes))
