#!/usr/bin/env python
"""Coverage study of ``hydroqft calibrate``'s 95 % intervals (issue 24).

Per draw: hidden beta, f_c, d, tau, f_s and C_l drawn log-uniformly over plausible
ranges (wider than the thesis's box: beta 0.4-1.6 GPa, f_c 8-80 N, d 150-1000 N s/m,
tau 12-60 ms, f_s 80-800 N, C_l 15-250 s/m); four logs made by the rig at the hidden
values with its sensor quantization and noise (sigma_x 10 um, sigma_f 5 N, sigma_p
20 kPa) and a converged step count (512 RK4 steps per sample), 2 s each at 200 Hz; then
the six parameters calibrated from the thesis's values with the CLI's default flags (one
start, one profile).  The record sets (``--set``):

* ``smooth`` (default): a 20 mm position step, an 800 N force step, a +-1.6 V square
  wave at 1.3 Hz and a +-3.0 V square wave at 2.6 Hz (both open-loop runs above the
  stick-slip band, at two velocities about 0.13 and 0.19 m/s);
* ``stick-slip``: the same with the +-3.0 V run replaced by a 0.5 V open-loop run in
  stick-slip (50-70 Hz, 3-4 samples per cycle), the set of the earlier studies.

Reported: the share of declared (identifiable) intervals that cover the truth with its
Clopper-Pearson 95 % interval, overall and per parameter; the share declared
identifiable per parameter; the share of draws with >= 3 parameters identifiable with
high/low <= 2; chi-square per sample at the truth per record (the fit's own model and
noise scales; 1 is the noise level) and at the estimate; wall time per calibration.

Resumable: every finished draw is one JSON line in ``--out`` and is skipped on a rerun;
``--workers`` processes run draws in parallel (each calibration single-threaded).

Usage::

    python benchmarks/bench_calibrate_coverage.py [--draws 50] [--workers 2]
                                                  [--out coverage.jsonl] [--seed 24]
                                                  [--set smooth|stick-slip]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

SYMBOLS = ("beta", "f_c", "d", "tau", "f_s", "C_l")
#: log-uniform draw ranges of the hidden values (inside the fit's default bounds)
DRAW = {"beta": (0.4e9, 1.6e9), "f_c": (8.0, 80.0), "d": (150.0, 1000.0),
        "tau": (0.012, 0.06), "f_s": (80.0, 800.0), "C_l": (15.0, 250.0)}
SENSORS = dict(sigma_f=5.0, sigma_x=1e-5, sigma_p=2e4)
LOG_SUBSTEPS = 512


def _rig():
    from hydroqft import ActuatorParameters

    return ActuatorParameters.default().with_overrides(**SENSORS)


def draw_truth(seed: int, k: int) -> dict[str, float]:
    """Hidden values of draw ``k`` (log-uniform over :data:`DRAW`)."""
    rng = np.random.default_rng([seed, k])
    return {s: float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
            for s, (lo, hi) in DRAW.items()}


#: the open-loop record of each set besides the +-1.6 V square wave: (name, u(t))
RECORD_SETS = {
    "smooth": ("fast", lambda t: 3.0 * np.sign(np.sin(2 * np.pi * 2.6 * t + 1e-9))),
    "stick-slip": ("slow", lambda t: np.where(t < 0.05, 0.0, np.where(t < 1.0, 0.5, -0.5))),
}


def make_records(truth, seed: int, record_set: str = "smooth", drive: str = "controller"
                 ) -> list:
    """The four logs of a draw, made by the rig at ``truth`` (sensors on, converged); the
    closed-loop ones log their valve input u too with ``drive = "logged_u"``."""
    from hydroqft.ident import CalibrationRecord
    from hydroqft.ident.calibration.logs import CHANNELS
    from hydroqft.ident.calibration.runs import record_setup
    from hydroqft.sim.closed_loop import simulate

    t = np.arange(401) / 200.0
    square = 1.6 * np.sign(np.sin(2 * np.pi * 1.3 * t + 1e-9))
    name4, u4 = RECORD_SETS[record_set]
    closed = ["u"] if drive == "logged_u" else []
    specs = [("x20", "position_step", ["x", *closed], {},
              dict(set_point=0.02, controller="position", drive=drive)),
             ("f800", "force_step", ["f", *closed], {},
              dict(set_point=800.0, controller="force-nonlinear", drive=drive)),
             ("square", "open_loop", ["x", "p_i", "p_o"], {"u": square},
              dict(contact="none", initial_position=-0.05)),
             (name4, "open_loop", ["x", "p_i", "p_o"], {"u": u4(t)},
              dict(contact="none", initial_position=-0.05))]
    recs = []
    for i, (name, exp, chans, sig, kw) in enumerate(specs):
        run_kw = {k: v for k, v in kw.items() if k != "drive"}   # the rig runs its loop
        stub = CalibrationRecord(name, exp, t, {**sig, **{c: 0 * t for c in chans}}, **run_kw)
        res = simulate(record_setup(stub, truth, seed=seed * 10 + i,
                                    substeps=LOG_SUBSTEPS))
        out = dict(sig)
        for c in chans:
            out[c] = np.interp(t, res.t, res[CHANNELS[c][1]])
        recs.append(CalibrationRecord(name, exp, t, out, **kw))
    return recs


def chi2_at(problem, params, substeps) -> dict[str, float]:
    """Chi-square per sample of every record with the fit's model at ``params``: its
    noise scales and its final step counts (``substeps``), raised where they are not
    converged at ``params`` as the fit raises them at its estimate."""
    from hydroqft.ident.calibration.runs import simulate_record, substeps_at

    steps = []
    for r, sig, n in zip(problem.records, problem.sigma, substeps, strict=True):
        more = substeps_at(r, params, n, sig, loop_sensors=problem.loop_sensors)
        steps.append(n if more is None else more[0])
    sims = [simulate_record(r, params, substeps=n, loop_sensors=problem.loop_sensors)
            for r, n in zip(problem.records, steps, strict=True)]
    r_all = problem.residuals_from(sims)
    out, start = {}, 0
    for rec in problem.records:
        size = len(rec.t) * len(rec.outputs)
        seg = r_all[start:start + size]
        out[rec.name] = float(seg @ seg) / size
        start += size
    return out


def one_draw(seed: int, k: int, record_set: str = "smooth", drive: str = "controller"
             ) -> dict:
    """Calibrate draw ``k``; everything the summary needs, JSON-ready."""
    from hydroqft.ident.calibration import Calibrator
    from hydroqft.ident.calibration.problem import CalibrationProblem

    hidden = draw_truth(seed, k)
    rig = _rig()
    truth = rig.with_overrides(**hidden)
    recs = make_records(truth, seed * 1000 + k, record_set, drive)
    t0 = time.perf_counter()
    cal = Calibrator(list(SYMBOLS), params=rig, profile=1, workers=1, seed=k).fit(recs)
    wall = time.perf_counter() - t0
    res = cal.result_
    scales = [(s, *res.bounds[s]) for s in SYMBOLS]
    from hydroqft.ident.calibration.space import ParameterScale

    problem = CalibrationProblem(recs, rig, [ParameterScale(*sc) for sc in scales], 1, True)
    from pages import commit

    return {"draw": k, "seed": seed, "set": record_set, "drive": drive, "commit": commit(),
            "truth": hidden, "estimates": res.estimates,
            "intervals": {s: (list(v) if v is not None else None)
                          for s, v in res.intervals.items()},
            "identifiable": res.identifiable, "verdicts": res.verdicts,
            "chi2_truth": chi2_at(problem, truth, [r.substeps for r in res.records]),
            "chi2_fit": {r.name: r.chi2_per_sample for r in res.records},
            "used": {r.name: r.used for r in res.records},
            "leverage": {r.name: dict(r.leverage) for r in res.records if r.used},
            "substeps": {r.name: r.substeps for r in res.records},
            "step_error": {r.name: r.step_error for r in res.records},
            "wall_s": wall, "evaluations": res.evaluations, "notes": list(res.notes)}


def clopper_pearson(k: int, n: int) -> tuple[float, float]:
    """Exact binomial 95 % interval of k successes in n."""
    from scipy.stats import beta

    lo = 0.0 if k == 0 else float(beta.ppf(0.025, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(0.975, k + 1, n - k))
    return lo, hi


def summarize(rows: list[dict]) -> list[str]:
    """The coverage table's lines."""
    n = len(rows)
    out: list[str] = []
    out.append(f"coverage study: {n} draws, six parameters, four records "
          f"({', '.join(rows[0]['chi2_truth'])}), default flags")
    out.append(f"{'param':>6} {'declared':>9} {'share':>6} {'cover':>6} {'rate':>6} "
          f"{'CP 95 %':>15} {'hi/lo<=2':>9}")
    tot_k = tot_n = 0
    for s in SYMBOLS:
        dec = [r for r in rows if r["intervals"][s] is not None]
        cov = sum(r["intervals"][s][0] <= r["truth"][s] <= r["intervals"][s][1] for r in dec)
        tight = sum(r["intervals"][s][1] <= 2 * r["intervals"][s][0] for r in dec)
        tot_k, tot_n = tot_k + cov, tot_n + len(dec)
        lo, hi = clopper_pearson(cov, len(dec)) if dec else (math.nan, math.nan)
        out.append(f"{s:>6} {len(dec):>9} {len(dec) / n:6.2f} {cov:>6} "
              f"{cov / max(len(dec), 1):6.2f} [{lo:.2f}, {hi:.2f}]{'':>3} {tight:>9}")
    lo, hi = clopper_pearson(tot_k, tot_n) if tot_n else (math.nan, math.nan)
    out.append(f"overall: {tot_k}/{tot_n} declared intervals cover the truth = "
          f"{tot_k / max(tot_n, 1):.2f}, Clopper-Pearson 95 % [{lo:.2f}, {hi:.2f}] "
          "(target >= 0.90)")
    three = sum(sum(r["intervals"][s] is not None
                    and r["intervals"][s][1] <= 2 * r["intervals"][s][0] for s in SYMBOLS) >= 3
                for r in rows)
    out.append(f"draws with >= 3 parameters identifiable within a factor 2: {three}/{n} = "
          f"{three / n:.2f} (target >= 0.80)")
    names = list(rows[0]["chi2_truth"])
    out.append("chi-square per sample at the truth (fit's model; target within [0.5, 2]): "
          + "; ".join(f"{m} median {statistics.median(r['chi2_truth'][m] for r in rows):.2f} "
                      f"max {max(r['chi2_truth'][m] for r in rows):.2f} in-range "
                      f"{sum(0.5 <= r['chi2_truth'][m] <= 2 for r in rows)}/{n}"
                      for m in names))
    out.append("chi-square per sample at the estimate: " + "; ".join(
        f"{m} median {statistics.median(r['chi2_fit'][m] for r in rows):.2f}" for m in names))
    out.append("step counts (median): " + ", ".join(
        f"{m} {statistics.median(r['substeps'][m] for r in rows):.0f}" for m in names))
    with_lev = [r for r in rows if "leverage" in r]
    if with_lev:
        out.append(f"which record determines which parameter ({len(with_lev)} draws): median over "
              "the draws that used the record of the standard error without it / with it "
              "(inf: only it determines the parameter), and the draws that used it")
        out.append(f"{'record':>8} {'used':>5}" + "".join(f"{s:>8}" for s in SYMBOLS))
        for m in names:
            lev = [r["leverage"][m] for r in with_lev if m in r["leverage"]]
            vals = [[math.inf if v.get(s) is None else v[s] for v in lev] for s in SYMBOLS]
            med = [statistics.median([x for x in xs if not math.isnan(x)] or [math.nan])
                   for xs in vals]
            out.append(f"{m:>8} {len(lev):>5}" + "".join(f"{v:8.3g}" for v in med))
    wall = statistics.median(r["wall_s"] for r in rows)
    out.append(f"wall time per calibration: median {wall:.1f}"
          f" s, max {max(r['wall_s'] for r in rows):.1f} s (one thread each); record "
          "simulations: median "
          f"{statistics.median(r.get('evaluations', 0) for r in rows):.0f}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=24)
    ap.add_argument("--set", default="smooth", choices=sorted(RECORD_SETS),
                    help="the records of each draw (see the module's docstring)")
    ap.add_argument("--drive", default="controller", choices=("controller", "logged_u"),
                    help="closed-loop records: simulate the loop, or replay their logged u")
    ap.add_argument("--md", default=None, help="also write the table as a Markdown page")
    ap.add_argument("--out", default="calibrate_coverage.jsonl",
                    help="JSON lines, one per finished draw (resumed from)")
    args = ap.parse_args()
    out = Path(args.out)
    done = {}
    if out.exists():
        for line in out.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                if (row["seed"] == args.seed and row.get("set", "stick-slip") == args.set
                        and row.get("drive", "controller") == args.drive):
                    done[row["draw"]] = row
    todo = [k for k in range(args.draws) if k not in done]
    print(f"{len(done)} draw(s) done in {out}, {len(todo)} to run on {args.workers} worker(s)")
    with ProcessPoolExecutor(max(args.workers, 1)) as pool, out.open("a") as fh:
        futures = {k: pool.submit(one_draw, args.seed, k, args.set, args.drive) for k in todo}
        for k, fut in futures.items():
            row = fut.result()
            done[k] = row
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            print(f"draw {k}: {sum(v is not None for v in row['intervals'].values())} "
                  f"identifiable, {row['wall_s']:.0f} s", flush=True)
    rows = [done[k] for k in sorted(done) if k < args.draws]
    lines = summarize(rows)
    print("\n".join(lines))
    if args.md:
        import datetime
        import os
        import platform

        from pages import commit

        from hydroqft._io import atomic_write_text

        commits = sorted({r.get("commit", "unknown") for r in rows})
        atomic_write_text(args.md, "\n".join([
            "<!-- generated by benchmarks/bench_calibrate_coverage.py; do not edit -->",
            f"# Calibration coverage study: set {args.set}, drive {args.drive}", "",
            f"Commit {', '.join(commits)} (the draws; page written at {commit()}), "
            f"{datetime.date.today().isoformat()}, {platform.machine()} {platform.system()}"
            f", {os.cpu_count()} cores, {args.workers} worker process(es) of one thread.", "",
            f"`python benchmarks/bench_calibrate_coverage.py --draws {args.draws} --set "
            f"{args.set} --drive {args.drive} --seed {args.seed} --out FILE --md PAGE`", "",
            "```", *lines, "```", ""]))
        print(f"wrote {args.md}")


if __name__ == "__main__":
    main()
