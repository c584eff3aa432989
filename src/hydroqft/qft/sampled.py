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

from hydroqft.errors import HydroqftError
from hydroqft.lti import DiscreteTransferFunction, nyquist_frequency, zoh
from hydroqft.lti.sampled import w_plane
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import (
    SpecCheck,
    StabilityReport,
    VerificationResult,
)
from hydroqft.qft.bounds import template_density
from hydroqft.qft.loop import check_loop
from hydroqft.qft.problem import DesignProblem as Design
from hydroqft.qft.refine import RefinementSettings, refine
from hydroqft.qft.result import VERIFICATION, DesignResult, Infeasibility, loop_curve
from hydroqft.qft.specs import LoopResponse, Spec, tracking_spec
from hydroqft.qft.templates import PlantFamily

__all__ = ["AnalysisResult", "SampledDesignResult", "SampledVerification",
           "characteristic_polynomial", "check_loop", "closed_loop_stability",
           "corner_notes", "member_transfer_functions", "sampled_check",
           "DewarpedWeight", "dewarp", "design_sampled", "realizable_band", "verify_sampled",
           "w_plane_problem", "warp", "with_sampled"]

#: points of the default sampled verification grid (1e-3 rad/s .. just below Nyquist)
GRID_POINTS = 400
#: the grid's last point, as a fraction of the Nyquist frequency
GRID_TOP = 0.999
#: fractions of the Nyquist frequency added to the bound frequencies of a sampled design
NEAR_NYQUIST = (0.5, 0.7, 0.85, 0.95)
#: top of the loop shaper's cost band in a sampled design, fraction of the Nyquist frequency
COST_TOP = 0.99
#: the sampled loop checks a lower tracking bound only where ``|Tl| >= TRACKING_FLOOR``
#: (-60 dB): a Tustin prefilter is zero at the Nyquist frequency (``s = inf`` maps to
#: ``z = -1``), so no sampled loop meets a continuous ``Tl`` there, at -120 dB and below
TRACKING_FLOOR = 1e-3
#: relative distance below which a pole and a zero count as cancelling
CANCEL_RTOL = 1e-6
#: a corner counts as inside the realizable band up to this relative excess: a repeated
#: corner at the band's top, computed back from the polynomial's roots, scatters by
#: about eps^(1/k) for a k-fold root (1.5e-8 double, 6e-6 triple)
BAND_TOLERANCE = 1e-4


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


def realizable_band(problem: Design, sample_rate: float | None = None) -> float:
    """Highest corner a sampled design may give its controller (rad/s).

    ``corner_fraction`` x the upper frequency (default the Nyquist frequency ``pi fs``),
    at most ``corner_range[1]``: 0.5 x 628.3 = 314 rad/s at 200 Hz by default.

    Parameters
    ----------
    problem : Design
        A design problem (its controller structure).
    sample_rate : float or None, Hz
        The loop's rate (default the problem's).

    Returns
    -------
    float, rad/s
        The band's top.
    """
    st = problem.structure
    fs = problem.sample_rate if sample_rate is None else sample_rate
    upper = st.upper_frequency or nyquist_frequency(fs)
    return float(min(st.corner_range[1], st.corner_fraction * upper))


def member_transfer_functions(family: PlantFamily) -> list[TransferFunction]:
    """The members of a sampled loop's family as transfer functions.

    Parameters
    ----------
    family : PlantFamily
        The family.

    Returns
    -------
    list of TransferFunction

    Raises
    ------
    HydroqftError
        A family of measured frequency responses (the hold is applied to each member).
    """
    tfs = family.transfer_functions
    if tfs is None:
        raise HydroqftError("a sampled design needs a family of transfer functions (the "
                            "hold is applied to each member); set [loop] sample_rate = 0 "
                            "for a measured frequency-response family")
    return list(tfs)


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


# ------------------------------------------------------------------- verification
def characteristic_polynomial(Gd: DiscreteTransferFunction, Pd: DiscreteTransferFunction
                              ) -> np.ndarray:
    """``A_G A_P + B_G B_P`` of the loop ``1 + G_d P_d``, zero ends dropped.

    Parameters
    ----------
    Gd, Pd : DiscreteTransferFunction
        Discrete controller and plant (same sample time).

    Returns
    -------
    numpy.ndarray
        Coefficients in ascending powers of ``z^-1`` (the descending powers of ``z`` whose
        roots are the closed-loop poles), without leading or trailing zeros (``[0.]``
        when identically zero).
    """
    n = max(Gd.order + Pd.order, 0)
    char = np.zeros(n + 1)
    for x in (np.convolve(Gd.a, Pd.a), np.convolve(Gd.b, Pd.b)):
        char[:x.size] += x[:n + 1]
    nz = np.flatnonzero(char)
    return char[nz[0]:nz[-1] + 1] if nz.size else np.zeros(1)


def closed_loop_stability(Gd: DiscreteTransferFunction, Pd: DiscreteTransferFunction, *,
                          char: np.ndarray | None = None, poles: np.ndarray | None = None,
                          cancellations: bool = True) -> StabilityReport:
    """Closed-loop poles in z of ``1 + G_d P_d``: the roots of ``A_G A_P + B_G B_P``.

    Parameters
    ----------
    Gd, Pd : DiscreteTransferFunction
        Discrete controller and plant (same sample time).
    char : numpy.ndarray or None
        The characteristic polynomial ``A_G A_P + B_G B_P`` (ascending powers of
        ``z^-1``) when the caller has it; default computed here.
    poles : numpy.ndarray or None
        Its roots when the caller has them (e.g. from a batched eigenvalue call).
    cancellations : bool
        Look for cancellations on or outside the unit circle (``False``: the caller
        knows there are none).

    Returns
    -------
    StabilityReport
        Stable when every closed-loop pole lies inside the unit disc; ``max_real_part``
        is ``ln max|z| / T`` (1/s); cancellations of a pole on or outside the unit
        circle by a zero within :data:`CANCEL_RTOL` (relative) are listed.
    """
    if poles is None:
        if char is None:
            char = characteristic_polynomial(Gd, Pd)
        nz = np.flatnonzero(char)
        char = char[nz[0]:nz[-1] + 1] if nz.size else np.zeros(1)
        poles = np.roots(char) if char.size > 1 else np.array([], dtype=complex)
    rmax = float(np.max(np.abs(poles))) if poles.size else 0.0
    max_re = math.log(rmax) / Gd.dt if rmax > 0 else -math.inf

    def cancels(p: np.ndarray, z: np.ndarray) -> list[complex]:
        out = []
        for pk in p[np.abs(p) >= 1.0]:
            if z.size and np.min(np.abs(z - pk)) <= CANCEL_RTOL * max(1.0, abs(pk)):
                out.append(complex(pk))
        return out

    canc = [] if not cancellations else (cancels(Pd.poles(), Gd.zeros())
                                         + cancels(Gd.poles(), Pd.zeros()))
    return StabilityReport(bool(rmax < 1.0), poles, max_re, tuple(canc))


@dataclass(frozen=True, eq=False)
class SampledVerification(VerificationResult):
    """:func:`verify_sampled`'s result: the specs checked on the implemented sampled loop.

    ``stability`` and ``nominal`` hold closed-loop poles in the z-plane (``stable``:
    every ``|z| < 1``; ``max_real_part`` is ``ln max|z| / T``, the equivalent s-plane
    decay rate, 1/s).

    Parameters
    ----------
    sample_rate : float, Hz
        Rate of the loop.
    delay : float, s
        Computation delay.
    controller_d, prefilter_d : DiscreteTransferFunction or None
        The implemented ``G_d`` and ``F_d`` (:func:`hydroqft.lti.implementation`).
    band : float or None, rad/s
        Top of the realizable band of the controller's corners.
    notes : tuple of str
        What the sampled loop leaves out (frequencies above Nyquist) or finds (a corner
        beyond the band), in words.
    intersample_db : float, dB
        Largest ratio of the continuous output's fundamental to the sampled response,
        ``max |P(j w) h(j w)| / |P_d(e^{j w T})|`` over members and the frequencies up
        to the realizable band (near Nyquist the ratio grows with the hold's zero
        near ``z = -1`` and says nothing about a loop that has no gain there).
    intersample_frequency : float, rad/s
        Where it occurs.
    in_band : bool
        Every pole and zero of ``G`` lies inside the realizable band (``ok`` requires it).
    """

    sample_rate: float = 0.0
    delay: float = 0.0
    controller_d: DiscreteTransferFunction | None = None
    prefilter_d: DiscreteTransferFunction | None = None
    band: float | None = None
    notes: tuple[str, ...] = ()
    intersample_db: float = 0.0
    intersample_frequency: float = math.nan
    in_band: bool = True

    @property
    def ok(self) -> bool:
        """Every spec satisfied, every closed loop stable in z, ``G`` inside the band."""
        return super().ok and self.in_band

    def loop_json(self) -> dict:
        """The sampled loop as JSON-ready data (the ``loop`` entry of :meth:`to_json`).

        Returns
        -------
        dict
            ``{sample_rate_hz, delay_s, nyquist_rad_s, band_rad_s, in_band, controller_d,
            prefilter_d, intersample_db, intersample_frequency, notes}``; a discrete
            filter is ``{b, a, poles}`` (ascending powers of ``z^-1``, poles in z as
            ``[re, im]``).
        """
        def filt(d):
            if d is None:
                return None
            return {"b": [float(v) for v in d.b], "a": [float(v) for v in d.a],
                    "poles": [[float(p.real), float(p.imag)] for p in d.poles()]}

        f = float(self.intersample_frequency)
        return {"sample_rate_hz": self.sample_rate, "delay_s": self.delay,
                "nyquist_rad_s": nyquist_frequency(self.sample_rate),
                "band_rad_s": self.band, "in_band": bool(self.in_band),
                "controller_d": filt(self.controller_d),
                "prefilter_d": filt(self.prefilter_d),
                "intersample_db": float(self.intersample_db),
                "intersample_frequency": f if math.isfinite(f) else None,
                "notes": list(self.notes)}

    def to_json(self) -> dict:
        """The verification as JSON-ready data.

        Returns
        -------
        dict
            :meth:`VerificationResult.to_json`'s keys plus ``loop``
            (:meth:`loop_json`).
        """
        return {**super().to_json(), "loop": self.loop_json()}


def corner_notes(G: TransferFunction, band: float | None, what: str = "controller"
                 ) -> list[str]:
    """The poles and zeros of ``G`` beyond the realizable band, in words.

    Parameters
    ----------
    G : TransferFunction
        Continuous controller or prefilter.
    band : float or None, rad/s
        The realizable band (:func:`realizable_band`); ``None``: no limit.
    what : str
        Its name in the notes (``"controller"``, ``"prefilter"``).

    Returns
    -------
    list of str
        One note per pole or zero above ``band``.
    """
    if band is None:
        return []
    roots = [("pole", r) for r in G.poles()] + [("zero", r) for r in G.zeros()]
    return [f"{what} {kind} at {abs(r):.4g} rad/s lies beyond the realizable band "
            f"{band:.4g} rad/s" for kind, r in roots if abs(r) > band * (1 + BAND_TOLERANCE)]


def sampled_check(name: str, spec: Spec, loop: LoopResponse, upper: np.ndarray,
                  lower: np.ndarray | None, informative: np.ndarray) -> SpecCheck:
    """One spec's check of a sampled loop at the frequencies ``loop.omega``.

    The lower tracking weight is checked where ``|Tl| >= TRACKING_FLOOR`` only (a Tustin
    prefilter is zero at the Nyquist frequency); the record keeps the real ``Tl``.

    Parameters
    ----------
    name : str
        The spec's name in the result.
    spec : Spec
        The specification.
    loop : LoopResponse
        The sampled loop's responses at the spec's frequencies (``(n_w, n_plants)``).
    upper : numpy.ndarray
        The spec's upper weight at those frequencies.
    lower : numpy.ndarray or None
        Its lower weight (tracking), or ``None``.
    informative : numpy.ndarray of bool
        Where the margin is informative (:meth:`Spec.informative`).

    Returns
    -------
    SpecCheck
    """
    w = loop.omega
    mag = np.abs(spec.closed_loop(loop))
    checked = None if lower is None else np.where(lower >= TRACKING_FLOOR, lower, 0.0)
    with np.errstate(divide="ignore"):
        margin, side = spec.margin_db(mag, upper, checked)
    i, k = np.unravel_index(int(np.argmin(margin)), margin.shape)
    worst = float(margin[i, k])
    return SpecCheck(name=name, kind=spec.kind, satisfied=bool(worst >= 0.0),
                     worst_margin_db=worst, worst_frequency=float(w[i]), worst_plant=int(k),
                     omega=w, magnitude=mag, upper=upper, lower=lower, margin_db=margin,
                     worst_side=side, required_margin_db=spec.required_margin_db,
                     frequency_margin_db=spec.margin_curve_db(mag, upper, checked),
                     informative=informative)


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
    from hydroqft.qft.verify import Verifier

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
        matplotlib.axes.Axes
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
                                 f"{self.problem.sample_rate:g} Hz)")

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

