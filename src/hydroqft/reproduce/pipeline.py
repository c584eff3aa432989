"""``hydroqft reproduce``: the thesis's whole method on one actuator, end to end.

Five steps, each writing its outputs into its own folder of ``out_dir`` as it
finishes (atomically: a failing step leaves no half-written files and the
earlier steps' files stay):

1. ``families/``  LTI-equivalent families from the nonlinear model (force, position,
   their disturbance families when available, and the experimental force route);
2. ``qft/``       QFT designs of the force and position controllers + prefilters over our
   families, verified, next to the thesis's own G/F (over our family and the thesis's);
3. ``scenarios/`` the thesis's experiments on the virtual rig, thesis controllers vs ours;
4. ``contact/``   the contact task of Ch. 6 (Figs. 6.2-6.4, Table 6.1): targets, contact
   events with the Filippov condition, rebounds, reset vs bumpless switching, mode poles;
5. ``report.html`` + ``summary.json`` (+ ``thesis_vs_hydroqft.csv``).

``summary.json`` is rewritten after every step; ``report.html`` is written at the end
whatever happened, with what exists.  The whole run goes into ``out_dir/.staging-<pid>``
and replaces the previous run's outputs when it ends (:func:`hydroqft._safety.staged_run`);
``out_dir`` is locked meanwhile.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hydroqft._io import (
    atomic_write_bytes,
    atomic_write_csv,
    atomic_write_json,
    staged_directory,
)
from hydroqft._safety import clean_leftovers, interrupt_in, output_lock, staged_run
from hydroqft.errors import HydroqftError
from hydroqft.progress import progress_bar
from hydroqft.reproduce.config import (
    CONTACT_SCENARIOS,
    QUICK_SCENARIOS,
    ReproduceConfig,
    load_config,
)
from hydroqft.reproduce.steps import (
    CExport,
    CharacterizationEntry,
    ContactStep,
    ControllerCoefficients,
    FamiliesStep,
    FamilyEntry,
    ModeCoefficients,
    QftDesigns,
    QftStep,
    RobustnessEntry,
    RobustnessRun,
    RobustnessStep,
    RunInfo,
    RunSummary,
    ScenarioEntry,
    ScenariosStep,
    StepStatus,
    summary_json_safe,
)

__all__ = ["STEPS", "ReproduceResult", "reproduce"]

#: (name, title, function name in this module); looked up at run time
STEPS = (("families", "LTI-equivalent families", "_step_families"),
         ("qft", "QFT designs", "_step_qft"),
         ("scenarios", "thesis scenarios", "_step_scenarios"),
         ("contact", "contact task", "_step_contact"),
         ("report", "report", "_step_report"))

#: (name, design file, family kind, disturbance family kind)
MODES = (("force", "force_nonlinear", "force", "force-disturbance"),
         ("position", "position", "position", "position-disturbance"))
#: families designed over together with a mode's model-based family: the experimental
#: route's members were identified from closed-loop runs on the rig with its dead-band and
#: friction, which the model-based route (as the thesis's) leaves out
EXTRA_DESIGN_FAMILIES = {"force": ("force-experiment",), "position": ("position-experiment",)}

#: top-level entries of ``out_dir`` that a run writes (and the next run replaces)
OWNED = (*(name for name, _, _ in STEPS if name != "report"), "report.html", "summary.json",
         "thesis_vs_hydroqft.csv")

_QUICK = {"samples": 4, "outputs": 2, "maxiter": 30}
_FULL = {"samples": 25, "outputs": 4, "maxiter": None}


@dataclass(frozen=True)
class ReproduceResult:
    """What :func:`reproduce` did: the typed step results and statuses (``run``), the
    report written and the first failure.

    Attributes
    ----------
    out_dir : pathlib.Path
        The output folder.
    ok : bool
        Every step succeeded.
    run : RunSummary
        Settings, step statuses and step results; ``run.to_json()`` is ``summary.json``.
    report : pathlib.Path or None
        ``report.html`` when written.
    failed_step, error : str or None
        The first step that failed and its one-line error.
    wall_time : float, s
        Wall time of the whole run.
    """

    out_dir: Path
    ok: bool
    run: RunSummary
    report: Path | None
    failed_step: str | None = None
    error: str | None = None
    wall_time: float = 0.0

    @property
    def steps(self) -> tuple[StepStatus, ...]:
        return self.run.steps

    @property
    def timings(self) -> dict[str, float | None]:
        """Wall time of each step (s), by name."""
        return {s.name: s.seconds for s in self.run.steps}

    def to_json(self) -> dict[str, Any]:
        """The outcome as JSON-ready data (the CLI's ``--json`` output).

        Returns
        -------
        dict
            ``{ok, out_dir, report, summary, failed_step, error, steps, headline,
            wall_time_s (s)}``; paths as strings.
        """
        return {"ok": self.ok, "out_dir": str(self.out_dir),
                "report": None if self.report is None else str(self.report),
                "summary": str(self.out_dir / "summary.json"),
                "failed_step": self.failed_step, "error": self.error,
                "steps": [s.to_json() for s in self.run.steps],
                "headline": self.run.headline(), "wall_time_s": self.wall_time}


@dataclass
class _Ctx:
    out: Path
    cfg: ReproduceConfig
    quick: bool
    progress: bool
    samples: int
    outputs: int
    maxiter: int | None
    info: RunInfo | None = None
    steps: list[StepStatus] = field(default_factory=list)
    results: dict[str, Any] = field(default_factory=dict)
    step: str = ""
    index: int = 0
    families: dict[str, Any] = field(default_factory=dict)
    controllers: dict[str, dict[str, Any]] = field(default_factory=dict)
    runs: dict[tuple[str, str], Any] = field(default_factory=dict)

    def log(self, text: str, seconds: float | None = None) -> None:
        if self.progress:
            tail = "" if seconds is None else f" ... {seconds:.1f} s"
            print(f"[{self.index}/{len(STEPS)}] {text}{tail}", file=sys.stderr, flush=True)

    def bar(self, items, desc: str, unit: str):
        return progress_bar(items, desc=f"[{self.index}/{len(STEPS)}] {desc}", unit=unit,
                            enabled=self.progress, leave=False)

    def snapshot(self) -> RunSummary:
        """The run so far as a :class:`RunSummary`."""
        assert self.info is not None
        r = self.results
        return RunSummary(self.info, tuple(self.steps), families=r.get("families"),
                          qft=r.get("qft"), scenarios=r.get("scenarios"),
                          contact=r.get("contact"))


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return text if isinstance(exc, HydroqftError) else f"{type(exc).__name__}: {text}"


# ----------------------------------------------------------------------- step 1
def _optional_family(kind: str, fn: Callable[[], Any]) -> tuple[Any, str | None]:
    """Run a family builder whose kind may not exist yet; (family, skip reason)."""
    try:
        return fn(), None
    except HydroqftError as exc:
        if "unknown family" in str(exc):
            return None, _one_line(exc)
        raise


def _family_file_writer():
    try:
        from hydroqft.ident.family_file import write_family_file
    except ImportError:
        return None
    return write_family_file


def _thesis_ranges(kind: str) -> dict[str, Any]:
    from hydroqft.reproduce.thesis import THESIS_VALUES

    return {row.family_range[1]: row.value for row in THESIS_VALUES
            if row.family_range is not None and row.family_range[0] == kind}


def _step_families(ctx: _Ctx) -> FamiliesStep:
    from hydroqft.ident.equivalent import THESIS_RANGES, model_based_family
    from hydroqft.ident.experiment import experimental_family
    from hydroqft.plotting import reproduce as figures

    params = ctx.cfg.params()
    kinds = [("force", False), ("position", False), ("force-disturbance", True),
             ("position-disturbance", True), ("force-experiment", False),
             ("position-experiment", False)]
    writer = _family_file_writer()
    out: dict[str, FamilyEntry] = {}
    skipped = []
    with staged_directory(ctx.out / "families") as tmp:
        for kind, optional in ctx.bar(kinds, "families", "family"):
            t0 = time.perf_counter()
            box = ctx.cfg.boxes.get(kind.split("-")[0])
            if kind.endswith("-experiment"):
                fam = experimental_family(seed=ctx.cfg.family_seed, params=params,
                                          kind=kind.split("-")[0])
                reason = None
            else:
                def build(kind=kind, box=box):
                    return model_based_family(kind, samples=ctx.samples,
                                              outputs_per_sample=ctx.outputs,
                                              seed=ctx.cfg.family_seed, params=params,
                                              box=box)
                if optional:
                    fam, reason = _optional_family(kind, build)
                else:
                    fam, reason = build(), None
            if fam is None:
                skipped.append({"item": kind, "reason": reason})
                out[kind] = FamilyEntry(kind, None, _thesis_ranges(kind), reason=reason)
                ctx.log(f"families: {kind} skipped ({reason})")
                continue
            ctx.families[kind] = fam
            entry = FamilyEntry(kind, fam, _thesis_ranges(kind) or {
                k: list(v) for k, v in THESIS_RANGES[fam.kind].items()})
            payload = {k: v for k, v in entry.to_json().items() if k != "files"}
            atomic_write_json(tmp / f"{kind}_family.json",
                              summary_json_safe({**payload, "alphas": fam.alphas.tolist(),
                                                 "fit_percent": fam.fit_percent.tolist(),
                                                 "conditions": fam.conditions}))
            files = [f"families/{kind}_family.json"]
            if writer is not None:
                writer(tmp / f"{kind}_family.toml", fam)
                files.append(f"families/{kind}_family.toml")
            atomic_write_bytes(tmp / f"{kind}_bode.png", figures.png_bytes(
                figures.bode_family(fam.transfer_functions, f"{kind} family")))
            files.append(f"families/{kind}_bode.png")
            out[kind] = dataclasses.replace(entry, files=tuple(files))
            ctx.log(f"families: {kind} ({payload['pairs']} models)", time.perf_counter() - t0)
    return FamiliesStep(out, tuple(skipped))


# ----------------------------------------------------------------------- step 2
def coefficients(tf) -> ControllerCoefficients | None:
    """Thesis normalized form of a controller or prefilter, plus the (wn, zeta) of its
    two non-origin poles when it has exactly two (the form of (4.54), (5.20))."""
    if tf is None:
        return None
    nf = tf.to_normalized()
    wn = zeta = None
    p = np.asarray(tf.poles())
    p = p[np.abs(p) > 1e-9 * max(1.0, float(np.max(np.abs(p))) if p.size else 1.0)]
    if p.size == 2:
        c = np.real(np.poly(p))
        wn = float(np.sqrt(c[2]))
        zeta = float(c[1] / (2.0 * wn))
    return ControllerCoefficients(
        gain=float(nf.gain), integrators=int(nf.integrators),
        zeros=tuple(sorted(float(z) for z in nf.zeros)),
        poles=tuple(sorted(float(p) for p in nf.poles)),
        complex_poles=tuple(tuple(map(float, c)) for c in nf.complex_poles),
        normalized=str(nf), wn=wn, zeta=zeta)


def _spread_members(fam, n: int = 4) -> list:
    """Up to ``n`` family members spanning its ranges (extremes of each coefficient)."""
    a = fam.alphas
    idx: list[int] = []
    for j in range(a.shape[1]):
        for k in (int(np.argmin(a[:, j])), int(np.argmax(a[:, j]))):
            if k not in idx:
                idx.append(k)
    tfs = fam.transfer_functions
    return [tfs[i] for i in idx[:n]]


def _nichols_png(result, thesis_G) -> bytes:
    from hydroqft.plotting import reproduce as figures
    from hydroqft.plotting.nichols import plot_nichols_comparison

    # a sampled design's bounds are its w-plane problem's: L0 = G(jnu) P0_w(jnu) there (the
    # Tustin controllers' response at the warped frequency nu)
    d = getattr(result, "w_problem", None) or result.problem
    bounds, where = result.bounds.at(d.omega), ""
    if d is not result.problem:     # labelled with the true frequencies, drawn at nu
        from hydroqft.qft.sampled import dewarp

        bounds = dataclasses.replace(bounds, omega=dewarp(bounds.omega,
                                                          result.problem.sample_rate))
        where = " (w-plane of the sampled loop)"
    fig = plot_nichols_comparison(
        bounds, {"thesis G/F": thesis_G * d.nominal, "hydroqft": result.controller * d.nominal},
        design_omega=d.omega,
        title=f"{result.problem.name}: bounds, L0 = G P0 of the thesis's G and ours{where}")
    return figures.png_bytes(fig)


def _write_reports(tmp: Path, prefix: str, designs: QftDesigns) -> None:
    for variant, rep in designs.reports().items():
        atomic_write_json(tmp / f"{prefix}_{variant}.json",
                          summary_json_safe(rep.to_json()))


def _step_qft(ctx: _Ctx) -> QftStep:
    from hydroqft.controllers.library import get
    from hydroqft.qft.design import (
        analyze,
        as_run,
        available_designs,
        design,
        load_design,
        with_family,
    )

    designs: dict[str, QftDesigns] = {}
    coeffs: dict[str, ModeCoefficients] = {}
    skipped = []
    seed = ctx.cfg.qft_seed
    with staged_directory(ctx.out / "qft") as tmp:
        for mode, file, kind, dkind in MODES:
            t0 = time.perf_counter()
            base = load_design(file)
            fam = ctx.families.get(kind)
            if fam is None:
                raise HydroqftError(f"no {kind} family from step 1")
            dist = ctx.families.get(dkind)
            extra = [k for k in EXTRA_DESIGN_FAMILIES.get(mode, ()) if k in ctx.families]
            plants = list(fam.transfer_functions)
            for k in extra:
                plants += ctx.families[k].transfer_functions
            d = with_family(base, plants,
                            disturbance=None if dist is None else _spread_members(dist),
                            name=f"{file}@hydroqft-family")
            if d.sampled:       # designed for, and verified on, the rig's own loop rate
                d = dataclasses.replace(d, sample_rate=ctx.cfg.params().sampling_rate)
            rig = _design_on_rig(ctx, mode, d)
            kept = rig.design
            # a later round designed over another family (grown, or the rig's own) and
            # asked more margin: "ours" is then its G/F checked over our family with the
            # file's own margins, the round's own verification "ours_as_designed"
            first = rig.rounds[rig.chosen].round == 1
            ours = kept if first else as_run(analyze(d, kept.controller, kept.prefilter))
            entry = QftDesigns(
                design_file=file, family="+".join([kind, *extra]),
                disturbance_family=dkind if dist is not None else
                f"{file} file's (no {dkind} family)",
                ours=ours, ours_as_designed=None if first else kept,
                thesis_on_our_family=as_run(analyze(d)),
                thesis_on_thesis_family=as_run(analyze(base)),
                ours_on_thesis_family=None if ctx.quick else design(base, seed=seed),
                rig=rig)
            G, F = ours.controller, ours.prefilter
            ctx.controllers[mode] = {"G": G, "F": F}
            thesis_G, thesis_F = get(base.thesis_G), get(base.thesis_F)
            coeffs[mode] = ModeCoefficients(coefficients(G), coefficients(F),
                                            coefficients(thesis_G), coefficients(thesis_F),
                                            (base.thesis_G, base.thesis_F))
            _write_reports(tmp, mode, entry)
            atomic_write_json(tmp / f"{mode}_rig.json", summary_json_safe(rig.to_json()))
            atomic_write_csv(tmp / f"{mode}_rig_rounds.csv", rig.to_pandas())
            try:
                atomic_write_bytes(tmp / f"{mode}_nichols.png", _nichols_png(kept, thesis_G))
                entry = dataclasses.replace(entry, nichols=f"qft/{mode}_nichols.png")
            except Exception as exc:  # a figure is not worth failing the step for
                interrupt = interrupt_in(exc)
                if interrupt is not None:
                    raise interrupt from None
                skipped.append({"item": f"{mode} Nichols chart", "reason": _one_line(exc)})
            designs[mode] = entry
            ctx.log(f"QFT designs: {mode} (satisfied: {ours.satisfied}; rig: "
                    f"{'passed' if rig.passed else 'not passed'} in {len(rig.rounds)} "
                    "round(s))", time.perf_counter() - t0)
        if "force_linear" in available_designs():
            t0 = time.perf_counter()
            base = load_design("force_linear")
            entry = QftDesigns(design_file="force_linear",
                               thesis_on_thesis_family=as_run(analyze(base)),
                               ours_on_thesis_family=None if ctx.quick else
                               design(base, seed=seed))
            _write_reports(tmp, "force_linear", entry)
            designs["force_linear"] = entry
            ctx.log("QFT designs: force_linear", time.perf_counter() - t0)
        else:
            skipped.append({"item": "force_linear", "reason": "design file force_linear is "
                            "not shipped in hydroqft/qft/data"})
        step = QftStep(designs, coeffs, {m: dict(c) for m, c in ctx.controllers.items()},
                       tuple(skipped))
        atomic_write_json(tmp / "controllers.json", step.controllers_json())
    return step


#: the design loop through the rig: most designs per mode (full, quick)
RIG_ROUNDS = {False: 4, True: 3}


def _design_on_rig(ctx: _Ctx, mode: str, problem: Any) -> Any:
    """Our design of ``mode`` closed through the nonlinear rig: the robustness sweep's
    scenario, box, samples and seed (:func:`hydroqft.studies.rig_design.design_on_rig`)."""
    import os

    from hydroqft.sim.scenario import load_scenario
    from hydroqft.studies.rig_design import design_on_rig

    name, kind = next((n, k) for n, k in ROBUSTNESS if k == mode)
    box = ctx.cfg.boxes.get(kind) or _DEFAULT_BOXES[kind]
    sc = load_scenario(name, base=ctx.cfg.params())
    return design_on_rig(problem, sc, box, rounds=RIG_ROUNDS[ctx.quick],
                         samples=_robustness_samples(ctx), seed=ctx.cfg.family_seed,
                         workers=min(2, os.cpu_count() or 1), design_seed=ctx.cfg.qft_seed,
                         maxiter=ctx.maxiter)


# ----------------------------------------------------------------------- step 3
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
    """Settling time, overshoot, steady-state error (worst over a schedule's steps)."""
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
        out["steady_state_error"] = worst("final_error", absolute=True)
        out["rise_time"] = worst("rise_time")
        out["steps"] = steps
    out["peak_velocity"] = float(np.max(np.abs(res["v"])))
    for k in ("contact_time", "approach_velocity", "switch_time", "rebounds", "switches",
              "contact_events"):
        if k in metrics:
            out[k] = metrics[k]
    return out


def _run_pair(ctx: _Ctx, name: str) -> tuple[Any, dict[str, Any]]:
    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import load_scenario

    sc = load_scenario(name, base=ctx.cfg.params())
    variants = {"thesis": sc}
    if ctx.controllers:
        variants["hydroqft"] = _with_ours(sc, ctx.controllers)
    results = {}
    for v, s in variants.items():
        key = (name, v)
        if key not in ctx.runs:
            ctx.runs[key] = run_scenario(s)
        results[v] = ctx.runs[key]
    return sc, results


def _scenario_outputs(tmp: Path, folder_name: str, name: str, sc,
                      results: dict[str, Any]) -> ScenarioEntry:
    """Write a scenario's runs (CSV, metrics JSON, overlay figure) under ``tmp/name``; the
    entry names them under ``folder_name/name``."""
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
    labels = {("hydroqft" if v == "hydroqft" else "thesis G/F"): r for v, r in results.items()}
    atomic_write_bytes(folder / f"{name}.png", figures.png_bytes(
        figures.scenario_overlay(sc.title, control, labels, thesis_figure=sc.figure)))
    files.append(f"{name}/{name}.png")
    entry = summary_json_safe(entry)
    return ScenarioEntry(name=name, title=sc.title, figure=sc.figure, control=control,
                         runs=tuple(label for label, _ in sc.runs), thesis=entry["thesis"],
                         thesis_runs=entry["thesis_runs"], ours=entry.get("ours"),
                         ours_runs=entry.get("ours_runs"),
                         plot=f"{folder_name}/{name}/{name}.png",
                         files=tuple(f"{folder_name}/{f}" for f in files))


def _scenario_names(ctx: _Ctx) -> list[str]:
    from hydroqft.sim.scenario import builtin_names, load_scenario

    if ctx.cfg.scenarios is not None:
        return list(ctx.cfg.scenarios)
    if ctx.quick:
        return list(QUICK_SCENARIOS)
    return [n for n in builtin_names() if load_scenario(n).runs[0][1].control != "open_loop"]


def _step_scenarios(ctx: _Ctx) -> ScenariosStep:
    out: dict[str, ScenarioEntry] = {}
    rows = []
    with staged_directory(ctx.out / "scenarios") as tmp:
        for name in ctx.bar(_scenario_names(ctx), "scenarios", "scenario"):
            t0 = time.perf_counter()
            sc, results = _run_pair(ctx, name)
            entry = _scenario_outputs(tmp, "scenarios", name, sc, results)
            out[name] = entry
            for v, (first, _) in entry.variants().items():
                rows.append({"scenario": name, "controllers": v,
                             **{k: first[k] for k in (*_HEAD, "peak_velocity")}})
            ctx.log(f"scenarios: {name}", time.perf_counter() - t0)
        import pandas as pd

        atomic_write_csv(tmp / "metrics.csv", pd.DataFrame(rows))
        robustness = _robustness(ctx, tmp)
        characterization = _characterization(ctx, tmp)
    return ScenariosStep(out, robustness, characterization)


def _characterization(ctx: _Ctx, tmp: Path) -> CharacterizationEntry | None:
    """Fig. 2.4 on the virtual rig: steady velocity against valve input (open loop); run
    with the default scenario list only (None when ``[scenarios] names`` is set)."""
    from hydroqft.plotting import reproduce as figures
    from hydroqft.plotting.rig import plot_steady_velocity
    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import load_scenario

    if ctx.cfg.scenarios is not None:
        return None
    t0 = time.perf_counter()
    sc = load_scenario("fig2.4", base=ctx.cfg.params())
    res = run_scenario(sc)
    pairs = tuple((float(u), float(v)) for u, v in res.metrics["steady_velocity"])
    import pandas as pd

    atomic_write_csv(tmp / "fig2.4" / "steady_velocity.csv",
                     pd.DataFrame(pairs, columns=["u [V]", "v [m/s]"]))
    u, v = np.array(pairs).T
    atomic_write_bytes(tmp / "fig2.4" / "fig2.4.png", figures.png_bytes(
        plot_steady_velocity(u, v, title=sc.title, label="virtual rig")))
    ctx.log("scenarios: fig2.4 (open-loop characterization)", time.perf_counter() - t0)
    return CharacterizationEntry(name="fig2.4", title=sc.title, figure=sc.figure,
                                 steady_velocity=pairs, plot="scenarios/fig2.4/fig2.4.png",
                                 files=("scenarios/fig2.4/steady_velocity.csv",
                                        "scenarios/fig2.4/fig2.4.png"))


#: robustness sweeps on the nonlinear rig: scenario, family kind (its uncertainty box)
ROBUSTNESS = (("fig4.20", "force"), ("fig5.7", "position"))
_DEFAULT_BOXES = {"force": "4.2", "position": "5.1"}


def _robustness(ctx: _Ctx, tmp: Path) -> RobustnessStep:
    """The thesis's controllers and ours on the nonlinear rig over the uncertainty boxes
    (Latin hypercube, the sweep's default pass/fail limits: 2 % settling <= 1.5 s,
    overshoot <= 5 %, steady-state error <= 2 %, Tu/Tl envelope within 2 %)."""
    from hydroqft.sim.scenario import load_scenario
    from hydroqft.sweep import PassSpec, run_sweep

    n = _robustness_samples(ctx)
    spec = PassSpec()
    runs: dict[str, RobustnessEntry] = {}
    for name, kind in ROBUSTNESS:
        t0 = time.perf_counter()
        box = ctx.cfg.boxes.get(kind) or _DEFAULT_BOXES[kind]
        sc = load_scenario(name, base=ctx.cfg.params())
        variants = {"thesis": sc}
        if ctx.controllers:
            variants["ours"] = _with_ours(sc, ctx.controllers)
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


def _robustness_samples(ctx: _Ctx) -> int:
    """Latin-hypercube samples of each robustness sweep (and of each rig design round)."""
    return 40 if ctx.quick else 400


def _max(table, col: str) -> float | None:
    if col not in table.columns:
        return None
    v = table[col].astype(float)
    return None if v.isna().all() else float(v.max())


# ----------------------------------------------------------------------- step 4
def table61_targets(metrics: dict[str, Any]) -> dict[str, Any]:
    """Table 6.1: every step's set-point reached (force within 2 %, position 0.5 mm)."""
    from hydroqft.contact import FORCE_TOLERANCE, POSITION_TOLERANCE

    checks = []
    for i, s in enumerate(metrics.get("steps", [])):
        target, final = s.get("target"), s.get("final_value")
        if target is None or final is None:
            checks.append({"step": i + 1, "met": False, "controlled": s.get("controlled")})
            continue
        if s["controlled"] == "force":
            tol = FORCE_TOLERANCE * abs(target)
        else:
            tol = POSITION_TOLERANCE
        err = final - target
        checks.append({"step": i + 1, "controlled": s["controlled"], "target": target,
                       "final_value": final, "error": err, "tolerance": tol,
                       "met": bool(abs(err) <= tol)})
    return {"steps": checks, "all_met": bool(checks) and all(c["met"] for c in checks)}


def _contact_module():
    try:
        import hydroqft.contact as contact
    except ImportError:
        return None
    if not all(hasattr(contact, n) for n in ("contact_mode_poles", "compare_switching")):
        return None
    return contact


def _step_contact(ctx: _Ctx) -> ContactStep:
    from hydroqft.controllers.library import PAIRS, get

    names = list(ctx.cfg.contact_scenarios or CONTACT_SCENARIOS)
    out: dict[str, ScenarioEntry] = {}
    skipped = []
    rebounds, filippov = 0, True
    c_export = None
    with staged_directory(ctx.out / "contact") as tmp:
        for name in ctx.bar(names, "contact", "scenario"):
            t0 = time.perf_counter()
            sc, results = _run_pair(ctx, name)
            entry = _scenario_outputs(tmp, "contact", name, sc, results)
            targets = {}
            for v, (_, runs) in entry.variants().items():
                for rm in runs.values():
                    if v == "thesis":
                        rebounds += int(rm.get("rebounds") or 0)
                        filippov = filippov and all(e["filippov_unique"]
                                                    for e in rm.get("contact_events", []))
                if name == "table6.1":
                    label = sc.runs[0][0]
                    src = results["hydroqft" if v == "ours" else "thesis"]
                    targets[v] = summary_json_safe(table61_targets(
                        src.metrics["runs"][label]))
            out[name] = dataclasses.replace(entry, targets=targets)
            ctx.log(f"contact task: {name}", time.perf_counter() - t0)
        contact = _contact_module()
        if contact is None:
            reason = "hydroqft.contact (mode poles, reset vs bumpless) not available"
            switching = {"status": "pending", "reason": reason}
            poles: dict[str, Any] = {"status": "pending", "reason": reason}
            skipped.append({"item": "switching and mode poles", "reason": reason})
        else:
            t0 = time.perf_counter()
            sw = contact.compare_switching("table6.1", **ctx.cfg.parameters)
            switching = summary_json_safe(sw.to_json())
            atomic_write_json(tmp / "switching.json", switching)
            poles = {}
            pos_f = ctx.families.get("position")
            frc_f = ctx.families.get("force")
            if pos_f is not None and frc_f is not None:
                pairs = {"thesis": (tuple(get(n) for n in PAIRS["position"]),
                                    tuple(get(n) for n in PAIRS["force-nonlinear"]))}
                if ctx.controllers:
                    c = ctx.controllers
                    pairs["hydroqft"] = ((c["position"]["G"], c["position"]["F"]),
                                         (c["force"]["G"], c["force"]["F"]))
                for v, (pp, fp) in pairs.items():
                    poles[v] = summary_json_safe(contact.contact_mode_poles(
                        pp, fp, pos_f.transfer_functions, frc_f.transfer_functions
                    ).to_json())
            atomic_write_json(tmp / "mode_poles.json", poles)
            ctx.log("contact task: reset vs bumpless, mode poles", time.perf_counter() - t0)
        certificate = _certificate(ctx, tmp, skipped)
        if ctx.controllers:
            c_export = _export_c(ctx, tmp)
    return ContactStep(out, total_rebounds=rebounds, filippov_all=filippov,
                       switching=switching, mode_poles=poles, c_export=c_export,
                       skipped=tuple(skipped), certificate=certificate)


def _certificate(ctx: _Ctx, tmp: Path, skipped: list[dict[str, Any]]) -> Any:
    """The contact-task stability certificate (Sec. 6.2.3) of the thesis controllers on
    the configured rig, written to ``certificate.json``; None (and a skipped item) when
    it cannot be computed. Quick runs leave out the bouncing validation."""
    from hydroqft.contact.certificate.report import certify_contact

    t0 = time.perf_counter()
    try:
        cert = certify_contact(params=ctx.cfg.params(), bounce=not ctx.quick)
    except (HydroqftError, ImportError) as exc:
        skipped.append({"item": "stability certificate", "reason": _one_line(exc)})
        return None
    atomic_write_json(tmp / "certificate.json", summary_json_safe(cert.to_json()))
    ctx.log("contact task: stability certificate", time.perf_counter() - t0)
    return cert


def _export_c(ctx: _Ctx, tmp: Path) -> CExport:
    """Our designed force/position controllers and the contact switching logic of the
    Table 6.1 scenario as dependency-free C99 (``contact/c/``)."""
    from hydroqft.controllers.c_export import LoopDesign, export_c
    from hydroqft.sim.scenario import load_scenario

    setup = load_scenario("table6.1", base=ctx.cfg.params()).runs[0][1]
    sw, pr = setup.switching, setup.params
    c = ctx.controllers
    files = export_c(tmp / "c", position=LoopDesign(c["position"]["G"], c["position"]["F"]),
                     force=LoopDesign(c["force"]["G"], c["force"]["F"]),
                     sampling_rate=pr.sampling_rate, u_max=pr.u_max, threshold=sw.threshold,
                     hysteresis=sw.hysteresis, min_dwell=sw.min_dwell, bumpless=sw.bumpless)
    ctx.log("contact task: C99 export of our controllers", 0.0)
    return CExport(files=tuple(f"contact/c/{p.name}" for p in files),
                   sampling_rate_hz=float(pr.sampling_rate), u_max_v=float(pr.u_max),
                   threshold_n=float(sw.threshold), hysteresis_n=float(sw.hysteresis),
                   min_dwell_s=float(sw.min_dwell), bumpless=bool(sw.bumpless))


# ----------------------------------------------------------------------- step 5
def _write_summary(ctx: _Ctx) -> RunSummary:
    run = ctx.snapshot()
    atomic_write_json(ctx.out / "summary.json", run.to_json())
    return run


def _step_report(ctx: _Ctx) -> None:
    from hydroqft.reproduce.report import write_report

    ctx.steps[-1] = dataclasses.replace(ctx.steps[-1], status="ok")  # as the report shows it
    run = _write_summary(ctx)
    import pandas as pd

    rows = [{**r, "thesis": str(r["thesis"]), "hydroqft": str(r["hydroqft"])}
            for r in run.thesis_vs_hydroqft()]
    atomic_write_csv(ctx.out / "thesis_vs_hydroqft.csv", pd.DataFrame(rows))
    write_report(ctx.out, run)


# ----------------------------------------------------------------------- driver
def reproduce(out_dir: str | Path = "reproduce_out", *, quick: bool = False,
              config: str | Path | ReproduceConfig | None = None,
              progress: bool = True) -> ReproduceResult:
    """Run the five steps (see the module docstring) into ``out_dir``.

    A bad config raises :class:`~hydroqft.errors.HydroqftError` before anything is
    written. A step that fails stops the run: its status is ``failed`` with a one-line
    error, later steps ``not run``; the report is still written. Same inputs, same
    outputs (the seeds are fixed); only the timings differ between runs.

    Parameters
    ----------
    out_dir : str or os.PathLike, optional
        The output folder (created; default ``reproduce_out``).
    quick : bool, optional
        Quick mode: smaller families, fewer loop-shaping iterations and a subset of
        the scenarios.
    config : str or os.PathLike or ReproduceConfig or None, optional
        The ``--config`` file (see :mod:`hydroqft.reproduce.config`) or an already
        parsed config; ``None``: the built-in thesis rig.
    progress : bool, optional
        Print a line per step and progress bars.

    Returns
    -------
    ReproduceResult
        The typed step results and statuses, the report written and the first failure.

    Raises
    ------
    HydroqftError
        A bad config, or ``out_dir`` exists and is not a directory.
    """
    from hydroqft._version import __version__

    start = time.perf_counter()
    cfg = config if isinstance(config, ReproduceConfig) else load_config(config)
    mode = _QUICK if quick else _FULL
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise HydroqftError(f"--out {out} exists and is not a directory")
    info = RunInfo(version=__version__, quick=quick, config=cfg.to_json(),
                   samples=cfg.samples or mode["samples"], outputs=cfg.outputs or mode["outputs"],
                   maxiter=cfg.maxiter or mode["maxiter"], seed=cfg.family_seed)
    with output_lock(out, "reproduce"):
        clean_leftovers(out)            # staging folders of a killed earlier run
        # the whole run is staged and replaces the previous one's files at the end, so
        # that an interrupted run leaves the previous results (and their report) intact
        with staged_run(out, owned=OWNED, last="report.html") as stage:
            ctx = _Ctx(out=stage, cfg=cfg, quick=quick, progress=progress,
                       samples=info.samples, outputs=info.outputs, maxiter=info.maxiter,
                       info=info,
                       steps=[StepStatus(i + 1, n, t) for i, (n, t, _) in enumerate(STEPS)])
            failed, error = _run_steps(ctx)
    report = out / "report.html"
    return ReproduceResult(out_dir=out, ok=failed is None, run=ctx.snapshot(),
                           report=report if report.exists() else None, failed_step=failed,
                           error=error, wall_time=time.perf_counter() - start)


def _run_steps(ctx: _Ctx) -> tuple[str | None, str | None]:
    """Run the steps into ``ctx.out``; the first failed step and its error (or None)."""
    failed = error = None
    module = sys.modules[__name__]
    for i, (name, title, fn_name) in enumerate(STEPS):
        ctx.index, ctx.step = i + 1, name
        if failed is not None and name != "report":
            continue
        t0 = time.perf_counter()
        try:
            result = getattr(module, fn_name)(ctx)
        except Exception as exc:
            interrupt = interrupt_in(exc)   # Ctrl-C inside compiled code: not a failure
            if interrupt is not None:
                raise interrupt from None
            import traceback

            st = dataclasses.replace(
                ctx.steps[i], status="failed", error=_one_line(exc),
                traceback=tuple(traceback.format_exc(limit=-4).splitlines()[-8:]),
                seconds=time.perf_counter() - t0)
            ctx.steps[i] = st
            if failed is None:
                failed, error = name, st.error
            ctx.log(f"{title}: FAILED: {st.error}")
            if name == "report":
                break
            continue
        if result is not None:
            ctx.results[name] = result
        ctx.steps[i] = st = dataclasses.replace(
            ctx.steps[i], status="ok", seconds=time.perf_counter() - t0,
            skipped=tuple(getattr(result, "skipped", ())))
        ctx.log(f"{title}: ok", st.seconds)
        if name != "report":
            _write_summary(ctx)
    if failed is not None and ctx.steps[-1].status == "ok":
        _write_summary(ctx)          # the final status of every step
    if failed is None:
        _write_summary(ctx)
    return failed, error
