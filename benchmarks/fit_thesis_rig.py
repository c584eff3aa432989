#!/usr/bin/env python
"""Fit the built-in ``thesis-calibrated`` rig to the numbers the thesis publishes.

The physical default rig (``params/data/thesis_rig.toml``) sizes what the thesis does not
give (chamber volumes, discharge coefficient, bulk modulus, no leakage) from physics.  This
script moves four of those choices,

* beta  - effective bulk modulus (air, hoses: the thesis's rig is much softer than oil),
* K_p0  - servovalve null leakage (flow-pressure coefficient per port),
* C_ip  - cross-piston leakage,
* c_d   - discharge coefficient (sets the flow gain K_s with the port width w),

to match, in the least-squares sense (log ratios; the measured behaviour weighs 3x the
Table 4.1 coefficients, :data:`WEIGHTS`), the thesis's

* Table 4.1: C = 1.5e-11 m^3/Pa, K_p = 2e-12 m^3/(Pa s), K_s = 0.45 m^2/s (nominal, with
  our linearization at the default operating point, :func:`hydroqft.plant.linearized.
  coefficients`);
* Fig. 5.8: peak velocity 0.075 m/s of the prefiltered 30 mm position step (fig5.7 with
  the thesis's (5.20)/(5.21));
* Fig. 6.2c: approach velocity about 0.12 m/s at contact (fig6.2, lumped contact);
* Figs. 4.20 and 5.7: 2 % settling about 1 s of the force and position steps (an
  unsettled run counts as its whole duration).

It also computes the four model-based equivalent families (4.46), (4.53), (5.9), (5.15)
on both rigs (small: ``--family-samples`` sets x 2 outputs; the calibrated rig's over
Table 4.2 / 5.1 without the fitted parameters, held at their fitted values: Table 4.2's
own beta range, 0.5-1.5 GPa, contradicts Table 4.1's C) for the comparison, and
inverts each target alone (the value of the moved parameter that target implies
with the rest at the default), and reports the equivalent-family indicators the
linearized model gives at once: the hydraulic natural frequency squared
omega_h^2 = beta (A_i^2 / V_i0 + A_o^2 / V_o0) / m_a, which is alpha_3 of the
disturbance families (4.53) / (5.15).

Writes ``src/hydroqft/params/data/thesis_calibrated_rig.toml`` (the values with their
provenance) and ``thesis_calibrated_fit.json`` (targets, both rigs' values, implied
parameters; read by the reproduce report, which computes nothing for it).

Usage::

    python benchmarks/fit_thesis_rig.py [--max-nfev N] [--dry-run] [--family-samples N]
                                        [--families-only]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq, least_squares

from hydroqft import ActuatorParameters
from hydroqft.ident.equivalent import KINDS, THESIS_RANGES
from hydroqft.plant.linearized import coefficients
from hydroqft.sim.runner import run_scenario
from hydroqft.sim.scenario import load_scenario

DATA = Path(__file__).resolve().parents[1] / "src" / "hydroqft" / "params" / "data"
#: moved parameters: symbol -> (low, high) of the search (log scale)
FREE = {"beta": (2e6, 1.5e9), "K_p0": (1e-14, 4e-12), "C_ip": (1e-15, 1e-11),
        "c_d": (0.3, 0.75)}
#: thesis targets: key -> (value, source)
TARGETS = {
    "C": (1.5e-11, "Table 4.1 (m^3/Pa)"),
    "K_p": (2.0e-12, "Table 4.1 (m^3/(Pa s))"),
    "K_s": (0.45, "Table 4.1 (m^2/s)"),
    "peak_velocity_fig5.8": (0.075, "Fig. 5.8 (m/s)"),
    "approach_velocity_fig6.2": (0.12, "Fig. 6.2c, about (m/s)"),
    "settling_fig4.20": (1.0, "Fig. 4.20 / (4.22), about (s)"),
    "settling_fig5.7": (1.0, "Fig. 5.7 / (5.17), about (s)"),
}
#: weights of the targets: the measured behaviour (Figs. 4.20, 5.7, 5.8, 6.2) counts 3x
#: the linear-model coefficients of Table 4.1 (which the thesis computed, not measured)
WEIGHTS = {"C": 1.0, "K_p": 1.0, "K_s": 1.0, "peak_velocity_fig5.8": 3.0,
           "approach_velocity_fig6.2": 3.0, "settling_fig4.20": 3.0, "settling_fig5.7": 3.0}
#: thesis disturbance-family alpha_3 ranges: the hydraulic omega_h^2 (1/s^2)
ALPHA3 = {"(4.53)": (8.7e3, 27.2e3), "(5.15)": (5.7e3, 17.2e3)}


def omega_h2(p: ActuatorParameters) -> float:
    """Hydraulic natural frequency squared at mid-stroke, 1/s^2."""
    return p.bulk_modulus * (p.area_blind**2 / p.volume_blind
                             + p.area_rod**2 / p.volume_rod) / p.mass


def measures(p: ActuatorParameters) -> dict[str, float]:
    """The thesis's quantities on rig ``p`` (simulations of fig5.7, fig4.20, fig6.2)."""
    c = coefficients(p)
    out = {"C": c["C"], "K_p": c["K_p"], "K_s": c["K_s"]}
    for name in ("fig5.7", "fig4.20", "fig6.2"):
        sc = load_scenario(name, base=p)
        res = run_scenario(sc, progress=False)
        label, run = res.results[0]
        m = res.metrics["runs"][label]
        if name == "fig5.7":
            out["peak_velocity_fig5.8"] = float(np.max(np.abs(run["v"])))
        if name == "fig6.2":
            out["approach_velocity_fig6.2"] = float(m.get("approach_velocity") or math.nan)
        else:
            st = m.get("settling_time")
            out[f"settling_{name}"] = float(st) if st is not None and math.isfinite(st) \
                else float(run.t[-1])
    out["omega_h2"] = omega_h2(p)
    return out


def residuals(p: ActuatorParameters) -> np.ndarray:
    m = measures(p)
    return np.array([WEIGHTS[k] * math.log(max(m[k], 1e-300) / v)
                     for k, (v, _) in TARGETS.items()])


def rig(base: ActuatorParameters, z: np.ndarray) -> ActuatorParameters:
    """The rig at scaled parameters z in [0, 1] (log scale between the FREE bounds)."""
    values = {s: math.exp(math.log(lo) + float(zi) * math.log(hi / lo))
              for (s, (lo, hi)), zi in zip(FREE.items(), z, strict=True)}
    return base.with_overrides(**values)


def to_z(symbol: str, value: float) -> float:
    lo, hi = FREE[symbol]
    return (math.log(value) - math.log(lo)) / math.log(hi / lo)


def plausible(symbol: str, value: float) -> tuple[bool, str]:
    """Whether a value is physically plausible for the thesis's rig, and why."""
    if symbol == "beta":
        # free air by volume eps at supply pressure: 1/beta = (1 - eps)/beta_oil + eps/beta_air,
        # beta_oil 1.6 GPa, beta_air = 1.4 p_s (isentropic) at the default 6.9 MPa
        b_oil, b_air = 1.6e9, 1.4 * 6.894757e6
        eps = (1.0 / value - 1.0 / b_oil) / (1.0 / b_air - 1.0 / b_oil)
        if value >= 5e8:
            return True, "oil with little air and stiff lines: 0.5-1.6 GPa"
        if eps >= 1.0:
            return False, (f"{100 * value / b_oil:.2g} % of oil's, below air's own "
                           f"{b_air / 1e6:.3g} MPa at supply pressure: impossible for a fluid")
        return False, (f"{100 * value / b_oil:.2g} % of oil's: needs {100 * eps:.2g} % free air "
                       "by volume at supply pressure, or very compliant lines")
    if symbol == "c_d":
        if 0.6 <= value <= 0.75:
            return True, "sharp-edged orifice: 0.6-0.7"
        if value >= 0.4:
            return True, ("low for a sharp-edged port (0.6-0.7); possible as an effective "
                          "c_d x w (a port narrower than w = 10 mm)")
        return False, "far below any orifice's (0.6-0.7)"
    if symbol == "K_p0":
        q = value * 3.45e6 * 6e4
        if value <= 2e-12:
            return True, (f"null leakage {q:.2g} L/min per port at half supply: a servovalve's "
                          "is 0.1-1 L/min")
        return False, f"null leakage {q:.2g} L/min per port at half supply: a worn valve"
    if symbol == "C_ip":
        q = value * 1e6 * 6e4
        if value <= 1e-12:
            return True, f"{q:.2g} L/min across the piston per MPa: a tight to worn seal"
        return False, f"{q:.2g} L/min across the piston per MPa: a failing seal"
    if symbol == "volume":
        return value <= 2e-3, ("the cylinder sweeps 0.23 L; its chambers and lines hold "
                               "about 0.26 L" + ("" if value <= 2e-3 else
                                                 ": tens of litres need an accumulator"))
    raise KeyError(symbol)


def implied(base: ActuatorParameters) -> list[dict]:
    """What single thesis numbers imply (the rest at the default), with plausibility."""
    out = []

    def add(what: str, symbol: str, value: float | None, unit: str, how: str) -> None:
        ok, why = (plausible(symbol, value) if value is not None
                   else (False, "no value in the searched range reproduces it"))
        out.append({"implied_by": what, "symbol": symbol, "value": value, "unit": unit,
                    "how": how, "plausible": ok, "why": why})

    c = coefficients(base)
    add("Table 4.1 C = 1.5e-11 m^3/Pa", "beta", base.bulk_modulus * c["C"] / 1.5e-11, "Pa",
        "C = (V_i + V_o)/(2 beta) at our volumes")
    add("Table 4.1 C = 1.5e-11 m^3/Pa", "volume",
        (base.volume_blind + base.volume_rod) * 1.5e-11 / c["C"], "m^3",
        "total chamber volume at beta = 1 GPa")
    add("Table 4.1 K_p = 2e-12 m^3/(Pa s)", "K_p0", 2e-12, "m^3/(Pa s)",
        "the orifice's K_p is 0 at null: all of it is null leakage")
    add("Table 4.1 K_s = 0.45 m^2/s", "c_d", base.discharge_coefficient * 0.45 / c["K_s"],
        "1", "K_s = c_d w sqrt(2 dp / rho) at our operating point")
    w2 = omega_h2(base)
    for ref, (lo, hi) in ALPHA3.items():
        add(f"{ref} alpha_3 in [{lo:.3g}, {hi:.3g}] 1/s^2", "beta",
            base.bulk_modulus * math.sqrt(lo * hi) / w2, "Pa",
            "alpha_3 = omega_h^2 = beta (A_i^2/V_i + A_o^2/V_o)/m_a at its geometric mid")

    def peak(lb: float) -> float:
        return measures(base.with_overrides(beta=math.exp(lb)))["peak_velocity_fig5.8"] - 0.075

    try:
        b = math.exp(brentq(peak, math.log(2e6), math.log(1.5e9), xtol=0.05))
    except ValueError:
        b = None
    add("Fig. 5.8 peak velocity 0.075 m/s", "beta", b, "Pa",
        "fig5.7 with (5.20)/(5.21), beta alone moved over [2e6, 1.5e9] Pa")
    return out


def families(p: ActuatorParameters, samples: int, fixed: tuple[str, ...] = ()
             ) -> dict[str, dict[str, list[float]]]:
    """Coefficient ranges of the four model-based equivalent families on rig ``p``
    (``samples`` parameter sets x 2 outputs, seed 0), over Table 4.2 (force) or 5.1
    (position) without the parameters ``fixed`` (kept at ``p``'s values)."""
    from hydroqft.ident.equivalent import model_based_family
    from hydroqft.params.uncertainty import load_box

    out = {}
    for kind in KINDS:
        box = load_box("4.2" if kind.startswith("force") else "5.1")
        box = box.subset([s for s in box.symbols if s not in fixed])
        out[kind] = model_based_family(kind, samples=samples, outputs_per_sample=2, seed=0,
                                       params=p, box=box).ranges()
    return out


def write(base: ActuatorParameters, fitted: ActuatorParameters, info: dict) -> None:
    lines = ["# The thesis's rig, calibrated to the numbers the thesis publishes",
             "# (benchmarks/fit_thesis_rig.py; docs/calibration.md).  Built-in name:",
             "# `thesis-calibrated` (--config thesis-calibrated).  Overrides of the physical",
             "# default thesis_rig.toml; everything else is the default's.",
             "#", "# Targets (log-ratio least squares; behaviour 3x the Table 4.1 coefficients):"]
    for k, (v, src) in TARGETS.items():
        lines.append(f"#   {k:<26} thesis {v:<9.4g} default {info['default'][k]:<10.4g} "
                     f"calibrated {info['calibrated'][k]:<10.4g} {src}")
    lines += ["#", "# What single numbers imply (the rest at the default):"]
    for e in info["implied"]:
        value = "none" if e["value"] is None else f"{e['value']:.3g} {e['unit']}"
        lines.append(f"#   {e['implied_by']}: {e['symbol']} = {value} "
                     f"({'plausible' if e['plausible'] else 'NOT plausible'}: {e['why']})")
    lines += ["#", "# Plausibility of the fitted values:"]
    for s, e in info["parameters"].items():
        lines.append(f"#   {s} = {e['calibrated']:.4g}: "
                     f"{'plausible' if e['plausible'] else 'NOT plausible'}, {e['why']}")
    lines += ["", "[parameters]"]
    for s in FREE:
        value = float(fitted.to_symbol_dict()[s])
        note = (f"fitted to {', '.join(TARGETS)}; default "
                f"{base.to_symbol_dict()[s]:.4g}")
        lines.append(f'{s} = {{ value = {value!r}, source = "fitted to the thesis\'s published '
                     f'numbers (benchmarks/fit_thesis_rig.py)", note = "{note}" }}')
    (DATA / "thesis_calibrated_rig.toml").write_text("\n".join(lines) + "\n")
    (DATA / "thesis_calibrated_fit.json").write_text(json.dumps(info, indent=1) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-nfev", type=int, default=30)
    ap.add_argument("--dry-run", action="store_true", help="print, do not write")
    ap.add_argument("--family-samples", type=int, default=6, help="parameter sets of the "
                    "equivalent families computed on both rigs for the comparison")
    ap.add_argument("--families-only", action="store_true", help="keep the shipped fit; "
                    "recompute only the families of both rigs into the cache")
    args = ap.parse_args()
    t0 = time.perf_counter()
    base = ActuatorParameters.default()
    if args.families_only:
        info = json.loads((DATA / "thesis_calibrated_fit.json").read_text())
        cal = ActuatorParameters.from_toml(DATA / "thesis_calibrated_rig.toml")
        info["families"] = {"samples": args.family_samples, "outputs": 2,
                            "thesis": {k: THESIS_RANGES[k] for k in KINDS},
                            "default": families(base, args.family_samples),
                            "calibrated": families(cal, args.family_samples, tuple(FREE)),
                            "calibrated_fixed": list(FREE)}
        print(json.dumps(info["families"], indent=1))
        if not args.dry_run:
            (DATA / "thesis_calibrated_fit.json").write_text(json.dumps(info, indent=1) + "\n")
        return
    # starts: the default (leakage at the bottom of its range) and two softer rigs
    starts = [[to_z("beta", 1e9), 0.0, 0.0, to_z("c_d", 0.6)],
              [to_z("beta", 1e8), 0.5, 0.5, to_z("c_d", 0.5)],
              [to_z("beta", 1e7), 0.9, 0.5, to_z("c_d", 0.45)]]
    sol = None
    for z0 in starts:
        trial = least_squares(lambda z: residuals(rig(base, z)), np.array(z0), bounds=(0, 1),
                              diff_step=0.02, x_scale=0.1, max_nfev=args.max_nfev)
        print(f"start {np.round(z0, 3)}: cost {trial.cost:.4g}, nfev {trial.nfev}")
        if sol is None or trial.cost < sol.cost:
            sol = trial
    fitted = rig(base, sol.x)
    info = {"targets": {k: {"value": v, "source": s} for k, (v, s) in TARGETS.items()},
            "default": measures(base), "calibrated": measures(fitted),
            "parameters": {s: {"default": base.to_symbol_dict()[s],
                               "calibrated": fitted.to_symbol_dict()[s],
                               **dict(zip(("plausible", "why"),
                                          plausible(s, fitted.to_symbol_dict()[s]),
                                          strict=True))} for s in FREE},
            "alpha_3_thesis": {k: list(v) for k, v in ALPHA3.items()},
            "implied": implied(base), "cost": float(sol.cost), "nfev": int(sol.nfev),
            "families": {"samples": args.family_samples, "outputs": 2,
                         "thesis": {k: THESIS_RANGES[k] for k in KINDS},
                         "default": families(base, args.family_samples),
                         "calibrated": families(fitted, args.family_samples, tuple(FREE)),
                         "calibrated_fixed": list(FREE)},
            "wall_time_s": time.perf_counter() - t0}
    print(json.dumps(info, indent=1))
    if not args.dry_run:
        write(base, fitted, info)


if __name__ == "__main__":
    main()
