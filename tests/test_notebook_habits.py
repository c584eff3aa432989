"""Every public result class behaves in a notebook (issue 26, docs/results.md).

The classes are discovered, not listed: every public class defined in a public module of
hydroqft whose name ends in Result, Certificate, Family or Verification.  Each gets a real
small instance (a 4-plant design, 0.3 s runs, a 3-sample sweep, a one-parameter
calibration, 2-member contact families at 10 Hz; the results of the long workflows,
design_on_rig, commission and reproduce, assembled from real parts by their
constructors), and the test checks: ``repr`` names the class and stays within 2048
characters; ``_repr_html_`` holds its table; ``to_pandas()`` is a DataFrame whose numbers
equal the object's own attributes (computed a second way where there is one);
``plot()`` returns a Figure and ``plot(ax=...)`` draws on the caller's axes and returns
their figure.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

import hydroqft

#: the names of result classes
PATTERN = re.compile(r"(Result|Certificate|Family|Verification)$")
#: result classes without a figure of their own, and why
NO_PLOT = {
    "CommissionResult": "its figures are the stages' files and report.html",
    "ReproduceResult": "its figures are in report.html",
    "ContactCertificate": "a verdict over members; the report draws the events",
    "ModeCertificate": "per-member numbers; no figure",
    "DwellCertificate": "a few dwell bounds; no figure",
    "RigFamily": "two modes' members in different units; no figure",
}


def discover() -> dict[str, type]:
    """Every public result class of hydroqft by name (redirect modules left out)."""
    found: dict[str, type] = {}
    for info in pkgutil.walk_packages(hydroqft.__path__, "hydroqft."):
        if any(p.startswith("_") for p in info.name.split(".")[1:]):
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)
            try:
                mod = importlib.import_module(info.name)
            except DeprecationWarning:          # a module moved in 0.3: a redirect
                continue
        for name, obj in vars(mod).items():
            if (inspect.isclass(obj) and not name.startswith("_") and PATTERN.search(name)
                    and obj.__module__ == info.name):
                found[name] = obj
    return found


# ----------------------------------------------------------------------- builders
def _build_qft():
    import control

    from hydroqft.qft import RobustStability, Sensitivity, Tracking, tracking_models
    from hydroqft.qft.design import analyze, design
    from hydroqft.qft.problem import DesignProblem
    from hydroqft.qft.refine import RefinementSettings
    from hydroqft.qft.sampled import design_sampled
    from hydroqft.qft.templates import PlantFamily

    fam = PlantFamily.from_box(lambda a1, a3: control.tf([a1], [1, a3 + 0.02, 0.02 * a3]),
                               {"a1": (2e4, 2e5), "a3": (20, 45)}, sampling="grid", n=2)
    Tu, Tl = tracking_models(5.0, 1.0)
    specs = [RobustStability(M=1.4), Sensitivity(M=1.2), Tracking(Tu=Tu, Tl=Tl)]
    structure = {"integrators": 1, "real_zeros": 2, "complex_poles": 1,
                 "corner_range": (0.1, 1e4)}
    d = DesignProblem.from_parts(fam, specs, [0.1, 1, 10, 50], structure, maxiter=40)
    # one shaping round, no template refinement: the result's habits (repr, table, plots)
    # are those of any DesignResult; how design() refines is tests/test_qft_*'s
    res = design(d, settings=RefinementSettings(refine_rounds=0, max_template_refinements=0))
    # without tracking (no prefilter fit) and one round: a quick, failing sampled design
    sd = design_sampled(DesignProblem.from_parts(fam, specs[:2], [0.1, 1, 10, 50], structure,
                                                 maxiter=20, sample_rate=200.0),
                        refine_rounds=0)
    ana = analyze(sd.problem, sd.controller)
    assert ana.sampled is not None, ana.sampled_error
    return {"PlantFamily": fam, "DesignResult": res, "VerificationResult": res.verification,
            "LoopShapingResult": res.optimizer.loop, "AnalysisResult": ana,
            "SampledVerification": sd.verification, "SampledDesignResult": sd}


def _build_sim_and_sweep():
    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import load_scenario
    from hydroqft.sweep.runner import run_sweep

    sc = load_scenario("fig4.20")
    short = dataclasses.replace(sc, runs=tuple((label, dataclasses.replace(s, duration=0.3))
                                               for label, s in sc.runs))
    scen = run_scenario(short, progress=False)
    sweep = run_sweep("fig4.20", {"k_e": (3e4, 1e5)}, n_samples=3, progress=False)
    return {"ScenarioResult": scen, "SimulationResult": scen.results[0][1],
            "SweepResult": sweep}


def _build_ident():
    from hydroqft import ActuatorParameters
    from hydroqft.ident import CalibrationRecord, calibrate
    from hydroqft.ident.calibrate import record_setup
    from hydroqft.ident.calibration.logs import CHANNELS
    from hydroqft.ident.equivalent import model_based_family
    from hydroqft.ident.experiment import ExperimentalFamily
    from hydroqft.sim.closed_loop import simulate

    rig = ActuatorParameters.default().with_overrides(sigma_x=1e-5)
    t = np.arange(121) / 200.0
    u = np.where(t < 0.05, 0.0, np.where(t < 0.3, 1.2, -1.2))
    kw = {"contact": "none", "initial_position": -0.08}
    stub = CalibrationRecord("open", "open_loop", t, {"u": u, "x": 0 * t}, **kw)
    log = simulate(record_setup(stub, rig.with_overrides(tau=0.034), seed=1, substeps=32))
    rec = CalibrationRecord("open", "open_loop", t,
                            {"u": u, "x": np.interp(t, log.t, log[CHANNELS["x"][1]])}, **kw)
    cal = calibrate([rec], params=rig, fit=["tau"], max_nfev=20)
    fam = model_based_family("force", samples=2, outputs_per_sample=1)
    exp = ExperimentalFamily("force-experiment", fam.alphas, fam.fit_percent,
                             fam.conditions, skipped=({"reason": "did not settle"},))
    return {"CalibrationResult": cal, "FamilyResult": fam, "ExperimentalFamily": exp}


def _build_contact():
    from hydroqft.contact.certificate.family import certify_dwell
    from hydroqft.contact.certificate.modes import certify_mode, sampled_mode
    from hydroqft.contact.certificate.report import ContactCertificate
    from hydroqft.contact.certificate.rig_family import FamilyMember, RigFamily
    from hydroqft.lti import TransferFunction as TF

    fs, ke = 10.0, (3.0, 8.0)
    pos = certify_mode(sampled_mode("position", TF([1.0, 2.0], [1.0, 0.0]),
                                    TF([1.0], [0.1, 1.0]),
                                    [TF([k], [1.0, 10.0, 0.0]) for k in (40.0, 80.0)],
                                    sample_rate=fs))
    frc = certify_mode(sampled_mode("force", TF([0.1, 0.1], [1.0, 0.0]),
                                    TF([1.0], [0.2, 1.0]),
                                    [TF([40.0 * k], [1.0, 10.0, 0.0]) for k in ke],
                                    sample_rate=fs))
    dwell = {name: certify_dwell(pos, frc, stiffness=ke, bumpless=b, min_dwell=0.35,
                                 hysteresis=2.0, brute_max=10)
             for name, b in (("reset", False), ("bumpless", True))}
    fam = RigFamily(tuple(FamilyMember("position", {}, {"position": 0.01 * i}, "small",
                                       m.plant) for i, m in enumerate(pos.mode.members)),
                    tuple(FamilyMember("force", {"k_e": k}, {"force": 100.0}, "small", m.plant)
                          for k, m in zip(ke, frc.mode.members, strict=True)), fs, "test")
    cert = ContactCertificate(sample_rate=fs, position=pos, force=frc, family=fam,
                              dwell=dwell, switch="bumpless", scenario="small",
                              switching={"threshold": 5.0, "hysteresis": 2.0,
                                         "min_dwell": 0.35, "bumpless": True},
                              events={"small": []}, bouncing=[], seconds={"total": 1.0})
    return {"ModeCertificate": pos, "DwellCertificate": dwell["reset"], "RigFamily": fam,
            "ContactCertificate": cert}


def _build_studies(q, s):
    from hydroqft.studies.commission import CommissionResult, Stage
    from hydroqft.studies.families import LinearizedFamily
    from hydroqft.studies.rig_design import RigDesignResult, RigRound
    from hydroqft.sweep.worst import WorstCase

    res, sweep = q["DesignResult"], s["SweepResult"]
    summ = sweep.summary()
    table = sweep.table
    worst = WorstCase({"k_e": 3e4}, "limit_ratio", 0.8, 12, passed=True)
    rounds = tuple(RigRound(round=k, family_size=len(res.problem.family), lti_ok=res.ok,
                            controller=res.controller, prefilter=res.prefilter,
                            samples=summ["samples"], pass_rate=summ["pass_rate"] * k / 2,
                            worst_settling_time=float(table["settling_time"].max()),
                            worst_overshoot_percent=float(table["overshoot_percent"].max()),
                            mean_settling_time=float(table["settling_time"].mean()) + k,
                            peak_control_voltage=float(table["peak_control_voltage"].max()),
                            worst_case=worst, failing=(), failed_checks={}, design=res)
                   for k in (1, 2))
    rig = RigDesignResult("fig4.20", "custom", rounds, 1, {"settling_time": 1.0}, 0,
                          "passed in round 2")
    com = CommissionResult(Path("out"), [Stage("calibrate", "ok", 1.25, "3 parameters"),
                                         Stage("box", "not passed", 0.5, "k_e at a bound"),
                                         Stage("families")], ["summary.json"])
    fam = res.problem.family
    lin = LinearizedFamily("force-linearized", tuple(fam.transfer_functions),
                           tuple(f"plant {k}" for k in range(len(fam))))
    return {"RigDesignResult": rig, "CommissionResult": com, "LinearizedFamily": lin}


def _build_frontier():
    """A FrontierResult assembled from a real limit (position at 200 Hz, coarse cells) and
    two design points (running design() per structure would take tens of seconds)."""
    from hydroqft.qft import load_design
    from hydroqft.qft.frontier import FrontierPoint, FrontierResult, at_rate
    from hydroqft.qft.frontier_limit import CellSettings, margin_limit

    problem = at_rate(load_design("position"), 200.0)
    limit = margin_limit(problem, cells=CellSettings(cell_db=2.0, cell_deg=6.0, members=4,
                                                     every=8))
    req = {k: 0.5 for k in limit.spec_db}
    points = tuple(FrontierPoint(200.0, s, {k: v - d for k, v in limit.spec_db.items()}, req,
                                 d < 1.0, 1.0) for s, d in (("1/3/1/1", 0.7), ("1/2/1/0", 2.0)))
    return {"FrontierResult": FrontierResult("position", points, (limit,), seconds=2.0)}


def _build_reproduce():
    from hydroqft.reproduce.pipeline import ReproduceResult
    from hydroqft.reproduce.steps import (
        ContactStep,
        RunInfo,
        RunSummary,
        ScenarioEntry,
        StepStatus,
    )

    target = {"step": 1, "controlled": "force", "target": 500.0, "final_value": 499.0,
              "error": -1.0, "tolerance": 10.0, "met": True}
    entry = ScenarioEntry(name="table6.1", title="Table 6.1", figure=None, control="contact",
                          runs=("run",), thesis={"rebounds": 0, "steps": []},
                          thesis_runs={"run": {"rebounds": 1, "approach_velocity": 0.125,
                                               "switches": 1, "contact_events": []}},
                          plot="", files=(),
                          targets={"thesis": {"all_met": True, "steps": [target]},
                                   "ours": {"all_met": False,
                                            "steps": [{**target, "met": False}]}})
    step = ContactStep({"table6.1": entry}, total_rebounds=1, filippov_all=True,
                       switching={"status": "pending", "reason": "not run"},
                       mode_poles={"status": "pending", "reason": "not run"})
    info = RunInfo(version="0", quick=True, config={}, samples=2, outputs=1, maxiter=5, seed=0)
    run = RunSummary(info, (StepStatus(4, "contact", "contact task", "ok", None, 1.0),),
                     contact=step)
    return {"ReproduceResult": ReproduceResult(Path("out"), True, run, None, wall_time=2.5)}


@pytest.fixture(scope="module")
def instances():
    import time

    out, t0 = {}, time.perf_counter()
    q, s = _build_qft(), _build_sim_and_sweep()
    out.update(q, **s, **_build_ident(), **_build_contact(), **_build_studies(q, s),
               **_build_reproduce(), **_build_frontier())
    print(f"built in {time.perf_counter() - t0:.1f} s")
    return out


# -------------------------------------------------- each table against its object
def _verification(obj, df):
    text = repr(obj)
    for c in obj.checks:        # the informative margin and where, as in the table
        assert f"{c.name}={c.informative_margin_db:.3g} dB at {c.binding_frequency:.3g}" in text
    assert list(df["name"]) == [c.name for c in obj.checks]
    assert df["worst_margin_db"].tolist() == [float(np.min(c.margin_db)) for c in obj.checks]
    np.testing.assert_array_equal(df["informative_margin_db"],
                                  [c.informative_margin_db for c in obj.checks])
    assert df["satisfied"].tolist() == [bool(c.satisfied) for c in obj.checks]


def _design(obj, df):
    assert f"plants={len(obj.problem.family)}" in repr(obj)
    for c in obj.verification.checks:
        rows = df[df["spec"] == c.name]
        np.testing.assert_array_equal(rows["omega"], c.omega)
        np.testing.assert_array_equal(rows["worst_plant_margin_db"],
                                      np.min(c.margin_db, axis=1))
    assert len(df) == sum(c.omega.size for c in obj.verification.checks)
    assert df["omega"].dtype == float


def _loop(obj, df):
    np.testing.assert_array_equal(df["omega"], obj.omega)
    np.testing.assert_array_equal(df["margin_db"], obj.margins_db)
    assert float(np.min(df["margin_db"])) == pytest.approx(obj.worst_margin_db)


def _plants(obj, df):
    assert df["nominal"].tolist() == [k == obj.nominal_index for k in range(len(obj))]
    for name in ("a1", "a3"):
        assert df[name].tolist() == [p[name] for p in obj.params]
    assert sorted(set(df["a1"])) == [2e4, 2e5]


def _simulation(obj, df):
    from hydroqft.sim.result import UNITS

    for k in ("t", "x", "f", "u"):
        np.testing.assert_array_equal(df[f"{k} [{UNITS[k]}]"], obj.signals[k])
    assert len(df) == obj.t.size


def _scenario(obj, df):
    assert list(df.index) == [label for label, _ in obj.results]
    for label, res in obj.results:
        m = obj.metrics["runs"][label]
        assert df.loc[label, "peak_control_voltage"] == pytest.approx(
            float(np.max(np.abs(res["u"]))), rel=1e-12)
        assert df.loc[label, "peak_control_voltage"] == m["peak_control_voltage"]
    assert pd.api.types.is_float_dtype(df["peak_control_voltage"])


def _sweep(obj, df):
    assert f"{len(df)} samples, {int(df['passed'].sum())} passed" in repr(obj)
    pd.testing.assert_frame_equal(df, obj.table)
    assert df["passed"].sum() == obj.summary()["passed"]


def _family(obj, df):
    assert f"{len(df)} members" in repr(obj)
    np.testing.assert_array_equal(df[["alpha_1", "alpha_2", "alpha_3"]].to_numpy(), obj.alphas)
    np.testing.assert_array_equal(df["fit_percent"], obj.fit_percent)


def _calibration(obj, df):
    assert f"tau={obj.estimates['tau']:.4g} s" in repr(obj)
    for s in obj.symbols:
        assert df.loc[s, "estimate"] == obj.estimates[s]
        assert (df.loc[s, "low_95"], df.loc[s, "high_95"]) == tuple(obj.intervals[s])
        assert df.loc[s, "identifiable"] == obj.identifiable[s]
    assert df.loc["tau", "low_95"] < 0.034 < df.loc["tau", "high_95"]     # the hidden value


def _rig(obj, df):
    assert df["pass_rate"].tolist() == [r.pass_rate for r in obj.rounds]
    assert df["mean_settling_time"].tolist() == [r.mean_settling_time for r in obj.rounds]


def _commission(obj, df):
    assert repr(obj) == "CommissionResult(NOT ok: calibrate ok, box not passed, families " \
        "skipped; 1 files in out)"
    assert df["stage"].tolist() == [s.name for s in obj.stages]
    assert df["seconds"].tolist() == [1.25, 0.5, 0.0]
    assert df["status"].tolist() == ["ok", "not passed", "skipped"]


def _linearized(obj, df):
    assert df["label"].tolist() == list(obj.labels)
    assert df["order"].tolist() == [len(tf.den_coeffs) - 1 for tf in obj.transfer_functions]


def _mode(obj, df):
    assert f"max |z|={np.max(df['spectral_radius']):.4g}" in repr(obj)
    radii = [float(np.max(np.abs(np.linalg.eigvals(A)))) for A in obj.mode.matrices]
    np.testing.assert_allclose(df["spectral_radius"], radii, rtol=1e-12)
    np.testing.assert_array_equal(df["rho"], obj.member_rho)


def _dwell(obj, df):
    assert df.loc["certified", "samples"] == obj.dwell_samples
    assert df.loc["certified", "seconds"] == obj.dwell_samples / obj.sample_rate
    assert df.loc["configured", "samples"] == obj.configured_samples == 4    # 0.35 s at 10 Hz


def _rig_family(obj, df):
    force = df[df["mode"] == "force"]
    assert force["k_e"].tolist() == [m.parameters["k_e"] for m in obj.force]
    assert df[df["mode"] == "position"]["position"].tolist() == [0.0, 0.01]


def _contact(obj, df):
    assert repr(obj).startswith(f"ContactCertificate({obj.verdict()}")
    for cert in (obj.position, obj.force):
        np.testing.assert_array_equal(df[df["mode"] == cert.mode.name]["spectral_radius"],
                                      cert.spectral_radii)
    assert (df["spectral_radius"] < 1.0).all() == obj.certified


def _reproduce_table(obj, df):
    entry = obj.run.contact.scenarios["table6.1"]
    row = df[df["check"].str.startswith("Table 6.1")].iloc[0]
    assert row["thesis_ok"] == entry.targets["thesis"]["all_met"]
    assert row["ours_ok"] == entry.targets["ours"]["all_met"]
    rebounds = df[df["check"].str.startswith("stable contact")].iloc[0]
    assert rebounds["thesis_ok"] == (entry.thesis_runs["run"]["rebounds"] == 0)


def _frontier(obj, df):
    rows = df[df["structure"] != "any (limit)"]
    np.testing.assert_array_equal(rows["over_required_db"],
                                  [p.over_required_db for p in obj.points])
    limit = df[df["structure"] == "any (limit)"].iloc[0]
    assert limit["over_required_db"] == obj.limits[0].uniform_db
    for name, value in obj.limits[0].spec_db.items():
        assert limit[f"{name}_db"] == value


TABLES = {"FrontierResult": _frontier, "VerificationResult": _verification,
          "AnalysisResult": _verification,
          "SampledVerification": _verification, "DesignResult": _design,
          "SampledDesignResult": _design, "LoopShapingResult": _loop, "PlantFamily": _plants,
          "SimulationResult": _simulation, "ScenarioResult": _scenario, "SweepResult": _sweep,
          "FamilyResult": _family, "ExperimentalFamily": _family,
          "CalibrationResult": _calibration, "RigDesignResult": _rig,
          "CommissionResult": _commission, "LinearizedFamily": _linearized,
          "ModeCertificate": _mode, "DwellCertificate": _dwell, "RigFamily": _rig_family,
          "ContactCertificate": _contact, "ReproduceResult": _reproduce_table}


# -------------------------------------------------------------------------- tests
def test_every_discovered_class_is_built_and_checked(instances):
    found = discover()
    assert set(found) == set(TABLES), "a result class without a check here"
    assert set(instances) == set(found)
    for name, cls in found.items():
        assert type(instances[name]) is cls, name
    assert set(NO_PLOT) <= set(found)


@pytest.mark.parametrize("name", sorted(TABLES))
def test_repr_is_short_and_names_the_class(instances, name):
    obj = instances[name]
    text = repr(obj)
    assert len(text) <= 2048, (name, len(text))
    assert text.startswith(f"{name}("), text[:80]
    html = obj._repr_html_()
    assert html.count("<table") == 1 and name in html


@pytest.mark.parametrize("name", sorted(TABLES))
def test_to_pandas_holds_the_objects_numbers(instances, name):
    obj = instances[name]
    df = obj.to_pandas()
    assert isinstance(df, pd.DataFrame) and len(df) > 0
    TABLES[name](obj, df)


def _drawn(ax) -> int:
    return len(ax.lines) + len(ax.collections) + len(ax.patches)


@pytest.mark.parametrize("name", sorted(set(TABLES) - set(NO_PLOT)))
def test_plot_returns_the_figure_and_draws_on_the_callers_axes(instances, name):
    obj = instances[name]
    fig = obj.plot()
    assert isinstance(fig, Figure)
    panels = [a for a in fig.axes if a.get_visible()]
    assert panels and all(_drawn(a) > 0 for a in panels)
    own = Figure()
    axes = own.subplots(len(panels), 1, squeeze=False)[:, 0]
    out = obj.plot(ax=axes[0] if len(panels) == 1 else list(axes))
    assert out is own
    assert all(_drawn(a) > 0 for a in axes), [_drawn(a) for a in axes]


@pytest.mark.parametrize("name", sorted(NO_PLOT))
def test_results_without_a_figure_have_no_plot(instances, name):
    assert not hasattr(instances[name], "plot"), NO_PLOT[name]


@pytest.mark.parametrize("name", ["DesignResult", "SampledDesignResult"])
def test_nichols_into_the_callers_axes_returns_its_figure(instances, name):
    own = Figure()
    ax = own.add_subplot()
    assert instances[name].nichols(ax=ax) is own
    assert len(ax.lines) > 0
    assert isinstance(instances[name].nichols(), Figure)


def test_design_plot_wants_two_axes(instances):
    from hydroqft.errors import HydroqftError

    with pytest.raises(HydroqftError, match="2 panel"):
        instances["DesignResult"].plot(ax=Figure().add_subplot())


def test_short_repr_is_cut_at_2048_characters_and_numbers_are_short():
    from hydroqft._display import MAX_REPR_CHARS, fmt, short_repr

    long = short_repr("X", "y" * 5000)
    assert len(long) == MAX_REPR_CHARS == 2048 and long.endswith(" ...)")
    assert short_repr("X", "ok", [("a", 1.23456789), ("b", np.int64(12345))]) \
        == "X(ok; a=1.235, b=12345)"
    assert fmt(float("inf")) == "inf" and len(fmt("z" * 1000)) == 160
