"""Sampled-data QFT: design in the w-plane, verify the implemented discrete loop.

A controller that runs at ``fs`` Hz (``T = 1/fs``) closes the loop through a zero-order
hold and, optionally, a computation delay ``tau``.  What the loop sees at the sample
instants is the exact discrete equivalent ``P_d(z)`` of every member
(:func:`hydroqft.lti.zoh`, aliasing included), and what runs is the Tustin filter
``G_d = implementation(G, fs)`` (:func:`hydroqft.lti.implementation`).

Design (:func:`design_sampled`, which :func:`hydroqft.qft.design.design` calls for a
:class:`~hydroqft.qft.design.Design` with a sample rate) works in the w-plane of the
bilinear map: every member becomes the rational ``P_w = w_plane(P_d)``, and at the
w-plane frequency ``nu = (2/T) tan(omega T/2)``

    ``G(j nu) P_w(j nu) = G_d(e^{j omega T}) P_d(e^{j omega T})``

exactly, so the continuous machinery (templates, bounds, loop shaping, prefilter,
nominal stability: the left half w-plane is the unit disc) designs the discrete loop
itself, and the continuous ``G`` it returns is the one whose plain Tustin map runs.
Design frequencies and spec ranges are warped to ``nu``; those at or above the Nyquist
frequency ``pi fs`` are dropped (a sampled loop has no response there), with a note.
Transfer-function weights (``Tu``, ``Tl``, ``W``) and disturbance paths ``P2`` are read
at the true frequency ``omega = dewarp(nu)`` (:class:`DewarpedWeight`), so the w-plane
problem is the sampled problem, exactly (``P2`` as a continuous path: its samples are
``P2(j omega)`` whatever the hold).

Verification (:func:`verify_sampled`) is the verdict and has no approximation: at the
true frequencies up to the Nyquist frequency, ``L_k = G_d(e^{j omega T})
P_{d,k}(e^{j omega T})``, ``F_d`` likewise, a continuous disturbance through the
continuous ``P2(j omega)`` (its samples are exactly ``P2(j omega) S_k``), stability from
the closed-loop poles ``|z| < 1`` of every member.  Margins hold at the sample instants;
between them the continuous output's fundamental is ``P(j omega) h(j omega)`` with the
hold ``h = (1 - e^{-j omega T})/(j omega T) e^{-j omega tau}``, and its largest ratio to
the sampled response is reported as ``intersample_db`` (the rig integrates the
continuous plant between samples and shows the rest).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from hydroqft._display import short_repr
from hydroqft.errors import HydroqftError
from hydroqft.lti import nyquist_frequency, zoh
from hydroqft.lti.sampled import w_plane
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import (
    VerificationResult,
)
from hydroqft.qft.bounds import template_density
from hydroqft.qft.checks import margin_items, verdict_head
from hydroqft.qft.loop import check_loop
from hydroqft.qft.problem import DesignProblem as Design
from hydroqft.qft.refine import RefinementSettings, refine
from hydroqft.qft.result import VERIFICATION, DesignResult, Infeasibility, loop_curve
from hydroqft.qft.sampled_loop import BAND_TOLERANCE as BAND_TOLERANCE
from hydroqft.qft.sampled_loop import CANCEL_RTOL as CANCEL_RTOL
from hydroqft.qft.sampled_loop import GRID_POINTS as GRID_POINTS
from hydroqft.qft.sampled_loop import GRID_TOP as GRID_TOP
from hydroqft.qft.sampled_loop import TRACKING_FLOOR as TRACKING_FLOOR
from hydroqft.qft.sampled_loop import SampledVerification as SampledVerification
from hydroqft.qft.sampled_loop import characteristic_polynomial as characteristic_polynomial
from hydroqft.qft.sampled_loop import closed_loop_stability as closed_loop_stability
from hydroqft.qft.sampled_loop import corner_notes as corner_notes
from hydroqft.qft.sampled_loop import member_transfer_functions as member_transfer_functions
from hydroqft.qft.sampled_loop import realizable_band as realizable_band
from hydroqft.qft.sampled_loop import sampled_check as sampled_check
from hydroqft.qft.specs import Spec, tracking_spec
from hydroqft.qft.templates import PlantFamily
from hydroqft.qft.verify import Verifier

# the sampled loop's pieces are hydroqft.qft.sampled_loop's (importable from here too)
__all__ = ["AnalysisResult", "DewarpedWeight", "SampledDesignResult", "check_loop",
           "design_sampled", "dewarp", "verify_sampled", "w_plane_problem", "warp",
           "with_sampled"]

#: fractions of the Nyquist frequency added to the bound frequencies of a sampled design
NEAR_NYQUIST = (0.5, 0.7, 0.85, 0.95)
#: top of the loop shaper's cost band in a sampled design, fraction of the Nyquist frequency
COST_TOP = 0.99


# ----------------------------------------------------------------------------- basics
def warp(omega, fs: float) -> np.ndarray:
    """w-plane frequency ``nu = 2 fs tan(omega / (2 fs))`` of true frequencies below Nyquist.

    Parameters
    ----------
    omega : array_like, rad/s
        True frequencies, ``< pi fs``.
    fs : float, Hz
        Sample rate.

    Returns
    -------
    numpy.ndarray, rad/s
        ``nu`` (``inf`` at and above the Nyquist frequency).
    """
    w = np.asarray(omega, dtype=float)
    with np.errstate(invalid="ignore"):
        nu = 2.0 * fs * np.tan(np.minimum(w, nyquist_frequency(fs)) / (2.0 * fs))
    return np.where(w >= nyquist_frequency(fs), np.inf, nu)


def dewarp(nu, fs: float) -> np.ndarray:
    """True frequency ``omega = 2 fs arctan(nu / (2 fs))`` of w-plane frequencies.

    Parameters
    ----------
    nu : array_like, rad/s
        w-plane frequencies.
    fs : float, Hz
        Sample rate.

    Returns
    -------
    numpy.ndarray, rad/s
        ``omega`` in ``[0, pi fs]``.
    """
    return 2.0 * fs * np.arctan(np.asarray(nu, dtype=float) / (2.0 * fs))


class DewarpedWeight(TransferFunction):
    """A weight or disturbance path given at true frequencies, read in the w-plane.

    Its coefficients are the continuous ``W(s)``'s; :meth:`freqresp` at a w-plane
    frequency ``nu`` returns ``W(j omega)`` at the true ``omega = dewarp(nu)``, so a spec
    of the w-plane problem sees its weights exactly where the sampled loop does.  Only
    the specs of :func:`w_plane_problem` hold one (weights are read through
    ``freqresp``).

    Parameters
    ----------
    tf : TransferFunction
        The weight (any unit).
    sample_rate : float, Hz
        Rate of the sampled loop.
    """

    def __init__(self, tf: TransferFunction, sample_rate: float) -> None:
        super().__init__(tf.num_coeffs, tf.den_coeffs)
        self.sample_rate = float(sample_rate)

    def freqresp(self, omega) -> np.ndarray:
        """``W(j dewarp(nu))`` at w-plane frequencies ``nu``.

        Parameters
        ----------
        omega : array_like, rad/s
            w-plane frequencies ``nu``.

        Returns
        -------
        numpy.ndarray
            Complex response, same shape.
        """
        return super().freqresp(dewarp(omega, self.sample_rate))


class _Cache:
    """One computation per distinct object (families repeat plants when paired)."""

    def __init__(self, fn):
        self.fn, self.memo = fn, {}

    def __call__(self, x):
        key = id(x)
        if key not in self.memo:
            self.memo[key] = (x, self.fn(x))
        return self.memo[key][1]


# ---------------------------------------------------------------------- the w-plane
def _warped_range(spec: Spec, fs: float) -> dict:
    wn = nyquist_frequency(fs)
    if spec.w_lo >= wn:
        raise HydroqftError(f"a {spec.kind} spec applies only from {spec.w_lo:g} rad/s, at "
                            f"or above the Nyquist frequency {wn:.6g} rad/s of the "
                            f"{fs:g} Hz loop; remove it or set [loop] sample_rate = 0")
    return {"w_lo": float(warp(spec.w_lo, fs)), "w_hi": float(warp(spec.w_hi, fs))}


def w_plane_problem(problem: Design) -> tuple[Design, tuple[str, ...]]:
    """The continuous design problem, in the w-plane, of a sampled one.

    Parameters
    ----------
    problem : Design
        A sampled design problem (:attr:`Design.sampled`).

    Returns
    -------
    Design
        Members ``w_plane(zoh(P, T, delay))``, weights and disturbance paths read at the
        true frequency (:class:`DewarpedWeight`), frequencies warped (:func:`warp`;
        those at or above the Nyquist frequency dropped, a few near it added to the
        bound frequencies), controller corners limited to :func:`realizable_band` and
        the cost band reaching :data:`COST_TOP` x the Nyquist frequency; no sample rate.
    notes : tuple of str
        What was dropped, in words.
    """
    fs, tau = problem.sample_rate, problem.delay
    if fs is None:
        raise HydroqftError("w_plane_problem needs a sampled design (a sample rate)")
    T, wn = 1.0 / fs, nyquist_frequency(fs)
    to_w = _Cache(lambda P: w_plane(zoh(P, T, tau)))
    weight = _Cache(lambda W: DewarpedWeight(W, fs))
    fam = _Cache(lambda F: PlantFamily.from_transfer_functions(
        [weight(t) for t in F.transfer_functions]))
    tfs = member_transfer_functions(problem.family)
    nominal = to_w(problem.nominal)
    notes = []

    def freqs(w: np.ndarray, what: str) -> np.ndarray:
        keep = w < wn
        if not np.all(keep):
            notes.append(f"{what} {', '.join(f'{x:g}' for x in w[~keep])} rad/s at or above "
                         f"the Nyquist frequency {wn:.4g} rad/s of the {fs:g} Hz loop: "
                         "dropped (a sampled loop has no response there)")
        return warp(w[keep], fs)

    omega = freqs(problem.omega, "design frequencies")
    if omega.size == 0:
        raise HydroqftError(f"every design frequency is at or above the Nyquist frequency "
                            f"{wn:.6g} rad/s; give frequencies below it")
    extra = np.unique(np.concatenate([freqs(problem.extra_omega, "extra frequencies"),
                                      warp(np.asarray(NEAR_NYQUIST) * wn, fs)]))
    specs = []
    for spec in problem.specs:
        kw = _warped_range(spec, fs)
        if spec.w_hi > wn:
            notes.append(f"{spec.kind} spec reaches {spec.w_hi:g} rad/s: checked up to the "
                         f"Nyquist frequency {wn:.4g} rad/s")
        for f in dataclasses.fields(spec):
            v = getattr(spec, f.name)
            if isinstance(v, TransferFunction):
                kw[f.name] = weight(v)
            elif isinstance(v, PlantFamily) and v.transfer_functions is not None:
                kw[f.name] = fam(v)
        specs.append(dataclasses.replace(spec, **kw))
    st = problem.structure
    band = realizable_band(problem)
    top = float(warp(COST_TOP * wn, fs))
    structure = dataclasses.replace(st, upper_frequency=top, corner_fraction=band / top)
    bwlo = tuple(None if lo is None else float(warp(min(lo, COST_TOP * wn), fs))
                 for lo in problem.bounds_w_lo)
    if problem.family.grid_counts is not None:
        # a grid over a box stays one, so that design() can refine the template
        family = problem.family.mapped(lambda P: w_plane(zoh(P, T, tau)), nominal=nominal)
    else:
        family = PlantFamily.from_transfer_functions([to_w(P) for P in tfs], nominal=nominal)
    d = dataclasses.replace(
        problem, family=family, nominal=nominal, specs=tuple(specs), omega=omega,
        extra_omega=extra, structure=structure, tracking=tracking_spec(specs),
        bounds_w_lo=bwlo, disturbance_tfs=tuple(weight(t) for t in problem.disturbance_tfs),
        sample_rate=None, delay=0.0)
    return d, tuple(dict.fromkeys(notes))


def verify_sampled(problem: Design, G: TransferFunction, F: TransferFunction | None = None,
                   omega=None, *, source: str | None = None) -> SampledVerification:
    """Check ``problem``'s specs on the sampled loop that runs ``G`` and ``F``.

    ``G_d = implementation(G, fs)`` and ``F_d`` (the coefficients the rig and the C
    export run), every member ``P_d = zoh(P, T, delay)`` evaluated at ``e^{j omega T}``,
    a continuous input disturbance through ``P2(j omega)``; the closed-loop poles of
    every member in z (see the module docstring); one call of
    :class:`~hydroqft.qft.verify.Verifier` (build one to verify many controllers with the
    members' responses computed once).

    Parameters
    ----------
    problem : Design
        A sampled design problem.
    G, F : TransferFunction
        Continuous controller and prefilter (``F`` ``None``: 1).
    omega : array_like or None, rad/s
        Frequencies up to the Nyquist frequency; default :data:`GRID_POINTS` log-spaced
        from 1e-3 rad/s to :data:`GRID_TOP` x Nyquist, plus each spec's finite ends.
    source : str or None
        Where ``G``/``F`` come from (``"thesis"``, ``"given"``, ``"design"``).

    Returns
    -------
    SampledVerification

    Raises
    ------
    HydroqftError
        No sample rate, or a pole of ``G``/``F`` at or above the Nyquist frequency
        (:func:`hydroqft.lti.implementation`).
    """
    if problem.sample_rate is None:
        raise HydroqftError("verify_sampled needs a sampled design; set a sample rate")
    return Verifier(problem, omega=omega, sample_rate=problem.sample_rate).verify(
        G, F, source=source)


# ------------------------------------------------------------------------ analysis
@dataclass(frozen=True, eq=False)
class AnalysisResult(VerificationResult):
    """:func:`~hydroqft.qft.design.analyze` of a sampled design: the continuous checks
    (the verdict's keys, as for a continuous design) next to the sampled loop's.

    Parameters
    ----------
    sampled : SampledVerification or None
        The same specs on the implemented sampled loop (``None`` when ``G``/``F`` cannot
        be implemented at the sample rate: ``sampled_error`` says why).
    sampled_error : str or None
        Why there is no sampled verification.
    """

    sampled: SampledVerification | None = None
    sampled_error: str | None = None

    def to_json(self) -> dict:
        """The analysis as JSON-ready data.

        Returns
        -------
        dict
            :meth:`VerificationResult.to_json`'s keys (the continuous loop) plus
            ``sampled`` (:meth:`SampledVerification.to_json`, or ``{"error": ...}``).
        """
        s = ({"error": self.sampled_error} if self.sampled is None
             else self.sampled.to_json())
        return {**super().to_json(), "sampled": s}

    def __repr__(self) -> str:
        s = (f"not implementable: {self.sampled_error}" if self.sampled is None
             else verdict_head(self.sampled, None) + f" at {self.sampled.sample_rate:g} Hz")
        return short_repr(type(self).__name__, verdict_head(self, self.design),
                          [*margin_items(self), ("sampled loop", s)])


def with_sampled(res: VerificationResult, problem: Design, verifier=None) -> AnalysisResult:
    """``res`` (a continuous verification) with the sampled loop's next to it.

    Parameters
    ----------
    res : VerificationResult
        The continuous verification of ``G``/``F``.
    problem : Design
        The sampled design problem.
    verifier : Verifier or None
        The sampled loop's :class:`~hydroqft.qft.verify.Verifier` of ``problem`` (default
        :func:`verify_sampled`'s).

    Returns
    -------
    AnalysisResult
    """
    base = {f.name: getattr(res, f.name) for f in dataclasses.fields(VerificationResult)}
    try:
        s = (verify_sampled(problem, res.controller, res.prefilter, source=res.source)
             if verifier is None else
             verifier.verify(res.controller, res.prefilter, source=res.source))
    except HydroqftError as exc:
        return AnalysisResult(**base, sampled=None, sampled_error=str(exc))
    return AnalysisResult(**base, sampled=s)


# -------------------------------------------------------------------------- design
@dataclass(frozen=True, eq=False)
class SampledDesignResult(DesignResult):
    """Result of :func:`design_sampled`: a :class:`~hydroqft.qft.design.DesignResult`
    whose ``verification`` is the sampled loop's (:class:`SampledVerification`).

    Parameters
    ----------
    w_problem : Design or None
        The w-plane problem that was designed (its ``bounds`` are at its frequencies).
    notes : tuple of str
        What the w-plane problem dropped, in words.
    """

    w_problem: Design | None = None
    notes: tuple[str, ...] = ()

    def nichols(self, ax=None, *, title: str | None = None):
        """Nichols chart of the w-plane bounds and ``L0 = P0_w G`` (the sampled loop),
        labelled with the true frequencies ``omega = dewarp(nu)``.

        Parameters
        ----------
        ax : matplotlib.axes.Axes or None
            Axes to draw into (default: a new figure's).
        title : str or None
            Axes title (default: the design's name).

        Returns
        -------
        matplotlib.figure.Figure
            The figure of ``ax`` (or the new one).
        """
        from hydroqft.plotting.qft import draw_nichols

        d, fs = self.w_problem, self.problem.sample_rate
        nu, L0 = loop_curve(d, self.controller)
        # drawn at the w-plane frequencies, labelled with the true ones (rad/s)
        b = self.bounds.at(d.omega)
        b = dataclasses.replace(b, omega=dewarp(b.omega, fs))
        return draw_nichols(b, L0, omega_L0=dewarp(nu, fs), design_omega=b.omega,
                            ax=ax, title=title or f"{d.name}: sampled-loop bounds and L0",
                            note=f"G = {self.controller} (Tustin at "
                                 f"{self.problem.sample_rate:g} Hz)").figure

    __repr__ = DesignResult.__repr__

    def to_json(self) -> dict:
        """The design as JSON-ready data.

        Returns
        -------
        dict
            :meth:`DesignResult.to_json`'s keys (``loop`` from the sampled verification)
            plus ``w_plane_notes`` (``template`` describes the w-plane family).
        """
        return {**super().to_json(),
                "template": {**template_density(self.w_problem.family, self.bounds),
                             "adequacy": self.adequacy},
                "w_plane_notes": list(self.notes)}


def _on_template(problem: Design, adequacy: dict | None) -> Design:
    """``problem`` on the grid density of ``adequacy["verified_on"]`` (itself when its
    family is not a grid, or already that dense)."""
    target = None if not adequacy else (adequacy.get("verified_on") or {}).get("n_per_axis")
    fam = problem.family
    if not target or fam.grid_counts is None:
        return problem
    while fam is not None and fam.grid_counts != target:
        if any(fam.grid_counts[k] > v for k, v in target.items()):
            return problem          # not a refinement of this grid
        fam = fam.refined()
    return problem if fam is None else dataclasses.replace(problem, family=fam)


def design_sampled(problem: Design, *, seed: int | None = None, maxiter: int | None = None,
                   refine_rounds: int = 5, progress: bool = False,
                   settings: RefinementSettings | None = None) -> DesignResult:
    """A sampled design: :func:`~hydroqft.qft.design.design` in the w-plane, verified
    on the sampled loop.

    Parameters
    ----------
    problem : Design
        A sampled design problem.
    seed, maxiter : int or None
        Optimiser seed and iterations (default the problem's).
    refine_rounds : int
        Most refinement rounds after the first.
    progress : bool
        Report the rounds on stderr.
    settings : RefinementSettings, optional
        How the w-plane design's rounds proceed (given: ``seed``, ``maxiter`` and
        ``refine_rounds`` are its fields, not the keywords).

    Returns
    -------
    SampledDesignResult
        ``verification``: :func:`verify_sampled` of the designed ``G``/``F`` (the
        verdict); ``bounds`` and ``w_problem``: the w-plane bounds and problem;
        ``infeasibility`` also when the sampled loop fails what the w-plane met.
    """
    dw, notes = w_plane_problem(problem)
    if settings is None:
        settings = RefinementSettings(refine_rounds=refine_rounds, seed=seed, maxiter=maxiter)
    res = refine(dw, settings, progress=progress)
    # the verdict on the template the w-plane design was verified on (a grid family may
    # have been refined, docs/qft.md "Template adequacy")
    ver = verify_sampled(_on_template(problem, res.adequacy), res.controller, res.prefilter,
                         source="design")
    inf = res.infeasibility
    if inf is None and not ver.ok:
        bad = [c for c in ver.checks if not c.satisfied]
        w = bad[0].worst_frequency if bad else math.nan
        inf = Infeasibility(VERIFICATION, w, "the sampled-loop verification finds "
                            f"{', '.join(c.name for c in bad) or 'an unstable loop'} "
                            "violated")
    if not ver.in_band:
        inf = Infeasibility(VERIFICATION, float(ver.band), next(
            n for n in ver.notes if "beyond the realizable band" in n))
    return SampledDesignResult(problem=problem, verification=ver, bounds=res.bounds,
                               optimizer=res.optimizer, infeasibility=inf, w_problem=dw,
                               notes=notes, adequacy=res.adequacy)

