"""Run a scenario, compute its metrics, write its data, plot and metrics.

Metrics (all SI):

* every run: ``peak_control_voltage`` (max |u|, V), ``saturation_time`` (time
  with |u_cmd| >= u_max, s), ``stuck_fraction``;
* a single set-point step (force or position): ``rise_time`` (10-90 %),
  ``settling_time`` (2 %), ``overshoot_percent``, ``steady_state_error``
  (set-point minus the mean of the last 5 %), computed on the true signal (the
  measured one is quantized: one ADC count is 11 N, 1 % of a 1000 N step),
  and, with ``envelope = true``, the largest excursion above Tu / below Tl
  (``envelope_above``, ``envelope_below``, in N or m);
* a schedule of several steps: the same per step (``steps``), on the force
  when the step ends in force control and on the position otherwise;
* contact: ``contact_time`` (first touch, s), ``switch_time`` (first switch to
  force control), ``approach_velocity`` (velocity at first touch, m/s),
  ``rebounds`` (contact losses while in force control), ``switches``, and
  ``contact_events``: per switch to force control its time, velocity, the desired
  (prefiltered) velocity and whether the Filippov uniqueness condition of Sec. 6.2.2
  (approach faster than desired, xdot > xdot_d) holds;
* characterization (``voltages``): ``steady_velocity`` as [voltage, velocity]
  pairs (Fig. 2.4), the mean velocity (displacement over time) of the last quarter
  of each run, and
  ``steady_friction`` as [velocity, friction force] pairs from (2.4) (Fig. 2.5).
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hydroqft._display import html_table, short_repr
from hydroqft._io import atomic_write_csv, atomic_write_json, staged_directory
from hydroqft._safety import clean_leftovers, output_lock
from hydroqft.controllers.library import tracking_bounds
from hydroqft.controllers.modes import Mode
from hydroqft.errors import HydroqftError
from hydroqft.progress import progress_bar
from hydroqft.sim import metrics as M
from hydroqft.sim.closed_loop import RigSetup, run_cost, simulate
from hydroqft.sim.cost import MAX_RECORD_BYTES, MAX_RK4_STEPS, check_budget
from hydroqft.sim.result import SimulationResult, TrackingEnvelope
from hydroqft.sim.scenario import Scenario

__all__ = ["ScenarioResult", "run_metrics", "run_metrics_for", "run_scenario",
           "scenario_envelope", "slugify"]


#: the metrics a scenario result's ``repr`` shows per run, where the run has them, and
#: their units
_KEY_METRICS = {"settling_time": " s", "overshoot_percent": " %", "steady_state_error": "",
                "rebounds": "", "peak_control_voltage": " V"}


def _scalar(v: Any) -> bool:
    """A metric that fits one cell: a real number or bool (not a list, dict or None)."""
    return isinstance(v, (bool, int, float, np.floating, np.integer))


@dataclass(frozen=True, eq=False)
class ScenarioResult:
    """All runs of a scenario with their metrics and what their figures draw.

    Attributes
    ----------
    scenario : Scenario
        The scenario that was run.
    results : tuple of (str, SimulationResult)
        Every run with its label, in the scenario's order.
    metrics : dict
        ``{"runs": {label: run metrics}}`` (see the module docstring), plus
        ``steady_velocity`` and ``steady_friction`` for a characterization.
    wall_time : float, s
        Time taken by :func:`run_scenario`.
    envelopes : tuple of (TrackingEnvelope or None)
        Per run (same order as ``results``), the tracking envelope the scenario asks
        for (:func:`scenario_envelope`), or None.
    """

    scenario: Scenario
    results: tuple[tuple[str, SimulationResult], ...]
    metrics: dict[str, Any]
    wall_time: float
    envelopes: tuple[TrackingEnvelope | None, ...]

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """The scenario's figure (runs overlaid when there are several).

        Parameters
        ----------
        ax : matplotlib.axes.Axes or sequence of them, optional
            The axes to draw into (default: a new figure): one for a characterization
            (Fig. 2.4), one per panel of :func:`~hydroqft.plotting.rig.plot_run` for a
            single run (4, or 3 open loop), two for several runs
            (:func:`~hydroqft.plotting.rig.plot_scenario`).
        **kwargs : Any
            ``figure``: a figure to draw into instead.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from hydroqft.plotting.rig import plot_run, plot_scenario, plot_steady_velocity

        if self.scenario.voltages:
            pairs = np.array(self.metrics["steady_velocity"])
            return plot_steady_velocity(pairs[:, 0], pairs[:, 1], title=self.scenario.title,
                                        ax=ax, **kwargs)
        if len(self.results) == 1:
            label, res = self.results[0]
            return plot_run(res, envelope=self.envelopes[0], title=self.scenario.title,
                            ax=ax, **kwargs)
        return plot_scenario(self, ax=ax, **kwargs)

    def to_pandas(self) -> Any:
        """The scalar metrics of every run, one row per run.

        Returns
        -------
        pandas.DataFrame
            Indexed by run label; one column per scalar metric of :attr:`metrics`
            (SI units: s, %, V, N or m; see the module docstring), NaN where a run
            lacks it. Per-step lists and contact events stay in :attr:`metrics`; each
            run's time series is ``results[i][1].to_pandas()``.
        """
        import pandas as pd

        rows = {label: {k: v for k, v in m.items() if _scalar(v)}
                for label, m in self.metrics.get("runs", {}).items()}
        df = pd.DataFrame.from_dict(rows, orient="index")
        df.index.name = "run"
        return df

    def __repr__(self) -> str:
        sc = self.scenario
        items: list[tuple[str, Any]] = []
        controls = {label: res.setup.control for label, res in self.results}
        for label, m in self.metrics.get("runs", {}).items():
            units = {**_KEY_METRICS, "steady_state_error":
                     " m" if controls.get(label) == "position" else " N"}
            key = [f"{k} {m[k]:.4g}{units[k]}" for k in _KEY_METRICS if _scalar(m.get(k))]
            items.append((repr(label), ", ".join(key) or "no step metrics"))
        return short_repr(type(self).__name__, f"scenario {sc.name!r} ({sc.title}), "
                          f"{len(self.results)} run(s), {self.wall_time:.3g} s", items,
                          sep=": ")

    def _repr_html_(self) -> str:
        return html_table(self)

    def to_json(self) -> dict[str, Any]:
        return {"scenario": self.scenario.name, "title": self.scenario.title,
                "figure": self.scenario.figure, "metrics": self.metrics,
                "wall_time_s": self.wall_time}

    def run_file_names(self) -> list[str]:
        """The CSV file name of every run (same order as ``results``), all distinct.

        ``<scenario>.csv`` for a single run, else ``<scenario>_<slugify(label)>.csv``;
        when two labels give the same slug, every name gets the run's number
        (``<scenario>_01_<slug>.csv``, ...) so that no run overwrites another.
        """
        name = self.scenario.name
        if len(self.results) == 1:
            return [f"{name}.csv"]
        slugs = [slugify(label) for label, _ in self.results]
        if len(set(slugs)) != len(slugs):
            width = len(str(len(slugs)))
            slugs = [f"{i:0{max(2, width)}d}_{slug}" for i, slug in enumerate(slugs, 1)]
        return [f"{name}_{slug}.csv" for slug in slugs]

    def save(self, out_dir: str | Path, *, plot: bool = True) -> list[str]:
        """Write one CSV per run, ``metrics.json`` and the figure (PNG) into out_dir.

        The folder is locked while writing (:func:`hydroqft._safety.output_lock`: a
        concurrent ``save`` into it fails with a one-line error), the files are staged
        and moved into place together (on any failure nothing is left half-written), and
        a folder holding another scenario's results is refused rather than mixed.

        Parameters
        ----------
        out_dir : str or Path
            The output folder (created if needed).
        plot : bool
            Also write the figure ``<scenario>.png``.

        Returns
        -------
        list of str
            The paths written, one per file (all distinct).

        Raises
        ------
        HydroqftError
            `out_dir` holds another scenario's ``metrics.json``, or another command is
            writing into it.
        """
        out_dir = Path(out_dir)
        names = [*self.run_file_names(), "metrics.json"]
        if plot:
            names.append(f"{self.scenario.name}.png")
        if len(set(names)) != len(names):
            raise HydroqftError(f"run file names of {self.scenario.name} collide: "
                                f"{', '.join(names)}; give the runs distinct labels")
        with output_lock(out_dir, "simulate"):
            _refuse_other_scenario(out_dir, self.scenario.name)
            clean_leftovers(out_dir.parent, prefix=f".{out_dir.name}.")
            clean_leftovers(out_dir)
            with staged_directory(out_dir) as tmp:
                tmp = Path(tmp)
                for name, (_, res) in zip(names, self.results, strict=False):
                    atomic_write_csv(tmp / name, res.to_pandas())
                atomic_write_json(tmp / "metrics.json", self.to_json())
                if plot:
                    from hydroqft.plotting.rig import save_figure

                    fig = self.plot()
                    save_figure(fig, tmp / f"{self.scenario.name}.png")
            return [str(out_dir / n) for n in names if (out_dir / n).is_file()]


def _refuse_other_scenario(out_dir: Path, name: str) -> None:
    """A folder with another scenario's ``metrics.json`` is not overwritten with this one's."""
    path = out_dir / "metrics.json"
    if not path.is_file():
        return
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        old = {}
    other = old.get("scenario") if isinstance(old, dict) else None
    if other is not None and other != name:
        raise HydroqftError(f"{out_dir} holds the results of scenario {other!r}; write "
                            f"{name!r} into another folder (--out) or delete {out_dir}")


def slugify(label: str) -> str:
    """A run label as a file-name part.

    A sign just before a number is kept as a letter (``-`` or ``\u2212`` -> ``m``,
    ``+`` -> ``p``: ``"u = -0.07 V"`` -> ``"u_m0.07_V"``, ``"u = +0.07 V"`` ->
    ``"u_p0.07_V"``, ``"u = 0.07 V"`` -> ``"u_0.07_V"``); then every run of characters
    other than ASCII letters, digits and ``.`` becomes one ``_`` and leading/trailing
    ``_`` are dropped (``"k_e = 35 kN/m"`` -> ``"k_e_35_kN_m"``); ``"run"`` when nothing
    is left.

    Parameters
    ----------
    label : str
        The run label.

    Returns
    -------
    str
    """
    signed = re.sub(r"\+(?=[0-9.])", "p", re.sub(r"[-\u2212](?=[0-9.])", "m", label))
    return re.sub(r"[^A-Za-z0-9.]+", "_", signed).strip("_") or "run"


def run_scenario(scenario: Scenario, *, progress: bool = False,
                 max_steps: float = MAX_RK4_STEPS,
                 max_memory: float = MAX_RECORD_BYTES) -> ScenarioResult:
    """Simulate every run of the scenario, compute the metrics and the tracking envelopes.

    Every run's cost is estimated and checked against the budget before the first
    one starts (:mod:`hydroqft.sim.cost`).

    Parameters
    ----------
    scenario : Scenario
        The scenario (:func:`hydroqft.sim.scenario.load_scenario`).
    progress : bool
        Show the progress over the runs (when there are several): a tqdm bar on a
        terminal, a line every 10 s elsewhere (:func:`hydroqft.progress.progress_bar`).
    max_steps : float, optional
        Budget of each run in RK4 steps (default :data:`hydroqft.sim.cost.MAX_RK4_STEPS`).
    max_memory : float, optional, bytes
        Budget of each run's arrays (default :data:`hydroqft.sim.cost.MAX_RECORD_BYTES`).

    Returns
    -------
    ScenarioResult
        The runs, their metrics and envelopes (what ``.plot()`` draws).

    Raises
    ------
    hydroqft.sim.cost.BudgetError
        A run's estimated cost exceeds the budget (checked before any run starts).
    """
    start = time.perf_counter()
    results = []
    runs = scenario.runs
    budget = {"max_steps": max_steps, "max_memory": max_memory}
    for _, setup in runs:
        check_budget(run_cost(setup), setup.name, **budget)
    iterator = progress_bar(runs, desc=scenario.name, unit="run",
                            enabled=progress and len(runs) > 1, leave=False)
    for label, setup in iterator:
        results.append((label, simulate(setup, **budget)))
    envelopes = tuple(scenario_envelope(scenario, res) for _, res in results)
    per_run = {label: run_metrics(res, env)
               for (label, res), env in zip(results, envelopes, strict=True)}
    metrics: dict[str, Any] = {"runs": per_run}
    if scenario.voltages:
        metrics["steady_velocity"] = [
            [v, per_run[label]["steady_velocity"]]
            for v, (label, _) in zip(scenario.voltages, results, strict=True)]
        metrics["steady_friction"] = [
            [per_run[label]["steady_velocity"], per_run[label]["steady_friction"]]
            for label, _ in results]
    return ScenarioResult(scenario, tuple(results), metrics, time.perf_counter() - start,
                          envelopes)


def scenario_envelope(scenario: Scenario, res: SimulationResult) -> TrackingEnvelope | None:
    """The tracking envelope of a run, when its scenario asks for one.

    Parameters
    ----------
    scenario : Scenario
        The run's scenario; only ``scenario.envelope`` is read.
    res : SimulationResult
        A force or position run with a single set-point step.

    Returns
    -------
    TrackingEnvelope or None
        The thesis's T_u/T_l bounds (:func:`hydroqft.controllers.library.tracking_bounds`)
        around the step, on the run's time grid, in N (force) or m (position, offset
        by the initial position); None when the scenario does not ask for an envelope,
        the schedule has more than one step or the step sets no value of the
        controlled quantity.
    """
    setup = res.setup
    if not scenario.envelope or len(setup.schedule) != 1:
        return None
    seg = setup.schedule[0]
    amplitude = seg.force if setup.control == "force" else seg.position
    if amplitude is None:
        return None
    y0 = 0.0 if setup.control == "force" else setup.initial_position
    tu, tl = tracking_bounds()
    t = res.t
    lower, upper = M.tracking_envelope(tu, tl, t - seg.start, amplitude - y0)
    return TrackingEnvelope(t, lower + y0, upper + y0)


def run_metrics_for(scenario: Scenario, res: SimulationResult) -> dict[str, Any]:
    """Metrics of one run of ``scenario`` (see the module docstring): :func:`run_metrics`
    with the envelope the scenario asks for (:func:`scenario_envelope`)."""
    return run_metrics(res, scenario_envelope(scenario, res))


def run_metrics(res: SimulationResult, envelope: TrackingEnvelope | None = None
                ) -> dict[str, Any]:
    """Metrics of one run (see the module docstring).

    Parameters
    ----------
    res : SimulationResult
        The run.
    envelope : TrackingEnvelope, optional
        Tracking bounds of a single-step force or position run; when given, the
        largest excursions above T_u / below T_l of the true force (N) or position
        (m) are reported as ``envelope_above`` / ``envelope_below``.

    Returns
    -------
    dict
        Metric name -> value (SI; see the module docstring).
    """
    setup = res.setup
    t = res.t
    u = res["u"]
    out: dict[str, Any] = {
        "peak_control_voltage": float(np.max(np.abs(u))),
        "saturation_time": float(np.sum(np.abs(res["u_cmd"]) >= setup.params.u_max)
                                 * setup.period),
        "stuck_fraction": float(np.mean(res["stuck"])),
        "wall_time_s": res.wall_time,
    }
    if setup.control == "open_loop":
        tail = t >= 0.75 * t[-1]
        pr = setup.params
        # the mean velocity is the displacement over the window: in stick-slip the
        # samples of v alias the cycles (a slip of a few ms between samples stuck)
        t_tail, x_tail = t[tail], res["x"][tail]
        mean_v = float((x_tail[-1] - x_tail[0]) / (t_tail[-1] - t_tail[0]))
        out["steady_velocity"] = mean_v
        # spread of the sampled velocity about that mean: large when the piston
        # stick-slips instead of sliding steadily
        out["velocity_std"] = float(np.sqrt(np.mean((res["v"][tail] - mean_v) ** 2)))
        # (2.4): friction force = p_i A_i - p_o A_o + m_a g in steady free-space motion
        out["steady_friction"] = float(np.mean(res["p_i"][tail] * pr.area_blind
                                               - res["p_o"][tail] * pr.area_rod)
                                       + pr.mass * pr.gravity)
        return out
    if setup.control == "contact":
        out.update(_contact_metrics(res))
    segments = sorted(setup.schedule, key=lambda s: s.start)
    if len(segments) == 1 and setup.control in ("force", "position"):
        out.update(_step(res, segments[0], setup.duration, setup))
        if envelope is not None:
            y = res["f"] if setup.control == "force" else res["x"]
            v = M.envelope_violation(t, y, envelope.lower, envelope.upper)
            out["envelope_above"] = v["max_above"]
            out["envelope_below"] = v["max_below"]
    else:
        steps = []
        for i, seg in enumerate(segments):
            end = segments[i + 1].start if i + 1 < len(segments) else setup.duration
            steps.append({"start": seg.start, "end": end,
                          **_step(res, seg, end, setup, previous=segments[:i])})
        out["steps"] = steps
    return out


def _step(res: SimulationResult, seg: Any, end: float, setup: RigSetup,
          previous: list | None = None) -> dict[str, Any]:
    t = res.t
    inside = (t >= seg.start - 1e-12) & (t <= end + 1e-12)
    idx = np.nonzero(inside)[0]
    mode_end = res["mode"][idx[-1]]
    in_force = setup.control == "force" or (setup.control == "contact"
                                            and mode_end == Mode.FORCE)
    use_force = in_force and seg.force is not None
    if use_force:
        y, target, kind = res["f"], seg.force, "force"
    elif seg.position is not None:
        y, target, kind = res["x"], seg.position, "position"
    else:
        return {"controlled": "none"}
    y0 = float(y[idx[0]])
    out: dict[str, Any] = {"controlled": kind, "target": target,
                           "final_value": float(np.mean(y[idx[-max(2, len(idx) // 20):]]))}
    out["final_error"] = target - out["final_value"]
    if abs(target - y0) > 1e-12 and len(idx) > 3:
        m = M.step_metrics(t[idx], y[idx], target, y0=y0, t0=seg.start)
        out.update({k: (None if isinstance(v, float) and math.isnan(v) else v)
                    for k, v in m.items()})
    return out


def _contact_metrics(res: SimulationResult) -> dict[str, Any]:
    t, f, v, mode = res.t, res["f"], res["v"], res["mode"]
    touching = f > 0.0
    out: dict[str, Any] = {"switches": res.switches, "contact_time": None,
                           "approach_velocity": None, "switch_time": None, "rebounds": 0}
    if np.any(touching):
        i = int(np.argmax(touching))
        out["contact_time"] = float(t[i])
        # mean velocity over the sample period into contact (as the contact events'
        # approach velocity; an instantaneous sample can catch a stick-slip pause)
        x = res["x"]
        out["approach_velocity"] = (float((x[i] - x[i - 1]) / (t[i] - t[i - 1])) if i > 0
                                    else float(v[i]))
        in_force = mode == Mode.FORCE
        lost = (~touching[1:]) & touching[:-1] & in_force[1:]
        out["rebounds"] = int(np.sum(lost))
    if np.any(mode == Mode.FORCE):
        out["switch_time"] = float(t[int(np.argmax(mode == Mode.FORCE))])
    out["contact_events"] = _switch_events(res)
    return out


def _switch_events(res: SimulationResult) -> list[dict[str, Any]]:
    """Every switch from position to force control, with the Filippov uniqueness
    condition of Sec. 6.2.2: at the switching surface the actuator must approach faster
    than the desired (prefiltered) position moves, xdot > xdot_d (Theorem 14 applies)."""
    t, x, mode, rf = res.t, res["x"], res["mode"], res["r_filtered"]
    events = []
    for k in np.nonzero((mode[1:] == Mode.FORCE) & (mode[:-1] == Mode.POSITION))[0] + 1:
        if k < 2:
            continue
        # velocities over the last sample period before the switch (stick-slip makes the
        # instantaneous velocity at a sample instant meaningless): actual from the piston
        # travel, desired from the prefiltered position reference
        dt = t[k] - t[k - 1]
        v_sw = float((x[k] - x[k - 1]) / dt)
        v_d = float((rf[k - 1] - rf[k - 2]) / dt)
        events.append({"time": float(t[k]), "approach_velocity": v_sw,
                       "desired_velocity": v_d, "filippov_unique": bool(v_sw > v_d)})
    return events
