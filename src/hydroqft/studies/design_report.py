"""Figures and the side-by-side table of a QFT design problem (``qft design --out``).

:func:`compare` puts the thesis's controller/prefilter and hydroqft's automatic design
next to each other, both judged by the same dense-grid verification
(:func:`~hydroqft.qft.analysis.verify`); :func:`write_outputs` writes the JSON report
and the figures of the thesis (Nichols chart with bounds and ``L0``, Figs. 3.3/4.2/4.16/
5.3; templates; closed-loop envelopes against ``Tu``/``Tl``, Figs. 4.3/4.17/5.4; family
step responses, Fig. 4.4) for every design present, through a staged directory so a
failure leaves nothing half-written; with a :class:`~hydroqft.controllers.file.ControllerSet`
(:func:`designed_controllers`) it also writes ``controllers.json``, the file that
``simulate``, ``sweep``, ``worst-case`` and ``export-c --controllers`` read.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hydroqft.controllers.file import ControllerPair, ControllerSet
from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import VerificationResult, family_step_responses
from hydroqft.qft.bounds import BoundSet, compute_bounds
from hydroqft.qft.design import DesignResult, analyze, as_design, design, loop_curve
from hydroqft.qft.problem import DesignProblem
from hydroqft.qft.templates import PlantFamily

__all__ = ["CONTROLLERS_FILE", "Comparison", "compare", "comparison_rows", "design_mode",
           "designed_controllers", "format_table", "verdict", "write_outputs"]

#: the controllers file of ``qft design --out``
CONTROLLERS_FILE = "controllers.json"
#: the control mode of each output unit of a design (``[design] output_unit``)
_UNIT_MODES = {"N": "force", "m": "position"}

#: most plants drawn in the time-response figure (an evenly spaced subset beyond that)
MAX_PLANTS_PLOTTED = 60


def _num(x: float):
    """JSON-safe margin: a float, or "inf"/"-inf" (no boundary / nothing allowed)."""
    x = float(x)
    return x if np.isfinite(x) else ("inf" if x > 0 else "-inf")


@dataclass(frozen=True, eq=False)
class Comparison:
    """The thesis's pair and hydroqft's design of one problem, judged the same way.

    Parameters
    ----------
    problem : DesignProblem
        The design problem.
    thesis : VerificationResult or None
        :func:`~hydroqft.qft.design.analyze` of the thesis's ``G``/``F`` (``None``: the
        file names none).
    hydroqft : DesignResult
        :func:`~hydroqft.qft.design.design`'s result.
    bounds : BoundSet
        The specs' bounds at the design frequencies only (the thesis's own view, with
        no design-time slack): the design-frequency margins and the thesis's Nichols chart.
    """

    problem: DesignProblem
    thesis: VerificationResult | None
    hydroqft: DesignResult
    bounds: BoundSet

    @property
    def design_frequency_margins_db(self) -> dict:
        """``{omega, thesis, hydroqft}``: composite-bound margin (dB; ``"inf"``/``"-inf"``
        where no boundary / nothing is allowed) of ``L0`` at each design frequency."""
        d = self.problem
        pairs = (("thesis", self.thesis), ("hydroqft", self.hydroqft.verification))
        return {"omega": [float(w) for w in d.omega],
                **{tag: [_num(self.bounds.margin_db(i, v)) for i, v in
                         enumerate((d.nominal * r.controller).freqresp(d.omega))]
                   for tag, r in pairs if r is not None}}

    def rows(self) -> list[dict]:
        """The side-by-side table (the ``table`` of the JSON).

        Returns
        -------
        list of dict
            :func:`comparison_rows` of the two results (for a sampled design, both
        verified on the sampled loop).
        """
        thesis = self.thesis
        if getattr(thesis, "sampled", None) is not None and self.problem.sampled:
            thesis = thesis.sampled         # a sampled design: both on the sampled loop
        return comparison_rows(thesis, self.hydroqft.verification)

    def to_json(self) -> dict:
        """The comparison as JSON-ready data.

        Returns
        -------
        dict
            ``{design, thesis, hydroqft, table, design_frequency_margins_db}``: the
            ``<name>_design.json`` of ``hydroqft qft design --out``.
        """
        return {"design": self.problem.name,
                "thesis": None if self.thesis is None else self.thesis.to_json(),
                "hydroqft": self.hydroqft.to_json(), "table": self.rows(),
                "design_frequency_margins_db": self.design_frequency_margins_db}


def design_mode(problem: DesignProblem) -> str | None:
    """The control mode a design is for: ``"force"`` or ``"position"``, or None when
    the file does not say.

    Read from ``[design] output_unit`` (``"N"``: force, ``"m"``: position), else the
    plant model's name (``model = "force_linear"``), else the library pair of the
    thesis controller (``G_5.20``: the position pair).

    Parameters
    ----------
    problem : DesignProblem
        A loaded design file.

    Returns
    -------
    str or None
    """
    from hydroqft.controllers.library import PAIRS

    raw = problem.raw if isinstance(problem.raw, dict) else {}
    unit = (raw.get("design") or {}).get("output_unit")
    if unit in _UNIT_MODES:
        return _UNIT_MODES[unit]
    model = str((raw.get("plant") or {}).get("model", ""))
    for mode in ("force", "position"):
        if model.startswith(mode):
            return mode
    for pair, (g, _) in PAIRS.items():
        if problem.thesis_G is not None and g == problem.thesis_G:
            return "position" if pair == "position" else "force"
    return None


def designed_controllers(problem: DesignProblem, G: TransferFunction,
                         F: TransferFunction | None, mode: str | None, source: str
                         ) -> ControllerSet:
    """The controllers file of a design: ``G``/``F`` under the design's mode.

    Parameters
    ----------
    problem : DesignProblem
        The design problem (its sampled loop's rate becomes ``sample_rate_hz``; a
        continuous design states none).
    G, F : TransferFunction, TransferFunction or None
        The designed controller and prefilter.
    mode : {"force", "position"} or None
        The mode; None: :func:`design_mode` of ``problem``.
    source : str
        What made them (``"qft design position.toml"``), recorded in the file.

    Returns
    -------
    ControllerSet

    Raises
    ------
    HydroqftError
        The mode is not given and the design file does not tell it.
    """
    mode = mode or design_mode(problem)
    if mode is None:
        raise HydroqftError(f"design {problem.name!r}: cannot tell whether G is a force or a "
                            "position controller; give --mode force|position or set "
                            "[design] output_unit = \"N\" or \"m\"")
    return ControllerSet({mode: ControllerPair(G, F)}, sample_rate=problem.sample_rate,
                         source=source)


def compare(problem: DesignProblem | str | os.PathLike, *, seed: int | None = None,
            maxiter: int | None = None, progress: bool = False) -> Comparison:
    """Design ``problem`` and verify the thesis's pair next to it.

    Parameters
    ----------
    problem : DesignProblem, str or path-like
        The design problem (see :func:`~hydroqft.qft.design.as_design`).
    seed, maxiter : int or None
        Passed to :func:`~hydroqft.qft.design.design`.
    progress : bool
        Progress of the design's rounds on stderr.

    Returns
    -------
    Comparison
    """
    d = as_design(problem)
    ours = design(d, seed=seed, maxiter=maxiter, progress=progress)
    thesis = analyze(d) if d.thesis_G is not None else None
    return Comparison(d, thesis, ours, compute_bounds(d.family, list(d.specs), d.omega))


def comparison_rows(thesis: VerificationResult | None, ours: VerificationResult) -> list[dict]:
    """One row per spec: worst margin (dB) and where (rad/s), for the thesis pair and ours.

    Parameters
    ----------
    thesis : VerificationResult or None
        The thesis pair's verification.
    ours : VerificationResult
        hydroqft's.

    Returns
    -------
    list of dict
        ``{spec, thesis_margin_db, thesis_frequency, thesis_satisfied,
        hydroqft_margin_db, hydroqft_frequency, hydroqft_satisfied, required_margin_db}``
        and, for ``thesis`` and ``hydroqft``, ``{tag}_informative_margin_db``,
        ``{tag}_binding_frequency`` and ``{tag}_required_margin_met`` (see
        :meth:`~hydroqft.qft.analysis.SpecCheck.to_json`; ``None`` where undefined).
    """
    rows = []
    tmap = {} if thesis is None else {c.name: c.to_json() for c in thesis.checks}
    for c in ours.checks:
        s = c.to_json()
        t = tmap.get(s["name"])
        rows.append({"spec": s["name"],
                     "thesis_margin_db": None if t is None else t["worst_margin_db"],
                     "thesis_frequency": None if t is None else t["worst_frequency"],
                     "thesis_satisfied": None if t is None else t["satisfied"],
                     "hydroqft_margin_db": s["worst_margin_db"],
                     "hydroqft_frequency": s["worst_frequency"],
                     "hydroqft_satisfied": s["satisfied"],
                     "required_margin_db": s["required_margin_db"],
                     **{f"{tag}_{k}": None if r is None else r[k]
                        for tag, r in (("thesis", t), ("hydroqft", s))
                        for k in ("informative_margin_db", "binding_frequency",
                                  "required_margin_met")}})
    return rows


def format_table(comparison: Comparison) -> str:
    """Plain-text side-by-side table of :func:`compare`'s result.

    Parameters
    ----------
    comparison : Comparison

    Returns
    -------
    str
    """
    result = comparison.to_json()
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
    labels = [f"{r['spec']} >= {r['required_margin_db']:g}" for r in result["table"]]
    wl = max([20, *(len(x) + 2 for x in labels)])
    lines.append(f"  {'required margin':<{wl}}{'thesis margin (dB)':>26}"
                 f"{'hydroqft margin (dB)':>28}")
    for label, r in zip(labels, result["table"], strict=True):
        cells = [cell(r[f"{tag}_informative_margin_db"], r[f"{tag}_binding_frequency"],
                      r[f"{tag}_required_margin_met"]) for tag in ("thesis", "hydroqft")]
        lines.append(f"  {label:<{wl}}{cells[0]:>26}{cells[1]:>28}")
    dm = result.get("design_frequency_margins_db")
    if dm:
        lines.append("  composite-bound margin of L0 at the design frequencies (dB):")
        lines.append("    w      " + " ".join(f"{w:>7g}" for w in dm["omega"]))
        for tag in ("thesis", "hydroqft"):
            if tag in dm:
                lines.append(f"    {tag:<7}" + " ".join(
                    f"{v:>7}" if isinstance(v, str) else f"{v:>7.2f}" for v in dm[tag]))
    ad = (ours.get("template") or {}).get("adequacy")
    if ad:
        how = (f"designed on {ad['designed_on']['n_plants']} plants, verified on "
               f"{ad['verified_on']['n_plants']} ({ad['refinements']} refinement(s))"
               if ad["refinable"] else "the family as given (not a grid over a box: "
               "not refined)")
        lines.append(f"  template: {how}")
    short = ours.get("margin_shortfall") or []
    if short:
        lines.append("  required margins NOT kept (no loop of the controller structure found "
                     "that keeps them): " + "; ".join(
                         f"{x['spec']} {x['margin_db']:.3f} dB < {x['required_margin_db']:g} dB "
                         f"(short {x['short_db']:.3f} dB at {x['binding_frequency']:.3g} rad/s)"
                         for x in short))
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


def _step_responses(d: DesignProblem, G: TransferFunction, F: TransferFunction | None):
    """Step responses of an evenly spaced subset of the family (``None``: no TFs)."""
    tfs = d.family.transfer_functions
    if tfs is None:
        return None
    idx = np.unique(np.linspace(0, len(tfs) - 1, min(len(tfs), MAX_PLANTS_PLOTTED))
                    .astype(int))
    p2 = None
    for s in d.specs:
        own = s.disturbance_plants()
        if isinstance(own, PlantFamily):
            p2_all = own.transfer_functions
            p2 = [p2_all[i] for i in idx]
        elif own is not None:
            p2 = own
    t = np.linspace(0.0, 3.0, 601)
    return family_step_responses([tfs[i] for i in idx], G, F, t, disturbance_plants=p2)


def verdict(report: dict) -> bool:
    """Whether a verified design meets its specs: every spec satisfied *and* the nominal
    loop and every loop of the family stable (a margin computed on an unstable loop
    means nothing, so "all specs met" is never True for one).  The JSON form of
    :attr:`~hydroqft.qft.analysis.VerificationResult.verdict`.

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


def _figures(comparison: Comparison, tag: str) -> dict:
    """Figures for the thesis's or hydroqft's (G, F) -> {filename: Figure}."""
    from hydroqft.plotting.qft import (
        draw_nichols,
        plot_closed_loop_envelopes,
        plot_family_time_responses,
    )

    d = comparison.problem
    title = f"{d.name}: bounds and L0 ({tag})"
    if tag == "hydroqft":
        res = comparison.hydroqft.verification
        ax = comparison.hydroqft.nichols(title=title).axes[0]
    else:
        res = comparison.thesis
        w, L0 = loop_curve(d, res.controller)
        ax = draw_nichols(comparison.bounds, L0, omega_L0=w, design_omega=d.omega,
                          title=title, note=f"G = {res.controller}")
    figs = {f"{tag}_nichols.png": ax.figure}
    if d.tracking is not None:
        figs[f"{tag}_closed_loop.png"] = plot_closed_loop_envelopes(
            res, title=f"{d.name}: |F T| of the family against Tu, Tl ({tag})")
    resp = _step_responses(d, res.controller, res.prefilter)
    if resp is not None:
        unit = str(d.raw.get("design", {}).get("output_unit", "N"))
        figs[f"{tag}_time_responses.png"] = plot_family_time_responses(
            resp, unit=unit, title=f"{d.name}: unit step and unit step disturbance ({tag})")
    return figs


def write_outputs(comparison: Comparison, out_dir, *, plots: bool = True,
                  controllers: ControllerSet | None = None) -> list[str]:
    """Write ``<name>_design.json`` (:meth:`Comparison.to_json`), ``<name>_table.txt``,
    the figures and ``controllers.json`` into ``out_dir`` atomically.

    Parameters
    ----------
    comparison : Comparison
        :func:`compare`'s result.
    out_dir : str or path-like
        Output folder.
    plots : bool
        Write the figures too.
    controllers : ControllerSet, optional
        Written as ``controllers.json`` (:func:`designed_controllers` of hydroqft's
        design).

    Returns
    -------
    list of str
        The written paths.
    """
    from hydroqft._io import atomic_write_json, staged_directory
    from hydroqft.plotting.qft import plot_templates
    from hydroqft.plotting.reproduce import bode_family
    from hydroqft.plotting.rig import save_figure

    d = comparison.problem
    out = Path(out_dir)
    names = []
    with staged_directory(out) as tmp:
        tmp = Path(tmp)
        atomic_write_json(tmp / f"{d.name}_design.json", comparison.to_json())
        (tmp / f"{d.name}_table.txt").write_text(format_table(comparison) + "\n",
                                                 encoding="utf-8")
        names += [f"{d.name}_design.json", f"{d.name}_table.txt"]
        if controllers is not None:
            controllers.write(tmp / CONTROLLERS_FILE)
            names.append(CONTROLLERS_FILE)
        if plots:
            figs = {"templates.png": plot_templates(d.family, d.omega,
                                                    title=f"{d.name}: plant templates")}
            tfs = d.family.transfer_functions
            if tfs is not None:       # Bode plot of the distinct plants (Figs. 4.1, 4.14)
                uniq = list({(tuple(t.num_coeffs), tuple(t.den_coeffs)): t for t in tfs}.values())
                figs["family_bode.png"] = bode_family(
                    uniq, f"{d.name}: plant family", np.geomspace(1e-2, 1e3, 400))
            for tag in ("thesis", "hydroqft"):
                if tag == "hydroqft" or comparison.thesis is not None:
                    figs.update(_figures(comparison, tag))
            for fname, fig in figs.items():
                save_figure(fig, tmp / f"{d.name}_{fname}")
                names.append(f"{d.name}_{fname}")
    return [str(out / n) for n in names]
