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
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydroqft._display import fmt, html_table, short_repr
from hydroqft._io import atomic_write_csv, atomic_write_json
from hydroqft._safety import (
    check_interrupt,
    clean_leftovers,
    interrupt_in,
    output_lock,
    staged_run,
)
from hydroqft.errors import HydroqftError
from hydroqft.reproduce.config import ReproduceConfig, load_config
from hydroqft.reproduce.contact_task import ContactStep, run_contact, start_ahead
from hydroqft.reproduce.context import Context, one_line
from hydroqft.reproduce.designs import QftStep, run_qft
from hydroqft.reproduce.families import FamiliesStep, run_families
from hydroqft.reproduce.scenarios import ScenariosStep, run_scenarios
from hydroqft.reproduce.status import RunInfo, StepStatus
from hydroqft.reproduce.steps import RunSummary
from hydroqft.reproduce.verdict import headline_line

__all__ = ["STEPS", "ReproduceResult", "Step", "StepResult", "reproduce"]

#: what a step returns: its typed result (the report step returns None)
StepResult = FamiliesStep | QftStep | ScenariosStep | ContactStep | None


@dataclass(frozen=True)
class Step:
    """One step of the run: its short name (the output folder it writes, the key of its
    result in :class:`RunSummary`), its title (log and report) and the function that runs
    it on the run's :class:`~hydroqft.reproduce.context.Context`.

    Attributes
    ----------
    name : str
        ``families``, ``qft``, ``scenarios``, ``contact`` or ``report``.
    title : str
        As printed in the log and the report.
    run : callable
        ``run(ctx) -> StepResult``; it writes into ``ctx.out`` and may read what the
        earlier steps left in ``ctx``.
    """

    name: str
    title: str
    run: Callable[[Context], StepResult]


def _snapshot(ctx: Context) -> RunSummary:
    """The run so far as a :class:`RunSummary`."""
    assert ctx.info is not None
    r = ctx.results
    return RunSummary(ctx.info, tuple(ctx.steps), families=r.get("families"),
                      qft=r.get("qft"), scenarios=r.get("scenarios"),
                      contact=r.get("contact"), actuator=_actuator(ctx),
                      notes=tuple(ctx.notes))


def _actuator(ctx: Context) -> dict[str, Any] | None:
    """A config file's rig for the report: each parameter's value (SI) and the thesis
    rig's, the file's own symbols first, and each kind's box; ``None`` for the built-in
    rig."""
    if not ctx.cfg.user_rig:
        return None
    from hydroqft.params.actuator import ActuatorParameters, field_by_key

    mine, thesis = ctx.params.to_symbol_dict(), ActuatorParameters.default().to_symbol_dict()
    given = [field_by_key(k).metadata["symbol"] for k in ctx.cfg.parameters]
    rows = [{"symbol": s, "value": mine[s], "thesis": thesis[s],
             "unit": field_by_key(s).metadata["unit"], "from_file": s in given}
            for s in [*given, *(s for s in mine if s not in given)]]
    boxes = {}
    for kind in ("force", "position"):
        box = ctx.box(kind)
        boxes[kind] = {"name": box.name, "relative_ranges": {
            k: list(v) for k, v in box.relative_ranges().items()}}
    return {"source": ctx.cfg.source, "parameters": rows, "boxes": boxes,
            "controllers": ctx.cfg.controllers}


def _write_summary(ctx: Context) -> RunSummary:
    run = _snapshot(ctx)
    atomic_write_json(ctx.out / "summary.json", run.to_json())
    return run


def run_report(ctx: Context) -> None:
    """Step 5: ``summary.json``, ``thesis_vs_hydroqft.csv`` and ``report.html``."""
    import pandas as pd

    from hydroqft.reproduce.report import write_report

    ctx.steps[-1] = dataclasses.replace(ctx.steps[-1], status="ok")  # as the report shows it
    run = _write_summary(ctx)
    rows = [{**r, "thesis": str(r["thesis"]), "hydroqft": str(r["hydroqft"])}
            for r in run.thesis_vs_hydroqft()]
    atomic_write_csv(ctx.out / "thesis_vs_hydroqft.csv", pd.DataFrame(rows))
    write_report(ctx.out, run)


#: the steps, in order
STEPS: tuple[Step, ...] = (Step("families", "LTI-equivalent families", run_families),
                           Step("qft", "QFT designs", run_qft),
                           Step("scenarios", "thesis scenarios", run_scenarios),
                           Step("contact", "contact task", run_contact),
                           Step("report", "report", run_report))

#: top-level entries of ``out_dir`` that a run writes (and the next run replaces)
OWNED = (*(s.name for s in STEPS if s.name != "report"), "report.html", "summary.json",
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

    def summary_lines(self) -> list[str]:
        """The text ``hydroqft reproduce`` prints on stdout: one line per step (status and
        wall time in s), the headline verdicts, and the report written.

        Returns
        -------
        list of str
        """
        lines = [f"  {st.index}. {st.title}: {st.status}"
                 + ("" if st.seconds is None else f" ({st.seconds:.1f} s)")
                 for st in self.steps]
        lines += [f"  {headline_line(key, val)}" for key, val in self.run.headline().items()]
        if self.report is not None:
            lines.append(f"report: {self.report}")
        return lines

    def to_pandas(self) -> Any:
        """The verdict table (the report's first table), one row per check and mode.

        Returns
        -------
        pandas.DataFrame
            ``mode``, ``check``, then per controller pair (``thesis``, ``ours``) the
            cell's text and ``thesis_ok`` / ``ours_ok`` (True, False, or None where not
            computed in this run).
        """
        import pandas as pd

        from hydroqft.reproduce.report import verdict

        return pd.DataFrame([{"mode": r.mode, "check": r.check, "thesis": r.thesis.text,
                              "thesis_ok": r.thesis.ok, "ours": r.ours.text,
                              "ours_ok": r.ours.ok} for r in verdict(self.run)],
                            columns=["mode", "check", "thesis", "thesis_ok", "ours", "ours_ok"])

    def __repr__(self) -> str:
        from hydroqft.reproduce.report import verdict

        rows = verdict(self.run)
        head = ("ok" if self.ok else f"FAILED at step {self.failed_step}: {self.error}")
        items: list[tuple[str, Any]] = [("steps", "[" + ", ".join(f"{s.name} {s.status}"
                                                                  for s in self.steps) + "]")]
        for v in ("thesis", "ours"):
            cells = [getattr(r, v).ok for r in rows]
            items.append((f"verdict {v}", f"{sum(c is True for c in cells)} passed, "
                          f"{sum(c is False for c in cells)} failed of {len(cells)} checks"))
        items += [("out_dir", self.out_dir), ("wall_time", f"{fmt(self.wall_time)} s")]
        return short_repr(type(self).__name__, head, items)

    def _repr_html_(self) -> str:
        return html_table(self)

    def failure_line(self) -> str | None:
        """The one stderr line of a failed run (``None`` when every step succeeded)."""
        if self.ok:
            return None
        idx = self.run.step(self.failed_step).index
        return (f"hydroqft: error: reproduce step {idx} ({self.failed_step}) failed: "
                f"{self.error}")



def reproduce(out_dir: str | Path = "reproduce_out", *, quick: bool = False,
              config: str | Path | ReproduceConfig | None = None,
              box: str | Path | None = None, controllers: str | Path | None = None,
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
    box : str or os.PathLike, optional
        An uncertainty box (a built-in name or a box TOML) for both the force and the
        position families and sweeps, in place of the config's ``[uncertainty]``. Without
        one, a config file's rig gets the thesis tables' relative ranges about its own
        values (:meth:`ReproduceConfig.box`).
    controllers : str or os.PathLike, optional
        A controllers file (JSON, :mod:`hydroqft.controllers.file`) whose G/F the
        scenarios, sweeps and contact task run in place of hydroqft's designs (step 2
        then designs nothing and says so); refused when it states another rate than the
        rig's.
    progress : bool, optional
        Print a line per step and progress bars.

    Returns
    -------
    ReproduceResult
        The typed step results and statuses, the report written and the first failure.

    Raises
    ------
    HydroqftError
        A bad config, box or controllers file, a controllers file for another rate than
        the rig's, or ``out_dir`` exists and is not a directory.
    """
    from hydroqft._version import __version__

    start = time.perf_counter()
    cfg = config if isinstance(config, ReproduceConfig) else load_config(config)
    cfg, ctl = _with_options(cfg, box, controllers)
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
            steps = STEPS
            ctx = Context(out=stage, cfg=cfg, quick=quick, progress=progress,
                          samples=info.samples, outputs=info.outputs, maxiter=info.maxiter,
                          info=info, controller_set=ctl,
                          steps=[StepStatus(i + 1, s.name, s.title)
                                 for i, s in enumerate(steps)])
            ctx.note(cfg.notes(ctx.params))
            try:
                failed, error = _run_steps(ctx, steps)
            finally:
                for job in ctx.ahead.values():
                    job.cancel()
    report = out / "report.html"
    return ReproduceResult(out_dir=out, ok=failed is None, run=_snapshot(ctx),
                           report=report if report.exists() else None, failed_step=failed,
                           error=error, wall_time=time.perf_counter() - start)


def _with_options(cfg: ReproduceConfig, box: str | Path | None,
                  controllers: str | Path | None) -> tuple[ReproduceConfig, Any]:
    """The config with ``--box`` for both kinds and ``--controllers`` recorded, and the
    controllers file read and checked against the rig's rate (or None)."""
    from hydroqft.controllers.file import read_controllers
    from hydroqft.params.uncertainty import load_box

    if box is not None:
        b = load_box(box)
        cfg = dataclasses.replace(cfg, boxes={"force": b, "position": b})
    if controllers is None:
        return cfg, None
    ctl = read_controllers(controllers)
    ctl.check_rate(cfg.params().sample_rate, f"the rig ({Path(cfg.source).name or 'thesis'})")
    return dataclasses.replace(cfg, controllers=str(controllers)), ctl


#: the step before which the contact certificate starts in a second process (full,
#: quick): the full run's certificate (about 10 s) overlaps everything from the start; the
#: quick run's (about 3 s) waits for the designs, where the other core idles once the
#: second process's design is done, and leaves the families' figures that core
AHEAD_BEFORE = {False: "families", True: "qft"}


def _run_steps(ctx: Context, steps: tuple[Step, ...]) -> tuple[str | None, str | None]:
    """Run ``steps`` into ``ctx.out``; the first failed step and its error (or None).

    After a failure the later steps are not run, except the report."""
    failed = error = None
    for i, step in enumerate(steps):
        check_interrupt()                   # a Ctrl-C some code swallowed: stop here
        ctx.index, ctx.step = i + 1, step.name
        if failed is not None and step.name != "report":
            continue
        if step.name == AHEAD_BEFORE[ctx.quick] and any(s.name == "contact" for s in steps):
            start_ahead(ctx)
        t0 = time.perf_counter()
        try:
            result = step.run(ctx)
        except Exception as exc:
            interrupt = interrupt_in(exc)   # Ctrl-C inside compiled code: not a failure
            if interrupt is not None:
                raise interrupt from None
            check_interrupt()               # an error that a swallowed Ctrl-C caused
            st = dataclasses.replace(
                ctx.steps[i], status="failed", error=one_line(exc),
                traceback=tuple(traceback.format_exc(limit=-4).splitlines()[-8:]),
                seconds=time.perf_counter() - t0)
            ctx.steps[i] = st
            if failed is None:
                failed, error = step.name, st.error
            ctx.log(f"{step.title}: FAILED: {st.error}")
            if step.name == "report":
                break
            continue
        if result is not None:
            ctx.results[step.name] = result
        ctx.steps[i] = st = dataclasses.replace(
            ctx.steps[i], status="ok", seconds=time.perf_counter() - t0,
            skipped=tuple(getattr(result, "skipped", ())))
        ctx.log(f"{step.title}: ok", st.seconds)
        if step.name != "report":
            _write_summary(ctx)
    if failed is not None and ctx.steps[-1].status == "ok":
        _write_summary(ctx)          # the final status of every step
    if failed is None:
        _write_summary(ctx)
    return failed, error
