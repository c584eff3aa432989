"""Typed results of the steps of ``hydroqft reproduce`` (frozen dataclasses).

Each step of :func:`hydroqft.reproduce.reproduce` returns one of
:class:`FamiliesStep`, :class:`QftStep`, :class:`ScenariosStep` or
:class:`ContactStep`; :class:`RunSummary` holds them with the run's settings and
step statuses. The report (:mod:`hydroqft.reproduce.report`) and the thesis table
(:mod:`hydroqft.reproduce.thesis`) read their attributes; ``summary.json`` is
:meth:`RunSummary.to_json`. Metrics of
a simulated run stay a mapping ``metric name -> value`` (SI units), as in
:class:`hydroqft.sim.result.SimulationResult`.

The QFT design and analysis reports are the result objects that
:func:`hydroqft.qft.design.design` (:class:`~hydroqft.qft.design.DesignResult`) and
:func:`~hydroqft.qft.design.analyze` (:class:`~hydroqft.qft.analysis.VerificationResult`)
return.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from hydroqft._io import json_ready

if TYPE_CHECKING:
    from hydroqft.ident.equivalent import FamilyResult
    from hydroqft.lti import TransferFunction
    from hydroqft.sweep import SweepResult

__all__ = ["CExport", "CharacterizationEntry", "ContactStep", "ControllerCoefficients",
           "FamiliesStep", "FamilyEntry", "ModeCoefficients", "QftDesigns", "QftStep",
           "RobustnessEntry", "RobustnessRun",
           "RobustnessStep", "RunInfo", "RunSummary", "ScenarioEntry", "ScenariosStep",
           "StepStatus", "summary_json_safe"]


def summary_json_safe(obj: Any) -> Any:
    """:func:`hydroqft._io.json_ready` without wall-clock timings (``wall_time_s``,
    ``wall_time``), so that the summary files are reproducible.

    Parameters
    ----------
    obj : object
        Any nesting of mappings, sequences, numpy arrays and scalars, dataclasses or
        objects with ``to_json`` (values in SI units, as the steps hold them).

    Returns
    -------
    object
        The same data made of JSON types only (non-finite numbers become ``None``),
        with every ``wall_time_s`` / ``wall_time`` key dropped at any depth.
    """
    return json_ready(obj, drop_keys=("wall_time_s", "wall_time"))


# ------------------------------------------------------------------- run status
@dataclass(frozen=True)
class StepStatus:
    """Status of one step: ``status`` is ``ok``, ``failed`` or ``not run``; ``seconds``
    (s) its wall time; ``skipped`` the optional items it left out (item, reason).

    Attributes
    ----------
    index : int
        Position of the step in the run, from 1.
    name : str
        Short name of the step (``families``, ``qft``, ``scenarios``, ``contact``,
        ``report``).
    title : str
        The step's title, as printed in the log and the report.
    status : str
        ``"ok"``, ``"failed"`` or ``"not run"`` (default).
    error : str or None
        One-line error of a failed step.
    seconds : float or None, s
        Wall time of the step (``None`` when not run).
    skipped : tuple of mapping
        The optional items the step left out, each with its ``reason``.
    traceback : tuple of str or None
        The last lines of a failed step's traceback.
    """

    index: int
    name: str
    title: str
    status: str = "not run"
    error: str | None = None
    seconds: float | None = None
    skipped: tuple[Mapping[str, Any], ...] = ()
    traceback: tuple[str, ...] | None = None

    def to_json(self) -> dict[str, Any]:
        """The status as JSON-ready data (one entry of ``summary.json``'s ``steps``).

        Returns
        -------
        dict
            ``{index, name, title, status, error, seconds (s), skipped}``, plus
            ``traceback`` (list of str) for a failed step.
        """
        out = {"index": self.index, "name": self.name, "title": self.title,
               "status": self.status, "error": self.error, "seconds": self.seconds,
               "skipped": [dict(s) for s in self.skipped]}
        if self.traceback is not None:
            out["traceback"] = list(self.traceback)
        return out


@dataclass(frozen=True)
class RunInfo:
    """Version, mode, configuration (its JSON) and the family / design settings.

    Attributes
    ----------
    version : str
        hydroqft's version.
    quick : bool
        Quick mode (smaller families, fewer iterations and scenarios).
    config : mapping
        :meth:`hydroqft.reproduce.config.ReproduceConfig.to_json` of the config used.
    samples : int
        Parameter sets per equivalent family.
    outputs : int
        Acceptable outputs per parameter set.
    maxiter : int or None
        Loop-shaping iterations (``None``: each design file's own).
    seed : int
        Seed of the family sampling.
    """

    version: str
    quick: bool
    config: Mapping[str, Any]
    samples: int
    outputs: int
    maxiter: int | None
    seed: int

    def to_json(self) -> dict[str, Any]:
        """The settings as JSON-ready data (the head of ``summary.json``).

        Returns
        -------
        dict
            ``{hydroqft_version, quick, config, settings: {samples, outputs, maxiter,
            seed}}``.
        """
        return {"hydroqft_version": self.version, "quick": self.quick,
                "config": dict(self.config),
                "settings": {"samples": self.samples, "outputs": self.outputs,
                             "maxiter": self.maxiter, "seed": self.seed}}


# ----------------------------------------------------------------------- step 1
@dataclass(frozen=True)
class FamilyEntry:
    """One family of step 1: the fitted :class:`~hydroqft.ident.equivalent.FamilyResult`,
    or ``None`` with the ``reason`` it was skipped; the thesis's coefficient ranges to
    compare with (``{}`` where the thesis has none) and the files written (relative to
    the output folder).

    Attributes
    ----------
    kind : str
        The family kind (``"force"``, ``"position"``, ``"force-disturbance"``, ...).
    family : FamilyResult or None
        The fitted family; ``None`` when skipped.
    thesis_ranges : mapping or None
        The thesis's ``[low, high]`` range of each coefficient (units of
        :data:`hydroqft.reproduce.thesis.ALPHA_UNITS`), by coefficient name.
    reason : str or None
        Why the family was skipped.
    files : tuple of str
        Files written, relative to the output folder.
    """

    kind: str
    family: FamilyResult | None
    thesis_ranges: Mapping[str, Any] | None
    reason: str | None = None
    files: tuple[str, ...] = ()

    @property
    def status(self) -> str:
        return "skipped" if self.family is None else "ok"

    def to_json(self) -> dict[str, Any]:
        """The family as JSON-ready data.

        Returns
        -------
        dict
            :meth:`FamilyResult.to_json` with ``thesis_ranges``, ``status`` (``"ok"``) and
            ``files`` added; for a skipped family ``{status: "skipped", reason,
            thesis_ranges}``.
        """
        if self.family is None:
            return {"status": "skipped", "reason": self.reason,
                    "thesis_ranges": self.thesis_ranges}
        payload = self.family.to_json()
        payload["thesis_ranges"] = self.thesis_ranges
        payload["status"] = "ok"
        payload["files"] = list(self.files)
        return payload


@dataclass(frozen=True)
class FamiliesStep:
    """Step 1: every family kind (built or skipped), by kind.

    Attributes
    ----------
    families : mapping of str to FamilyEntry
        Every family kind, built or skipped, by kind.
    skipped : tuple of mapping
        The optional families left out, each with its ``reason``.
    """

    families: Mapping[str, FamilyEntry]
    skipped: tuple[Mapping[str, Any], ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The step as JSON-ready data.

        Returns
        -------
        dict
            ``{"families": {kind: FamilyEntry.to_json()}}``.
        """
        return {"families": {k: e.to_json() for k, e in self.families.items()}}


# ----------------------------------------------------------------------- step 2
@dataclass(frozen=True)
class ControllerCoefficients:
    """A controller or prefilter in the thesis's normalized form: gain, integrators,
    real zeros and poles (rad/s), complex pole pairs, the printed form, and ``wn``
    (rad/s) / ``zeta`` of its two non-origin poles when it has exactly two.

    Attributes
    ----------
    gain : float
        Gain of the normalized form (in the units of the controller or prefilter).
    integrators : int
        Number of poles at the origin.
    zeros, poles : tuple of float, rad/s
        Corner frequencies of the real zeros and poles (negative: right half plane).
    complex_poles : tuple of tuple of float
        Each complex pole pair as ``(wn in rad/s, zeta dimensionless)``.
    normalized : str
        The printed normalized form.
    wn : float or None, rad/s
        Natural frequency of the two non-origin poles, when there are exactly two.
    zeta : float or None
        Their damping ratio.
    """

    gain: float
    integrators: int
    zeros: tuple[float, ...]
    poles: tuple[float, ...]
    complex_poles: tuple[tuple[float, ...], ...]
    normalized: str
    wn: float | None = None
    zeta: float | None = None

    def to_json(self) -> dict[str, Any]:
        """The coefficients as JSON-ready data.

        Returns
        -------
        dict
            ``{gain, integrators, zeros (rad/s), poles (rad/s), complex_poles,
            normalized, wn (rad/s), zeta}``; ``wn``/``zeta`` ``None`` without two
            non-origin poles (e.g. a sampled design with one real pole).
        """
        return {"gain": self.gain, "integrators": self.integrators,
                "zeros": list(self.zeros), "poles": list(self.poles),
                "complex_poles": [list(c) for c in self.complex_poles],
                "normalized": self.normalized, "wn": self.wn, "zeta": self.zeta}


def _coef_json(c: ControllerCoefficients | None) -> dict[str, Any] | None:
    return None if c is None else c.to_json()


@dataclass(frozen=True)
class ModeCoefficients:
    """Our designed G and F next to the thesis's (named ``thesis_names``).

    Attributes
    ----------
    G, F : ControllerCoefficients or None
        Our designed controller and prefilter (``None`` when not designed).
    thesis_G, thesis_F : ControllerCoefficients or None
        The thesis's controller and prefilter of the same mode.
    thesis_names : tuple of str
        The names of the thesis's G and F (the design file's ``thesis_G`` /
        ``thesis_F``).
    """

    G: ControllerCoefficients | None
    F: ControllerCoefficients | None
    thesis_G: ControllerCoefficients | None
    thesis_F: ControllerCoefficients | None
    thesis_names: tuple[str, str]

    def to_json(self) -> dict[str, Any]:
        """The coefficients as JSON-ready data.

        Returns
        -------
        dict
            ``{G, F, thesis_G, thesis_F, thesis_names}``, each controller as
            :meth:`ControllerCoefficients.to_json` or ``None``.
        """
        return {"G": _coef_json(self.G), "F": _coef_json(self.F),
                "thesis_G": _coef_json(self.thesis_G), "thesis_F": _coef_json(self.thesis_F),
                "thesis_names": list(self.thesis_names)}


#: the report variants of a mode, in order, and the keys of the design summary kept
QFT_VARIANTS = ("ours", "ours_as_designed", "thesis_on_our_family",
                "thesis_on_thesis_family", "ours_on_thesis_family")
_BRIEF = ("source", "nominal_stable", "family_stable", "satisfied", "ok", "specs",
          "controller", "prefilter")


@dataclass(frozen=True)
class QftDesigns:
    """The QFT reports of one design file: our design over our family (``ours``), the
    thesis's G/F over our family and over the thesis's, our design over the thesis's
    family (full mode only); ``None`` where not computed. ``family`` names the families
    designed over (None for a file checked on its own family only); ``nichols`` the
    Nichols chart (None when it could not be drawn).

    Attributes
    ----------
    design_file : str
        The design file (built-in name or path).
    thesis_on_thesis_family : VerificationResult
        The thesis's G/F verified over the thesis's family.
    family : str or None
        The family kinds designed over, joined by ``+`` (e.g. ``"force"``).
    disturbance_family : str or None
        The disturbance family kind used, or why the design file's own was kept.
    ours : DesignResult, VerificationResult or None
        Our design over our family: the design result itself when the rig loop kept its
        first round, else the kept G/F verified over our family with the design file's
        own margins (the sampled loop's verification for a sampled design).
    ours_as_designed : DesignResult or None
        The rig loop's kept round when it is not the first: its design over the family
        it was made on (grown by identified plants, or the rig's own) with the margins
        it asked for.
    thesis_on_our_family : VerificationResult or None
        The thesis's G/F verified over our family.
    ours_on_thesis_family : DesignResult or None
        Our design run over the thesis's family (full mode only).
    nichols : str or None
        The Nichols chart, relative to the output folder.
    rig : RigDesignResult or None
        The design loop through the nonlinear rig that gave ``ours``: every round
        (:func:`hydroqft.studies.rig_design.design_on_rig`).
    """

    design_file: str
    thesis_on_thesis_family: Any
    family: str | None = None
    disturbance_family: str | None = None
    ours: Any = None
    ours_as_designed: Any = None
    thesis_on_our_family: Any = None
    ours_on_thesis_family: Any = None
    nichols: str | None = None
    rig: Any = None

    def reports(self) -> dict[str, Any]:
        """The computed reports by variant (:data:`QFT_VARIANTS` order).

        Returns
        -------
        dict
            ``{variant: report}`` for the variants that are not ``None``.
        """
        return {v: getattr(self, v) for v in QFT_VARIANTS if getattr(self, v) is not None}

    def to_json(self) -> dict[str, Any]:
        """The designs as JSON-ready data.

        Returns
        -------
        dict
            ``{design_file, family, disturbance_family, <variant>..., nichols, rig}``
            (``rig``: :meth:`RigDesignResult.to_json
            <hydroqft.studies.rig_design.RigDesignResult.to_json>`, when run); each
            variant keeps the report's ``source``, ``nominal_stable``,
            ``family_stable``, ``satisfied``, ``ok``, ``specs``, ``controller`` and
            ``prefilter`` (margins in dB, frequencies in rad/s).
        """
        out: dict[str, Any] = {"design_file": self.design_file}
        if self.family is not None:
            out["family"] = self.family
            out["disturbance_family"] = self.disturbance_family
        for v, rep in self.reports().items():
            js = rep.to_json()
            out[v] = {k: js.get(k) for k in _BRIEF}
        if self.family is not None:
            out["nichols"] = self.nichols
        if self.rig is not None:
            out["rig"] = self.rig.to_json()
        return out


@dataclass(frozen=True)
class QftStep:
    """Step 2: the reports by design (``force``, ``position``, ``force_linear``), the
    coefficients of each mode's G/F against the thesis's, and our controllers
    (mode -> {"G": ..., "F": ...}).

    Attributes
    ----------
    designs : mapping of str to QftDesigns
        The reports by design.
    coefficients : mapping of str to ModeCoefficients
        Our G/F against the thesis's, by mode.
    controllers : mapping of str to mapping of str to TransferFunction or None
        Our controller ``G`` and prefilter ``F`` by mode (``None`` where not
        designed).
    skipped : tuple of mapping
        The optional designs left out, each with its ``reason``.
    """

    designs: Mapping[str, QftDesigns]
    coefficients: Mapping[str, ModeCoefficients]
    controllers: Mapping[str, Mapping[str, TransferFunction | None]]
    skipped: tuple[Mapping[str, Any], ...] = ()

    def controllers_json(self) -> dict[str, Any]:
        """Our controllers as JSON-ready data.

        Returns
        -------
        dict
            ``{mode: {"G": tf_json, "F": tf_json}}``, each transfer function as its
            ``to_json()`` (coefficients in descending powers of s) or ``None``.
        """
        return {m: {k: (None if v is None else v.to_json()) for k, v in c.items()}
                for m, c in self.controllers.items()}

    def to_json(self) -> dict[str, Any]:
        """The step as JSON-ready data.

        Returns
        -------
        dict
            ``{qft: {design: QftDesigns.to_json()}, coefficients, controllers}``.
        """
        return {"qft": {m: d.to_json() for m, d in self.designs.items()},
                "coefficients": {m: c.to_json() for m, c in self.coefficients.items()},
                "controllers": self.controllers_json()}


# ----------------------------------------------------------------------- step 3
@dataclass(frozen=True)
class ScenarioEntry:
    """One scenario run with the thesis's controllers and (when designed) ours.

    ``thesis`` / ``ours``: headline metrics of the first run (settling time in s,
    overshoot in %, steady-state error in N or m, peak control voltage in V, peak
    velocity in m/s, the steps of a schedule, contact metrics); ``thesis_runs`` /
    ``ours_runs``: the same for every run, by label; ``targets``: the Table 6.1
    check of the first run by variant (``thesis``, ``ours``), for that scenario only.

    Attributes
    ----------
    name : str
        The scenario's name (``fig4.20``, ``table6.1``, ...).
    title : str
        Its title.
    figure : str or None
        The thesis figure it reproduces.
    control : str
        The controlled quantity (``"force"`` or ``"position"``).
    runs : tuple of str
        The labels of its runs.
    thesis : mapping
        Headline metrics of the first run with the thesis's controllers (SI units).
    thesis_runs : mapping of str to mapping
        The same for every run, by label.
    plot : str
        The plot written, relative to the output folder.
    files : tuple of str
        Every file written, relative to the output folder.
    ours, ours_runs : mapping or None
        The same with our controllers (``None`` when not designed).
    targets : mapping of str to mapping
        The Table 6.1 check of the first run by variant.
    """

    name: str
    title: str
    figure: str | None
    control: str
    runs: tuple[str, ...]
    thesis: Mapping[str, Any]
    thesis_runs: Mapping[str, Mapping[str, Any]]
    plot: str
    files: tuple[str, ...]
    ours: Mapping[str, Any] | None = None
    ours_runs: Mapping[str, Mapping[str, Any]] | None = None
    targets: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def variants(self) -> dict[str, tuple[Mapping[str, Any], Mapping[str, Any]]]:
        """``{"thesis": (first run, runs), "ours": ...}`` for the variants that ran.

        Returns
        -------
        dict
            ``{variant: (first-run metrics, metrics by run label)}``.
        """
        out = {"thesis": (self.thesis, self.thesis_runs)}
        if self.ours is not None:
            out["ours"] = (self.ours, self.ours_runs or {})
        return out

    def to_json(self) -> dict[str, Any]:
        """The scenario as JSON-ready data.

        Returns
        -------
        dict
            ``{title, figure, control, runs, <variant>, <variant>_runs, plot, files}``;
            each variant's first-run metrics (SI units) with its ``targets`` when
            checked.
        """
        out: dict[str, Any] = {"title": self.title, "figure": self.figure,
                               "control": self.control, "runs": list(self.runs)}
        for v, (first, runs) in self.variants().items():
            out[v] = {**first, **({"targets": self.targets[v]} if v in self.targets else {})}
            out[f"{v}_runs"] = dict(runs)
        out["plot"] = self.plot
        out["files"] = list(self.files)
        return out


@dataclass(frozen=True)
class RobustnessRun:
    """One controller pair swept over a box: pass rate (fraction), worst settling time
    (s) and overshoot (%), runs that never settled, failures per check, simulation
    errors, the CSV written and the :class:`~hydroqft.sweep.SweepResult` itself.

    Attributes
    ----------
    pass_rate : float
        Fraction of the samples that passed every check (0 to 1).
    worst_settling_time : float or None, s
        Largest 2 % settling time over the samples.
    never_settled : int or None
        Number of samples that never settled.
    worst_overshoot_percent : float or None, %
        Largest overshoot over the samples.
    failed_checks : mapping of str to int
        Number of samples failing each check, by check name.
    errors : int
        Number of samples whose simulation raised.
    file : str
        The CSV of the sweep, relative to the output folder.
    sweep : SweepResult or None
        The sweep itself (not compared, not in the JSON).
    """

    pass_rate: float
    worst_settling_time: float | None
    never_settled: int | None
    worst_overshoot_percent: float | None
    failed_checks: Mapping[str, int]
    errors: int
    file: str
    sweep: SweepResult | None = field(default=None, repr=False, compare=False)

    def to_json(self) -> dict[str, Any]:
        """The sweep's summary as JSON-ready data.

        Returns
        -------
        dict
            ``{pass_rate, worst_settling_time (s), never_settled,
            worst_overshoot_percent (%), failed_checks, errors, file}``.
        """
        return {"pass_rate": self.pass_rate, "worst_settling_time": self.worst_settling_time,
                "never_settled": self.never_settled,
                "worst_overshoot_percent": self.worst_overshoot_percent,
                "failed_checks": dict(self.failed_checks), "errors": self.errors,
                "file": self.file}


@dataclass(frozen=True)
class RobustnessEntry:
    """A scenario's robustness sweeps: the box and each controller pair's result.

    Attributes
    ----------
    box : str
        The uncertainty box swept (name or path).
    thesis : RobustnessRun
        The sweep with the thesis's controllers.
    ours : RobustnessRun or None
        The sweep with ours (``None`` when not designed).
    """

    box: str
    thesis: RobustnessRun
    ours: RobustnessRun | None = None

    def to_json(self) -> dict[str, Any]:
        """The sweeps as JSON-ready data.

        Returns
        -------
        dict
            ``{box, thesis, ours}``, each pair as :meth:`RobustnessRun.to_json`
            (``ours`` only when run).
        """
        out: dict[str, Any] = {"box": self.box, "thesis": self.thesis.to_json()}
        if self.ours is not None:
            out["ours"] = self.ours.to_json()
        return out


@dataclass(frozen=True)
class RobustnessStep:
    """Latin-hypercube sweeps of the uncertainty boxes on the nonlinear rig: samples per
    pair, method, seed, the pass/fail limits and the sweeps by scenario.

    Attributes
    ----------
    samples : int
        Samples per controller pair.
    method : str
        The sampling method (``"lhs"``).
    seed : int
        Seed of the sampling.
    limits : mapping
        The pass/fail limits (:class:`hydroqft.sweep.spec.SweepSpec` as JSON: s, %,
        fractions).
    runs : mapping of str to RobustnessEntry
        The sweeps by scenario.
    """

    samples: int
    method: str
    seed: int
    limits: Mapping[str, Any]
    runs: Mapping[str, RobustnessEntry]

    def to_json(self) -> dict[str, Any]:
        """The step's sweeps as JSON-ready data.

        Returns
        -------
        dict
            ``{samples, method, seed, limits, runs: {scenario: RobustnessEntry}}``.
        """
        return {"samples": self.samples, "method": self.method, "seed": self.seed,
                "limits": dict(self.limits),
                "runs": {k: e.to_json() for k, e in self.runs.items()}}


@dataclass(frozen=True)
class CharacterizationEntry:
    """An open-loop characterization of the rig (Fig. 2.4): ``steady_velocity`` as
    (valve input in V, steady piston velocity in m/s) pairs, the figure and files written
    (relative to the output folder).

    Attributes
    ----------
    name : str
        The scenario's name.
    title : str
        Its title.
    figure : str or None
        The thesis figure it reproduces.
    steady_velocity : tuple of tuple of float
        ``(valve input in V, steady piston velocity in m/s)`` pairs.
    plot : str
        The plot written, relative to the output folder.
    files : tuple of str
        Every file written, relative to the output folder.
    """

    name: str
    title: str
    figure: str | None
    steady_velocity: tuple[tuple[float, float], ...]
    plot: str
    files: tuple[str, ...]

    def to_json(self) -> dict[str, Any]:
        """The characterization as JSON-ready data.

        Returns
        -------
        dict
            ``{name, title, figure, steady_velocity: [[V, m/s], ...], plot, files}``.
        """
        return {"name": self.name, "title": self.title, "figure": self.figure,
                "steady_velocity": [list(p) for p in self.steady_velocity],
                "plot": self.plot, "files": list(self.files)}


@dataclass(frozen=True)
class ScenariosStep:
    """Step 3: the thesis's scenarios by name, the robustness sweeps and the open-loop
    characterization (Fig. 2.4; None when not run).

    Attributes
    ----------
    scenarios : mapping of str to ScenarioEntry
        The scenarios by name.
    robustness : RobustnessStep
        The robustness sweeps.
    characterization : CharacterizationEntry or None
        The open-loop characterization (``None`` when not run).
    """

    scenarios: Mapping[str, ScenarioEntry]
    robustness: RobustnessStep
    characterization: CharacterizationEntry | None = None

    def to_json(self) -> dict[str, Any]:
        """The step as JSON-ready data.

        Returns
        -------
        dict
            ``{scenarios, robustness, characterization}`` (the last only when run).
        """
        out = {"scenarios": {k: e.to_json() for k, e in self.scenarios.items()},
               "robustness": self.robustness.to_json()}
        if self.characterization is not None:
            out["characterization"] = self.characterization.to_json()
        return out


# ----------------------------------------------------------------------- step 4
@dataclass(frozen=True)
class CExport:
    """The C99 export of our controllers: files (relative to the output folder),
    sampling rate (Hz), saturation (V), switching threshold and hysteresis (N),
    minimum dwell (s), bumpless switching.

    Attributes
    ----------
    files : tuple of str
        The C files written, relative to the output folder.
    sampling_rate_hz : float, Hz
        Sampling rate of the discretized controllers.
    u_max_v : float, V
        Saturation of the control voltage.
    threshold_n : float, N
        Force threshold of the position-to-force switch.
    hysteresis_n : float, N
        Hysteresis of the switch.
    min_dwell_s : float, s
        Minimum dwell time in a mode.
    bumpless : bool
        Bumpless switching (the new mode's state is initialized from the old).
    """

    files: tuple[str, ...]
    sampling_rate_hz: float
    u_max_v: float
    threshold_n: float
    hysteresis_n: float
    min_dwell_s: float
    bumpless: bool

    def to_json(self) -> dict[str, Any]:
        """The export as JSON-ready data.

        Returns
        -------
        dict
            ``{files, sampling_rate_hz (Hz), u_max_v (V), threshold_n (N),
            hysteresis_n (N), min_dwell_s (s), bumpless}``.
        """
        return {"files": list(self.files), "sampling_rate_hz": self.sampling_rate_hz,
                "u_max_v": self.u_max_v, "threshold_n": self.threshold_n,
                "hysteresis_n": self.hysteresis_n, "min_dwell_s": self.min_dwell_s,
                "bumpless": self.bumpless}


@dataclass(frozen=True)
class ContactStep:
    """Step 4: the contact scenarios by name, rebounds over the thesis-controller runs,
    Filippov uniqueness at every switch, reset vs bumpless switching and the mode poles
    (their JSON, or ``{"status": "pending", "reason": ...}``), the C export and the
    stability certificate (:class:`hydroqft.contact.certificate.report.ContactCertificate`,
    Sec. 6.2.3).

    Attributes
    ----------
    scenarios : mapping of str to ScenarioEntry
        The contact scenarios by name.
    total_rebounds : int
        Contact losses over the thesis-controller runs.
    filippov_all : bool
        Filippov uniqueness held at every switch.
    switching : mapping
        Reset vs bumpless switching comparison (JSON, SI units).
    mode_poles : mapping
        The closed-loop poles of each mode (rad/s), or ``{"status": "pending",
        "reason": ...}``.
    c_export : CExport or None
        The C export (``None`` when not run).
    skipped : tuple of mapping
        The optional items left out, each with its ``reason``.
    certificate : ContactCertificate or None
        The stability certificate (``None`` when not computed).
    """

    scenarios: Mapping[str, ScenarioEntry]
    total_rebounds: int
    filippov_all: bool
    switching: Mapping[str, Any]
    mode_poles: Mapping[str, Any]
    c_export: CExport | None = None
    skipped: tuple[Mapping[str, Any], ...] = ()
    certificate: Any = None

    def to_json(self) -> dict[str, Any]:
        """The step as JSON-ready data.

        Returns
        -------
        dict
            ``{"contact": {<scenario>..., total_rebounds, filippov_all, switching,
            mode_poles, c_export, certificate}}`` without wall-clock timings.
        """
        out: dict[str, Any] = {k: e.to_json() for k, e in self.scenarios.items()}
        out["total_rebounds"] = self.total_rebounds
        out["filippov_all"] = self.filippov_all
        out["switching"] = dict(self.switching)
        out["mode_poles"] = dict(self.mode_poles)
        if self.c_export is not None:
            out["c_export"] = self.c_export.to_json()
        if self.certificate is not None:
            out["certificate"] = self.certificate.to_json()
        return {"contact": summary_json_safe(out)}


# ------------------------------------------------------------------------- run
@dataclass(frozen=True)
class RunSummary:
    """Everything a reproduce run computed: settings, step statuses and the step results
    (``None`` for a step that did not run or failed).

    Attributes
    ----------
    info : RunInfo
        Version, mode and settings.
    steps : tuple of StepStatus
        The status of every step, in order.
    families : FamiliesStep or None
        Step 1.
    qft : QftStep or None
        Step 2.
    scenarios : ScenariosStep or None
        Step 3.
    contact : ContactStep or None
        Step 4.
    """

    info: RunInfo
    steps: tuple[StepStatus, ...]
    families: FamiliesStep | None = None
    qft: QftStep | None = None
    scenarios: ScenariosStep | None = None
    contact: ContactStep | None = None

    def step(self, name: str) -> StepStatus:
        """The status of the step called ``name``.

        Parameters
        ----------
        name : str
            The step's short name (``families``, ``qft``, ``scenarios``, ``contact``,
            ``report``).

        Returns
        -------
        StepStatus
            Its status.

        Raises
        ------
        StopIteration
            No step has that name.
        """
        return next(s for s in self.steps if s.name == name)

    def headline(self) -> dict[str, Any]:
        """Per design variant: all specs satisfied, specs satisfied (k/n), worst margin
        (dB); Table 6.1 targets met per controller pair.

        Returns
        -------
        dict
            ``{"<mode>.<variant>": {satisfied, specs_satisfied, worst_margin_db (dB)},
            "table6.1.<pair>.targets_met": bool}`` for what was computed.
        """
        h: dict[str, Any] = {}
        if self.qft is not None:
            for mode in ("force", "position"):
                d = self.qft.designs.get(mode)
                if d is None:
                    continue
                for v, rep in d.reports().items():
                    js = rep.to_json()
                    specs = js.get("specs") or []
                    h[f"{mode}.{v}"] = {
                        "satisfied": js.get("satisfied"),
                        "specs_satisfied": f"{sum(bool(s['satisfied']) for s in specs)}/"
                                           f"{len(specs)}",
                        "worst_margin_db": min((s["worst_margin_db"] for s in specs
                                                if s.get("worst_margin_db") is not None),
                                               default=None)}
        t61 = None if self.contact is None else self.contact.scenarios.get("table6.1")
        if t61 is not None:
            for v in ("thesis", "ours"):
                if v in t61.targets:
                    h[f"table6.1.{v}.targets_met"] = t61.targets[v]["all_met"]
        return h

    def thesis_vs_hydroqft(self) -> list[dict[str, Any]]:
        """The rows of :data:`hydroqft.reproduce.thesis.THESIS_VALUES` with our values.

        Returns
        -------
        list of dict
            One row per thesis value (:meth:`hydroqft.reproduce.thesis.ThesisValue.row`),
            JSON-ready.
        """
        from hydroqft.reproduce.thesis import compare

        return summary_json_safe(compare(self))

    def to_json(self) -> dict[str, Any]:
        """The content of ``summary.json``.

        Returns
        -------
        dict
            Settings, step statuses, every step's JSON, ``headline`` and
            ``thesis_vs_hydroqft``, without wall-clock timings.
        """
        out: dict[str, Any] = {**self.info.to_json(),
                               "steps": [s.to_json() for s in self.steps]}
        if self.families is not None:
            out.update(self.families.to_json())
        out["headline"] = self.headline()
        out["thesis_vs_hydroqft"] = self.thesis_vs_hydroqft()
        for step in (self.qft, self.scenarios, self.contact):
            if step is not None:
                out.update(step.to_json())
        return summary_json_safe(out)
