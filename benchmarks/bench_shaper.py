#!/usr/bin/env python
"""Benchmark of the loop shaper's server side (issue 14's speed targets).

* an edit -> updated ``L0``, margins (the same verification as ``qft analyze``) and
  closed-loop plots (``/api/evaluate``'s work, JSON encoding included): <= 50 ms for
  the 216-loop ``force_nonlinear`` family, <= 100 ms for the 648-plant ``force_linear``;
* opening a design (bounds at the design frequencies, everything static): <= 2 s;
* a rig run (fig4.20's two runs, or fig5.7 for ``position``): <= 0.3 s.

Also: the first edit after an open (for a sampled design it waits for the sampled
loop's per-design cache, built in the background while the page loads), the
step-response request (``/api/steps``), and one ``analyze()`` for scale.
Each number is the median of ``--repeats`` runs after one warm-up (numba compiled);
the first open (compilation included) is reported separately.

Usage::

    python benchmarks/bench_shaper.py [--repeats N] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from hydroqft.controllers.library import get  # noqa: E402
from hydroqft.qft.design import analyze  # noqa: E402
from hydroqft.shaper.controller import controller_from_json, controller_from_tf  # noqa: E402
from hydroqft.shaper.state import ShaperSession  # noqa: E402

CASES = (("force_nonlinear", "G_4.54", "F_4.55", "fig4.20", 0.050),
         ("force_linear", "G_4.24", "F_4.25", "fig4.20", 0.100),
         ("position", "G_5.20", "F_5.21", "fig5.7", 0.050))


def _median(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--json", help="write the table as JSON here")
    args = ap.parse_args()
    rows = []
    for name, g, f, scenario, target in CASES:
        t0 = time.perf_counter()
        s = ShaperSession(name)
        s.open_payload()
        first_open = time.perf_counter() - t0
        G = controller_from_tf(get(g)).to_json()
        F = controller_from_json(controller_from_tf(get(f)).to_json())
        opens, firsts = [], []
        for _ in range(max(3, args.repeats // 5)):
            t0 = time.perf_counter()
            s2 = ShaperSession(name)
            s2.open_payload()
            t1 = time.perf_counter()
            s2.evaluate(controller_from_json(G), F)   # waits for the sampled loop's cache
            opens.append(t1 - t0)
            firsts.append(time.perf_counter() - t1)
        open_s, first_edit_s = statistics.median(opens), statistics.median(firsts)
        k = [1.0]

        def edit(s=s, G=G, F=F, k=k):
            k[0] *= 1.01                      # every edit a new controller
            Gc = controller_from_json({**G, "gain": G["gain"] * k[0]})
            json.dumps(s.evaluate(Gc, F), allow_nan=False)

        edit_s = _median(edit, args.repeats)
        Gc = controller_from_json(G)
        steps_s = _median(lambda s=s, Gc=Gc, F=F: json.dumps(s.steps(Gc, F)), args.repeats)
        rig_s = _median(lambda s=s, Gc=Gc, F=F, sc=scenario: s.rig(Gc, F, sc), args.repeats)
        an_s = _median(lambda n=name, Gc=Gc, F=F: analyze(n, Gc.tf(), F.tf()),
                       max(3, args.repeats // 3))
        rows.append({"design": name, "plants": len(s.design.family),
                     "edit_ms": 1e3 * edit_s, "edit_target_ms": 1e3 * target,
                     "open_s": open_s, "first_open_s": first_open,
                     "first_edit_s": first_edit_s, "steps_ms": 1e3 * steps_s,
                     "rig_s": rig_s, "rig_scenario": scenario, "analyze_ms": 1e3 * an_s})
    head = (f"{'design':<16}{'plants':>7}{'edit ms':>9}{'target':>8}{'open s':>8}"
            f"{'1st open':>10}{'1st edit s':>11}{'steps ms':>10}{'rig s':>8}{'analyze ms':>12}")
    print(head)
    print("-" * len(head))
    ok = True
    for r in rows:
        print(f"{r['design']:<16}{r['plants']:>7}{r['edit_ms']:>9.1f}{r['edit_target_ms']:>8.0f}"
              f"{r['open_s']:>8.3f}{r['first_open_s']:>10.2f}{r['first_edit_s']:>11.3f}"
              f"{r['steps_ms']:>10.1f}"
              f"{r['rig_s']:>8.3f}{r['analyze_ms']:>12.1f}")
        ok &= r["edit_ms"] <= r["edit_target_ms"] and r["open_s"] <= 2.0 and r["rig_s"] <= 0.3
    print(f"medians of {args.repeats} runs; targets: edit as listed, open <= 2 s, rig <= 0.3 s:"
          f" {'met' if ok else 'NOT met'}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
