"""Step 3 of ``hydroqft reproduce``: the thesis's experiments on the virtual rig with
the thesis's controllers and ours, the robustness sweeps over the boxes, the
open-loop characterization, and their typed results."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hydroqft._io import atomic_write_csv, atomic_write_json, staged_directory
from hydroqft.reproduce.config import QUICK_SCENARIOS
from hydroqft.reproduce.context import (
    ROBUSTNESS,
    Context,
    PendingFigures,
    robustness_samples,
)
from hydroqft.reproduce.status import summary_json_safe

if TYPE_CHECKING:
    from hydroqft.sweep import SweepResult

__all__ = ["CharacterizationEntry", "RobustnessEntry", "RobustnessRun", "RobustnessStep",
           "ScenarioEntry", "ScenariosStep", "headline", "ours_variant", "run_pair",
           "run_scenarios", "scenario_outputs"]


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


def _with_ours(sc, ours: dict[str, dict[str, Any]]):
    runs = []
    for label, setup in sc.runs:
        c = setup.controllers
        changes: dict[str, Any] = {}
        if c.force is not None and "force" in ours:
            changes["force"], changes["force_prefilter"] = ours["force"]["G"], \
                ours["force"]["F"]
        if c.position is not None and "position" in ours:
            changes["position"], changes["position_prefilter"] = ours["position"]["G"], \
                ours["position"]["F"]
        runs.append((label, dataclasses.replace(
            setup, controllers=dataclasses.replace(c, **changes))))
    return dataclasses.replace(sc, runs=tuple(runs))


_HEAD = ("rise_time", "settling_time", "overshoot_percent", "steady_state_error",
         "peak_control_voltage")


def headline(metrics: dict[str, Any], res) -> dict[str, Any]:
    """Settling time, overshoot, steady-state error (worst over a schedule's steps; for a
    schedule also ``steady_state_error_force`` (N) and ``steady_state_error_position`` (m)
    over its force and position steps, ``steady_state_error`` ``None`` when it has both)."""
    out: dict[str, Any] = {k: metrics.get(k) for k in _HEAD}
    steps = [s for s in metrics.get("steps", []) if s.get("controlled") != "none"]
    if steps:
        def worst(key, absolute=False):
            vals = [s.get(key) for s in steps if "rise_time" in s or key == "final_error"]
            if any(v is None for v in vals) or not vals:
                return None
            return max(vals, key=abs) if absolute else max(vals)
        out["settling_time"] = worst("settling_time")
        out["overshoot_percent"] = worst("overshoot_percent")
        # a schedule's force steps (N) and position steps (m) apart; one worst of both
        # only when the steps control one quantity
        for kind in ("force", "position"):
            errs = [st["final_error"] for st in steps if st.get("controlled") == kind
                    and st.get("final_error") is not None]
            out[f"steady_state_error_{kind}"] = max(errs, key=abs) if errs else None
        kinds = {st.get("controlled") for st in steps}
        out["steady_state_error"] = (worst("final_error", absolute=True) if len(kinds) == 1
                                     else None)
        out["rise_time"] = worst("rise_time")
        out["steps"] = steps
    out["peak_velocity"] = float(np.max(np.abs(res["v"])))
    for k in ("contact_time", "approach_velocity", "switch_time", "rebounds", "switches",
              "contact_events"):
        if k in metrics:
            out[k] = metrics[k]
    return out


def _modes(sc) -> set[str]:
    """The control modes whose controllers a scenario's runs use."""
    return {m for _, setup in sc.runs for m in ("force", "position")
            if getattr(setup.controllers, m) is not None}


def ours_variant(ctx: Context, sc, name: str):
    """The scenario ``sc`` with our controllers, or ``None`` when there are none for it:
    our designs (:func:`_with_ours`), or with ``reproduce --controllers`` the file's
    (``load_scenario(..., controllers=)``, refused at a run whose rate differs) when it
    holds every mode the scenario uses; with hydroqft's contact confirmation
    (:func:`hydroqft.contact.confirmation.with_contact_confirmation`)."""
    from hydroqft.contact.confirmation import with_contact_confirmation

    if ctx.controller_set is None:
        ours = _with_ours(sc, ctx.controllers) if ctx.controllers else None
    elif not _modes(sc) <= set(ctx.controller_set.pairs):
        return None
    else:
        ours = ctx.scenario(name, controllers=ctx.controller_set)
    # hydroqft's contact controller confirms contact over two samples (an impact's
    # one-sample force spike does not switch it; hydroqft.contact.confirmation)
    return None if ours is None else with_contact_confirmation(ours)


def run_pair(ctx: Context, name: str) -> tuple[Any, dict[str, Any]]:
    from hydroqft.sim.runner import run_scenario

    sc = ctx.scenario(name)
    variants = {"thesis": sc}
    ours = ours_variant(ctx, sc, name)
    if ours is not None:
        variants["hydroqft"] = ours
    results = {}
    for v, s in variants.items():
        key = (name, v)
        if key not in ctx.runs:
            ctx.runs[key] = run_scenario(s)
        results[v] = ctx.runs[key]
    return sc, results


def ours_label(ctx: Context) -> str:
    """The figures' label of the run's own controllers: ``"hydroqft"`` for our designs,
    ``"controllers <file>"`` for ``reproduce --controllers FILE``."""
    if ctx.controller_set is None:
        return "hydroqft"
    c = ctx.controller_set
    return f"controllers {Path(c.path).name}" if c.path else f"controllers ({c.source})"


#: thesis figures whose thesis runs use the linear-model force design (4.24)/(4.25), while
#: the "hydroqft" runs use our force design over the nonlinear-model family
LINEAR_DESIGN_FIGURES = ("4.5", "4.7", "4.8")
#: the note drawn under those figures' titles
LINEAR_DESIGN_NOTE = ("thesis G/F: its linear-model design (4.24)/(4.25); hydroqft: our "
                      "force design over the nonlinear-model family (as in Fig. 4.20)")


def scenario_outputs(tmp: Path, folder_name: str, name: str, sc,
                     results: dict[str, Any], ours: str,
                     pending: PendingFigures) -> ScenarioEntry:
    """Write a scenario's runs (CSV, metrics JSON) under ``tmp/name`` and hand its overlay
    figure to ``pending`` (drawn in a second process meanwhile); the entry names them
    under ``folder_name/name``; ``ours`` labels the run's own controllers in the figure
    (:func:`ours_label`)."""
    from hydroqft.plotting import reproduce as figures
    from hydroqft.sim.runner import slugify

    control = sc.runs[0][1].control
    entry: dict[str, Any] = {}
    folder = tmp / name
    files = []
    for v, result in results.items():
        per_run = {}
        for label, res in result.results:
            fname = f"{v}_{slugify(label)}.csv"
            atomic_write_csv(folder / fname, res.to_pandas())
            files.append(f"{name}/{fname}")
            per_run[label] = headline(result.metrics["runs"][label], res)
        first = result.results[0][0]
        entry["ours" if v == "hydroqft" else "thesis"] = per_run[first]
        entry[f"{'ours' if v == 'hydroqft' else 'thesis'}_runs"] = per_run
        atomic_write_json(folder / f"{v}_metrics.json", summary_json_safe(result.metrics))
        files.append(f"{name}/{v}_metrics.json")
    labels = {(ours if v == "hydroqft" else "thesis G/F"): r for v, r in results.items()}
    note = (LINEAR_DESIGN_NOTE if sc.figure in LINEAR_DESIGN_FIGURES and ours == "hydroqft"
            and "hydroqft" in results else None)
    pending.add(folder / f"{name}.png", figures.scenario_overlay, sc.title, control, labels,
                thesis_figure=sc.figure, styles={ours: "hydroqft"}, note=note)
    files.append(f"{name}/{name}.png")
    entry = summary_json_safe(entry)
    return ScenarioEntry(name=name, title=sc.title, figure=sc.figure, control=control,
                         runs=tuple(label for label, _ in sc.runs), thesis=entry["thesis"],
                         thesis_runs=entry["thesis_runs"], ours=entry.get("ours"),
                         ours_runs=entry.get("ours_runs"),
                         plot=f"{folder_name}/{name}/{name}.png",
                         files=tuple(f"{folder_name}/{f}" for f in files))


def _scenario_names(ctx: Context) -> list[str]:
    from hydroqft.sim.scenario import builtin_names, load_scenario

    if ctx.cfg.scenarios is not None:
        return list(ctx.cfg.scenarios)
    if ctx.quick:
        return list(QUICK_SCENARIOS)
    return [n for n in builtin_names() if load_scenario(n).runs[0][1].control != "open_loop"]


def run_scenarios(ctx: Context) -> ScenariosStep:
    out: dict[str, ScenarioEntry] = {}
    rows = []
    with staged_directory(ctx.out / "scenarios") as tmp, PendingFigures() as pending:
        for name in ctx.bar(_scenario_names(ctx), "scenarios", "scenario"):
            t0 = time.perf_counter()
            sc, results = run_pair(ctx, name)
            entry = scenario_outputs(tmp, "scenarios", name, sc, results, ours_label(ctx),
                                     pending)
            out[name] = entry
            for v, (first, _) in entry.variants().items():
                rows.append({"scenario": name, "controllers": v,
                             **{k: first[k] for k in (*_HEAD, "peak_velocity")}})
            ctx.log(f"scenarios: {name}", time.perf_counter() - t0)
        import pandas as pd

        atomic_write_csv(tmp / "metrics.csv", pd.DataFrame(rows))
        robustness = _robustness(ctx, tmp)
        characterization = _characterization(ctx, tmp, pending)
    return ScenariosStep(out, robustness, characterization)


def _characterization(ctx: Context, tmp: Path, pending: PendingFigures
                      ) -> CharacterizationEntry | None:
    """Fig. 2.4 on the virtual rig: steady velocity against valve input (open loop); run
    with the default scenario list only (None when ``[scenarios] names`` is set)."""
    from hydroqft.plotting.rig import plot_steady_velocity
    from hydroqft.sim.runner import run_scenario

    if ctx.cfg.scenarios is not None:
        return None
    t0 = time.perf_counter()
    sc = ctx.scenario("fig2.4")
    res = run_scenario(sc)
    pairs = tuple((float(u), float(v)) for u, v in res.metrics["steady_velocity"])
    import pandas as pd

    atomic_write_csv(tmp / "fig2.4" / "steady_velocity.csv",
                     pd.DataFrame(pairs, columns=["u [V]", "v [m/s]"]))
    u, v = np.array(pairs).T
    pending.add(tmp / "fig2.4" / "fig2.4.png", plot_steady_velocity, u, v, title=sc.title,
                label="virtual rig")
    ctx.log("scenarios: fig2.4 (open-loop characterization)", time.perf_counter() - t0)
    return CharacterizationEntry(name="fig2.4", title=sc.title, figure=sc.figure,
                                 steady_velocity=pairs, plot="scenarios/fig2.4/fig2.4.png",
                                 files=("scenarios/fig2.4/steady_velocity.csv",
                                        "scenarios/fig2.4/fig2.4.png"))


def _robustness(ctx: Context, tmp: Path) -> RobustnessStep:
    """The thesis's controllers and ours on the nonlinear rig over the uncertainty boxes
    (Latin hypercube, the sweep's default pass/fail limits: 2 % settling <= 1.5 s,
    overshoot <= 5 %, steady-state error <= 2 %, Tu/Tl envelope within 2 %)."""
    from hydroqft.sweep import PassSpec, run_sweep

    n = robustness_samples(ctx)
    spec = PassSpec()
    runs: dict[str, RobustnessEntry] = {}
    for name, kind in ROBUSTNESS:
        t0 = time.perf_counter()
        box = ctx.sweep_box(kind)
        sc = ctx.scenario(name)
        variants = {"thesis": sc}
        ours = ours_variant(ctx, sc, name)
        if ours is not None:
            variants["ours"] = ours
        pairs: dict[str, RobustnessRun] = {}
        for v, scv in variants.items():
            sweep = run_sweep(scv, box, n, "lhs", seed=ctx.cfg.family_seed, spec=spec,
                              progress=False)
            table = sweep.to_pandas()
            fname = f"{name}_{v}_sweep.csv"
            atomic_write_csv(tmp / fname, table)
            failed = table["failed"].astype(str)
            checks = sorted({c for f in failed for c in f.split(";") if c})
            pairs[v] = RobustnessRun(
                pass_rate=float(table["passed"].mean()),
                worst_settling_time=_max(table, "settling_time"),
                never_settled=int(table["settling_time"].isna().sum())
                if "settling_time" in table.columns else None,
                worst_overshoot_percent=_max(table, "overshoot_percent"),
                failed_checks={c: int(sum(c in f.split(";") for f in failed))
                               for c in checks},
                errors=int((table["error"].astype(str) != "").sum()),
                file=f"scenarios/{fname}", sweep=sweep)
        runs[name] = RobustnessEntry(getattr(box, "name", str(box)), pairs["thesis"],
                                     pairs.get("ours"))
        ctx.log(f"scenarios: robustness sweep {name} ({n} samples per controller pair)",
                time.perf_counter() - t0)
    return RobustnessStep(samples=n, method="lhs", seed=ctx.cfg.family_seed,
                          limits=dataclasses.asdict(spec), runs=runs)


def _max(table, col: str) -> float | None:
    if col not in table.columns:
        return None
    v = table[col].astype(float)
    return None if v.isna().all() else float(v.max())
