#!/usr/bin/env python
"""Benchmark of the compiled virtual rig on Table 6.1's 16 s multi-step scenario.

Targets (from the project's issue), one core, after compilation:

* at least 1000x real time: 16 s of rig time in <= 16 ms of kernel time;
* at least 100x faster than the plain ``scipy.integrate.solve_ivp`` (LSODA)
  implementation of the same model and controller
  (:func:`hydroqft.sim.reference.simulate_reference`), with the two
  trajectories agreeing: position within 0.5 mm and force within 2 % of 1000 N
  (20 N) at every sample.

Also reported: cold- and warm-cache compile time (each in a fresh subprocess),
peak RSS and the peak of traced Python allocations of one run.

Usage::

    python benchmarks/bench_rig.py [--repeats N] [--quick] [--json PATH]
    python benchmarks/bench_rig.py --against REV [--rounds 3]   # kernel vs a git revision

See benchmarks/README.md for what each number means.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

# One core: fix the thread pools before numpy / numba are imported (they are
# imported lazily, inside the functions below, so this runs first).
for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
             "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

SCENARIO = "table6.1"
#: agreement tolerances, checked at every sample
POS_TOL_MM = 0.5
FORCE_TOL_N = 20.0          # 2 % of the 1000 N set-point
#: targets
RT_TARGET = 1000.0          # rig seconds per kernel second
SPEEDUP_TARGET = 100.0      # LSODA time / kernel time
LSODA_RTOL = 1e-6


# ----------------------------------------------------------------- setup
def _fallback_setup():
    """Table 6.1's scenario, built in code (used when no scenario file exists)."""
    from hydroqft import ActuatorParameters
    from hydroqft.controllers import get
    from hydroqft.sim.closed_loop import Controllers, RigSetup
    from hydroqft.sim.profiles import Segment

    p = ActuatorParameters.default().with_overrides(x_star=0.03, k_e=35e3)
    c = Controllers(position=get("G_5.20"), position_prefilter=get("F_5.21"),
                    force=get("G_4.54"), force_prefilter=get("F_4.55"))
    return RigSetup(p, 16.0, control="contact", controllers=c,
                    schedule=(Segment(0, 0.02), Segment(4, 0.04, 500.0),
                              Segment(8, None, 1000.0), Segment(12, 0.02, 0.0)),
                    name=SCENARIO)


def _differences(a, b) -> list[str]:
    """Fields (other than the name) in which two RigSetups differ."""
    from dataclasses import fields

    diff = []
    for f in fields(a):
        if f.name == "name":
            continue
        try:
            same = bool(getattr(a, f.name) == getattr(b, f.name))
        except Exception:  # e.g. array-valued fields that do not compare to a bool
            same = False
        if not same:
            diff.append(f.name)
    return diff


def build_setup():
    """(setup, source): the built-in scenario file if it loads, else the code above."""
    reference = _fallback_setup()
    try:
        from hydroqft.sim.scenario import load_scenario

        setup = load_scenario(SCENARIO).runs[0][1]
    except Exception as exc:  # any failure: use the fallback
        return reference, (f"built in bench_rig.py (load_scenario('{SCENARIO}') unavailable: "
                           f"{type(exc).__name__})")
    diff = _differences(setup, reference)
    check = ("same as the issue's definition" if not diff
             else f"DIFFERS from the issue's definition in: {', '.join(diff)}")
    return setup, f"load_scenario('{SCENARIO}').runs[0][1] ({check})"


# ----------------------------------------------------------------- helpers
def peak_rss_mib() -> float:
    """Peak resident set size of this process so far, MiB."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024   # bytes vs KiB


def _median(xs):
    return statistics.median(xs) if xs else float("nan")


def _timed(fn, *args, **kw):
    """(result, seconds) of one call with the garbage collector off (as timeit does)."""
    gc.collect()
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        start = time.perf_counter()
        out = fn(*args, **kw)
        return out, time.perf_counter() - start
    finally:
        if was_enabled:
            gc.enable()


def pin_one_core(cpu: int | None) -> int | None:
    """Pin this process (and its children) to one CPU; returns it (None if unsupported)."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[0] if cpu is None else cpu
    os.sched_setaffinity(0, {cpu})
    return cpu


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


# ----------------------------------------------------------------- compile time
def child_first_call() -> None:
    """Run in a fresh subprocess: time the first simulate() (imports excluded)."""
    t0 = time.perf_counter()
    from hydroqft.sim.closed_loop import simulate
    setup, _ = build_setup()
    import_s = time.perf_counter() - t0
    rss_before = peak_rss_mib()
    r, first = _timed(simulate, setup)
    _, second = _timed(simulate, setup)
    print(json.dumps({"import_s": import_s, "first_call_s": first,
                      "first_kernel_s": r.wall_time, "second_call_s": second,
                      "peak_rss_before_mib": rss_before, "peak_rss_mib": peak_rss_mib()}))


def run_child(cache_dir: str | None) -> dict:
    """First-call timing in a fresh interpreter; ``cache_dir`` overrides NUMBA_CACHE_DIR."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child"],
                          env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"compile-time subprocess failed (rc {proc.returncode}):\n"
                           f"{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def compile_times(repeats: int) -> dict:
    cold, warm = [], []
    for _ in range(repeats):
        tmp = tempfile.mkdtemp(prefix="hydroqft-numba-cold-")
        try:
            cold.append(run_child(tmp))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    for _ in range(repeats):
        warm.append(run_child(None))   # default cache, populated by this process's runs
    return {
        "repeats": repeats,
        "cold_first_call_s": _median([c["first_call_s"] for c in cold]),
        "cold_first_call_all_s": [c["first_call_s"] for c in cold],
        "cold_peak_rss_mib": max(c["peak_rss_mib"] for c in cold),
        "cold_rss_before_first_call_mib": max(c["peak_rss_before_mib"] for c in cold),
        "warm_first_call_s": _median([w["first_call_s"] for w in warm]),
        "warm_first_call_all_s": [w["first_call_s"] for w in warm],
        "warm_peak_rss_mib": max(w["peak_rss_mib"] for w in warm),
        "import_s": _median([c["import_s"] for c in cold + warm]),
    }


# ----------------------------------------------------- against another revision
def child_kernel(repeats: int) -> None:
    """Run in a subprocess: kernel and full-call medians of ``repeats`` runs (JSON)."""
    import hydroqft

    setup, _ = build_setup()
    _, k = time_kernel(setup, repeats)
    print(json.dumps({"kernel_median_s": k["kernel_median_s"],
                      "full_median_s": k["full_median_s"], "module": hydroqft.__file__}))


def compare_against(rev: str, rounds: int, repeats: int) -> int:
    """Single-run kernel of this tree against revision ``rev`` (``git archive`` of its
    ``src``), alternating fresh subprocesses ``rounds`` times: medians and ratios."""
    repo = Path(__file__).resolve().parent.parent
    results: dict[str, list[dict]] = {"this tree": [], rev: []}
    with tempfile.TemporaryDirectory(prefix="hydroqft-rev-") as tmp:
        archive = subprocess.run(["git", "-C", str(repo), "archive", rev, "src"],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        trees = {"this tree": str(repo / "src"), rev: str(Path(tmp) / "src")}
        for _ in range(rounds):
            for name, src in trees.items():
                env = dict(os.environ, PYTHONPATH=src)
                proc = subprocess.run([sys.executable, str(Path(__file__).resolve()),
                                       "--kernel-child", str(repeats)], env=env,
                                      capture_output=True, text=True, check=False)
                if proc.returncode != 0:
                    raise RuntimeError(f"{name}: kernel subprocess failed:\n"
                                       f"{proc.stderr[-2000:]}")
                out = json.loads(proc.stdout.strip().splitlines()[-1])
                if not out["module"].startswith(src):
                    raise RuntimeError(f"{name}: imported {out['module']}, not {src}")
                results[name].append(out)
    load = os.getloadavg()[0]
    print(f"single-run kernel, {SCENARIO}, {rounds} alternating rounds of {repeats} runs "
          f"(median of the round medians), load average {load:.2f}")
    print("| tree | kernel ms | full call ms |")
    print("|---|---:|---:|")
    med = {}
    for name, rs in results.items():
        med[name] = (_median([r["kernel_median_s"] for r in rs]),
                     _median([r["full_median_s"] for r in rs]))
        print(f"| {name} | {med[name][0] * 1e3:.2f} | {med[name][1] * 1e3:.2f} |")
    k_ratio = med[rev][0] / med["this tree"][0]
    f_ratio = med[rev][1] / med["this tree"][1]
    print(f"speed ratio ({rev} / this tree): kernel {k_ratio:.3f}x, full call {f_ratio:.3f}x")
    return 0


# ----------------------------------------------------------------- timings
def time_kernel(setup, repeats: int, warmup: int = 3):
    from hydroqft.sim.closed_loop import simulate

    first, first_s = _timed(simulate, setup)
    for _ in range(warmup):
        simulate(setup)
    kernel, full = [], []
    r = first
    for _ in range(repeats):
        r, dt = _timed(simulate, setup)
        kernel.append(r.wall_time)
        full.append(dt)
    return r, {
        "repeats": repeats,
        "warmup": warmup,
        "in_process_first_call_s": first_s,
        "kernel_median_s": _median(kernel),
        "kernel_min_s": min(kernel),
        "full_median_s": _median(full),
        "full_min_s": min(full),
        "kernel_all_s": kernel,
        "full_all_s": full,
    }


def time_baseline(setup, repeats: int):
    from dataclasses import replace

    from hydroqft.sim.reference import simulate_reference

    # warm the compiled derivatives/controller the reference calls, on a short run
    simulate_reference(replace(setup, duration=0.05), method="LSODA", rtol=LSODA_RTOL)
    loop_s, full = [], []
    ref = None
    for _ in range(repeats):
        out, dt = _timed(simulate_reference, setup, method="LSODA", rtol=LSODA_RTOL)
        if ref is None:
            ref = out
        loop_s.append(out.wall_time)
        full.append(dt)
    return ref, {
        "repeats": repeats,
        "method": "LSODA",
        "rtol": LSODA_RTOL,
        "atol": "hydroqft.sim.reference.ATOL (per state)",
        "median_s": _median(loop_s),
        "min_s": min(loop_s),
        "full_median_s": _median(full),
        "all_s": loop_s,
    }


def agreement(r, ref) -> dict:
    import numpy as np

    dx = (np.asarray(r["x"]) - np.asarray(ref["x"])) * 1e3
    df = np.asarray(r["f"]) - np.asarray(ref["f"])
    ix, jf = int(np.argmax(np.abs(dx))), int(np.argmax(np.abs(df)))
    out = {
        "samples": int(dx.size),
        "max_abs_dx_mm": float(np.max(np.abs(dx))),
        "rms_dx_mm": float(np.sqrt(np.mean(dx**2))),
        "t_max_dx_s": float(r.t[ix]),
        "max_abs_df_n": float(np.max(np.abs(df))),
        "rms_df_n": float(np.sqrt(np.mean(df**2))),
        "t_max_df_s": float(r.t[jf]),
        "mode_mismatch_samples": int(np.sum(np.asarray(r["mode"]) != np.asarray(ref["mode"]))),
        "switches_kernel": int(r.switches),
        "switches_reference": int(ref.switches),
        "pos_tol_mm": POS_TOL_MM,
        "force_tol_n": FORCE_TOL_N,
    }
    out["pass"] = bool(out["max_abs_dx_mm"] <= POS_TOL_MM and out["max_abs_df_n"] <= FORCE_TOL_N)
    return out


def traced_peak_mib(setup) -> float:
    """Peak of Python-traced allocations (numpy arrays included) during one simulate()."""
    from hydroqft.sim.closed_loop import simulate

    gc.collect()
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        simulate(setup)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2**20


# ----------------------------------------------------------------- report
def _ms(s: float) -> str:
    return f"{s * 1e3:.2f} ms"


def _s(s: float) -> str:
    return f"{s:.3f} s" if s < 10 else f"{s:.1f} s"


def _pf(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def format_table(res: dict) -> str:
    k, b, c, a, m = (res["kernel"], res["baseline"], res["compile"], res["agreement"],
                     res["memory"])
    sc = res["scenario"]
    rows = [
        ("kernel median", _ms(k["kernel_median_s"]),
         f"r.wall_time: integration loop only; {k['repeats']} runs after {k['warmup']} "
         "warm-up"),
        ("kernel min", _ms(k["kernel_min_s"]), ""),
        ("full call median", _ms(k["full_median_s"]),
         f"simulate() incl. prepare + result (min {_ms(k['full_min_s'])})"),
        ("LSODA baseline", _s(b["median_s"]),
         f"simulate_reference(LSODA, rtol={b['rtol']:g}), median of {b['repeats']}"),
        ("speed-up vs LSODA", f"{res['speedup']:.0f}x", "baseline median / kernel median"),
        ("real-time factor", f"{res['realtime_factor']:.0f}x",
         f"{sc['duration_s']:g} s / kernel median (full call: "
         f"{res['realtime_factor_full']:.0f}x)"),
        (f"target >= {RT_TARGET:.0f}x real time", _pf(res["targets"]["realtime_pass"]),
         f"kernel median <= {_ms(sc['duration_s'] / RT_TARGET)}"),
        (f"target >= {SPEEDUP_TARGET:.0f}x vs LSODA", _pf(res["targets"]["speedup_pass"]), ""),
        ("compile, cold cache", _s(c["cold_first_call_s"]),
         f"1st simulate(), fresh process, empty NUMBA_CACHE_DIR; median of {c['repeats']}"),
        ("compile, warm cache", _s(c["warm_first_call_s"]),
         f"1st simulate(), fresh process, default (warm) cache; median of {c['repeats']}"),
        ("import + build setup", _s(c["import_s"]), "fresh process; not in the compile times"),
        ("peak RSS, cold compile", f"{c['cold_peak_rss_mib']:.0f} MiB",
         f"fresh process (after import: {c['cold_rss_before_first_call_mib']:.0f} MiB)"),
        ("peak RSS, this process", f"{m['peak_rss_mib']:.0f} MiB",
         f"after kernel runs: {m['peak_rss_after_kernel_mib']:.0f} MiB; incl. baseline"),
        ("tracemalloc peak", f"{m['traced_peak_mib']:.2f} MiB", "Python/numpy allocations, "
         "one simulate()"),
        ("max |x_kernel - x_ref|", f"{a['max_abs_dx_mm']:.3f} mm",
         f"tol {POS_TOL_MM:g} mm, at t = {a['t_max_dx_s']:.3f} s; rms {a['rms_dx_mm']:.4f} mm"),
        ("max |f_kernel - f_ref|", f"{a['max_abs_df_n']:.2f} N",
         f"tol {FORCE_TOL_N:g} N, at t = {a['t_max_df_s']:.3f} s; rms {a['rms_df_n']:.3f} N"),
        ("agreement", _pf(a["pass"]),
         f"all {a['samples']} samples; switches {a['switches_kernel']}/"
         f"{a['switches_reference']}, mode differs at {a['mode_mismatch_samples']} samples"),
    ]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    env = res["environment"]
    head = [
        f"hydroqft virtual-rig benchmark: {sc['name']} ({sc['duration_s']:g} s, "
        f"{sc['control']} control, {sc['samples']} samples at {sc['sample_rate_hz']:g} Hz)",
        f"setup: {sc['source']}",
        f"{env['cpu']}; pinned CPU {env['pinned_cpu']}; NUMBA_NUM_THREADS=1; python "
        f"{env['python']}, numpy {env['numpy']}, numba {env['numba']}, scipy {env['scipy']}",
    ]
    width = max(w0 + w1 + 4 + max(len(r[2]) for r in rows), *(len(h) for h in head))
    lines = head + ["-" * width,
                    f"{'quantity':<{w0}}  {'value':>{w1}}  note", "-" * width]
    lines += [f"{n:<{w0}}  {v:>{w1}}  {note}".rstrip() for n, v, note in rows]
    lines.append("-" * width)
    return "\n".join(lines)


# ----------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=20, help="kernel runs timed (default 20)")
    ap.add_argument("--quick", action="store_true",
                    help="1 baseline run and 1 run of each compile measurement (instead of 3)")
    ap.add_argument("--compile-repeats", type=int, default=None,
                    help="fresh-process runs per compile measurement (default 3, 1 with --quick)")
    ap.add_argument("--baseline-repeats", type=int, default=None,
                    help="LSODA baseline runs (default 3, 1 with --quick)")
    ap.add_argument("--cpu", type=int, default=None,
                    help="CPU to pin to (default: the first one allowed)")
    ap.add_argument("--no-pin", action="store_true", help="do not pin to one CPU")
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    ap.add_argument("--against", metavar="REV", default=None,
                    help="only compare the single-run kernel with git revision REV "
                         "(alternating fresh processes)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds of --against")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--kernel-child", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.child:
        child_first_call()
        return 0
    if args.kernel_child is not None:
        pin_one_core(args.cpu)
        child_kernel(args.kernel_child)
        return 0
    if args.against is not None:
        return compare_against(args.against, args.rounds, args.repeats)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    n_compile = args.compile_repeats or (1 if args.quick else 3)
    n_base = args.baseline_repeats or (1 if args.quick else 3)
    cpu = None if args.no_pin else pin_one_core(args.cpu)

    import numba
    import numpy as np
    import scipy

    setup, source = build_setup()
    rss_start = peak_rss_mib()

    print(f"kernel: warm-up + {args.repeats} runs ...", file=sys.stderr, flush=True)
    r, kernel = time_kernel(setup, args.repeats)
    rss_kernel = peak_rss_mib()
    traced = traced_peak_mib(setup)

    print(f"compile: {n_compile} cold + {n_compile} warm fresh processes ...", file=sys.stderr,
          flush=True)
    comp = compile_times(n_compile)

    print(f"baseline: {n_base} LSODA run(s) ...", file=sys.stderr, flush=True)
    ref, base = time_baseline(setup, n_base)
    agree = agreement(r, ref)

    rt = setup.duration / kernel["kernel_median_s"]
    speedup = base["median_s"] / kernel["kernel_median_s"]
    res = {
        "scenario": {"name": setup.name, "source": source, "duration_s": setup.duration,
                     "control": setup.control, "samples": setup.n_samples,
                     "sample_rate_hz": setup.params.sample_rate,
                     "rhs_evaluations": r.rhs_evaluations},
        "environment": {"cpu": cpu_model(), "pinned_cpu": cpu,
                        "python": platform.python_version(), "numpy": np.__version__,
                        "numba": numba.__version__, "scipy": scipy.__version__,
                        "platform": platform.platform(),
                        "numba_num_threads": os.environ["NUMBA_NUM_THREADS"]},
        "kernel": kernel,
        "baseline": base,
        "speedup": speedup,
        "realtime_factor": rt,
        "realtime_factor_full": setup.duration / kernel["full_median_s"],
        "targets": {"realtime_target": RT_TARGET, "realtime_pass": rt >= RT_TARGET,
                    "speedup_target": SPEEDUP_TARGET, "speedup_pass": speedup >= SPEEDUP_TARGET},
        "compile": comp,
        "memory": {"peak_rss_mib": peak_rss_mib(), "peak_rss_after_setup_mib": rss_start,
                   "peak_rss_after_kernel_mib": rss_kernel, "traced_peak_mib": traced},
        "agreement": agree,
    }
    print(format_table(res))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2) + "\n")
        print(f"wrote {args.json}")
    ok = res["targets"]["realtime_pass"] and res["targets"]["speedup_pass"] and agree["pass"]
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
