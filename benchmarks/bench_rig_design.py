#!/usr/bin/env python
"""Benchmark of the QFT design loop closed through the nonlinear rig (issue 12, parts 3-4).

Runs ``hydroqft reproduce`` (full by default) and reads, per mode (force: fig4.20 over
Table 4.2; position: fig5.7 over Table 5.1), our pair against the thesis's pair on the
same 400 Latin-hypercube samples of the robustness sweep:

* pass rate with the sweep's limits, worst overshoot, mean 2 % settling time, peak |u|
  (the valve limit is +-3 V);
* the global worst case (differential evolution seeded with that sweep, limit ratio):
  ours from the design loop's kept round, the thesis's computed here the same way;
* the time the closed loop added to the reproduce (the rounds beyond the first LTI
  design).

Targets: ours pass 100 % and the worst case passes; our mean settling time is at most
the thesis pair's; peak |u| within 3 V; the loop adds at most 120 s per mode. When
robustness and speed cannot both hold, the measured trade-off (pass rate against mean
settling time of every design tried) is printed.

Usage::

    nice python benchmarks/bench_rig_design.py [--quick] [--out DIR] [--json PATH]

The exit status is 0 when every target holds and 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

MODES = (("force", "fig4.20"), ("position", "fig5.7"))
U_LIMIT_V = 3.0
ADDED_LIMIT_S = 120.0


def _pair_figures(table) -> dict:
    return {"pass_rate": float(table["passed"].mean()),
            "worst_overshoot_percent": float(table["overshoot_percent"].max()),
            "mean_settling_time": float(table["settling_time"].mean()),
            "peak_u": float(table["peak_control_voltage"].abs().max())}


def _thesis_worst_case(name: str, box: str, table, workers: int) -> dict:
    from hydroqft.sim.scenario import load_scenario
    from hydroqft.sweep import LIMIT_RATIO, limit_ratios, worst_case

    sc = load_scenario(name)
    wc = worst_case(sc, box, LIMIT_RATIO, start=table.assign(
        **{LIMIT_RATIO: limit_ratios(table)}), generations=10, maxiter=100, seed=0,
        workers=workers)
    return wc.to_json()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a --quick reproduce (40 samples)")
    ap.add_argument("--out", help="reproduce output folder (default: a temporary one)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--json", help="also write every number to this JSON file")
    args = ap.parse_args(argv)

    import pandas as pd

    from hydroqft.reproduce import reproduce

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="bench_rig_design_"))
    t0 = time.perf_counter()
    res = reproduce(out, quick=args.quick, progress=True)
    total = time.perf_counter() - t0
    if not res.ok:
        print(f"reproduce failed at {res.failed_step}: {res.error}", file=sys.stderr)
        return 1
    summary = json.loads((out / "summary.json").read_text())
    rb = summary["robustness"]
    rows, ok, report = [], True, {"reproduce_seconds": total, "quick": args.quick,
                                  "timings": res.timings, "modes": {}}
    tradeoffs = {}
    for mode, name in MODES:
        entry = rb["runs"][name]
        rig = summary["qft"][mode]["rig"]
        chosen = next(r for r in rig["rounds"] if r["round"] == rig["chosen_round"])
        figs = {}
        for v in ("thesis", "ours"):
            figs[v] = _pair_figures(pd.read_csv(out / entry[v]["file"]))
        thesis_table = pd.read_csv(out / entry["thesis"]["file"])
        thesis_table["failed"] = thesis_table["failed"].astype(object).fillna("").astype(str)
        thesis_table["error"] = thesis_table["error"].astype(object).fillna("").astype(str)
        figs["thesis"]["worst_case"] = _thesis_worst_case(name, entry["box"], thesis_table,
                                                          args.workers)
        figs["ours"]["worst_case"] = chosen["worst_case"]
        added = float(rig["added_seconds"])
        targets = {
            "ours pass 100 %": figs["ours"]["pass_rate"] == 1.0,
            "ours worst case passes": bool(chosen["worst_case"]["passed"]),
            "ours mean settling <= thesis": figs["ours"]["mean_settling_time"]
            <= figs["thesis"]["mean_settling_time"],
            "peak |u| <= 3 V": figs["ours"]["peak_u"] <= U_LIMIT_V,
            "added time <= 120 s": added <= ADDED_LIMIT_S}
        ok = ok and all(targets.values())
        report["modes"][mode] = {"scenario": name, "box": entry["box"], "pairs": figs,
                                 "rounds": len(rig["rounds"]), "added_seconds": added,
                                 "targets": targets, "message": rig["message"]}
        if not (targets["ours pass 100 %"] and targets["ours mean settling <= thesis"]):
            tradeoffs[mode] = rig["tradeoff"]
        for v, label in (("thesis", "thesis G/F"), ("ours", "hydroqft G/F")):
            f = figs[v]
            wc = f["worst_case"]
            rows.append([f"{mode} ({name}, Table {entry['box']})", label,
                         f"{100 * f['pass_rate']:.1f} %", f"{f['worst_overshoot_percent']:.2f} %",
                         f"{f['mean_settling_time']:.3f} s", f"{f['peak_u']:.2f} V",
                         f"{'pass' if wc['passed'] else 'FAIL'} "
                         f"({'n/a' if wc['value'] is None else format(wc['value'], '.3f')})",
                         f"{added:.1f} s ({len(rig['rounds'])} rounds)" if v == "ours" else "-"])
    header = ["mode", "pair", "pass", "worst OS", "mean Ts 2 %", "peak |u|",
              "worst case (limit ratio)", "added by the loop"]
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    samples = rb["samples"]
    print(f"\n{samples} LHS samples per pair (seed {rb['seed']}), sweep limits; reproduce "
          f"{'--quick ' if args.quick else ''}total {total:.1f} s "
          f"(QFT step {res.timings.get('qft', math.nan):.1f} s)")
    print(" | ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    print("-+-".join("-" * w for w in widths))
    for r in rows:
        print(" | ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)))
    for mode, info in report["modes"].items():
        bad = [k for k, v in info["targets"].items() if not v]
        print(f"{mode}: {'all targets hold' if not bad else 'NOT MET: ' + ', '.join(bad)}; "
              f"{info['message']}")
    for mode, rows_t in tradeoffs.items():
        print(f"{mode}: robustness and speed do not both hold; measured trade-off (pass rate "
              "vs mean settling of every design tried):")
        for t in rows_t:
            ms = t["mean_settling_time"]
            print(f"  round {t['round']}: {100 * t['pass_rate']:.1f} %, "
                  f"{'n/a' if ms is None else f'{ms:.3f} s'}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2, default=str))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
