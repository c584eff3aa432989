#!/usr/bin/env python
"""Benchmark of the Nelder-Mead polishes' objectives (issue 27).

The loop shaper polishes every differential-evolution result with scipy's Nelder-Mead
(``hydroqft.qft.loopshaping._search``: about 60 000 single-point calls of
``_LoopCost.cost`` per quick reproduce), the prefilter fit its five best grid points
(``hydroqft.qft.prefilter._search``: about 32 000 calls).  The single-point paths give the
same doubles as the batch / first-written formulas (``tests/test_loopshaping_cost.py``);
this script times them against those baselines, in the same run, on the real cost
objects of a small design (``tests/numba_prewarm.py::_small_design``, exact checks on):

* ``cost`` against ``cost_batch`` on one column (what ``cost`` was before issue 27),
  on the polish's last point, with and without the exact checks;
* one whole polish (``scipy.optimize.minimize``, the shaper's options) of each objective:
  the same iterates, so the ratio is the polish's;
* the prefilter polish's objective against its first-written clip-and-score;
* scipy's Nelder-Mead bookkeeping per iteration (7 parameters; the function's time
  subtracted).

Usage::

    python benchmarks/bench_polish.py [--repeats N] [--calls N]

Prints one row per item: median microseconds per call over ``--repeats`` (each the mean
of ``--calls`` calls) and the ratio baseline / new.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

NM_OPTIONS = {"xatol": 1e-7, "fatol": 1e-9, "maxiter": 3000, "adaptive": True}


def _capture():
    """The cost objects and polish results of the small design, and the prefilter
    searches' arguments."""
    import numba_prewarm

    import hydroqft.qft.loopshaping as LS
    import hydroqft.qft.prefilter as PF

    shaped, fits = [], []
    search, pf_search = LS._search, PF._search

    def spy(lc, k, x_start, de):
        out = search(lc, k, x_start, de)
        shaped.append((lc, out[0]))
        return out

    def pf_spy(*args):
        out = pf_search(*args)
        fits.append((args, out))
        return out

    LS._search, PF._search = spy, pf_spy
    try:
        numba_prewarm._small_design()
    finally:
        LS._search, PF._search = search, pf_search
    return shaped, fits


def _per_call(f, calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean time of ``calls`` calls of ``f``, us."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(calls):
            f()
        times.append((time.perf_counter() - t) / calls * 1e6)
    return statistics.median(times)


def _once(f, repeats: int) -> float:
    """Median wall time of ``repeats`` calls of ``f``, ms."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def _prefilter_rows(fits, calls, repeats):
    """(name, baseline us, new us) of the prefilter polish objective, when this tree has
    the issue-27 path."""
    import hydroqft.qft.prefilter as PF
    from hydroqft.qft import _kernels as K

    if not hasattr(PF, "_polish_score") or not fits:
        return []
    (w, lo, hi, nz, npole, nc, (clo, chi), held, _), best = fits[-1]
    nr, extra = nz + npole, 0 if held else 1
    dlo, dhi = PF.PREFILTER_DAMPING
    wide = (hi - lo) > PF.WIDE_BAND_DB
    low = np.array([clo - extra] * (nr + nc) + [dlo] * nc)
    high = np.array([chi + extra] * (nr + nc) + [dhi] * nc)
    new = PF._polish_score(w, lo, hi, wide, nz, nc, low, high)
    w_c, lo_c, hi_c = (np.ascontiguousarray(a, dtype=float) for a in (w, lo, hi))
    wide_c = np.ascontiguousarray(wide, dtype=np.bool_)

    def old(x):
        x = np.array(x, dtype=float)
        x[..., :nr + nc] = np.clip(x[..., :nr + nc], clo - extra, chi + extra)
        x[..., nr + nc:] = np.clip(x[..., nr + nc:], dlo, dhi)
        x = np.ascontiguousarray(x, dtype=float)
        return K.prefilter_score(w_c, x, nz, nc, lo_c, hi_c, wide_c, PF.CENTERING_WEIGHT)

    assert old(best) == new(best)
    kernel = _per_call(lambda: K.prefilter_score(w_c, best, nz, nc, lo_c, hi_c, wide_c,
                                                 PF.CENTERING_WEIGHT), calls, repeats)
    return [(f"prefilter objective ({w.size} frequencies; kernel alone {kernel:.1f} us)",
             _per_call(lambda: -old(best), calls, repeats),
             _per_call(lambda: -new(best), calls, repeats))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--calls", type=int, default=5000)
    args = ap.parse_args(argv)
    from scipy.optimize import minimize

    shaped, fits = _capture()
    rows = []
    for label, want in (("with exact checks", True), ("bounds only", False)):
        pick = [(lc, x) for lc, x in shaped if (lc.direct is not None) is want]
        if not pick:
            continue
        lc, x = pick[-1]

        def batch(x, lc=lc):
            return float(lc.cost_batch(np.asarray(x, dtype=float)[:, None])[0])

        assert batch(x) == lc.cost(x)
        rows.append((f"cost, {label}", _per_call(lambda b=batch, x=x: b(x), args.calls,
                                                  args.repeats),
                     _per_call(lambda lc=lc, x=x: lc.cost(x), args.calls, args.repeats)))
        start = x + 0.05
        a = minimize(batch, start, method="Nelder-Mead", options=NM_OPTIONS)
        b = minimize(lc.cost, start, method="Nelder-Mead", options=NM_OPTIONS)
        assert np.array_equal(a.x, b.x) and a.nfev == b.nfev
        rows.append((f"one polish, {label} ({b.nfev} calls), ms",
                     _once(lambda s=start, f=batch: minimize(f, s, method="Nelder-Mead",
                                                             options=NM_OPTIONS), args.repeats),
                     _once(lambda s=start, lc=lc: minimize(lc.cost, s, method="Nelder-Mead",
                                                           options=NM_OPTIONS), args.repeats)))
    rows += _prefilter_rows(fits, args.calls, args.repeats)

    def rosen(x):
        return sum(100.0 * (x[i + 1] - x[i] ** 2) ** 2 + (1 - x[i]) ** 2 for i in range(6))

    r = minimize(rosen, np.full(7, -1.2), method="Nelder-Mead", options=NM_OPTIONS)
    xs = np.full(7, -1.2)
    total = _once(lambda: minimize(rosen, xs, method="Nelder-Mead", options=NM_OPTIONS),
                  args.repeats) * 1e3
    f_us = _per_call(lambda: rosen(xs), args.calls, args.repeats)
    nm_us = (total - r.nfev * f_us) / r.nit
    print(f"{'item':64s} {'baseline':>10s} {'new':>10s} {'ratio':>7s}")
    for name, base, new in rows:
        unit = "" if name.endswith("ms") else " us"
        print(f"{name:64s} {base:9.1f}{unit:3s} {new:7.1f}{unit:3s} {base / new:6.2f}x")
    print(f"scipy Nelder-Mead bookkeeping per iteration (7 parameters, {r.nit} iterations): "
          f"{nm_us:.1f} us (Rosenbrock's function, {f_us:.1f} us a call, subtracted)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
