"""Classic QFT textbook problems: automatic design vs the published controller.

Both problems are the worked examples of the QFT Frequency Domain Control Design Toolbox
for MATLAB (Borghesani, Chait, Yaniv; Terasoft, 1995/2003), stated with their published
controllers in docs/qft.md:

* ``qftex2`` (Example 2, two degrees of freedom): ``P = k a/(s (s + a))``,
  ``k, a in [1, 10]``; ``|T| <= 1.2``; ``|Tl| <= |F T| <= |Tu|`` for ``w <= 15`` rad/s.
* ``qftex1`` (Example 1, main example): ``P = k/((s + a)(s + b))``, ``k in [1, 10]``,
  ``a in [1, 5]``, ``b in [20, 30]``; ``|T| <= 1.2``; output disturbance
  ``|S| <= 0.02 |(s^3 + 64 s^2 + 748 s + 2400)/(s^2 + 14.4 s + 169)|`` for ``w <= 10``;
  input disturbance ``|P S| <= 0.01`` for ``w <= 50``.

The specs are the textbook's as published, with no margin required beyond them
(``required_margin_db = 0``; the published controllers have none to spare either).  For
every template density and seed the automatic design is checked by an independent numpy
verifier (brute-force closed loops of a dense family on 3000 frequencies, 1e-2..1e4 rad/s,
and the closed-loop poles of every member) and its high-frequency gain (peak ``|G|`` from
the nominal crossover to the upper frequency, 1000 rad/s) is compared with the published
controller's (target: ratio <= 1.00 for every seed and density, each design <= 10 s; the
last table says where each problem stands).  Design time: median of 3 runs for one case
(wall clock and the process's CPU time, which a shared machine inflates less), with a
baseline (one verification of the published pair) timed in the same run.

Run: ``python benchmarks/bench_qft_textbook.py`` (prints a table).
"""

from __future__ import annotations

import itertools
import statistics
import time
from dataclasses import dataclass

import numpy as np

from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.design import Design, analyze, design
from hydroqft.qft.specs import InputDisturbance, RobustStability, Sensitivity, Tracking
from hydroqft.qft.templates import PlantFamily

UPPER = 1000.0
#: template points per axis (5x5 .. 20x20; qftex1's box has three axes) and seeds
DENSITIES = (5, 10, 15, 20)
SEEDS = (0, 1, 2)
TU = TransferFunction([0.6584, 0.6584 * 30.0], [1.0, 4.0, 19.752])
TL = TransferFunction([120.0], [1.0, 17.0, 82.0, 120.0])
W_OUT = TransferFunction([0.02, 0.02 * 64.0, 0.02 * 748.0, 0.02 * 2400.0], [1.0, 14.4, 169.0])


def _ex2_plant(k: float, a: float) -> TransferFunction:
    return TransferFunction([k * a], [1.0, a, 0.0])


def _ex1_plant(k: float, a: float, b: float) -> TransferFunction:
    return TransferFunction([k], [1.0, a + b, a * b])


@dataclass(frozen=True)
class Problem:
    """A textbook problem: plant, box, nominal, specs, published pair, structures."""

    name: str
    plant: object
    box: dict
    nominal: dict
    specs: tuple
    frequencies: tuple
    structure: dict
    prefilter_structure: str
    G: TransferFunction
    F: TransferFunction | None

    def design_problem(self, n: int, dense_ratio: float = 1.25) -> Design:
        family = PlantFamily.from_box(self.plant, self.box, n=n, nominal=self.nominal)
        return Design.from_parts(family, self.specs, list(self.frequencies),
                                 {**self.structure, "upper_frequency": UPPER},
                                 prefilter_structure=self.prefilter_structure,
                                 dense_ratio=dense_ratio, name=self.name)


QFTEX2 = Problem(
    "qftex2", _ex2_plant, {"k": (1.0, 10.0), "a": (1.0, 10.0)}, {"k": 1.0, "a": 1.0},
    (RobustStability(M=1.2, required_margin_db=0.0),
     Tracking(Tu=TU, Tl=TL, w_hi=15.0, required_margin_db=0.0)),
    (0.1, 0.5, 1.0, 2.0, 5.0, 15.0, 100.0),
    {"real_zeros": 2, "real_poles": 1, "complex_poles": 1}, "complex poles",
    TransferFunction([3.0787e6, 3.5365e8, 3.8529e8], [1.0, 1.5288e3, 1.0636e6, 4.2810e7]),
    TransferFunction([1.0], [1.0 / 16.0, 1.4 / 4.0, 1.0]))

QFTEX1 = Problem(
    "qftex1", _ex1_plant, {"k": (1.0, 10.0), "a": (1.0, 5.0), "b": (20.0, 30.0)},
    {"k": 1.0, "a": 1.0, "b": 20.0},
    (RobustStability(M=1.2, required_margin_db=0.0),
     Sensitivity(M=W_OUT, w_hi=10.0, required_margin_db=0.0),
     InputDisturbance(W=0.01, w_hi=50.0, required_margin_db=0.0)),
    (0.1, 0.5, 1.0, 2.0, 10.0, 15.0, 50.0, 100.0),
    {"real_zeros": 1, "complex_poles": 1}, "2 real poles",
    TransferFunction([379.0 / 42.0, 379.0], [1.0 / 247.0 ** 2, 1.0 / 247.0, 1.0]), None)


def _resp(tf: TransferFunction, s: np.ndarray) -> np.ndarray:
    return np.polyval(tf.num_coeffs, s) / np.polyval(tf.den_coeffs, s)


def independent_check(p: Problem, G: TransferFunction, F: TransferFunction | None,
                      n: int = 21) -> dict:
    """Worst margin (dB) of every spec over a dense family and grid, and the largest
    closed-loop pole real part, in plain numpy (no hydroqft code but the coefficients)."""
    w = np.geomspace(1e-2, 1e4, 3000)
    s = 1j * w
    g = _resp(G, s)
    f = None if F is None else _resp(F, s)
    worst: dict = {}
    max_re = -np.inf
    axes = [np.linspace(lo, hi, n) for lo, hi in p.box.values()]
    for point in itertools.product(*axes):
        P = p.plant(*point)
        pj = _resp(P, s)
        L = pj * g
        S = 1.0 / (1.0 + L)
        T = L * S
        m = {"stability": 1.2 / np.abs(T)}
        if p.name == "qftex2":
            sel = w <= 15.0
            ft = np.abs(f * T)
            m["tracking"] = np.where(sel, np.minimum(np.abs(_resp(TU, s)) / ft,
                                                     ft / np.abs(_resp(TL, s))), np.inf)
        else:
            m["output_disturbance"] = np.where(w <= 10.0, np.abs(_resp(W_OUT, s)) / np.abs(S),
                                               np.inf)
            m["input_disturbance"] = np.where(w <= 50.0, 0.01 / np.abs(pj * S), np.inf)
        for k, v in m.items():
            worst[k] = min(worst.get(k, np.inf), float(np.min(20 * np.log10(v))))
        char = np.polyadd(np.polymul(P.den_coeffs, G.den_coeffs),
                          np.polymul(P.num_coeffs, G.num_coeffs))
        max_re = max(max_re, float(np.max(np.roots(np.trim_zeros(char, "f")).real)))
    return {**worst, "max_pole_re": max_re}


def hf_gain_db(p: Problem, G: TransferFunction, upper: float = UPPER) -> float:
    """Peak ``|G|`` (dB) from the nominal loop's last crossover to ``upper``."""
    w = np.geomspace(1e-2, upper, 4000)
    g = np.abs(_resp(G, 1j * w))
    L = np.abs(_resp(p.plant(*p.nominal.values()), 1j * w)) * g
    return float(20 * np.log10(g[int(np.flatnonzero(L >= 1.0)[-1]):].max()))


def _plants(density: dict | None) -> str:
    return "-" if density is None else str(density["n_plants"])


def main() -> None:
    print("| problem | template | seed | ok | worst independent margin [dB] | max Re pole | "
          "hf gain [dB] | vs published | design [s] | design CPU [s] | baseline verify [s] | "
          "template designed / verified on | G |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    summary = []
    for p in (QFTEX2, QFTEX1):
        t0 = time.perf_counter()
        analyze(p.design_problem(5), p.G, p.F)
        t_base = time.perf_counter() - t0
        ref = independent_check(p, p.G, p.F)
        hf_ref = hf_gain_db(p, p.G)
        print(f"| {p.name} | published | - | - | "
              f"{min(v for k, v in ref.items() if k != 'max_pole_re'):.3f} | "
              f"{ref['max_pole_re']:.3f} | {hf_ref:.2f} | 1.000 | - | - | {t_base:.3f} | - | "
              f"{p.G} |")
        ratios, longest = [], 0.0
        for n, seed in itertools.product(DENSITIES, SEEDS):
            times, cpu = [], []
            for _ in range(3 if (n, seed) == (10, 0) else 1):
                t0, c0 = time.perf_counter(), time.process_time()
                res = design(p.design_problem(n), seed=seed)
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            chk = independent_check(p, res.controller, res.prefilter)
            hf = hf_gain_db(p, res.controller)
            worst = min(v for k, v in chk.items() if k != "max_pole_re")
            print(f"| {p.name} | {n}^{len(p.box)} | {seed} | {res.ok} | {worst:.3f} | "
                  f"{chk['max_pole_re']:.3f} | {hf:.2f} | {10 ** ((hf - hf_ref) / 20):.3f} | "
                  f"{statistics.median(times):.2f} | {statistics.median(cpu):.2f} | "
                  f"{t_base:.3f} | {_plants(res.adequacy['designed_on'])} / "
                  f"{_plants(res.adequacy['verified_on'])} | {res.controller} |", flush=True)
            ratios.append((10 ** ((hf - hf_ref) / 20), res.ok and worst >= -1e-3
                           and chk["max_pole_re"] < 0))
            longest = max(longest, statistics.median(times))
        summary.append((p.name, ratios, longest))
    print("\n| problem | designs | all verified | HF gain ratio min / max | spread | "
          "longest design [s] | ratio <= 1.00 | design <= 10 s |")
    print("|---|---|---|---|---|---|---|---|")
    for name, ratios, longest in summary:
        r = [x for x, _ in ratios]
        print(f"| {name} | {len(r)} | {all(ok for _, ok in ratios)} | {min(r):.3f} / "
              f"{max(r):.3f} | {max(r) / min(r):.3f} | {longest:.2f} | "
              f"{'met' if max(r) <= 1.0 else 'MISSED'} | "
              f"{'met' if longest <= 10.0 else 'MISSED'} |")


if __name__ == "__main__":
    main()
