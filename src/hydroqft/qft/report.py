"""Figures and the side-by-side table of a QFT design problem (``qft design --out``).

:func:`compare` puts the thesis's controller/prefilter and hydroqft's automatic design
next to each other, both judged by the same dense-grid verification
(:func:`~hydroqft.qft.analysis.verify`); :func:`write_outputs` writes the JSON report
and the figures of the thesis (Nichols chart with bounds and ``L0``, Figs. 3.3/4.2/4.16/
5.3; templates; closed-loop envelopes against ``Tu``/``Tl``, Figs. 4.3/4.17/5.4; family
step responses, Fig. 4.4) for every design present, through a staged directory so a
failure leaves nothing half-written.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import family_step_responses, verify
from hydroqft.qft.bounds import compute_bounds
from hydroqft.qft.design import Design, _as_design, analyze, design

__all__ = ["compare", "comparison_rows", "verdict", "write_outputs"]

#: most plants drawn in the time-response figure (an evenly spaced subset beyond that)
MAX_PLANTS_PLOTTED = 60


def _tf(d: dict | None) -> TransferFunction | None:
    return None if d is None else TransferFunction(d["num"], d["den"])


def compare(problem: Design | str | os.PathLike, *, seed: int | None = None,
            maxiter: int | None = None) -> dict:
    """``{"design": name, "thesis": analyze(...) or None, "hydroqft": design(...),
    "table": comparison_rows(...)}`` for one design problem."""
    d = _as_design(problem)
    ours = design(d, seed=seed, maxiter=maxiter)
    thesis = analyze(d) if d.thesis_G is not None else None
    out = {"design": d.name, "thesis": thesis, "hydroqft": ours,
           "table": comparison_rows(thesis, ours)}
    # the thesis's own view: composite-bound margins of L0 at its design frequencies only
    bounds = compute_bounds(d.family, list(d.specs), d.omega)
    out["design_frequency_margins_db"] = {
        "omega": [float(w) for w in d.omega],
        **{tag: [_num(bounds.margin_db(i, v)) for i, v in
                 enumerate((d.nominal * _tf(r["controller"])).freqresp(d.omega))]
           for tag, r in (("thesis", thesis), ("hydroqft", ours)) if r is not None}}
    return out


def _num(x: float):
    """JSON-safe margin: a float, or "inf"/"-inf" (no boundary / nothing allowed)."""
    x = float(x)
    return x if np.isfinite(x) else ("inf" if x > 0 else "-inf")


def comparison_rows(thesis: dict | None, ours: dict) -> list[dict]:
    """One row per spec: worst margin (dB) and where, for the thesis pair and ours."""
    rows = []
    tmap = {s["name"]: s for s in (thesis or {}).get("specs", [])}
    for s in ours["specs"]:
        t = tmap.get(s["name"])
        rows.append({"spec": s["name"],
                     "thesis_margin_db": None if t is None else t["worst_margin_db"],
                     "thesis_frequency": None if t is None else t["worst_frequency"],
                     "thesis_satisfied": None if t is None else t["satisfied"],
                     "hydroqft_margin_db": s["worst_margin_db"],
                     "hydroqft_frequency": s["worst_frequency"],
                     "hydroqft_satisfied": s["satisfied"]})
    return rows


def format_table(result: dict) -> str:
    """Plain-text side-by-side table of :func:`compare`'s result."""
    th, ours = result["thesis"], result["hydroqft"]
    lines = [f"design problem: {result['design']}"]
    if th is not None:
        lines.append(f"  thesis   G = {th['controller']['normalized']}")
        lines.append(f"           F = {(th['prefilter'] or {}).get('normalized')}")
    lines.append(f"  hydroqft G = {ours['controller']['normalized']}")
    lines.append(f"           F = {(ours['prefilter'] or {}).get('normalized')}")
    lines.append(f"  {'spec':<20}{'thesis margin (dB)':>26}{'hydroqft margin (dB)':>28}")

    def cell(m, w, ok):
        if m is None:
            return "-"
        where = "" if w is None else f" @ {w:.3g}"
        return f"{m:+.3f}{where} {'ok' if ok else 'FAIL'}"

    for r in result["table"]:
        th_cell = cell(r["thesis_margin_db"], r["thesis_frequency"], r["thesis_satisfied"])
        our_cell = cell(r["hydroqft_margin_db"], r["hydroqft_frequency"],
                        r["hydroqft_satisfied"])
        lines.append(f"  {r['spec']:<20}{th_cell:>26}{our_cell:>28}")
    dm = result.get("design_frequency_margins_db")
    if dm:
        lines.append("  composite-bound margin of L0 at the design frequencies (dB):")
        lines.append("    w      " + " ".join(f"{w:>7g}" for w in dm["omega"]))
        for tag in ("thesis", "hydroqft"):
            if tag in dm:
                lines.append(f"    {tag:<7}" + " ".join(
                    f"{v:>7}" if isinstance(v, str) else f"{v:>7.2f}" for v in dm[tag]))
    loop = (ours.get("optimizer") or {}).get("loop") or {}
    if not verdict(ours) and loop.get("message"):
        lines.append("  " + loop["message"])
    if th is not None:
        lines.append(f"  nominal stable: thesis {th['nominal_stable']}, hydroqft "
                     f"{ours['nominal_stable']}; all specs met: thesis {verdict(th)}, "
                     f"hydroqft {verdict(ours)}")
    else:
        lines.append(f"  nominal stable: hydroqft {ours['nominal_stable']}; all specs met: "
                     f"hydroqft {verdict(ours)}")
    return "\n".join(lines)


def verdict(report: dict) -> bool:
    """Whether a verified design meets its specs: every spec satisfied *and* the nominal
    loop and every loop of the family stable (a margin computed on an unstable loop
    means nothing, so "all specs met" is never True for one).

    Parameters
    ----------
    report : dict
        An :func:`~hydroqft.qft.design.analyze` / :func:`~hydroqft.qft.design.design`
        payload (``satisfied``, ``nominal_stable``, ``family_stable``).

    Returns
    -------
    bool
        The verdict.
    """
    return bool(report["satisfied"] and report["nominal_stable"]
                and report.get("family_stable") is not False)


def _figures(d: Design, payload: dict, tag: str) -> dict:
    """Figures for one (G, F) of design problem ``d`` -> {filename: Figure}."""
    from hydroqft.plotting.qft import (
        plot_closed_loop_envelopes,
        plot_family_time_responses,
        plot_nichols,
    )

    G, F = _tf(payload["controller"]), _tf(payload["prefilter"])
    L0 = d.nominal * G
    bounds = compute_bounds(d.family, list(d.specs), d.omega)
    fig = plot_nichols(bounds, L0, title=f"{d.name}: bounds and L0 ({tag})")
    fig.axes[0].text(0.01, 0.01, f"G = {G}", transform=fig.axes[0].transAxes, fontsize=6,
                     va="bottom")
    figs = {f"{tag}_nichols.png": fig}
    res = verify(d.family, G, F, d.specs, check_stability=False)
    if d.tracking is not None:
        figs[f"{tag}_closed_loop.png"] = plot_closed_loop_envelopes(
            res, title=f"{d.name}: |F T| of the family against Tu, Tl ({tag})")
    tfs = d.family.transfer_functions
    if tfs is not None:
        idx = np.unique(np.linspace(0, len(tfs) - 1, min(len(tfs), MAX_PLANTS_PLOTTED))
                        .astype(int))
        p2 = None
        for s in d.specs:
            if s.kind == "input_disturbance" and s.disturbance_plant is not None:
                p2_all = s.disturbance_plant.transfer_functions
                p2 = [p2_all[i] for i in idx]
        t = np.linspace(0.0, 3.0, 601)
        resp = family_step_responses([tfs[i] for i in idx], G, F, t, disturbance_plants=p2)
        unit = str(d.raw.get("design", {}).get("output_unit", "N"))
        figs[f"{tag}_time_responses.png"] = plot_family_time_responses(
            resp, unit=unit, title=f"{d.name}: unit step and unit step disturbance ({tag})")
    return figs


def write_outputs(problem: Design | str | os.PathLike, result: dict, out_dir,
                  *, plots: bool = True) -> list[str]:
    """Write ``<name>_design.json`` (the :func:`compare` result), ``<name>_table.txt`` and
    the figures into ``out_dir`` atomically; returns the written paths."""
    from hydroqft._io import atomic_write_json, staged_directory
    from hydroqft.plotting.qft import plot_templates
    from hydroqft.plotting.reproduce import bode_family
    from hydroqft.plotting.rig import save_figure

    d = _as_design(problem)
    out = Path(out_dir)
    names = []
    with staged_directory(out) as tmp:
        tmp = Path(tmp)
        atomic_write_json(tmp / f"{d.name}_design.json", result)
        (tmp / f"{d.name}_table.txt").write_text(format_table(result) + "\n", encoding="utf-8")
        names += [f"{d.name}_design.json", f"{d.name}_table.txt"]
        if plots:
            figs = {"templates.png": plot_templates(d.family, d.omega,
                                                    title=f"{d.name}: plant templates")}
            tfs = d.family.transfer_functions
            if tfs is not None:       # Bode plot of the distinct plants (Figs. 4.1, 4.14)
                uniq = list({(tuple(t.num), tuple(t.den)): t for t in tfs}.values())
                figs["family_bode.png"] = bode_family(
                    uniq, f"{d.name}: plant family", np.geomspace(1e-2, 1e3, 400))
            for tag in ("thesis", "hydroqft"):
                if result.get(tag) is not None:
                    figs.update(_figures(d, result[tag], tag))
            for fname, fig in figs.items():
                save_figure(fig, tmp / f"{d.name}_{fname}")
                names.append(f"{d.name}_{fname}")
    return [str(out / n) for n in names]
