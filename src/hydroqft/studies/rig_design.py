"""A QFT design loop closed through the nonlinear virtual rig.

:func:`design_on_rig` repeats, at most ``rounds`` times:

1. the LTI design (:func:`hydroqft.qft.design.design`) over the current family; its
   prefilter judged by the sweep's own limits on the sampled loop's steps over that
   family, and refit in the time domain when they miss (with ``refit_prefilter``,
   :func:`~hydroqft.studies.rig_prefilter.prefilter_for_rig`: the magnitude band of
   the tracking spec does not hold the step's overshoot, which an actuator with stiction
   cannot take back);
2. a rig sweep of the designed ``G``/``F``: the scenario's first run at ``samples``
   Latin-hypercube points of the box, judged by the sweep's pass/fail limits
   (:class:`~hydroqft.sweep.PassSpec`), then a global worst-case search of
   :data:`~hydroqft.sweep.LIMIT_RATIO` seeded with the sweep
   (:func:`~hydroqft.sweep.worst_case`, differential evolution);
3. when some sample or the worst case fails: at the failing conditions and the
   near-failing ones (limit ratio at least ``near``), the worst first, the closed-loop
   run with the *current* controller is recorded (valve voltage, measured force or
   position) and Golubev's method fits the thesis's form ``a1/((s+a2)(s+a3))`` to it:
   the experimental route (:mod:`hydroqft.ident.experiment`) at those parameter
   points. The fitted plants join the family (:func:`~hydroqft.qft.design.with_family`,
   same nominal, specs and structures), the next design asks every spec for
   ``margin_step_db`` more margin (at most ``max_extra_margin_db`` in all), and the loop
   goes back to 1.

**Which family the later rounds design over** (``family``). The first round always
designs over the problem's own family (the model's LTI-equivalent plants). With
``family="model"`` the identified plants are added to it. With ``family="rig"`` the
later rounds design over the rig's own equivalent plants instead: after every failing
round, ``survey`` Latin-hypercube points of the box (seed ``seed + 1``, not the sweep's
samples) are identified with the current controller the same way, and the family is
every surveyed plant so far plus every plant identified at failing conditions. The
default ``"auto"`` switches to the rig's family when the first round's design does not
keep its specs' required margins over the model family: the model family then asks
for more than the sampled loop can give, and designing a compromise over plants the
actuator does not show only costs gain where it does (the force loop at 200 Hz, see
``docs/qft.md``). The kept controller is then also verified over the model family
(:attr:`RigDesignResult.model_check`), so what it gives up there is reported.

It stops when the rig passes (every sample and the worst case) or after ``rounds``
designs. The result keeps every round; when no round passes it says so, with the
conditions that still fail and the trade-off measured between pass rate and mean
settling time over the designs tried.

The knobs named above (``rounds``, ``samples``, ``near``, ``margin_step_db``, ``family``,
``survey``, ...) are the fields of one frozen :class:`RigDesignSettings`
(:mod:`hydroqft.studies.rig_settings`), given as ``settings=`` or as keywords. The loop
itself is a series of single-purpose steps: the round's problem, its design, the rig
sweep and worst-case search, the round's record, the learning after a failing round,
the stopping rule, the result.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from hydroqft._display import fmt, html_table, short_repr
from hydroqft.errors import HydroqftError
from hydroqft.studies.rig_identify import (  # noqa: F401 - the rig side, public here too
    MEASURED,
    identify_plants,
    loop_mode,
    with_controllers,
)
from hydroqft.studies.rig_settings import (  # noqa: F401 - the loop's defaults, public here too
    FAMILIES,
    FIT_WINDOW,
    MARGIN_STEP_DB,
    MAX_EXTRA_MARGIN_DB,
    MIN_FIT_PERCENT,
    SURVEY,
    RigDesignSettings,
)

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from hydroqft.lti.transfer import TransferFunction
    from hydroqft.qft.problem import DesignProblem
    from hydroqft.qft.result import DesignResult
    from hydroqft.sweep import WorstCase

__all__ = ["RigCondition", "RigDesignResult", "RigDesignSettings", "RigRound", "design_on_rig",
           "identify_plants", "with_controllers"]



@dataclass(frozen=True)
class RigCondition:
    """A parameter point where the rig fails or nearly fails.

    Parameters
    ----------
    parameters : dict of str to float
        ``{symbol: SI value}``.
    limit_ratio : float
        Largest ratio of a checked metric to its limit (above 1: fails; ``inf``: a run
        that never settled or failed).
    failed : tuple of str
        The checks it fails.
    source : str
        ``"sweep sample N"`` or ``"worst case"``.
    """

    parameters: dict[str, float]
    limit_ratio: float
    failed: tuple[str, ...]
    source: str

    def to_json(self) -> dict[str, Any]:
        """The condition as JSON-ready data.

        Returns
        -------
        dict
            ``{parameters (SI), limit_ratio, failed, source}`` (``inf`` as ``None``).
        """
        r = self.limit_ratio
        return {"parameters": dict(self.parameters),
                "limit_ratio": r if math.isfinite(r) else None,
                "failed": list(self.failed), "source": self.source}


@dataclass(frozen=True, eq=False)
class RigRound:
    """One design of :func:`design_on_rig` and what the rig made of it.

    Parameters
    ----------
    round : int
        Round number, 1 first.
    family_size : int
        Plants of the family designed over (disturbance pairing not counted).
    lti_ok : bool
        The LTI design verifies over its family (every spec, every loop stable).
    controller, prefilter : TransferFunction
        The designed ``G`` and ``F`` (``F`` is ``None`` without a tracking spec).
    samples : int
        Rig sweep samples.
    pass_rate : float
        Fraction of the sweep samples that pass (0 to 1).
    worst_settling_time : float or None, s
        Largest 2 % settling time over the sweep (``inf``: one never settled).
    worst_overshoot_percent : float or None, %
        Largest overshoot over the sweep.
    mean_settling_time : float or None, s
        Mean 2 % settling time over the samples that settled.
    peak_control_voltage : float or None, V
        Largest ``|u|`` over the sweep.
    worst_case : WorstCase
        The global worst case of the limit ratio, seeded with the sweep.
    failing : tuple of RigCondition
        The failing conditions (sweep samples and the worst case), worst first.
    failed_checks : dict of str to int
        Sweep samples failing each check.
    identified : int
        Plants identified at this round's failing and near-failing conditions and
        added to the next round's family.
    surveyed : int
        Plants identified at the survey's box points after this round (0 unless the
        loop designs over the rig's family).
    family_source : str
        What this round designed over: ``"model"`` (the problem's own family),
        ``"model + identified"`` or ``"rig"`` (surveyed and identified plants only).
    skipped : tuple of str
        Conditions whose record could not be fitted, with the reason.
    seconds : float, s
        Wall time of the round (design, sweep, worst case, identification).
    design_seconds : float, s
        Wall time of its LTI design alone.
    extra_margin_db : float, dB
        Margin this round's design asked of every spec on top of its own required
        margin (raised by ``margin_step_db`` after each round that fails on the rig).
    margins_met : bool or None
        Every spec keeps its own required margin (the design file's, without the extra)
        over this round's family, on the verification grid; ``None`` without a design.
    prefilter_check : dict or None
        The LTI steps judged by the sweep's limits and, when they missed, the prefilter
        refit to them (:func:`~hydroqft.studies.rig_prefilter.prefilter_for_rig`:
        ``designed_F``, ``step_limit_ratio_designed``, ``refit``, ``step_limit_ratio``,
        ``tracking_verified``, ...); ``None`` without a prefilter or with the check off.
    design : DesignResult or None
        The LTI design result itself (not in the JSON).
    """

    round: int
    family_size: int
    lti_ok: bool
    controller: TransferFunction
    prefilter: TransferFunction | None
    samples: int
    pass_rate: float
    worst_settling_time: float | None
    worst_overshoot_percent: float | None
    mean_settling_time: float | None
    peak_control_voltage: float | None
    worst_case: WorstCase
    failing: tuple[RigCondition, ...]
    failed_checks: dict[str, int]
    identified: int = 0
    surveyed: int = 0
    family_source: str = "model"
    skipped: tuple[str, ...] = ()
    seconds: float = 0.0
    design_seconds: float = 0.0
    extra_margin_db: float = 0.0
    margins_met: bool | None = None
    prefilter_check: dict | None = None
    design: DesignResult | None = field(default=None, repr=False)

    @property
    def passed(self) -> bool:
        """Every sweep sample and the worst case pass."""
        return self.pass_rate == 1.0 and bool(self.worst_case.passed)

    def to_json(self) -> dict[str, Any]:
        """The round as JSON-ready data.

        Returns
        -------
        dict
            The fields (controller and prefilter as ``TransferFunction.to_json()``,
            times in s, overshoot in %, |u| in V), ``passed``, the worst case as
            :meth:`WorstCase.to_json <hydroqft.sweep.WorstCase.to_json>` and the
            failing conditions as :meth:`RigCondition.to_json`.
        """
        from hydroqft._io import json_ready

        return json_ready({
            "round": self.round, "family_size": self.family_size, "lti_ok": self.lti_ok,
            "controller": _tf_json(self.controller), "prefilter": _tf_json(self.prefilter),
            "samples": self.samples, "pass_rate": self.pass_rate, "passed": self.passed,
            "worst_settling_time": self.worst_settling_time,
            "worst_overshoot_percent": self.worst_overshoot_percent,
            "mean_settling_time": self.mean_settling_time,
            "peak_control_voltage": self.peak_control_voltage,
            "worst_case": self.worst_case.to_json(),
            "failing": [c.to_json() for c in self.failing],
            "failed_checks": dict(self.failed_checks), "identified": self.identified,
            "surveyed": self.surveyed, "family_source": self.family_source,
            "skipped": list(self.skipped), "seconds": self.seconds,
            "design_seconds": self.design_seconds, "extra_margin_db": self.extra_margin_db,
            "margins_met": self.margins_met, "prefilter_check": self.prefilter_check})


def _tf_json(tf: TransferFunction | None) -> dict[str, Any] | None:
    return None if tf is None else tf.to_json()


@dataclass(frozen=True, eq=False)
class RigDesignResult:
    """What :func:`design_on_rig` did: every round and the design it keeps.

    Parameters
    ----------
    scenario : str
        The rig scenario.
    box : str
        The uncertainty box (name or path, or ``"custom"``).
    rounds : tuple of RigRound
        Every round, in order.
    chosen : int
        Index into ``rounds`` of the kept design: the first that passes the rig (one
        that also verifies over its LTI family before one that does not), else the
        best (highest pass rate, then lowest worst-case limit ratio, then lowest mean
        settling time).
    limits : dict
        The pass/fail limits (:class:`~hydroqft.sweep.PassSpec` fields: s, %, fractions).
    seed : int
        Seed of the sweeps, of the worst-case search and of the LTI designs' base.
    message : str
        One paragraph in words: passed in round k, or why no controller of the
        structure passed, with the failing conditions and the trade-off measured.
    model_check : dict of str to float or None
        When the kept round designed over the rig's family: per spec, the kept
        ``G``/``F``'s worst margin over the problem's own (model) family at the
        frequencies where it is informative (dB, against the spec's bound: negative
        violates it, below the spec's required margin misses that), on the sampled loop
        for a sampled design; ``None`` otherwise.
    """

    scenario: str
    box: str
    rounds: tuple[RigRound, ...]
    chosen: int
    limits: dict[str, Any]
    seed: int
    message: str
    model_check: dict[str, float] | None = None

    @property
    def passed(self) -> bool:
        """The kept design passes the rig (every sample and the worst case)."""
        return self.rounds[self.chosen].passed

    @property
    def design(self) -> DesignResult:
        """The LTI design result of the kept round."""
        d = self.rounds[self.chosen].design
        assert d is not None
        return d

    @property
    def controller(self) -> TransferFunction:
        """The kept controller ``G``."""
        return self.rounds[self.chosen].controller

    @property
    def prefilter(self) -> TransferFunction | None:
        """The kept prefilter ``F``."""
        return self.rounds[self.chosen].prefilter

    @property
    def added_seconds(self) -> float:
        """Wall time the loop took beyond the first LTI design alone (s)."""
        return sum(r.seconds for r in self.rounds) - self.rounds[0].design_seconds

    def summary(self) -> str:
        """The result in one paragraph (:attr:`message`).

        Returns
        -------
        str
        """
        return self.message

    def tradeoff(self) -> list[dict[str, Any]]:
        """Pass rate against mean settling time for every design tried.

        Returns
        -------
        list of dict
            One ``{round, pass_rate, mean_settling_time (s), worst_overshoot_percent
            (%), worst_case_limit_ratio}`` per round.
        """
        return [{"round": r.round, "pass_rate": r.pass_rate,
                 "mean_settling_time": r.mean_settling_time,
                 "worst_overshoot_percent": r.worst_overshoot_percent,
                 "worst_case_limit_ratio": r.worst_case.value} for r in self.rounds]

    def to_json(self) -> dict[str, Any]:
        """The result as JSON-ready data (``hydroqft qft design --rig ... --json``).

        Returns
        -------
        dict
            ``{scenario, box, passed, chosen_round, message, limits, seed,
            added_seconds (s), controller, prefilter, model_check, rounds:
            [RigRound.to_json()], tradeoff}``.
        """
        from hydroqft._io import json_ready

        return json_ready({
            "scenario": self.scenario, "box": self.box, "passed": self.passed,
            "chosen_round": self.rounds[self.chosen].round, "message": self.message,
            "limits": dict(self.limits), "seed": self.seed,
            "added_seconds": self.added_seconds,
            "controller": _tf_json(self.controller), "prefilter": _tf_json(self.prefilter),
            "model_check": None if self.model_check is None else dict(self.model_check),
            "rounds": [r.to_json() for r in self.rounds], "tradeoff": self.tradeoff()})

    def to_pandas(self) -> pd.DataFrame:
        """One row per round.

        Returns
        -------
        pandas.DataFrame
            ``round``, ``family_size``, ``lti_ok``, ``pass_rate``, ``passed``,
            ``worst_settling_time`` (s), ``worst_overshoot_percent`` (%),
            ``mean_settling_time`` (s), ``peak_control_voltage`` (V),
            ``worst_case_limit_ratio``, ``worst_case_passed``, ``failing`` (count),
            ``identified``, ``surveyed``, ``family_source``, ``controller``,
            ``prefilter`` (normalized forms), ``seconds`` (s).
        """
        import pandas as pd

        rows = [{"round": r.round, "family_size": r.family_size, "lti_ok": r.lti_ok,
                 "pass_rate": r.pass_rate, "passed": r.passed,
                 "worst_settling_time": r.worst_settling_time,
                 "worst_overshoot_percent": r.worst_overshoot_percent,
                 "mean_settling_time": r.mean_settling_time,
                 "peak_control_voltage": r.peak_control_voltage,
                 "worst_case_limit_ratio": r.worst_case.value,
                 "worst_case_passed": r.worst_case.passed, "failing": len(r.failing),
                 "identified": r.identified, "surveyed": r.surveyed,
                 "family_source": r.family_source,
                 "controller": str(r.controller.to_normalized()),
                 "prefilter": None if r.prefilter is None else str(r.prefilter.to_normalized()),
                 "seconds": r.seconds} for r in self.rounds]
        return pd.DataFrame(rows)

    def plot(self, ax: Any = None) -> Figure:
        """The trade-off: pass rate against mean settling time, one point per round,
        via :func:`hydroqft.plotting.rig_design.plot_rig_rounds`.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into (default: a new figure).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from hydroqft.plotting.rig_design import plot_rig_rounds

        df = self.to_pandas()
        return plot_rig_rounds(df["round"].to_numpy(), df["pass_rate"].to_numpy(float),
                               df["mean_settling_time"].to_numpy(float),
                               df["passed"].to_numpy(bool), chosen=self.chosen,
                               title=f"{self.scenario} over {self.box}: design rounds", ax=ax)

    def __repr__(self) -> str:
        k = self.rounds[self.chosen]
        head = (f"{self.scenario!r} over {self.box!r}: " + ("passed" if self.passed else
                "NOT passed") + f", kept round {k.round} of {len(self.rounds)}")
        items = [(f"round {r.round}", f"pass rate {fmt(100 * r.pass_rate)} % of {r.samples}, "
                  f"mean settling {fmt(r.mean_settling_time)} s") for r in self.rounds]
        return short_repr(type(self).__name__, head, [("G", k.controller), ("F", k.prefilter),
                                                      *items])

    def _repr_html_(self) -> str:
        return html_table(self)


# ------------------------------------------------------------------ the loop
def _base_plants(d: DesignProblem) -> list:
    """The plants of a design problem without its disturbance pairing."""
    tfs = list(d.family.transfer_functions or [])
    n = len(d.disturbance_tfs)
    return tfs[::n] if n else tfs


def _finite_max(values: np.ndarray) -> float | None:
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return None
    if np.isnan(v).any():
        return math.inf
    return float(v.max())


def _box_label(box: Any) -> str:
    if isinstance(box, str | os.PathLike):
        return str(box)
    return str(getattr(box, "name", None) or "custom")


def _conditions(table: pd.DataFrame, ratios: np.ndarray, names: tuple[str, ...],
                wc: WorstCase, near: float, limit: int) -> tuple[list[RigCondition],
                                                                  list[RigCondition]]:
    """(failing conditions, conditions to identify at), worst first."""
    order = np.argsort(-ratios, kind="stable")
    rows = []
    for i in order:
        r = float(ratios[i])
        if not r >= near:
            break
        rec = table.iloc[int(i)]
        failed = tuple(c for c in str(rec["failed"]).split(";") if c)
        rows.append(RigCondition({k: float(rec[k]) for k in names}, r, failed,
                                 f"sweep sample {int(rec['sample'])}"))
    wc_cond = RigCondition(dict(wc.parameters), float(wc.value), tuple(wc.failed),
                           "worst case")
    failing = [c for c in rows if c.failed]
    found = wc.found_by == "search"        # else the worst case is one of the sweep's rows
    if not wc.passed and found:
        failing.insert(0, wc_cond)
    pick = ([wc_cond] if wc.value >= near and found else []) + rows
    return failing, pick[:limit]


def design_on_rig(design: DesignProblem | str | os.PathLike, scenario: Any, box: Any, *,
                  settings: RigDesignSettings | None = None, progress: bool = False,
                  callback: Callable[[RigRound], None] | None = None,
                  pinned: Sequence[Any] = (), **knobs: Any) -> RigDesignResult:
    """Design ``G``/``F``, check them on the nonlinear rig, learn from its failures.

    See the module docstring for the loop.

    Parameters
    ----------
    design : DesignProblem, str or path-like
        The LTI design problem (a :class:`~hydroqft.qft.problem.DesignProblem`, a design file
        or a shipped design's name); its family is the first round's.
    scenario : str, Path or Scenario
        A force or position scenario (e.g. ``"fig4.20"``, ``"fig5.7"``); its first
        run is swept with the designed controller in place of its own.
    box : UncertaintyBox, str, Path or mapping of str to (low, high)
        The uncertainty box of the sweep (``"4.2"``, ``"5.1"``, a box TOML or SI
        ranges).
    settings : RigDesignSettings, optional
        The loop's knobs (rounds, samples, seeds, pass/fail limits, worst-case search,
        margin steps, family mode, survey, identification); default
        :class:`RigDesignSettings()`.
    progress : bool
        A progress bar over the rounds on stderr.
    pinned : sequence of TransferFunction, optional
        Plants in the family of *every* round, whatever the family mode (e.g. the
        linearized members a contact certificate checks, so that a rig round that
        designs over the rig's own plants keeps them); none by default.
    callback : callable, optional
        Called with each finished :class:`RigRound` (its sweep, worst case and
        identification done), before the loop decides whether to go on: progress for a
        caller such as the loop shaper's background job. An exception it raises stops
        the loop and propagates to the caller (a way to cancel between rounds).
    **knobs
        The fields of :class:`RigDesignSettings` as keywords (``rounds=2,
        samples=40``), instead of ``settings``: the settings are built from them.

    Returns
    -------
    RigDesignResult
        Every round; the kept design; the message.

    Raises
    ------
    HydroqftError
        A bad setting, ``settings`` given together with its keywords, a scenario that
        is not force or position control, or bad design, box or scenario input.
    TypeError
        A keyword that is no setting.
    """
    from hydroqft.progress import progress_bar
    from hydroqft.qft.design import as_design
    from hydroqft.sweep import sweep_box
    from hydroqft.sweep.runner import resolve_scenario

    if settings is not None and knobs:
        raise HydroqftError(f"design_on_rig: give settings= or its keywords "
                            f"({', '.join(knobs)}), not both")
    s = settings if settings is not None else \
        RigDesignSettings.from_keywords("design_on_rig", **knobs)
    problem = as_design(design)
    base = resolve_scenario(scenario)
    mode = loop_mode(base)
    _check_output_unit(problem, base, mode)
    b = sweep_box(box)
    state = _LoopState(model=_base_plants(problem), on_rig=s.family == "rig",
                       pinned=list(pinned))
    done: list[RigRound] = []
    reason = f"the round limit ({s.rounds}) was reached"
    bar = progress_bar(total=s.rounds, desc=f"rig design {problem.name} on {base.name}",
                       unit="round", enabled=progress, leave=False)
    try:
        for rnd in range(1, s.rounds + 1):
            rr = _one_round(rnd, problem, base, b, state, s)
            done.append(rr)
            if bar is not None:
                bar.update(1)
            if callback is not None:
                callback(rr)
            stop = _stop_reason(rr, s)
            if stop is not None:
                reason = stop
                break
    finally:
        if bar is not None:
            bar.close()
    return _result(done, problem, base, mode, box, s, reason)


@dataclass
class _LoopState:
    """What one :func:`design_on_rig` call has learned so far (local to the call).

    ``model``: the problem's own plants; ``learned``: identified at failing and
    near-failing conditions, all rounds; ``surveyed``: identified at the survey's box
    points, all rounds; ``on_rig``: the later rounds design over the rig's family;
    ``extra``: margin (dB) the next design asks on top of each spec's own; ``pinned``:
    plants in every round's family.
    """

    model: list
    learned: list = field(default_factory=list)
    surveyed: list = field(default_factory=list)
    on_rig: bool = False
    extra: float = 0.0
    pinned: list = field(default_factory=list)


def _check_output_unit(problem: DesignProblem, base: Any, mode: str) -> None:
    """A design for force (N) or position (m) swept on a scenario of that mode."""
    unit = (problem.raw.get("design") or {}).get("output_unit") \
        if isinstance(problem.raw, dict) else None
    if unit in ("N", "m") and unit != {"force": "N", "position": "m"}[mode]:
        raise HydroqftError(f"design {problem.name!r} is for an output in {unit} but scenario "
                            f"{base.name!r} runs {mode} control; pick a "
                            f"{'position' if unit == 'm' else 'force'} scenario")


def _round_problem(rnd: int, problem: DesignProblem, state: _LoopState
                   ) -> tuple[DesignProblem, list, str]:
    """(problem designed over, its plants, family source) of round ``rnd``."""
    from hydroqft.qft.design import with_family

    pin = " + pinned" if state.pinned else ""
    if rnd == 1:
        if not state.pinned:
            return problem, state.model, "model"
        plants = state.model + state.pinned
        return with_family(problem, plants, nominal=problem.nominal), plants, "model" + pin
    plants = (state.surveyed if state.on_rig else state.model) + state.learned + state.pinned
    source = ("rig" if state.on_rig else "model + identified") + pin
    return with_family(problem, plants, nominal=problem.nominal), plants, source


def _one_round(rnd: int, problem: DesignProblem, base: Any, b: Any, state: _LoopState,
               s: RigDesignSettings) -> RigRound:
    """Round ``rnd``: design, sweep, worst case, and (failing, not last) learning."""
    from hydroqft.qft.design import design as run_design
    from hydroqft.studies.rig_prefilter import prefilter_for_rig

    t0 = time.perf_counter()
    d, plants, source = _round_problem(rnd, problem, state)
    res = run_design(_with_extra_margin(d, state.extra), seed=s.design_seed,
                     maxiter=s.maxiter)
    t_design = time.perf_counter() - t0
    met, check = _margins_met(res, d), None     # the LTI design's margins, before any refit
    if s.refit_prefilter:       # judged on the plants of the step, not the pinned ones
        stepped = plants[:len(plants) - len(state.pinned)]
        res, check = prefilter_for_rig(res, stepped, base, s.spec, seed=s.seed)
    sc = with_controllers(base, res.controller, res.prefilter)
    table, ratios, wc = _sweep_and_search(sc, b, s)
    failing, pick = _conditions(table, ratios, b.symbols, wc, s.near, s.max_conditions)
    rr = _round_record(rnd, table, wc, failing, res, plants, source, t_design,
                       state.extra, met, check)
    if not rr.passed and rnd < s.rounds:
        rr = _learn(rr, sc, b, pick, state, s)
    return dataclasses.replace(rr, seconds=time.perf_counter() - t0)


def _sweep_and_search(sc: Any, b: Any, s: RigDesignSettings) -> tuple[pd.DataFrame,
                                                                       np.ndarray, WorstCase]:
    """The round's rig sweep, its limit ratios and the worst case seeded with it."""
    from hydroqft.sweep import LIMIT_RATIO, limit_ratios, run_sweep, worst_case

    sweep = run_sweep(sc, b, s.samples, "lhs", s.seed, spec=s.spec, workers=s.workers,
                      progress=False)
    table = sweep.to_pandas()
    ratios = limit_ratios(table, s.spec)
    wc = worst_case(sc, b, LIMIT_RATIO, start=table.assign(**{LIMIT_RATIO: ratios}),
                    spec=s.spec, generations=s.generations, maxiter=s.worst_case_maxiter,
                    seed=s.seed, workers=s.workers)
    return table, ratios, wc


def _round_record(rnd: int, table: pd.DataFrame, wc: WorstCase,
                  failing: list[RigCondition], res: DesignResult, plants: list,
                  source: str, t_design: float, extra: float, met: bool,
                  check: dict | None) -> RigRound:
    """The round's figures from its sweep table, worst case and design."""
    settle = table["settling_time"].to_numpy(float) \
        if "settling_time" in table else np.empty(0)
    failed = [c for f in table["failed"].astype(str) for c in f.split(";") if c]
    return RigRound(
        round=rnd, family_size=len(plants), lti_ok=bool(res.ok), controller=res.controller,
        prefilter=res.prefilter, samples=len(table),
        pass_rate=float(table["passed"].mean()),
        worst_settling_time=_finite_max(settle),
        worst_overshoot_percent=_finite_max(table["overshoot_percent"].to_numpy())
        if "overshoot_percent" in table else None,
        mean_settling_time=float(np.nanmean(settle)) if np.isfinite(settle).any()
        else None,
        peak_control_voltage=_finite_max(np.abs(table["peak_control_voltage"]))
        if "peak_control_voltage" in table else None,
        worst_case=wc, failing=tuple(failing),
        failed_checks={c: failed.count(c) for c in sorted(set(failed))},
        design_seconds=t_design, extra_margin_db=extra,
        margins_met=met, family_source=source, prefilter_check=check,
        design=res)


def _learn(rr: RigRound, sc: Any, b: Any, pick: list[RigCondition], state: _LoopState,
           s: RigDesignSettings) -> RigRound:
    """After a failing round: identify plants at ``pick`` (and at the survey's points
    when the loop designs over the rig's family), raise the next round's margin."""
    fit = {"fit_window": s.fit_window, "min_fit_percent": s.min_fit_percent}
    fam, skipped = identify_plants(sc, [c.parameters for c in pick], **fit)
    new = [] if fam is None else list(fam.transfer_functions)
    state.learned = state.learned + new
    if s.family == "auto" and rr.round == 1 and not rr.margins_met:
        state.on_rig = True
    more: list = []
    if state.on_rig:
        fam, why = identify_plants(sc, list(b.lhs(s.survey, seed=s.seed + 1)), **fit)
        more = [] if fam is None else list(fam.transfer_functions)
        state.surveyed = state.surveyed + more
        skipped = skipped + tuple(f"survey {w}" for w in why)
    state.extra = min(state.extra + s.margin_step_db, s.max_extra_margin_db)
    return dataclasses.replace(rr, identified=len(new), surveyed=len(more), skipped=skipped)


def _stop_reason(rr: RigRound, s: RigDesignSettings) -> str | None:
    """Why the loop stops after ``rr`` (``None``: it goes on, or ends at the limit)."""
    if rr.passed:
        return "passed"
    if rr.identified == 0 and rr.surveyed == 0 and rr.round < s.rounds and (
            s.margin_step_db == 0 or rr.extra_margin_db >= s.max_extra_margin_db):
        return "no new plant could be identified at the failing conditions"
    return None


def _result(done: list[RigRound], problem: DesignProblem, base: Any, mode: str, box: Any,
            s: RigDesignSettings, reason: str) -> RigDesignResult:
    """The loop's result: the kept round, its model check, the message."""
    chosen = _choose(done)
    check = None if done[chosen].family_source != "rig" else \
        _model_check(problem, done[chosen].controller, done[chosen].prefilter)
    return RigDesignResult(base.name, _box_label(box), tuple(done), chosen,
                           dataclasses.asdict(s.spec), int(s.seed),
                           _message(done, chosen, problem, mode, reason, check), check)


def _model_check(problem: DesignProblem, G: TransferFunction,
                 F: TransferFunction | None) -> dict[str, float]:
    """Per spec, ``G``/``F``'s worst informative margin (dB) over ``problem``'s own
    family (the sampled loop's for a sampled design)."""
    from hydroqft.qft.design import analyze, as_run

    return {c.name: float(c.informative_margin_db)
            for c in as_run(analyze(problem, G, F)).checks}


def _with_extra_margin(d: DesignProblem, extra: float) -> DesignProblem:
    """``d`` with every spec asking ``extra`` dB more than its own required margin."""
    if extra <= 0:
        return d
    return dataclasses.replace(d, specs=tuple(
        dataclasses.replace(s, required_margin_db=s.required_margin_db + extra)
        for s in d.specs))


def _margins_met(res: DesignResult, d: DesignProblem) -> bool:
    """Every spec of ``res`` keeps the required margin of ``d``'s own spec of that name
    (``res`` may have been designed with more)."""
    own = {s.kind: s.required_margin_db for s in d.specs}
    return bool(res.ok) and all(
        c.informative_margin_db >= own.get(c.name, c.required_margin_db) - 1e-9
        for c in res.verification.checks)


def _choose(rounds: list[RigRound]) -> int:
    passing = [i for i, r in enumerate(rounds) if r.passed]
    if passing:         # the first that passes the rig, verified over its family if any is
        return next((i for i in passing if rounds[i].lti_ok), passing[0])

    def key(i: int) -> tuple:
        r = rounds[i]
        ms = r.mean_settling_time if r.mean_settling_time is not None else math.inf
        return (-r.pass_rate, r.worst_case.value, ms, i)

    return min(range(len(rounds)), key=key)


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def _refit_words(r: RigRound) -> str:
    """The round's prefilter check in words (empty when its F was kept)."""
    c = r.prefilter_check
    if not c or not c["refit"]:
        return ""
    return (f"; its prefilter refit to the sweep's limits on the sampled steps (worst limit "
            f"ratio over the family {c['step_limit_ratio_designed']:.3g} -> "
            f"{c['step_limit_ratio']:.3g}; designed F {c['designed_F']})")


def _message(rounds: list[RigRound], chosen: int, problem: DesignProblem, mode: str,
             why: str, check: Mapping[str, float] | None = None) -> str:
    r = rounds[chosen]
    trade = "; ".join(
        f"round {q.round}: {_pct(q.pass_rate)}, mean settling "
        f"{'n/a' if q.mean_settling_time is None else f'{q.mean_settling_time:.3f} s'}"
        for q in rounds)
    fam = f"family {r.family_size} plants"
    if r.family_source == "rig":
        fam = (f"designed over the rig's own {r.family_size} equivalent plants (round 1 "
               "missed its required margins over the model family)")
    if check:
        req = {q.kind: q.required_margin_db for q in problem.specs}
        fam += "; worst margins over the model family: " + ", ".join(
            f"{k} {v:+.2f} dB" + (f" (required {req[k]:g})" if k in req else "")
            for k, v in check.items())
    fam += _refit_words(r)
    if r.passed:
        return (f"round {r.round} of {len(rounds)} passes the rig: {_pct(r.pass_rate)} of "
                f"{r.samples} samples and the worst case (limit ratio "
                f"{r.worst_case.value:.3g}); {fam}"
                + ("" if r.lti_ok else "; its pair misses its LTI specs over the family it "
                   "was designed on (the verification says by how much)")
                + f"; pass rate vs mean settling: {trade}")
    fails = "; ".join(
        f"{c.source} ({', '.join(c.failed) or 'near'}; ratio {c.limit_ratio:.3g}) at "
        + ", ".join(f"{k}={v:.4g}" for k, v in c.parameters.items())
        for c in r.failing[:3])
    return (f"no {mode} controller of the structure {problem.structure} passed the rig "
            f"({why}); best: round {r.round}, {_pct(r.pass_rate)} of {r.samples} samples, "
            f"worst-case limit ratio {r.worst_case.value:.3g}, {fam}; failing: "
            f"{fails or 'none'}; pass rate vs mean settling: {trade}")
