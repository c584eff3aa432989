#!/usr/bin/env python
"""Profile of ``hydroqft reproduce``: the wall time of every step and sub-stage, with
the number of rig runs each one made.

Sub-stages come from two hooks, both set in this process only (nothing in hydroqft
changes):

* the progress lines the steps already log (``Context.log``: one per family route, per
  QFT design, per scenario, per sweep, the certificate), recorded with their own
  seconds;
* timers wrapped around the engine entry points the steps reach through a module
  attribute (the families' routes, each design's refinement / verification / rig
  rounds, sweeps, worst-case searches, the rig's plant identification, the contact
  certificate).  Timers nest: a sweep inside a rig round is listed under it.

Rig runs are counted at the compiled kernels (``run_loop`` as ``simulate`` calls it,
and the batched kernels of ``hydroqft.sim.batch``), in this process and in forked
worker processes (a shared counter), and attributed to the innermost open timer.

The table (markdown) goes to ``--md`` (default ``benchmarks/reproduce_profile.md``, the
file ``docs/reproduce.md`` includes) and everything to ``--json``; ``--before`` takes
the JSON of an earlier run and adds a before/after column per stage::

    python benchmarks/bench_reproduce.py --quick                 # ~1 min
    python benchmarks/bench_reproduce.py --full --quick          # both, ~3-5 min
    python benchmarks/bench_reproduce.py --quick --before old.json
    python benchmarks/bench_reproduce.py --quick --against REV   # REV's src, alternating

The ratio column is before / now (above 1: faster now).
"""

from __future__ import annotations

import argparse
import importlib
import json
import multiprocessing
import os
import shutil
import statistics
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent

#: (module, attribute, label) of the engine entry points timed; the steps import these
#: lazily or look them up as module globals, so the wrapper is what they call
TIMED = (
    ("hydroqft.ident.equivalent", "model_based_family", "family: model-based route"),
    ("hydroqft.ident.experiment", "experimental_family", "family: experimental route"),
    ("hydroqft.studies.rig_design", "_one_round", "rig round"),
    ("hydroqft.qft.design", "design", "QFT design (refine + prefilter + verify)"),
    ("hydroqft.qft.design", "refine", "QFT refinement (templates, bounds, shaping)"),
    ("hydroqft.qft.design", "analyze", "QFT verification (analyze)"),
    ("hydroqft.studies.rig_design", "_sweep_and_search", "rig: sweep + worst case"),
    ("hydroqft.sweep", "run_sweep", "sweep"),
    ("hydroqft.sweep", "worst_case", "worst-case search"),
    ("hydroqft.studies.rig_design", "identify_plants", "rig: plant identification"),
    ("hydroqft.contact.certificate.report", "certify_contact", "contact certificate"),
)
#: the batched kernels: a call makes len(args[0]) rig runs
BATCH_KERNELS = ("run_batch_kernel", "run_batch_serial")


def _in_child() -> bool:
    """Whether this process is a ``hydroqft._safety.Background`` child (False for a
    revision without them)."""
    try:
        from hydroqft._safety import in_background
    except ImportError:
        return False
    return in_background()


class Profiler:
    """Timers, log lines and rig-run counts of one reproduce run.

    Work that reproduce runs in a forked ``Background`` child (the certificate, a
    design) is timed there: its rows go to a file per child, read back at the end, and
    its rig runs to a counter of their own (not into the parent's steps and lines)."""

    def __init__(self) -> None:
        self.runs = multiprocessing.Value("q", 0, lock=True)  # shared with forked workers
        self.child_runs = multiprocessing.Value("q", 0, lock=True)
        self.child_dir = Path(tempfile.mkdtemp(prefix="bench_reproduce_"))
        self._local_runs = 0          # a child's own count (each child has its copy)
        self.stack: list[list[Any]] = []           # [label, path, t0, runs at start]
        self.rows: list[dict[str, Any]] = []       # closed timers
        self.lines: list[dict[str, Any]] = []      # Context.log lines
        self.step = ""
        self._last_log_runs = 0
        self._undo: list[tuple[Any, str, Any]] = []

    # ------------------------------------------------------------- patching
    def _patch(self, module: str, attr: str, wrapper: Callable[[Any], Any]) -> None:
        try:
            mod = importlib.import_module(module)
        except ImportError:
            return
        orig = getattr(mod, attr, None)
        if orig is None:
            return
        self._undo.append((mod, attr, orig))
        setattr(mod, attr, wrapper(orig))

    def install(self) -> None:
        for module, attr, label in TIMED:
            self._patch(module, attr, lambda f, label=label: self._timed(f, label))
        # single runs: simulate() calls ``loop.run_loop`` through closed_loop's module
        # reference, which gets a counting proxy (compiled callers of run_loop, such as
        # the batched kernel, are not affected)
        self._patch("hydroqft.sim.closed_loop", "loop", lambda mod: _CountingLoop(
            mod, self._counted(mod.run_loop, None)))
        for attr in BATCH_KERNELS:
            self._patch("hydroqft.sim.batch", attr, lambda f: self._counted(f, 0))
        from hydroqft.reproduce import context

        orig_log = context.Context.log
        prof = self

        def log(ctx: Any, text: str, seconds: float | None = None) -> None:
            runs = prof.runs.value
            prof.lines.append({"step": ctx.step, "text": text, "seconds": seconds,
                               "rig_runs": runs - prof._last_log_runs})
            prof._last_log_runs = runs
            prof.step = ctx.step
            return orig_log(ctx, text, seconds)

        self._undo.append((context.Context, "log", orig_log))
        context.Context.log = log

    def uninstall(self) -> None:
        for obj, attr, orig in reversed(self._undo):
            setattr(obj, attr, orig)
        self._undo.clear()

    def _timed(self, f: Callable[..., Any], label: str) -> Callable[..., Any]:
        prof = self

        def wrapped(*args: Any, **kwargs: Any) -> Any:
            child = _in_child()
            count = (lambda: prof._local_runs) if child else (lambda: prof.runs.value)
            path = " > ".join([*(s[0] for s in prof.stack), label])
            prof.stack.append([label, path, time.perf_counter(), count()])
            try:
                return f(*args, **kwargs)
            finally:
                _, p, t0, r0 = prof.stack.pop()
                row = {"step": prof.step, "stage": p, "seconds": time.perf_counter() - t0,
                       "rig_runs": count() - r0}
                if child:
                    row.update(step=prof.step or "(before the steps)",
                               stage="second process > " + p)
                    with open(prof.child_dir / f"{os.getpid()}.jsonl", "a") as fh:
                        fh.write(json.dumps(row) + "\n")
                else:
                    prof.rows.append(row)

        wrapped.__wrapped__ = f
        return wrapped

    def _counted(self, f: Callable[..., Any], arg: int | None) -> Callable[..., Any]:
        prof = self

        def wrapped(*args: Any, **kwargs: Any) -> Any:
            n = 1 if arg is None else len(args[arg])
            shared = prof.runs
            if _in_child():
                shared = prof.child_runs
                prof._local_runs += n
            with shared.get_lock():
                shared.value += n
            return f(*args, **kwargs)

        wrapped.__wrapped__ = f
        return wrapped


class _CountingLoop:
    """``hydroqft.sim.loop`` with a counted ``run_loop``."""

    def __init__(self, module: Any, run_loop: Callable[..., Any]) -> None:
        self._module, self.run_loop = module, run_loop

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)


def _step_tracker(prof: Profiler) -> None:
    """Time each step and track the running one: ``reproduce`` reads the module's
    ``STEPS`` when it starts, so its steps are replaced by timed copies."""
    import dataclasses

    from hydroqft.reproduce import pipeline

    def timed(st: Any) -> Any:
        def run(ctx: Any) -> Any:
            prof.step = st.name
            t0, r0 = time.perf_counter(), prof.runs.value
            try:
                return st.run(ctx)
            finally:
                prof.rows.append({"step": st.name, "stage": "(whole step)",
                                  "seconds": time.perf_counter() - t0,
                                  "rig_runs": prof.runs.value - r0})
        return dataclasses.replace(st, run=run)

    prof._undo.append((pipeline, "STEPS", pipeline.STEPS))
    pipeline.STEPS = tuple(timed(st) for st in pipeline.STEPS)
    if hasattr(pipeline, "AHEAD_BEFORE"):     # the work started ahead, under its step
        start_ahead = pipeline.start_ahead

        def ahead(ctx: Any) -> None:
            prof.step = ctx.step
            start_ahead(ctx)

        prof._undo.append((pipeline, "start_ahead", start_ahead))
        pipeline.start_ahead = ahead


def profile_once(quick: bool) -> dict[str, Any]:
    """One reproduce run under the profiler: total, per step, per sub-stage."""
    from hydroqft.reproduce.pipeline import reproduce

    prof = Profiler()
    prof.install()
    _step_tracker(prof)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = reproduce(Path(tmp) / "out", quick=quick, progress=False)
            wall = time.perf_counter() - t0
    finally:
        prof.uninstall()
    for f in sorted(prof.child_dir.glob("*.jsonl")):
        prof.rows += [json.loads(line) for line in f.read_text().splitlines()]
    shutil.rmtree(prof.child_dir, ignore_errors=True)
    return {"quick": quick, "ok": res.ok, "wall_s": wall,
            "rig_runs": prof.runs.value + prof.child_runs.value,
            "steps": {k: v for k, v in res.timings.items()}, "timers": prof.rows,
            "lines": prof.lines}


def aggregate(run: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows (step, stage, calls, seconds, rig runs): timers summed by path, log lines
    as they are."""
    acc: dict[tuple[str, str], list[float]] = defaultdict(lambda: [0, 0.0, 0])
    order: list[tuple[str, str]] = []
    for r in run["timers"]:
        key = (r["step"], r["stage"])
        if key not in acc:
            order.append(key)
        a = acc[key]
        a[0] += 1
        a[1] += r["seconds"]
        a[2] += r["rig_runs"]
    rows = [{"step": k[0], "stage": k[1], "calls": int(acc[k][0]),
             "seconds": acc[k][1], "rig_runs": int(acc[k][2]), "kind": "timer"}
            for k in order]
    rows += [{"step": ln["step"], "stage": "log: " + ln["text"], "calls": 1,
              "seconds": ln["seconds"], "rig_runs": ln["rig_runs"], "kind": "log"}
             for ln in run["lines"]]
    step_order = list(run["steps"])
    rows.sort(key=lambda r: (step_order.index(r["step"]) if r["step"] in step_order
                             else len(step_order), r["stage"] != "(whole step)",
                             r["kind"] == "log", r["stage"]))
    return rows


def _median_runs(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The run of median wall time (its rows are one consistent run)."""
    ranked = sorted(runs, key=lambda r: r["wall_s"])
    med = dict(ranked[len(ranked) // 2])
    med["all_wall_s"] = [r["wall_s"] for r in runs]
    med["median_wall_s"] = statistics.median(med["all_wall_s"])
    return med


def _fmt(v: float | None) -> str:
    return "" if v is None else f"{v:.1f}"


def markdown(results: dict[str, dict[str, Any]], before: dict[str, Any] | None,
             load: tuple[float, float, float], before_label: str = "before") -> str:
    out = ["<!-- written by benchmarks/bench_reproduce.py; do not edit by hand -->", ""]
    out.append(f"Machine: {os.cpu_count()} cores, load average before the run "
               f"{load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min).")
    out.append("")
    for name, run in results.items():
        old = (before or {}).get(name)
        old_rows = {(r["step"], r["stage"]): r for r in aggregate(old)} if old else {}
        walls = ", ".join(f"{w:.1f}" for w in run["all_wall_s"])
        out.append(f"### `reproduce{' --quick' if run['quick'] else ''}`: "
                   f"{run['median_wall_s']:.1f} s (median of {len(run['all_wall_s'])}: "
                   f"{walls} s), {run['rig_runs']} rig runs"
                   + (f"; {before_label}: {old['median_wall_s']:.1f} s (median of "
                      f"{len(old['all_wall_s'])}), {old['rig_runs']} rig runs" if old else ""))
        out.append("")
        head = "| step | stage | calls | s | rig runs |"
        sep = "|---|---|---:|---:|---:|"
        if old:
            head += f" s {before_label} | speed-up |"
            sep += "---:|---:|"
        out += [head, sep]
        for r in aggregate(run):
            cells = [r["step"], r["stage"].replace("|", "/"), str(r["calls"]),
                     _fmt(r["seconds"]), str(r["rig_runs"])]
            if old:
                o = old_rows.get((r["step"], r["stage"]))
                os_ = None if o is None else o["seconds"]
                cells += [_fmt(os_), "" if not os_ or not r["seconds"]
                          else f"{os_ / r['seconds']:.2f}x"]
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    out.append("Stages nest (`a > b`: b inside a); a log line is the step's own progress "
               "line and the rig runs since the previous one. Rig runs are kernel calls "
               "(one per simulated run, forked workers included). `second process > ...`: "
               "work run meanwhile in a forked child (`hydroqft._safety.Background`), "
               "under the step that started it; its rig runs are in the total, not in "
               "the parent's rows.")
    return "\n".join(out) + "\n"


def _child_run(src: str, mode: str, out: Path) -> dict[str, Any]:
    """One profiled run of ``mode`` in a fresh process importing hydroqft from ``src``."""
    import subprocess
    import sys

    env = dict(os.environ, PYTHONPATH=src)
    cmd = [sys.executable, str(Path(__file__).resolve()), f"--{mode}", "--md", os.devnull,
           "--json", str(out)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if not out.exists():
        raise RuntimeError(f"profile of {src} failed (rc {proc.returncode}):\n"
                           f"{proc.stderr[-2000:]}")
    return json.loads(out.read_text())[mode]


#: compiles (or loads into numba's cache) every kernel a reproduce run uses, in a child:
#: one quick run (a warm-up of the sweeps alone left the QFT, identification and
#: certificate kernels to the first timed run, which took about 35 s against about 20 s
#: for the revision's later quick runs)
WARM_UP = ("import tempfile\n"
           "from hydroqft.reproduce.pipeline import reproduce\n"
           "with tempfile.TemporaryDirectory() as d:\n"
           "    reproduce(d + '/out', quick=True, progress=False)\n")


def against(args: argparse.Namespace) -> int:
    """This tree against revision ``args.against``, runs alternating (old first), each
    mode ``--repeats`` times; the revision's median run is the before column."""
    import subprocess
    import sys

    repo = HERE.parent
    modes = [m for m, on in (("full", args.full), ("quick", args.quick)) if on] or ["quick"]
    load = os.getloadavg()
    new: dict[str, dict[str, Any]] = {}
    old: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="hydroqft-rev-") as tmp:
        archive = subprocess.run(["git", "-C", str(repo), "archive", args.against, "src"],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        trees = {args.against: str(Path(tmp) / "src"), "this tree": str(repo / "src")}
        for src in trees.values():   # numba's cache of a fresh tree: compile before timing
            subprocess.run([sys.executable, "-c", WARM_UP], env=dict(os.environ, PYTHONPATH=src),
                           capture_output=True, check=False)
        for mode in modes:
            runs: dict[str, list[dict[str, Any]]] = {k: [] for k in trees}
            for i in range(args.repeats):
                for name, src in trees.items():
                    r = _child_run(src, mode, Path(tmp) / f"{mode}-{i}-{len(runs[name])}"
                                   f"-{name.replace(' ', '_')}.json")
                    runs[name].append(r)
                    print(f"{name} {mode} #{i + 1}: {r['wall_s']:.1f} s, {r['rig_runs']} rig "
                          f"runs", flush=True)
            old[mode] = _median_runs(runs[args.against])
            new[mode] = _median_runs(runs["this tree"])
    text = markdown(new, old, load, before_label=args.against)
    args.md.write_text(text)
    print(text)
    if args.json is not None:
        args.json.write_text(json.dumps({"load": load, "this": new, args.against: old},
                                        indent=1, default=str))
    return 0 if all(r["ok"] for r in new.values()) else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="profile reproduce --quick")
    ap.add_argument("--full", action="store_true", help="profile the full reproduce")
    ap.add_argument("--repeats", type=int, default=1, help="runs of each (median kept)")
    ap.add_argument("--md", type=Path, default=HERE / "reproduce_profile.md")
    ap.add_argument("--json", type=Path, default=None, help="also write every number")
    ap.add_argument("--before", type=Path, default=None,
                    help="JSON of an earlier run: adds before / ratio columns")
    ap.add_argument("--against", metavar="REV", default=None,
                    help="measure git revision REV's src the same way, alternating with this "
                         "tree (fresh processes), as the before columns")
    ap.add_argument("--child", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.against is not None:
        return against(args)
    modes = [m for m, on in (("full", args.full), ("quick", args.quick)) if on] or ["quick"]
    load = os.getloadavg()
    results: dict[str, dict[str, Any]] = {}
    for mode in modes:
        runs = []
        for i in range(args.repeats):
            r = profile_once(mode == "quick")
            print(f"reproduce {mode} #{i + 1}: {r['wall_s']:.1f} s, {r['rig_runs']} rig "
                  f"runs, ok={r['ok']}", flush=True)
            runs.append(r)
        results[mode] = _median_runs(runs)
    before = json.loads(args.before.read_text()) if args.before else None
    text = markdown(results, before, load)
    args.md.write_text(text)
    print(text)
    if args.json is not None:
        args.json.write_text(json.dumps({"load": load, **results}, indent=1, default=str))
    return 0 if all(r["ok"] for r in results.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
