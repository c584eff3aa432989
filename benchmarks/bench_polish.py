#!/usr/bin/env python
"""Benchmark of the Nelder-Mead polishes' objectives (issue 27).

The loop shaper polishes every differential-evolution result with scipy's Nelder-Mead
(``hydroqft.qft.loopshaping._search``: about 60 000 single-point calls of
``_LoopCost.cost`` per quick reproduce), the prefilter fit its five best grid points
(``hydroqft.qft.prefilter._search``: about 32 000 calls).  The single-point paths give the
same doubles as the batch / first-written formulas (``tests/test_loopshaping_cost.py``);
this script times them against those baselines, in the same run, on the real cost
objects of a small design (four plants, four frequencies, three specs: the problem of
``tests/numba_prewarm.py::_small_design`` as it was for issue 27, exact checks on):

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
of ``--calls`` calls; baseline and new timed in turn) and the ratio baseline / new.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

NM_OPTIONS = {"xatol": 1e-7, "fatol": 1e-9, "maxiter": 3000, "adaptive": True}


def _capture():
    """The cost objects and polish results of the small design, and the prefilter
    searches' arguments."""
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
        _small_design()
    finally:
        LS._search, PF._search = search, pf_search
    return shaped, fits


def _small_design() -> None:
    """A four-plant QFT design over four frequencies (two rounds: the second polishes
    against exact checks)."""
    from hydroqft.lti.transfer import TransferFunction
    from hydroqft.qft import PlantFamily, RobustStability, Sensitivity, Tracking, tracking_models
    from hydroqft.qft.design import design
    from hydroqft.qft.problem import DesignProblem

    fam = PlantFamily.from_transfer_functions(
        [TransferFunction([a1], [1.0, a3 + 0.02, 0.02 * a3])
         for a1 in (2e4, 2e5) for a3 in (20.0, 45.0)])
    Tu, Tl = tracking_models(5.0, 1.0)
    specs = [RobustStability(M=1.4), Sensitivity(M=1.2), Tracking(Tu=Tu, Tl=Tl)]
    design(DesignProblem.from_parts(fam, specs, [0.1, 1, 10, 50],
                                    {"integrators": 1, "real_zeros": 2, "complex_poles": 1,
                                     "corner_range": (0.1, 1e4)}, maxiter=40))


def _per_call(f, calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean time of ``calls`` calls of ``f``, us."""
    return _pair(f, f, calls, repeats)[0]


def _pair(base, new, calls: int, repeats: int) -> tuple[float, float]:
    """Medians over ``repeats`` of the mean time of ``calls`` calls of ``base`` and of
    ``new``, us, the two timed in turn (a shared machine's load falls on both alike)."""
    times: tuple[list, list] = ([], [])
    for _ in range(repeats):
        for f, out in ((base, times[0]), (new, times[1])):
            t = time.perf_counter()
            for _ in range(calls):
                f()
            out.append((time.perf_counter() - t) / calls * 1e6)
    return statistics.median(times[0]), statistics.median(times[1])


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
             *_pair(lambda: -old(best), lambda: -new(best), calls, repeats))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--calls", type=int, default=1000)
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
        rows.append((f"cost, {label}", *_pair(lambda b=batch, x=x: b(x),
                                               lambda lc=lc, x=x: lc.cost(x), args.calls,
                                               args.repeats)))
        start = x + 0.05
        a = minimize(batch, start, method="Nelder-Mead", options=NM_OPTIONS)
        b = minimize(lc.cost, start, method="Nelder-Mead", options=NM_OPTIONS)
        assert np.array_equal(a.x, b.x) and a.nfev == b.nfev
        base_ms, new_ms = _pair(
            lambda s=start, f=batch: minimize(f, s, method="Nelder-Mead", options=NM_OPTIONS),
            lambda s=start, f=lc.cost: minimize(f, s, method="Nelder-Mead", options=NM_OPTIONS),
            1, args.repeats)
        rows.append((f"one polish, {label} ({b.nfev} calls), ms", base_ms / 1e3, new_ms / 1e3))
    rows += _prefilter_rows(fits, args.calls, args.repeats)

    def rosen(x):
        return sum(100.0 * (x[i + 1] - x[i] ** 2) ** 2 + (1 - x[i]) ** 2 for i in range(6))

    r = minimize(rosen, np.full(7, -1.2), method="Nelder-Mead", options=NM_OPTIONS)
    xs = np.full(7, -1.2)
    total = _per_call(lambda: minimize(rosen, xs, method="Nelder-Mead", options=NM_OPTIONS),
                      1, args.repeats)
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
