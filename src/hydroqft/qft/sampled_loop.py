"""The sampled loop's pieces (no design in them): its verification grid, the realizable
band of a controller's corners, the closed-loop stability in z, one spec's check and the
:class:`SampledVerification` record.

:class:`~hydroqft.qft.verify.Verifier` builds the sampled loop of
:mod:`hydroqft.qft.sampled` (Tustin ``G_d``/``F_d``, ZOH members) from them;
:mod:`hydroqft.qft.sampled` re-exports every name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hydroqft._display import short_repr
from hydroqft.errors import HydroqftError
from hydroqft.lti import DiscreteTransferFunction, nyquist_frequency
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.checks import (
    SpecCheck,
    StabilityReport,
    VerificationResult,
    margin_items,
    verdict_head,
)
from hydroqft.qft.specs import LoopResponse, Spec
from hydroqft.qft.templates import PlantFamily

__all__ = ["BAND_TOLERANCE", "CANCEL_RTOL", "GRID_POINTS", "GRID_TOP", "MAX_RESOLUTION_DB",
           "TRACKING_FLOOR", "SampledVerification", "characteristic_polynomial",
           "closed_loop_stability", "corner_notes", "member_transfer_functions",
           "realizable_band", "sampled_check", "tracking_resolution_db", "z_stability_report"]

#: points of the default sampled verification grid (1e-3 rad/s .. just below Nyquist)
GRID_POINTS = 400
#: the grid's last point, as a fraction of the Nyquist frequency
GRID_TOP = 0.999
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
#: dB: the coarsest resolution a tracking band is judged to (1e-6 dB is a relative gain
#: of 1.2e-7, far below any measurement; :func:`tracking_resolution_db`)
MAX_RESOLUTION_DB = 1e-6


def realizable_band(problem, sample_rate: float | None = None) -> float:
    """Highest corner a sampled design may give its controller (rad/s).

    ``corner_fraction`` x the upper frequency (default the Nyquist frequency ``pi fs``),
    at most ``corner_range[1]``: 0.5 x 628.3 = 314 rad/s at 200 Hz by default.

    Parameters
    ----------
    problem : DesignProblem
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

    def cancels(p: np.ndarray, z: np.ndarray) -> list[complex]:
        out = []
        for pk in p[np.abs(p) >= 1.0]:
            if z.size and np.min(np.abs(z - pk)) <= CANCEL_RTOL * max(1.0, abs(pk)):
                out.append(complex(pk))
        return out

    canc = [] if not cancellations else (cancels(Pd.poles(), Gd.zeros())
                                         + cancels(Gd.poles(), Pd.zeros()))
    return z_stability_report(poles, Gd.dt, canc)


def z_stability_report(poles: np.ndarray, dt: float, cancellations=(),
                       max_abs: float | None = None) -> StabilityReport:
    """The report of closed-loop poles in z: stable when every ``|z| < 1``.

    Parameters
    ----------
    poles : numpy.ndarray, complex
        The closed-loop poles in z.
    dt : float, s
        Sample period.
    cancellations : sequence of complex
        Poles on or outside the unit circle cancelled by a zero.
    max_abs : float or None
        The largest ``|z|`` when the caller has it (default computed here).

    Returns
    -------
    StabilityReport
        ``max_real_part`` is ``ln max|z| / dt`` (1/s).
    """
    if max_abs is None:
        max_abs = float(np.max(np.abs(poles))) if poles.size else 0.0
    max_re = math.log(max_abs) / dt if max_abs > 0 else -math.inf
    return StabilityReport(bool(max_abs < 1.0), poles, max_re, tuple(cancellations))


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

    def __repr__(self) -> str:
        return short_repr(type(self).__name__, verdict_head(self, self.design)
                          + f" on the sampled loop at {self.sample_rate:g} Hz",
                          [*margin_items(self), ("in_band", self.in_band),
                           ("intersample_db", self.intersample_db)])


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
                  lower: np.ndarray | None, informative: np.ndarray, *,
                  resolution_db: float = 0.0) -> SpecCheck:
    """One spec's check of a sampled loop at the frequencies ``loop.omega``.

    The lower tracking weight is checked where ``|Tl| >= TRACKING_FLOOR`` only (a Tustin
    prefilter is zero at the Nyquist frequency); the record keeps the real ``Tl``.  A
    tracking band is judged to ``resolution_db``: near DC it has zero width, and the
    realized prefilter's coefficients fix its gain there only to
    :meth:`~hydroqft.lti.discrete.DiscreteTransferFunction.gain_resolution`
    (:func:`tracking_resolution_db`), so a loop outside the band by less is not told
    from one inside it.  Every other spec is judged exactly.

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

    resolution_db : float, dB
        The tracking band's resolution (0: exact; ignored for other specs).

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
    tol = resolution_db if spec.is_tracking else 0.0
    return SpecCheck(name=name, kind=spec.kind, satisfied=bool(worst >= -tol),
                     worst_margin_db=worst, worst_frequency=float(w[i]), worst_plant=int(k),
                     omega=w, magnitude=mag, upper=upper, lower=lower, margin_db=margin,
                     worst_side=side, required_margin_db=spec.required_margin_db,
                     frequency_margin_db=spec.margin_curve_db(mag, upper, checked),
                     informative=informative)


def tracking_resolution_db(prefilter: DiscreteTransferFunction | None) -> float:
    """The resolution (dB) to which a sampled loop's tracking band is judged.

    Parameters
    ----------
    prefilter : DiscreteTransferFunction or None
        The realized prefilter (``None``: 1, exact).

    Returns
    -------
    float, dB
        ``20 log10(1 + rho)`` of the prefilter's
        :meth:`~hydroqft.lti.discrete.DiscreteTransferFunction.gain_resolution`, at most
        :data:`MAX_RESOLUTION_DB` (a filter known worse than that near DC is judged at
        that resolution, not excused further); 0 without a prefilter.
    """
    if prefilter is None:
        return 0.0
    rho = prefilter.gain_resolution()
    return min(20.0 * math.log10(1.0 + rho), MAX_RESOLUTION_DB) if math.isfinite(rho) \
        else MAX_RESOLUTION_DB
