"""Classic QFT textbook problem: automatic design vs the published controller.

Problem (QFT Toolbox for MATLAB, Borghesani, Chait and Yaniv, Terasoft 1995/2003, Example 2,
``qftex2.m``): ``P = k a / (s (s + a))``, ``k in [1, 10]``, ``a in [1, 10]``; robust margins
``|L/(1+L)| <= 1.2`` for all ``w``; tracking ``|Tl| <= |F L/(1+L)| <= |Tu|`` for
``w <= 15`` rad/s with ``Tu = 0.6584 (s + 30)/(s^2 + 4 s + 19.752)`` and
``Tl = 120/(s^3 + 17 s^2 + 82 s + 120)``; published ``G = (3.0787e6 s^2 + 3.5365e8 s +
3.8529e8)/(s^3 + 1.5288e3 s^2 + 1.0636e6 s + 4.2810e7)``, ``F = 1/(s^2/16 + 1.4 s/4 + 1)``.

For every template density and seed the automatic design is checked by an independent numpy
verifier (brute-force closed loops of a dense 41 x 41 family on 3000 frequencies, closed-loop
poles of every member) and its high-frequency gain (peak ``|G|`` from the nominal crossover to
the upper frequency, 1000 rad/s) is compared with the published controller's.  Design time:
median of 3 runs, with a baseline (the published pair's verification) timed in the same run.

Run: ``python benchmarks/bench_qft_textbook.py`` (prints a table).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.design import Design, analyze, design
from hydroqft.qft.specs import RobustStability, Tracking
from hydroqft.qft.templates import PlantFamily

TU = TransferFunction([0.6584, 0.6584 * 30.0], [1.0, 4.0, 19.752])
TL = TransferFunction([120.0], [1.0, 17.0, 82.0, 120.0])
G_PUBLISHED = TransferFunction([3.0787e6, 3.5365e8, 3.8529e8],
                               [1.0, 1.5288e3, 1.0636e6, 4.2810e7])
F_PUBLISHED = TransferFunction([1.0], [1.0 / 16.0, 1.4 / 4.0, 1.0])
#: 7 bound frequencies (the toolbox's 6 plus 5 rad/s), rad/s
FREQUENCIES = [0.1, 0.5, 1.0, 2.0, 5.0, 15.0, 100.0]
UPPER = 1000.0
STRUCTURE = {"real_zeros": 2, "real_poles": 1, "complex_poles": 1}


def plant(k: float, a: float) -> TransferFunction:
    """``k a / (s (s + a))``."""
    return TransferFunction([k * a], [1.0, a, 0.0])


def problem(n: int = 5, dense_ratio: float = 1.25) -> Design:
    """The problem with an ``n x n`` grid template (nominal ``k = a = 1``)."""
    family = PlantFamily.from_box(plant, {"k": (1.0, 10.0), "a": (1.0, 10.0)}, n=n,
                                  nominal={"k": 1.0, "a": 1.0})
    specs = [RobustStability(M=1.2), Tracking(Tu=TU, Tl=TL, w_hi=15.0)]
    return Design.from_parts(family, specs, FREQUENCIES,
                             {**STRUCTURE, "upper_frequency": UPPER},
                             prefilter_structure="complex poles", dense_ratio=dense_ratio,
                             name="qftex2")


def independent_check(G: TransferFunction, F: TransferFunction, n: int = 41) -> dict:
    """Worst margins (dB) of the specs over a dense family and grid, plain numpy."""
    w = np.geomspace(1e-2, 1e4, 3000)
    s = 1j * w
    g = np.polyval(G.num_coeffs, s) / np.polyval(G.den_coeffs, s)
    f = np.polyval(F.num_coeffs, s) / np.polyval(F.den_coeffs, s)
    tu = np.abs(np.polyval(TU.num_coeffs, s) / np.polyval(TU.den_coeffs, s))
    tl = np.abs(np.polyval(TL.num_coeffs, s) / np.polyval(TL.den_coeffs, s))
    track = w <= 15.0
    m_stab, m_track, max_re = np.inf, np.inf, -np.inf
    for k in np.linspace(1.0, 10.0, n):
        for a in np.linspace(1.0, 10.0, n):
            L = k * a / (s * (s + a)) * g
            T = L / (1.0 + L)
            m_stab = min(m_stab, float(np.min(20 * np.log10(1.2 / np.abs(T)))))
            ft = np.abs(f * T)[track]
            m_track = min(m_track, float(np.min(20 * np.log10(np.minimum(
                tu[track] / ft, ft / tl[track])))))
            char = np.polyadd(np.polymul([1.0, a, 0.0], G.den_coeffs),
                              k * a * np.asarray(G.num_coeffs))
            max_re = max(max_re, float(np.max(np.roots(char).real)))
    return {"stability_db": m_stab, "tracking_db": m_track, "max_pole_re": max_re}


def hf_gain_db(G: TransferFunction, upper: float = UPPER) -> float:
    """Peak ``|G|`` (dB) from the nominal loop's last crossover to ``upper``."""
    w = np.geomspace(1e-2, upper, 4000)
    s = 1j * w
    g = np.abs(np.polyval(G.num_coeffs, s) / np.polyval(G.den_coeffs, s))
    L = np.abs(plant(1.0, 1.0).freqresp(w)) * g
    i = int(np.flatnonzero(L >= 1.0)[-1])
    return float(20 * np.log10(g[i:].max()))


def main() -> None:
    t0 = time.perf_counter()
    analyze(problem(5), G_PUBLISHED, F_PUBLISHED)
    t_base = time.perf_counter() - t0
    ref = independent_check(G_PUBLISHED, F_PUBLISHED)
    hf_ref = hf_gain_db(G_PUBLISHED)
    print(f"published G: hf gain {hf_ref:.2f} dB; check {ref}; verify baseline "
          f"{t_base:.2f} s")
    print(f"{'n':>3} {'seed':>4} {'ok':>5} {'stab dB':>8} {'track dB':>8} {'max Re':>8} "
          f"{'hf dB':>7} {'hf/pub':>7} {'time s':>7}  G")
    for n in (5, 9):
        for seed in (0, 1, 2):
            times = []
            for _ in range(3 if seed == 0 and n == 5 else 1):
                t0 = time.perf_counter()
                res = design(problem(n), seed=seed)
                times.append(time.perf_counter() - t0)
            chk = independent_check(res.controller, res.prefilter)
            hf = hf_gain_db(res.controller)
            print(f"{n:>3} {seed:>4} {res.ok!s:>5} {chk['stability_db']:8.3f} "
                  f"{chk['tracking_db']:8.3f} {chk['max_pole_re']:8.3f} {hf:7.2f} "
                  f"{10 ** ((hf - hf_ref) / 20):7.3f} {statistics.median(times):7.2f}  "
                  f"{res.controller}")


if __name__ == "__main__":
    main()
