"""LTI-equivalent plant families (thesis Sec. 4.2.2), experimental route.

The thesis records closed-loop runs on the rig with a *proportional* force controller
and a second-order prefilter, the gain tuned per operating condition (by trial and
error) to a settling time of about 1 s and less than 5 % overshoot, over
k_e 30-100 kN/m, p_s 500-1500 psi and set-points 500-1000 N; Golubev's method then fits
``alpha_1 / ((s + alpha_2)(s + alpha_3))`` to every (valve voltage, force reading) pair,
giving (4.36): alpha_1 in 1e4 [2.1, 21.5], alpha_2 in [0.01, 0.5], alpha_3 in [15.6, 44].

Here the rig is the virtual one (:func:`hydroqft.sim.closed_loop.simulate`, friction,
valve dead-band and quantized force sensor included) and the trial and error is a
deterministic search over the gain (:func:`tune_proportional`).

Choices (documented, not in the thesis):

* Prefilter ``F(s) = 1 / (s/p + 1)^2`` (unit DC gain, critically damped). Its own 2 %
  settling time is ``5.834 / p``, so by default ``p = 5.834 / target_settling``
  (5.83 rad/s for 1 s): the filtered reference settles in the target time, and the loop
  gain is then what decides how closely the force follows it.
* Step figures are taken on the *measured* force ``f_meas`` (what the operator sees),
  relative to its own final value: friction / stick-slip and the dead-band make a pure
  P loop stop short of the set-point, an error the thesis accepted; it is reported as
  ``steady_state_error`` (set-point minus final value).
* The fit uses the measured, quantized force ``f_meas`` (as on the real rig) over the
  first ``fit_window`` seconds (1.5 s by default) of the record. After the transient the
  voltage sits inside the dead-band while friction holds the force: that part carries no
  information about the linear dynamics and, fitted with the near-integrating form,
  gives complex or negative poles (whole 4 s records: most fits fail or score < 0 %).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.ident.equivalent import FamilyResult
from hydroqft.ident.golubev import GolubevEstimator
from hydroqft.lti import TransferFunction
from hydroqft.params.actuator import ActuatorParameters
from hydroqft.sim.batch import simulate_batch
from hydroqft.sim.closed_loop import Controllers, RigSetup
from hydroqft.sim.metrics import step_metrics
from hydroqft.sim.profiles import Segment
from hydroqft.sim.result import SimulationResult

#: p * t_s of a critically damped double pole at the 2 % band: (1 + x) exp(-x) = 0.02
CRITICAL_SETTLING_PRODUCT = 5.8335
#: the thesis's operating range (Sec. 4.2.2): k_e (N/m), p_s (Pa), set-point (N)
PSI = 6894.757293168361
K_E_RANGE = (30e3, 100e3)
P_S_RANGE = (500 * PSI, 1500 * PSI)
SET_POINT_RANGE = (500.0, 1000.0)
#: position route (beyond the thesis, same procedure in free space): p_s (Pa), bulk
#: modulus (Pa, Table 5.1's range), step size (m, the range of k in (5.1))
BETA_RANGE = (0.5e9, 1.5e9)
POSITION_SET_POINT_RANGE = (0.01, 0.05)
#: gain search: log grid over [KP_MIN, KP_MAX] V/N (force) or V/m (position), then a finer
#: grid about the best
KP_MIN, KP_MAX = 1e-3, 1.0
KP_RANGE = {"force": (KP_MIN, KP_MAX), "position": (1.0, 1.0e4)}
#: the measured output of each route and its unit
_MEASURED = {"force": ("f_meas", "N"), "position": ("x_meas", "m")}
_COARSE_PER_DECADE = 4
_REFINE_POINTS = 7
_SETTLING_TIE = 0.02        # s: settling times this close count as equally fast


def prefilter(pole: float) -> TransferFunction:
    """Second-order prefilter ``1 / (s/p + 1)^2`` with double pole at ``-pole`` rad/s.

    Parameters
    ----------
    pole : float, rad/s
        The pole p, positive.

    Returns
    -------
    TransferFunction, -
        Unit DC gain, critically damped.

    Raises
    ------
    hydroqft.errors.HydroqftError
        ``pole`` is not a positive number.
    """
    if not (math.isfinite(pole) and pole > 0):
        raise HydroqftError(f"prefilter pole = {pole} rad/s must be a positive number")
    return TransferFunction([pole ** 2], [1.0, 2.0 * pole, pole ** 2])


def default_prefilter_pole(target_settling: float = 1.0) -> float:
    """The pole that makes the prefilter alone settle (2 %) in ``target_settling`` s.

    Parameters
    ----------
    target_settling : float, optional, s
        Settling time of the filtered reference (default 1).

    Returns
    -------
    float, rad/s
        ``5.834 / target_settling``.

    Raises
    ------
    hydroqft.errors.HydroqftError
        ``target_settling`` is not positive.
    """
    if not (math.isfinite(target_settling) and target_settling > 0):
        raise HydroqftError(f"target_settling = {target_settling} s must be positive")
    return CRITICAL_SETTLING_PRODUCT / target_settling


@dataclass(frozen=True)
class TunedLoop:
    """Result of :func:`tune_proportional` (figures on the measured force).

    Parameters
    ----------
    kp : float, V/N or V/m
        The chosen proportional gain (V/m for ``kind="position"``).
    prefilter_pole : float, rad/s
        Double pole of the prefilter.
    settling_time : float, s
        2 % band about the final value.
    overshoot_percent : float, %
        About the final value.
    steady_state_error : float, N or m
        Set-point minus final value.
    u_peak : float, V
        Largest valve input.
    meets_spec : bool
        Overshoot below the limit and settling within 1.5 x the target.
    evaluations : int
        Simulations run by the search.
    result : SimulationResult
        The run with the chosen gain.
    """

    kp: float                       # V/N
    prefilter_pole: float           # rad/s
    settling_time: float            # s, 2 % band about the final value
    overshoot_percent: float        # about the final value
    steady_state_error: float       # N, set-point minus final value
    u_peak: float                   # V
    meets_spec: bool                # overshoot < max and settling <= 1.5 x target
    evaluations: int                # simulations run by the search
    result: SimulationResult = field(repr=False, compare=False)

    def as_dict(self) -> dict[str, float]:
        """The figures as a JSON-ready dict.

        Returns
        -------
        dict of str to float
            ``kp`` (V/N or V/m), ``prefilter_pole`` (rad/s), ``settling_time`` (s),
            ``overshoot_percent`` (%), ``steady_state_error`` (N or m), ``u_peak`` (V).
        """
        return {"kp": self.kp, "prefilter_pole": self.prefilter_pole,
                "settling_time": self.settling_time,
                "overshoot_percent": self.overshoot_percent,
                "steady_state_error": self.steady_state_error, "u_peak": self.u_peak}


def _setup(params: ActuatorParameters, set_point: float, kp: float, pole: float,
           duration: float, seed: int, kind: str = "force") -> RigSetup:
    """The run of one candidate gain."""
    if kind == "force":
        setup = RigSetup(params, duration, control="force",
                         schedule=(Segment(0.0, force=float(set_point)),),
                         controllers=Controllers(force=TransferFunction([kp], [1.0]),
                                                 force_prefilter=prefilter(pole)),
                         seed=seed, name=f"experiment kp={kp:.4g}")
    else:       # free space (no contact), a step from mid-stroke
        setup = RigSetup(params, duration, control="position", contact_model="none",
                         schedule=(Segment(0.0, position=float(set_point)),),
                         controllers=Controllers(position=TransferFunction([kp], [1.0]),
                                                 position_prefilter=prefilter(pole)),
                         seed=seed, name=f"experiment kp={kp:.4g}")
    return setup


def _figures(res: SimulationResult, set_point: float, kind: str = "force") -> dict[str, float]:
    y = res[_MEASURED[kind][0]]
    final = float(step_metrics(res.t, y, set_point, y0=0.0)["final_value"])
    m = step_metrics(res.t, y, final, y0=0.0) if final > 0 else {
        "settling_time": math.nan, "overshoot_percent": math.inf}
    return {"settling_time": float(m["settling_time"]),
            "overshoot_percent": float(m["overshoot_percent"]),
            "steady_state_error": float(set_point - final),
            "u_peak": float(np.max(np.abs(res["u"])))}


def tune_proportional(params: ActuatorParameters, set_point: float,
                      prefilter_pole: float | None = None, *, target_settling: float = 1.0,
                      max_overshoot: float = 5.0, duration: float = 4.0,
                      seed: int = 0, kind: str = "force") -> TunedLoop:
    """The thesis's trial and error, made deterministic.

    Candidate gains: a log grid of ``KP_MIN..KP_MAX`` V/N (4 per decade), then 7 points
    between the best coarse gain's neighbours (about 20 simulations). A gain qualifies if
    the measured force settles (2 % about its final value) within the record, overshoots
    less than ``max_overshoot`` % and the voltage stays below saturation (the prefilter
    is there to prevent it). Of those, the fastest settling wins; settling times within
    0.02 s are ties, broken towards the lower gain (more margin, less noise).
    ``kind="position"``: the same in free space on the measured position (gain in V/m,
    grid over :data:`KP_RANGE`), ``set_point`` a step in m from mid-stroke.

    Parameters
    ----------
    params : ActuatorParameters
        The rig (operating condition included: k_e, p_s, ...).
    set_point : float, N or m
        Force step (N) or position step from mid-stroke (m), positive.
    prefilter_pole : float, optional, rad/s
        Prefilter pole; :func:`default_prefilter_pole` of ``target_settling`` by
        default.
    target_settling : float, optional, s
        Target settling time (default 1).
    max_overshoot : float, optional, %
        Overshoot limit (default 5).
    duration : float, optional, s
        Length of each simulated record (default 4).
    seed : int, optional
        Seed of the sensor noise (default 0).
    kind : {"force", "position"}, optional
        Which loop (default ``"force"``).

    Returns
    -------
    TunedLoop
        The chosen gain, its figures and its run.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An invalid argument, or no gain on the grid meets the overshoot limit.
    """
    if kind not in _MEASURED:
        raise HydroqftError(f"kind {kind!r}: use force or position")
    unit = _MEASURED[kind][1]
    if not (math.isfinite(set_point) and set_point > 0):
        raise HydroqftError(f"set_point = {set_point} {unit} must be positive")
    if not max_overshoot > 0:
        raise HydroqftError(f"max_overshoot = {max_overshoot} % must be positive")
    pole = default_prefilter_pole(target_settling) if prefilter_pole is None \
        else float(prefilter_pole)
    prefilter(pole)                                     # validates the pole
    tried: dict[float, tuple[dict[str, float], SimulationResult]] = {}

    def evaluate(kps) -> None:
        """Run the gains not tried yet, together (one batched kernel call, the same
        results as one simulate() each); a run's error is raised in the gains' order."""
        new = [float(kp) for kp in dict.fromkeys(kps) if float(kp) not in tried]
        runs = simulate_batch([_setup(params, set_point, kp, pole, duration, seed, kind)
                               for kp in new])
        for kp, res in zip(new, runs, strict=True):
            if isinstance(res, Exception):
                raise res
            tried[kp] = (_figures(res, set_point, kind), res)

    def feasible(kp: float) -> bool:
        f = tried[kp][0]
        return (math.isfinite(f["settling_time"]) and f["overshoot_percent"] < max_overshoot
                and f["u_peak"] < 0.999 * params.u_max)

    def best() -> float | None:
        ok = sorted(k for k in tried if feasible(k))
        if not ok:
            return None
        fastest = min(tried[k][0]["settling_time"] for k in ok)
        return next(k for k in ok if tried[k][0]["settling_time"] <= fastest + _SETTLING_TIE)

    kmin, kmax = KP_RANGE[kind]
    n = int(round(math.log10(kmax / kmin) * _COARSE_PER_DECADE)) + 1
    coarse = list(np.geomspace(kmin, kmax, n))
    evaluate(coarse)
    kp0 = best()
    if kp0 is None:
        raise HydroqftError(f"no proportional gain in [{kmin}, {kmax}] V/{unit} meets "
                            f"overshoot < {max_overshoot} % without saturating at "
                            f"set-point {set_point} {unit}")
    i = coarse.index(kp0)
    lo, hi = coarse[max(i - 1, 0)], coarse[min(i + 1, n - 1)]
    evaluate(np.geomspace(lo, hi, _REFINE_POINTS + 2)[1:-1])
    kp = best()
    assert kp is not None
    figs, res = tried[kp]
    meets = (figs["overshoot_percent"] < max_overshoot
             and figs["settling_time"] <= 1.5 * target_settling)
    return TunedLoop(kp, pole, figs["settling_time"], figs["overshoot_percent"],
                     figs["steady_state_error"], figs["u_peak"], bool(meets), len(tried), res)


@dataclass(frozen=True)
class ExperimentalFamily(FamilyResult):
    """An :class:`FamilyResult` plus what was skipped on the way.

    Parameters
    ----------
    skipped : tuple of dict
        One dict per skipped condition, with the condition and the reason; the
        other fields are those of :class:`FamilyResult`.
    """

    skipped: tuple[dict[str, Any], ...] = field(default=(), repr=False)

    def to_json(self) -> dict[str, Any]:
        """The family as JSON-ready data, with the number of skipped conditions.

        Returns
        -------
        dict
            :meth:`FamilyResult.to_json` plus ``skipped`` (a count).
        """
        out = super().to_json()
        out["skipped"] = len(self.skipped)
        return out

    def __repr__(self) -> str:
        return FamilyResult.__repr__(self)[:-1] + f", skipped={len(self.skipped)})"


def default_conditions(n_per_axis: int = 2) -> list[dict[str, float]]:
    """Grid over the thesis's range of operating conditions of the force route.

    ``n_per_axis`` values of k_e, p_s and set-point each, ends included (2: the 8
    vertices, "the extreme conditions").

    Parameters
    ----------
    n_per_axis : int, optional
        Values per axis, at least 2 (default 2).

    Returns
    -------
    list of dict of str to float
        ``{"k_e": N/m, "p_s": Pa, "set_point": N}`` per condition.

    Raises
    ------
    hydroqft.errors.HydroqftError
        ``n_per_axis < 2``.
    """
    if n_per_axis < 2:
        raise HydroqftError(f"n_per_axis = {n_per_axis}: use >= 2 (the range's ends)")
    axes = [np.linspace(*r, n_per_axis) for r in (K_E_RANGE, P_S_RANGE, SET_POINT_RANGE)]
    return [{"k_e": float(k), "p_s": float(p), "set_point": float(f)}
            for k, p, f in itertools.product(*axes)]


def default_position_conditions(n_per_axis: int = 2) -> list[dict[str, float]]:
    """Grid for the position route: p_s (Pa), bulk modulus beta (Pa) and step (m).

    Parameters
    ----------
    n_per_axis : int, optional
        Values per axis, at least 2 (default 2).

    Returns
    -------
    list of dict of str to float
        ``{"p_s": Pa, "beta": Pa, "set_point": m}`` per condition.

    Raises
    ------
    hydroqft.errors.HydroqftError
        ``n_per_axis < 2``.
    """
    if n_per_axis < 2:
        raise HydroqftError(f"n_per_axis = {n_per_axis}: use >= 2 (the range's ends)")
    axes = [np.linspace(*r, n_per_axis) for r in (P_S_RANGE, BETA_RANGE,
                                                   POSITION_SET_POINT_RANGE)]
    return [{"p_s": float(p), "beta": float(b), "set_point": float(x)}
            for p, b, x in itertools.product(*axes)]


def experimental_family(conditions: list[dict[str, float]] | None = None, *,
                        n_per_axis: int = 2, seed: int = 0,
                        params: ActuatorParameters | None = None,
                        target_settling: float = 1.0, max_overshoot: float = 5.0,
                        duration: float = 4.0, fit_window: float = 1.5,
                        min_fit_percent: float = 50.0,
                        kind: str = "force") -> ExperimentalFamily:
    """Tune, record and fit every operating condition.

    The fit is Golubev's alpha form on ``(t, u, f_meas)`` over ``[0, fit_window]``.
    A condition is skipped (and listed in ``skipped`` with the reason) when no gain meets
    the overshoot limit, when the fitted poles are complex or not of the thesis form
    (alpha_1, alpha_3 > 0, finite), or when the fit scores below ``min_fit_percent``.
    ``seed`` seeds the sensor noise of every run; the result is deterministic.

    ``kind="position"`` (beyond the thesis, which identified its position family from the
    model only): the same procedure in free space with a proportional position loop,
    conditions with ``p_s``, ``beta`` (Pa) and ``set_point`` (m; default
    :func:`default_position_conditions`), fitted on ``(t, u, x_meas)``; the family is
    ``"position-experiment"``. Its members carry the rig's dead-band and friction.

    Parameters
    ----------
    conditions : list of dict of str to float, optional
        Operating conditions: ``k_e`` (N/m), ``p_s`` (Pa) and ``set_point`` (N)
        for the force route; :func:`default_conditions` by default.
    n_per_axis : int, optional
        Grid size of the default conditions (default 2).
    seed : int, optional
        Seed of the sensor noise (default 0).
    params : ActuatorParameters, optional
        The rig; :meth:`ActuatorParameters.default` by default.
    target_settling : float, optional, s
        Target settling time of the tuning (default 1).
    max_overshoot : float, optional, %
        Overshoot limit of the tuning (default 5).
    duration : float, optional, s
        Length of each record (default 4).
    fit_window : float, optional, s
        Length of the record fitted (default 1.5).
    min_fit_percent : float, optional, %
        Lowest accepted fit score (default 50).
    kind : {"force", "position"}, optional
        Which route (default ``"force"``).

    Returns
    -------
    ExperimentalFamily
        The fitted family and the skipped conditions.

    Raises
    ------
    hydroqft.errors.HydroqftError
        An invalid argument, or no condition gave a fit of the thesis's form.
    """
    if kind not in _MEASURED:
        raise HydroqftError(f"kind {kind!r}: use force or position")
    base = params or ActuatorParameters.default()
    if conditions is None:
        conditions = (default_conditions(n_per_axis) if kind == "force"
                      else default_position_conditions(n_per_axis))
    conditions = list(conditions)
    if not fit_window > 0:
        raise HydroqftError(f"fit_window = {fit_window} s must be positive")
    est = GolubevEstimator(0, 2, form="alpha", window=None)   # the thesis's fit: from rest
    alphas, fits, conds, skipped = [], [], [], []
    for cond in conditions:
        pr = base.with_overrides(**{k: v for k, v in cond.items() if k != "set_point"})
        try:
            tuned = tune_proportional(pr, cond["set_point"], target_settling=target_settling,
                                      max_overshoot=max_overshoot, duration=duration,
                                      seed=seed, kind=kind)
        except HydroqftError as exc:
            skipped.append({**cond, "reason": f"tuning: {exc}"})
            continue
        res = tuned.result
        keep = res.t <= fit_window + 1e-9
        try:
            est.fit(res.t[keep], res["u"][keep], res[_MEASURED[kind][0]][keep])
        except HydroqftError as exc:
            skipped.append({**cond, **tuned.as_dict(), "reason": f"fit: {exc}"})
            continue
        a = np.asarray(est.alphas_, dtype=float)
        fp = float(est.fit_percent_)
        if not (np.all(np.isfinite(a)) and a[0] > 0 and a[2] > 0):
            skipped.append({**cond, **tuned.as_dict(), "reason": f"not of the form: {a}"})
            continue
        if not fp >= min_fit_percent:
            skipped.append({**cond, **tuned.as_dict(), "reason": f"fit {fp:.1f} %"})
            continue
        alphas.append(a)
        fits.append(fp)
        conds.append({**cond, **tuned.as_dict()})
    if not alphas:
        raise HydroqftError("no operating condition gave a fit of the thesis's form")
    return ExperimentalFamily(f"{kind}-experiment", np.array(alphas), np.array(fits), conds,
                              skipped=tuple(skipped))


def experiment_conditions(kind: str, box: Any, params: Any) -> list[dict[str, float]] | None:
    """The operating conditions of the experimental route on a config file's rig.

    The route's own grid (:func:`default_conditions`: k_e and
    p_s for force, p_s and beta for position, the ends of the thesis's ranges) is in
    absolute values; on a user's rig its ends are those of the run's ``box`` instead
    (the rig's own value where the box has no such symbol), the set points as before.

    Parameters
    ----------
    kind : {"force", "position"}
        The route.
    box : UncertaintyBox or None
        The run's box of the kind; ``None``: the route's own grid.
    params : ActuatorParameters
        The rig.

    Returns
    -------
    list of dict or None
        The conditions (SI), or ``None`` for the route's own grid.
    """
    import itertools

    from hydroqft.params.actuator import field_by_key

    if box is None:
        return None
    if kind == "force":
        axes = {"k_e": None, "p_s": None, "set_point": SET_POINT_RANGE}
    else:
        axes = {"p_s": None, "beta": None,
                "set_point": POSITION_SET_POINT_RANGE}
    values = {}
    for sym, rng in axes.items():
        if rng is None:
            rng = ((box[sym].low, box[sym].high) if sym in box
                   else (float(getattr(params, field_by_key(sym).name)),) * 2)
        values[sym] = sorted({float(rng[0]), float(rng[1])})
    return [dict(zip(values, combo, strict=True))
            for combo in itertools.product(*values.values())]
