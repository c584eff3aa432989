"""``hydroqft qft frontier FILE``: margins per rate and structure beside the limit."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from hydroqft.cli.common import clean, rig


def run_frontier(args: argparse.Namespace) -> int:
    """Parse the lists (one-line errors before any design), run, print or write."""
    from hydroqft import qft as qd
    from hydroqft.qft import frontier as fr

    rates = fr.parse_rates(args.rates)
    problem = qd.load_design(args.file, rig=rig(args.config))
    sts = None if not args.structures else [
        fr.parse_structure(s, problem.structure) for s in args.structures.split(",")]
    if args.relax is not None:
        fr.relaxed(problem, args.relax, 0.0)
    if not args.json:
        print(f"frontier of {problem.name}: {len(rates)} rate(s) ...", file=sys.stderr,
              flush=True)
    res = fr.frontier(problem, rates, sts, relax=args.relax, seed=args.seed)
    files: list[str] = []
    if args.out:
        from hydroqft._io import atomic_write_json, atomic_write_text

        out = Path(args.out)
        stem = f"{Path(str(args.file)).stem}_frontier"
        atomic_write_json(out / f"{stem}.json", clean(res.to_json()))
        atomic_write_text(out / f"{stem}.md", res.table() + "\n")
        files = [str(out / f"{stem}.json"), str(out / f"{stem}.md")]
        if not args.no_plot:
            from hydroqft.plotting import save_figure

            path = out / f"{stem}.png"
            save_figure(res.plot(), path)
            files.append(str(path))
    if args.json:
        print(json.dumps(clean({**res.to_json(), "files": files}), indent=2))
        return 0
    _print(res)
    for f in files:
        print(f"wrote {f}")
    return 0


def _print(res: Any) -> None:
    print(res.table())
    for m in res.limits:
        verdict = "not ruled out" if m.uniform_db >= 0 else "IMPOSSIBLE for any controller"
        if m.uniform_db < 0 and m.spread_db < min(m.pointwise_db, m.integral_db):
            verdict += (" with its poles in the closed unit disc and a stable nominal loop "
                        "(the gain-spread integral's premises, docs/qft.md)")
        print(f"limit at {m.sample_rate:g} Hz: least margin over required <= "
              f"{m.uniform_db:+.2f} dB (per frequency {m.pointwise_db:+.2f}, Bode integral "
              f"{m.integral_db:+.2f}, gain-spread integral {m.spread_db:+.2f}): keeping "
              f"every required margin is {verdict}")
    for r in res.relaxations:
        print(f"relax {r.spec} at {r.sample_rate:g} Hz: design() keeps every margin with "
              f"{r.relax_db:.2f} dB (not with {r.failed_db:.2f} dB); any controller needs "
              f">= {r.limit_db:.2f} dB ({r.designs} designs)")
    for v in res.violations:
        print(f"LIMIT CHECK FAILED: {v}")


def add_frontier_parser(qsub: Any) -> None:
    """Add ``qft frontier`` to the ``qft`` subcommands."""
    q = qsub.add_parser("frontier", help="the performance frontier: margins design() reaches "
                        "per sample rate and structure, beside the limit of any controller")
    q.add_argument("file", help="design file (TOML) or shipped name: force_nonlinear, "
                   "force_nonlinear_relaxed, position")
    q.add_argument("--rates", default="200,500,1000", help="sample rates, Hz, comma-separated "
                   "(default 200,500,1000; the file's delay is kept)")
    q.add_argument("--structures", help="controller structures, comma-separated, each "
                   "integrators/real zeros/real poles/complex pairs (e.g. 1/2/1/0) or 'file' "
                   "(default: the file's, one zero and pole fewer, one more)")
    q.add_argument("--relax", metavar="SPEC", help="also the least relaxation (dB) of this "
                   "spec (or of several, comma-separated, relaxed together) with which "
                   "design() keeps every margin at the first rate, with the first structure")
    q.add_argument("--seed", type=int, default=None, help="design()'s seed (default the "
                   "file's)")
    q.add_argument("--config", help="TOML file of actuator parameters (your rig) or a "
                   "built-in rig name")
    q.add_argument("--out", help="folder for the JSON, the Markdown table and the figure")
    q.add_argument("--no-plot", action="store_true", help="with --out: no figure")
    q.add_argument("--json", action="store_true")
