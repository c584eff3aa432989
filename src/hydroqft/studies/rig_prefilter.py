"""The prefilter judged by the rig's own limits: the sampled closed-loop steps of a design
over its family, and a refit of ``F`` in the time domain when they miss those limits.

QFT's tracking spec bounds only the *magnitude* ``Tl <= |F T| <= Tu``; the rig judges the
step in time (:class:`~hydroqft.sweep.PassSpec`: 2 % settling time, overshoot, the
Tu/Tl step envelope, steady-state error).  A prefilter can sit inside the magnitude band
and still let every member overshoot: a slow zero of ``G`` (a closed-loop zero) that
``F`` does not cover lifts the response above its final value.  On an actuator with
stiction a response that overshoots past the settling band can *stick* there while the
integrator unwinds the valve's dead band, and the settling time is then the unwinding
time, not the loop's (measured on a 3 kg, 1 kHz test actuator, ``benchmarks/
bench_commission.py``'s ``small1k``: 2.4 % overshoot, the piston held 0.72 mm above a
30 mm target for about 0.8 s, settling 1.88 s against 1.5 s, while the same loop's
linear steps settle within 1.25 s).  Hence the rule of :func:`prefilter_for_rig`:

* the design's ``G``/``F`` are run as the rig runs them (``F`` and ``G`` Tustin at the
  rig's rate, every member zero-order held with the design's delay), a unit step per
  member over the scenario's duration (:class:`FamilySteps`);
* each step is judged by the sweep's limits, the overshoot limit being the smaller of
  the spec's and the settling band (:data:`SETTLING_BAND`): a step that overshoots by
  less than the band settles without coming back through it;
* when the worst limit ratio over the members exceeds 1, ``F`` (same structure) is
  refit to minimize that worst ratio (:func:`refit_prefilter`) and kept when it lowers
  it.  ``F`` shapes only the reference's path: stability, disturbance rejection and
  sensitivity of the loop are ``G``'s and do not change.  The refit ``F`` is verified
  again over the family; where it leaves the magnitude band of the tracking spec the
  design no longer verifies there, and the round says so.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["SETTLING_BAND", "FamilySteps", "prefilter_for_rig", "refit_prefilter"]

#: the settling band of the rig's metrics, a fraction of the step
#: (:func:`hydroqft.sim.metrics.step_metrics`'s ``settle_band``)
SETTLING_BAND = 0.02
#: lowest prefilter corner the refit tries, rad/s
LOWEST_CORNER = 1e-2
#: random starts of the refit besides the design's own F, and their spread (decades)
STARTS, SPREAD = 8, 0.7


@dataclass(frozen=True, eq=False)
class FamilySteps:
    """Unit steps of the sampled loop ``G`` closes around every member, before ``F``.

    Built by :meth:`of`; :meth:`ratios` judges ``F`` applied to them.

    Parameters
    ----------
    t : numpy.ndarray, s
        Sample times ``k / sample_rate`` over the duration.
    steps : numpy.ndarray
        ``(members, samples)``: the unit-step responses of ``G_d P_d / (1 + G_d P_d)``.
    sample_rate : float, Hz
        The rig's rate.
    spec : PassSpec
        The limits.
    envelope : (numpy.ndarray, numpy.ndarray) or None
        The Tu/Tl step envelope ``(lower, upper)`` at ``t`` for a unit step (``None``:
        the scenario asks for none).
    """

    t: np.ndarray = field(repr=False)
    steps: np.ndarray = field(repr=False)
    sample_rate: float
    spec: Any
    envelope: tuple | None = field(default=None, repr=False)

    @classmethod
    def of(cls, plants: list, G: Any, sample_rate: float, spec: Any, *, duration: float,
           delay: float = 0.0, envelope: bool = True) -> FamilySteps:
        """The sampled closed-loop steps of ``G`` around ``plants``.

        Parameters
        ----------
        plants : list of TransferFunction
            The members (N/V or m/V).
        G : TransferFunction
            The controller (V/N or V/m), Tustin at ``sample_rate``
            (:func:`hydroqft.lti.implementation`, as the rig runs it).
        sample_rate : float, Hz
            The rig's rate.
        spec : PassSpec
            The limits the steps are judged by.
        duration : float, s
            Length of the steps (the scenario's run).
        delay : float, s
            Computation delay of the loop (each member ``zoh(P, T, delay)``).
        envelope : bool
            Judge the Tu/Tl step envelope (the thesis's (4.22), as the sweep does).

        Returns
        -------
        FamilySteps
        """
        from scipy.signal import lfilter

        from hydroqft.controllers.library import tracking_bounds
        from hydroqft.lti import implementation, zoh
        from hydroqft.qft.sampled_loop import characteristic_polynomial
        from hydroqft.sim.metrics import tracking_envelope

        fs = float(sample_rate)
        n = int(round(duration * fs)) + 1
        t = np.arange(n) / fs
        Gd = implementation(G, fs)
        steps = np.empty((len(plants), n))
        for k, P in enumerate(plants):
            Pd = zoh(P, 1.0 / fs, delay)
            num = np.convolve(Gd.b, Pd.b)
            den = characteristic_polynomial(Gd, Pd)
            m = max(num.size, den.size)
            steps[k] = lfilter(np.pad(num, (0, m - num.size)),
                               np.pad(den, (0, m - den.size)), np.ones(n))
        env = tracking_envelope(*tracking_bounds(), t, 1.0) if envelope else None
        return cls(t, steps, fs, spec, env)

    def responses(self, F: Any) -> np.ndarray:
        """``(members, samples)``: the unit steps with ``F`` (Tustin) in front.

        Parameters
        ----------
        F : TransferFunction or None
            The prefilter (``None``: 1).

        Returns
        -------
        numpy.ndarray
        """
        from scipy.signal import lfilter

        from hydroqft.lti import implementation

        if F is None:
            return self.steps
        Fd = implementation(F, self.sample_rate, what="prefilter")
        return lfilter(Fd.b, Fd.a, self.steps, axis=1)

    def ratios(self, F: Any) -> dict[str, np.ndarray]:
        """Per check, each member's value over its limit (above 1 fails).

        Parameters
        ----------
        F : TransferFunction or None
            The prefilter.

        Returns
        -------
        dict of str to numpy.ndarray
            ``settling_time`` (2 % band; ``inf``: outside at the end), ``overshoot_percent``
            (over the smaller of the spec's limit and :data:`SETTLING_BAND`),
            ``steady_state_error`` (at the end), ``envelope_above``, ``envelope_below``;
            the checks the spec disables are left out.
        """
        y = self.responses(F)
        s, n = self.spec, self.t.size
        out: dict[str, np.ndarray] = {}
        if s.settling_time is not None:
            outside = np.abs(y - 1.0) > SETTLING_BAND
            last = n - 1 - np.argmax(outside[:, ::-1], axis=1)
            settle = np.where(last >= n - 1, math.inf, self.t[np.minimum(last + 1, n - 1)])
            out["settling_time"] = np.where(outside.any(axis=1), settle, 0.0) \
                / s.settling_time
        if s.overshoot_percent is not None:
            limit = min(s.overshoot_percent, 100.0 * SETTLING_BAND)
            out["overshoot_percent"] = 100.0 * np.maximum(y.max(axis=1) - 1.0, 0.0) / limit
        if s.steady_state_error_fraction is not None:
            out["steady_state_error"] = np.abs(y[:, -1] - 1.0) / s.steady_state_error_fraction
        if s.envelope_tolerance_fraction is not None and self.envelope is not None:
            lower, upper = self.envelope
            tol = s.envelope_tolerance_fraction
            out["envelope_above"] = np.maximum((y - upper).max(axis=1), 0.0) / tol
            out["envelope_below"] = np.maximum((lower - y).max(axis=1), 0.0) / tol
        return out

    def worst(self, F: Any) -> tuple[float, dict[str, float]]:
        """The worst limit ratio over members and checks, and each check's worst.

        Parameters
        ----------
        F : TransferFunction or None
            The prefilter.

        Returns
        -------
        (float, dict of str to float)
        """
        per = {k: float(np.max(v)) for k, v in self.ratios(F).items()}
        return max(per.values(), default=0.0), per


def _corners(F: Any, nz: int, npole: int, nc: int) -> np.ndarray | None:
    """``F``'s parameters as :func:`refit_prefilter` searches them (log10 corners, then
    per complex pair log10 wn and zeta), or ``None`` when ``F`` has another structure."""
    def split(roots: np.ndarray) -> tuple[list, list]:
        real = sorted(float(abs(r)) for r in roots if abs(r.imag) <= 1e-9 * abs(r))
        pairs = [(float(abs(r)), float(-r.real / abs(r))) for r in roots if r.imag > 1e-9 * abs(r)]
        return real, pairs

    zr, zc = split(np.asarray(F.zeros(), complex))
    pr, pc = split(np.asarray(F.poles(), complex))
    if len(zr) != nz or zc or len(pr) != npole or len(pc) != nc or 0.0 in zr + pr:
        return None
    return np.array([math.log10(c) for c in zr + pr] + [math.log10(w) for w, _ in pc]
                    + [z for _, z in pc])


def refit_prefilter(steps: FamilySteps, F: Any, structure: str, *, top: float,
                    seed: int = 0) -> tuple[Any, float]:
    """The prefilter of ``structure`` whose steps have the least worst limit ratio.

    Nelder-Mead on the log corner frequencies (and each complex pair's damping within
    :data:`~hydroqft.qft.prefilter.PREFILTER_DAMPING`), started from the best of ``F``
    itself and :data:`STARTS` random points about it; DC gain 1.

    Parameters
    ----------
    steps : FamilySteps
        The members' steps before ``F``.
    F : TransferFunction
        The design's prefilter (the start).
    structure : str
        A key of :data:`hydroqft.qft.prefilter.STRUCTURES`.
    top : float, rad/s
        Highest corner (the realizable band of the sampled loop).
    seed : int
        Seed of the random starts.

    Returns
    -------
    (TransferFunction, float)
        The prefilter and its worst limit ratio.
    """
    from scipy.optimize import minimize

    from hydroqft.lti.transfer import normalized
    from hydroqft.qft.prefilter import PREFILTER_DAMPING, STRUCTURES

    nz, npole, nc = STRUCTURES[structure]
    nr = nz + npole
    lo, hi = math.log10(LOWEST_CORNER), math.log10(top)

    def make(x: np.ndarray) -> Any:
        c = 10.0 ** np.clip(x[:nr + nc], lo, hi)
        zeta = np.clip(x[nr + nc:], *PREFILTER_DAMPING)
        return normalized(1.0, zeros=tuple(c[:nz]), poles=tuple(sorted(c[nz:nr])),
                          complex_poles=tuple(zip(c[nr:], zeta, strict=True)))

    def cost(x: np.ndarray) -> float:
        return steps.worst(make(x))[0]

    x0 = _corners(F, nz, npole, nc)
    if x0 is None:       # another structure: start from corners spread over the band
        x0 = np.concatenate([np.linspace(0.0, 1.0, nr + nc), np.full(nc, 0.7)])
    rng = np.random.default_rng(seed)
    starts = [x0] + [x0 + np.concatenate([rng.uniform(-SPREAD, SPREAD, nr + nc),
                                          np.zeros(nc)]) for _ in range(STARTS)]
    x = min(starts, key=cost)
    r = minimize(cost, x, method="Nelder-Mead",
                 options={"maxiter": 200 * x.size, "xatol": 1e-3, "fatol": 1e-4})
    best = r.x if r.fun <= cost(x) else x
    return make(best), cost(best)


def prefilter_for_rig(res: Any, plants: list, scenario: Any, spec: Any, *,
                      seed: int = 0) -> tuple[Any, dict[str, Any] | None]:
    """A design's ``F`` judged by the rig's limits on its sampled steps; refit if they miss.

    Parameters
    ----------
    res : DesignResult
        The LTI design (its ``problem`` gives the delay and the prefilter structure).
    plants : list of TransferFunction
        The members it was designed over.
    scenario : Scenario
        The rig scenario the design is swept on (its first run's rig rate, duration and
        envelope).
    spec : PassSpec
        The sweep's limits.
    seed : int
        Seed of the refit's random starts.

    Returns
    -------
    (DesignResult, dict or None)
        The design (with the refit ``F`` and its verification when ``F`` was refit), and
        ``{designed_F, step_limit_ratio_designed, step_ratios_designed, refit,
        step_limit_ratio, step_ratios, tracking_verified}`` (``None`` without a
        prefilter).
    """
    from hydroqft.qft.sampled_loop import realizable_band

    F = res.prefilter
    if F is None or not plants:
        return res, None
    d = res.problem
    setup = scenario.runs[0][1]
    fs = float(setup.params.sample_rate)
    steps = FamilySteps.of(plants, res.controller, fs, spec, duration=float(setup.duration),
                           delay=float(d.delay), envelope=bool(scenario.envelope))
    before, per = steps.worst(F)
    record = {"designed_F": str(F.to_normalized()), "step_limit_ratio_designed": before,
              "step_ratios_designed": per, "refit": False, "step_limit_ratio": before,
              "step_ratios": per, "tracking_verified": bool(res.ok)}
    if before <= 1.0:
        return res, record
    F2, after = refit_prefilter(steps, F, d.prefilter_structure,
                                top=realizable_band(d, fs), seed=seed)
    if not after < before:
        return res, record
    ver = _verify(d, res.controller, F2)
    record.update(refit=True, step_limit_ratio=after, step_ratios=steps.worst(F2)[1],
                  tracking_verified=bool(ver.ok), F=str(F2.to_normalized()))
    inf = res.infeasibility
    bad = [c for c in ver.checks if not c.satisfied]
    if not ver.ok and inf is None:
        from hydroqft.qft.result import VERIFICATION, Infeasibility

        inf = Infeasibility(VERIFICATION, bad[0].worst_frequency if bad else math.nan,
                            "the prefilter refit to the rig's limits on the sampled steps "
                            f"misses {', '.join(c.name for c in bad) or 'a spec'} "
                            "(worst " + ", ".join(f"{c.worst_margin_db:+.2f} dB"
                                                  for c in bad) + ")")
    return dataclasses.replace(res, verification=ver, infeasibility=inf), record


def _verify(d: Any, G: Any, F: Any) -> Any:
    """``G``/``F`` verified over ``d``'s family as its design was (sampled or not)."""
    if d.sampled:
        from hydroqft.qft.sampled import verify_sampled

        return verify_sampled(d, G, F, source="design")
    return d.verify(G, F, source="design")
