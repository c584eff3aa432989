"""The loop shaper's session: one design problem, its bounds and every computation the
page asks for (Nichols data, live verification, prefilter band, rig runs, saving).

The page holds the controller and prefilter (element JSON, see
:mod:`hydroqft.shaper.controller`) and its undo history; every request carries them,
so the server keeps no editing state and a reload loses nothing but the history.
Static data (bounds, closed-loop magnitude contours, templates) is computed once when
the session opens (:meth:`ShaperSession.open_payload`); an edit only re-evaluates what
depends on ``G``/``F`` (:meth:`ShaperSession.evaluate`).
"""

from __future__ import annotations

import functools
import json
import math
import os
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hydroqft._deprecated import renamed_keywords
from hydroqft._io import atomic_write_group, json_text
from hydroqft.controllers.file import ControllerSet
from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.bounds import BoundSet, compute_bounds
from hydroqft.qft.design import NICHOLS_OMEGA
from hydroqft.qft.design_file import load_design
from hydroqft.qft.prefilter import STRUCTURES, fit_prefilter, prefilter_band
from hydroqft.qft.problem import DesignProblem
from hydroqft.qft.sampled import AnalysisResult, corner_notes
from hydroqft.qft.specs import spec_names
from hydroqft.qft.templates import PlantFamily
from hydroqft.shaper.autoshape import AutoShapeJob
from hydroqft.shaper.chart import m_contours_json, polylines
from hydroqft.shaper.controller import (
    EditableController,
    controller_from_json,
    controller_from_tf,
)
from hydroqft.shaper.delay import DelayModel, pade_model, sample_delay
from hydroqft.shaper.evaluate import FastVerifier, step_responses
from hydroqft.shaper.files import normalized_table, toml_text
from hydroqft.shaper.jsonnum import finite as _num
from hydroqft.shaper.jsonnum import fixed as _fixed
from hydroqft.shaper.jsonnum import rounded as _round
from hydroqft.shaper.margins import loop_margins
from hydroqft.shaper.rig import SCENARIOS, ShaperRig, resolve_rig
from hydroqft.shaper.start import starting_controller, structure_start

__all__ = ["AutoShapeJob", "ShaperSession", "controllers_path"]

#: points of the L0 curve sent to the page (log-spaced, plus the design frequencies)
CURVE_POINTS = 500
#: points of the closed-loop plots (a subsample of the verification grid)
PLOT_POINTS = 200
#: band of the margins readout of the continuous loop, rad/s
MARGIN_BAND = (1e-4, 1e4)


def controllers_path(design_path: str | os.PathLike) -> Path:
    """The controllers file "save" writes next to a design file: ``NAME.toml`` ->
    ``NAME_controllers.json`` in the same folder.

    Parameters
    ----------
    design_path : str or path-like
        The saved design file.

    Returns
    -------
    pathlib.Path
    """
    p = Path(os.path.expanduser(os.fspath(design_path)))
    return p.with_name(f"{p.stem}_controllers.json")


# ----------------------------------------------------------------------------- helpers
def _db(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(x))


def _unwrapped_phase_deg(L: np.ndarray) -> np.ndarray:
    ph = np.degrees(np.unwrap(np.angle(L)))
    # the low-frequency end in (-360, 0]: the window of the bounds
    shift = 360.0 * np.ceil(-ph[0] / 360.0 - 1e-9) if ph[0] > 0 else \
        -360.0 * np.floor(-ph[0] / 360.0)
    return ph + shift


def _loop_kind(d: DesignProblem) -> str:
    """``"position"`` or ``"force"``: the rig loop a design's controller belongs to."""
    if d.thesis_G == "G_5.20" or "position" in d.name.lower():
        return "position"
    return "force"


# ----------------------------------------------------------------------------- the session
class ShaperSession:
    """Everything the loop shaper computes for one design problem on one rig.

    Parameters
    ----------
    design : DesignProblem, str or path-like
        The design problem, or a design file / shipped name loaded with
        :func:`~hydroqft.qft.design_file.load_design` at the rig's rate.
    rig : ActuatorParameters, str or path-like, optional
        The actuator the rig runs, the sweeps and the C export use: parameters, a
        parameter TOML file (``--config``) or a built-in rig name; its ``f_samp`` is the
        loop's rate (default: the built-in default actuator).
    box : UncertaintyBox, str, path-like or mapping, optional
        The box of the sweeps and the rig design (default: the thesis table of the
        loop, about the rig's own values on a user's rig; see :mod:`hydroqft.shaper.rig`).
    save_path : str or path-like, optional
        Where "save" writes the design file (default ``<name>_shaped.toml`` in the
        current folder); the page may choose another path.
    rig_name : str, optional
        How the page names the rig (default: the file's name).

    Attributes
    ----------
    rig_setup : ShaperRig
        The rig, its rate, scenarios and boxes.
    sample_rate : float, Hz
        The rig's ``f_samp``.
    """

    def __init__(self, design: DesignProblem | str | os.PathLike, *, rig: Any = None,
                 box: Any = None, save_path: str | os.PathLike | None = None,
                 rig_name: str | None = None):
        t0 = time.perf_counter()
        params, label, user = resolve_rig(rig, rig_name)
        d = design if isinstance(design, DesignProblem) else load_design(design, rig=params)
        self.design = d
        self.save_path = str(save_path) if save_path is not None else \
            str(Path.cwd() / f"{d.name}_shaped.toml")
        self.loop = _loop_kind(d)
        self.rig_setup = ShaperRig(self.loop, params if user else None, box, rig_name=label)
        self.rig_setup.check_design(d)
        self.sample_rate = self.rig_setup.sample_rate
        self.bounds: BoundSet = compute_bounds(d.family, d.specs, d.omega)
        self.verifier = FastVerifier(d)
        self.verifier.prepare()          # the sampled loop's cache, while the page loads
        self.names = spec_names(list(d.specs))
        self.thesis_G = self.thesis_F = None
        if d.thesis_G is not None:
            from hydroqft.controllers.library import get

            self.thesis_G = get(d.thesis_G)
            self.thesis_F = None if d.thesis_F is None else get(d.thesis_F)
        given_G = getattr(d, "G", None)
        given_F = getattr(d, "F", None)
        self.start_note = ""
        if given_G is not None:
            self.initial_G, self.initial_F = given_G, given_F
        elif self.thesis_G is not None:
            self.initial_G, self.initial_F = self.thesis_G, self.thesis_F
        else:
            self.initial_G, self.start_note = starting_controller(
                d, self.verifier.stability, structure_start(d))
            self.initial_F = None
        self._delay_models: dict[float, DelayModel] = {}
        self.curve_omega = np.unique(np.concatenate(
            [np.geomspace(NICHOLS_OMEGA[0], NICHOLS_OMEGA[-1], CURVE_POINTS), d.omega]))
        self.p0_curve = d.nominal.freqresp(self.curve_omega)
        self._curve_omega_json = _round(self.curve_omega)
        self.p0_design = d.nominal.freqresp(d.omega)
        self.design_index = np.searchsorted(self.curve_omega, d.omega)
        tmpl = d.family.templates(d.omega)
        self.template_ratio = tmpl / self.p0_design[:, None]
        self.tfs = d.family.transfer_functions or []
        t_end = self._step_horizon()
        self.t_step = np.linspace(0.0, t_end, 301)
        tr = d.tracking
        self.tu_step = self.tl_step = None
        if tr is not None and isinstance(tr.Tu, TransferFunction):
            self.tu_step, self.tl_step = tr.Tu.step(self.t_step), tr.Tl.step(self.t_step)
        self.job: AutoShapeJob | None = None
        self._open: dict | None = None
        self.lock = threading.Lock()
        self.open_seconds = time.perf_counter() - t0

    # ------------------------------------------------------------------ set-up
    def _step_horizon(self) -> float:
        w = float(np.min(self.design.omega[self.design.omega > 0]))
        w = max(w, 0.3)
        return float(min(max(8.0 / w, 0.5), 10.0)) if self.design.tracking is None else 3.0

    # ------------------------------------------------------------------ parsing
    @staticmethod
    def parse(data: dict, key: str, required: bool = True) -> EditableController | None:
        """The controller or prefilter named ``key`` of a request body.

        Parameters
        ----------
        data : dict
            The request's JSON body.
        key : str
            ``"G"`` or ``"F"``.
        required : bool
            Refuse a missing value (else ``None``).

        Returns
        -------
        EditableController or None
        """
        v = data.get(key)
        if v is None:
            if required:
                raise HydroqftError(f"request has no {key}; send {key} = {{gain, integrators, "
                                    "elements}")
            return None
        return controller_from_json(v, allow_delay=key == "G")

    # ------------------------------------------------------------------ the delay
    def delay_model(self, delay: float) -> DelayModel:
        """The Pade model of a delay element in the continuous loop, accurate to
        :data:`~hydroqft.shaper.delay.PADE_TOL_DEG` up to ten times the highest design
        frequency where its order allows (:func:`~hydroqft.shaper.delay.pade_model`).

        Parameters
        ----------
        delay : float, s
            The delay.

        Returns
        -------
        DelayModel
        """
        m = self._delay_models.get(delay)
        if m is None:
            m = pade_model(delay, 10.0 * float(np.max(self.design.omega)))
            self._delay_models = {**dict(list(self._delay_models.items())[-15:]), delay: m}
        return m

    def loop_tf(self, Gc: EditableController) -> TransferFunction:
        """``G`` with its delay's Pade model: what the continuous verification, the step
        responses and the prefilter band use.

        Parameters
        ----------
        Gc : EditableController
            The controller.

        Returns
        -------
        TransferFunction
        """
        G = Gc.tf()
        return G * self.delay_model(Gc.delay).tf() if Gc.delay else G

    def rig_tf(self, Gc: EditableController) -> TransferFunction:
        """``G`` as the rig runs it: the delay as ``round(delay f_samp)`` whole sample
        periods (:func:`~hydroqft.shaper.delay.sample_delay`, Tustin ``z^-N``); the rig
        has no continuous delay.

        Parameters
        ----------
        Gc : EditableController
            The controller.

        Returns
        -------
        TransferFunction
        """
        G = Gc.tf()
        if not Gc.delay:
            return G
        n, sections = sample_delay(Gc.delay, self.sample_rate)
        return G * sections if n else G

    def delay_json(self, Gc: EditableController) -> dict | None:
        """What the page says of the delay element (``None`` without one).

        Parameters
        ----------
        Gc : EditableController
            The controller.

        Returns
        -------
        dict or None
            :meth:`DelayModel.to_json` plus ``rig_samples`` (the whole periods the rig
            runs) and ``sample_rate_hz``.
        """
        if not Gc.delay:
            return None
        n, _ = sample_delay(Gc.delay, self.sample_rate)
        return {**self.delay_model(Gc.delay).to_json(), "rig_samples": n,
                "sample_rate_hz": self.sample_rate}

    # ------------------------------------------------------------------ payloads
    def open_payload(self) -> dict:
        """Static data of the page: bounds, contours, templates, specs, thesis pair.

        Returns
        -------
        dict
            JSON-ready.
        """
        if self._open is not None:
            return self._open
        d = self.design
        b = self.bounds
        per_spec = {}
        for name, ib in [("composite", b.composite), *b.specs.items()]:
            per_spec[name] = [{"omega": float(w),
                               "lines": polylines(ib.lo[f], ib.hi[f], ib.count[f], b.phases)
                               if ib.active[f] else []}
                              for f, w in enumerate(b.omega)]
        rat = self.template_ratio
        templates = [{"omega": float(w), "dphase": _round(np.degrees(np.angle(rat[f])), 4),
                      "ddb": _round(_db(rat[f]), 4)} for f, w in enumerate(d.omega)]
        thesis = None
        if self.thesis_G is not None:
            thesis = {"G": controller_from_tf(self.thesis_G).to_json(), "name": d.thesis_G,
                      "F": None if self.thesis_F is None else
                      controller_from_tf(self.thesis_F).to_json(), "F_name": d.thesis_F}
        self._open = {
            "design": {"name": d.name, "description": d.description, "path": d.path,
                       "n_plants": len(d.family), "omega": [float(w) for w in d.omega],
                       "specs": self.names, "loop": self.loop,
                       "structure": {"integrators": d.structure.integrators,
                                     "real_zeros": d.structure.real_zeros,
                                     "real_poles": d.structure.real_poles,
                                     "complex_poles": d.structure.complex_poles},
                       "prefilter_structure": d.prefilter_structure,
                       "prefilter_structures": list(STRUCTURES),
                       "has_tracking": d.tracking is not None},
            "bounds": per_spec,
            "phases": [float(p) for p in (b.phases[0], b.phases[-1])],
            "m_contours": json.loads(m_contours_json(2.0)),
            "templates": templates,
            "initial": {"G": controller_from_tf(self.initial_G).to_json(),
                        "F": None if self.initial_F is None else
                        controller_from_tf(self.initial_F).to_json()},
            "thesis": thesis,
            "start_note": self.start_note,
            "scenarios": list(SCENARIOS),
            "default_scenario": "fig5.7" if self.loop == "position" else "fig4.20",
            "save_path": self.save_path,
            "controllers_path": str(controllers_path(self.save_path)),
            "rig": self.rig_setup.to_json(len(d.family)),
            "open_seconds": round(self.open_seconds, 3),
        }
        return self._open

    def loop_payload(self, Gc: EditableController) -> dict:
        """``L0 = P0 G`` (its delay exact) on the chart's grid and at the design
        frequencies, and ``G`` itself (the Bode view).

        Parameters
        ----------
        Gc : EditableController
            The controller.

        Returns
        -------
        dict
            ``omega`` (rad/s), ``phase`` (deg, unwrapped), ``db``; ``markers`` at the
            design frequencies with their bound margins (dB, composite bound);
            ``controller``: ``{db, phase}`` of ``G`` on the same grid.
        """
        Gw = Gc.freqresp(self.curve_omega)
        L = self.p0_curve * Gw
        ph = _unwrapped_phase_deg(L)
        db = _db(L)
        markers = []
        for f, (i, w) in enumerate(zip(self.design_index, self.design.omega, strict=True)):
            markers.append({"omega": float(w), "phase": float(ph[i]), "db": float(db[i]),
                            "margin_db": _num(self.bounds.margin_db(f, complex(L[i])))})
        g_ph = np.degrees(np.unwrap(np.angle(Gw)))
        g_ph -= 360.0 * np.round(g_ph[0] / 360.0)
        return {"omega": self._curve_omega_json, "phase": _fixed(ph, 4),
                "db": _fixed(db, 4), "markers": markers,
                "controller": {"db": _fixed(_db(Gw), 4), "phase": _fixed(g_ph, 4)}}

    def margins(self, Gc: EditableController) -> dict:
        """Gain/phase margins and crossovers of the nominal loop (:func:`loop_margins`):
        the continuous ``P0 G e^{-sT}`` (delay exact) and, for a sampled design, the
        sampled loop ``G_d(z) P0_d(z)`` (Tustin ``G``, ZOH nominal with the loop's delay)
        up to the Nyquist frequency.

        Parameters
        ----------
        Gc : EditableController
            The controller.

        Returns
        -------
        dict
            ``continuous`` and ``sampled`` (``None`` for a continuous design or where
            ``G`` cannot be sampled), each :func:`loop_margins`'s dict.
        """
        P0 = self.design.nominal
        out = {"continuous": loop_margins(lambda w: P0.freqresp(w) * Gc.freqresp(w),
                                          *MARGIN_BAND), "sampled": None}
        sv = self.verifier.sampled_for(Gc.delay)
        if sv is not None and sv.nominal is not None:
            from hydroqft.lti.sampled import implementation

            try:
                Gd = implementation(Gc.tf(), self.sample_rate)
            except HydroqftError:
                return out
            wn = math.pi * self.sample_rate
            out["sampled"] = loop_margins(lambda w: Gd.freqresp(w) * sv.nominal.freqresp(w),
                                          MARGIN_BAND[0], wn * (1.0 - 1e-6))
        return out

    def evaluate(self, Gc: EditableController, Fc: EditableController | None,
                 thesis: bool = False) -> dict:
        """Everything that changes with an edit: ``L0``, the verification, closed loops.

        Parameters
        ----------
        Gc, Fc : EditableController
            Controller and prefilter (``Fc`` ``None``: ``F = 1``).
        thesis : bool
            Add the thesis pair's ``L0`` (drawn for comparison).

        Returns
        -------
        dict
            ``loop`` (:meth:`loop_payload`), ``verification`` (``to_json`` of the same
            :class:`~hydroqft.qft.analysis.VerificationResult` ``qft analyze`` gives, plus
            per spec the failing frequencies and the closed-loop curves; for a sampled
            design also ``sampled``, see :meth:`_sampled_json`), ``G``/``F`` as transfer
            functions, ``server_ms``.
        """
        t0 = time.perf_counter()
        F = None if Fc is None else Fc.tf()
        G = Gc.tf()
        model = self.delay_model(Gc.delay) if Gc.delay else None
        res = self.verifier.verify(G, F, delay=Gc.delay,
                                   delay_model=None if model is None else model.tf())
        out = res.to_json()
        specs = []
        for c, js in zip(res.checks, out["specs"], strict=True):
            n = c.omega.size
            sel = np.unique(np.linspace(0, n - 1, min(PLOT_POINTS, n)).astype(int)) if n else \
                np.zeros(0, dtype=int)
            mag = c.magnitude[sel] if n else np.zeros((0, 1))
            bad = c.violated_frequencies
            js = {**js, "kind": c.kind, "margin_met": bool(c.margin_met),
                  "worst_plant": c.worst_plant, "worst_side": c.worst_side,
                  "failing": {"count": int(bad.size), "omega": _round(bad[:60]),
                              "from": _num(bad.min()) if bad.size else None,
                              "to": _num(bad.max()) if bad.size else None},
                  "plot": {"omega": _round(c.omega[sel]),
                           "fail": (np.min(c.margin_db[sel], axis=1) < 0).astype(int).tolist()
                           if n else [],
                           "max_db": _fixed(_db(mag.max(axis=1))) if n else [],
                           "min_db": _fixed(_db(mag.min(axis=1))) if n else [],
                           "upper_db": _fixed(_db(c.upper[sel])) if n else [],
                           "lower_db": None if c.lower is None or not n
                           else _fixed(_db(c.lower[sel]))}}
            specs.append(js)
        out["specs"] = specs
        stab = res.stability
        out["stability"] = {"nominal": str(res.nominal), "family_unstable": [] if stab is None
                            else stab.unstable[:50],
                            "n_unstable": 0 if stab is None else len(stab.unstable),
                            "max_real_part": None if stab is None else _num(stab.max_real_part)}
        if "sampled" in out:
            out["sampled"] = self._sampled_json(res, out["sampled"])
        g_text = str(G) + (f" e^(-{Gc.delay:g} s)" if Gc.delay else "")
        payload = {"loop": self.loop_payload(Gc), "verification": out,
                   "margins": _margins_json(self.margins(Gc)), "delay": self.delay_json(Gc),
                   "G_text": g_text, "F_text": "1" if F is None else str(F)}
        if thesis and self.thesis_G is not None:
            payload["thesis_loop"] = self.loop_payload(controller_from_tf(self.thesis_G))
        payload["server_ms"] = round(1e3 * (time.perf_counter() - t0), 2)
        return payload

    def _sampled_json(self, res: AnalysisResult, js: dict) -> dict:
        """The sampled loop's part of the payload: ``analyze()``'s ``sampled`` entry
        (``{"error": ...}`` where ``G``/``F`` cannot be sampled), plus ``stability``
        (members unstable in z, the largest closed-loop ``|z|``) and ``warnings`` (the
        controller's corners beyond the realizable band)."""
        sv = res.sampled
        if sv is None:
            return js
        stab = sv.stability
        T = 1.0 / sv.sample_rate
        js["stability"] = {"n_unstable": len(stab.unstable),
                           "family_unstable": stab.unstable[:50],
                           "max_abs_z": _num(math.exp(stab.max_real_part * T)),
                           "nominal_max_abs_z": _num(math.exp(sv.nominal.max_real_part * T))}
        js["warnings"] = corner_notes(sv.controller, sv.band)
        return js

    def steps(self, Gc: EditableController, Fc: EditableController | None) -> dict:
        """LTI step responses of the family, ``F P_k G / (1 + P_k G)``, with Tu/Tl.

        Parameters
        ----------
        Gc, Fc : EditableController
            Controller and prefilter.

        Returns
        -------
        dict
            ``t`` (s), ``min``/``max`` envelopes and up to 40 plants' responses
            (``curves``), ``tu``/``tl`` step responses, ``server_ms``.
        """
        t0 = time.perf_counter()
        if not self.tfs:
            raise HydroqftError("this family is measured frequency data: no step responses")
        G = self.loop_tf(Gc)
        F = None if Fc is None else Fc.tf()
        stab = self.verifier.stability(G)
        y = step_responses(self.tfs, G, F, self.t_step, [r.poles for r in stab.reports])
        y = np.where(np.abs(y) > 1e3, np.nan, y)
        pick = np.unique(np.linspace(0, len(self.tfs) - 1, min(40, len(self.tfs))).astype(int))
        with np.errstate(all="ignore"):
            lo, hi = np.nanmin(y, axis=0), np.nanmax(y, axis=0)
        return {"t": _round(self.t_step), "min": _round(lo), "max": _round(hi),
                "curves": [_round(y[k], 4) for k in pick],
                "tu": None if self.tu_step is None else _round(self.tu_step),
                "tl": None if self.tl_step is None else _round(self.tl_step),
                "n_unstable": len(stab.unstable),
                "server_ms": round(1e3 * (time.perf_counter() - t0), 2)}

    def _band_omega(self) -> np.ndarray:
        tr = self.design.tracking
        w = np.geomspace(1e-2, 1e3, 160)
        return w[tr.active(w)]

    @functools.cached_property
    def _band_family(self) -> PlantFamily:
        """The family's responses on the prefilter band's grid, computed once (a
        frequency-data family: every ``G`` of the band reuses them)."""
        w = self._band_omega()
        return PlantFamily.from_frequency_data(w, self.design.family.templates(w).T)

    def prefilter(self, Gc: EditableController, Fc: EditableController | None) -> dict:
        """The allowed ``|F|`` band for ``G`` and ``|F|`` itself.

        Parameters
        ----------
        Gc, Fc : EditableController
            Controller and prefilter.

        Returns
        -------
        dict
            ``omega`` (rad/s), ``lower_db``/``upper_db`` (the band), ``f_db`` (|F|),
            ``worst_margin_db`` (dB, least margin of |F| in the band).
        """
        tr = self.design.tracking
        if tr is None:
            raise HydroqftError(f"design {self.design.name!r} has no tracking spec: no "
                                "prefilter band")
        G = self.loop_tf(Gc)
        w = self._band_omega()
        band = prefilter_band(self._band_family, G, tr.Tu, tr.Tl, w)
        F = TransferFunction([1.0], [1.0]) if Fc is None else Fc.tf()
        m = band.margin_db(F)
        return {"omega": _round(w), "lower_db": _round(band.lower_db),
                "upper_db": _round(band.upper_db), "f_db": _round(_db(F.freqresp(w))),
                "worst_margin_db": _num(np.min(m)), "n_infeasible":
                int(band.infeasible_frequencies.size)}

    def fit_prefilter(self, Gc: EditableController, structure: str | None = None) -> dict:
        """:func:`~hydroqft.qft.prefilter.fit_prefilter` for ``G``.

        Parameters
        ----------
        Gc : EditableController
            The controller.
        structure : str or None
            A key of ``STRUCTURES`` (default the design's).

        Returns
        -------
        dict
            ``F`` (element JSON), ``feasible``, ``worst_margin_db`` (dB).
        """
        tr = self.design.tracking
        if tr is None:
            raise HydroqftError("no tracking spec: nothing to fit a prefilter to")
        structure = structure or self.design.prefilter_structure
        if structure not in STRUCTURES:
            raise HydroqftError(f"unknown prefilter structure {structure!r}; choose one of "
                                f"{', '.join(STRUCTURES)}")
        band = prefilter_band(self._band_family, self.loop_tf(Gc), tr.Tu, tr.Tl,
                              self._band_omega())
        fit = fit_prefilter(band, structure=structure)
        return {"F": controller_from_tf(fit.F).to_json(), "feasible": bool(fit.feasible),
                "worst_margin_db": _num(fit.worst_margin_db)}

    # ------------------------------------------------------------------ auto-shape
    def start_autoshape(self, Gc: EditableController, chunks: int = 4,
                        iterations: int = 30, Fc: EditableController | None = None) -> dict:
        """Start :class:`AutoShapeJob` from the current controller's structure.

        Parameters
        ----------
        Gc : EditableController
            The current controller: its integrators, real zeros/poles and complex pole
            pairs give the structure (complex zeros and notches cannot be tuned).
        chunks, iterations : int
            Chunks and differential-evolution iterations per chunk.
        Fc : EditableController, optional
            The page's prefilter: the result is verified with it (``None``: ``F = 1``).

        Returns
        -------
        dict
            The job's :meth:`AutoShapeJob.status`.
        """
        with self.lock:
            if self.job is not None and self.job.state == "running":
                raise HydroqftError("an auto-shape run is already going; cancel it first")
            n = Gc.structure_counts()
            if Gc.delay:
                raise HydroqftError("auto-shape does not model the delay element: set the "
                                    "delay to 0 first")
            if n["other"]:
                raise HydroqftError("auto-shape tunes gain, real zeros/poles and complex pole "
                                    "pairs; remove the complex zeros and notches first")
            if n["integrators"] < 0:
                raise HydroqftError("auto-shape needs integrators >= 0")
            st = replace(self.design.structure, integrators=n["integrators"],
                         real_zeros=n["real_zeros"], real_poles=n["real_poles"],
                         complex_poles=n["complex_poles"])
            f = Gc.factors()
            x0 = np.array([math.log10(abs(f["gain"]))]
                          + [math.log10(abs(z)) for z in sorted(f["zeros"])]
                          + [math.log10(abs(p)) for p in sorted(f["poles"])]
                          + [math.log10(w) for w, _ in sorted(f["complex_poles"])]
                          + [z for _, z in sorted(f["complex_poles"])])
            lo_c, hi_c = st.corner_limits(self.design.omega)
            corners = x0[1:1 + n["real_zeros"] + n["real_poles"] + n["complex_poles"]]
            dlo, dhi = st.damping_range
            zetas = x0[1 + corners.size:]
            inside = (f["gain"] > 0 and np.all(corners >= math.log10(lo_c))
                      and np.all(corners <= math.log10(hi_c))
                      and np.all((zetas >= dlo) & (zetas <= dhi)))
            self.job = AutoShapeJob(self, st, x0 if inside else None, chunks, iterations,
                                    prefilter=None if Fc is None else Fc.tf())
            return self.job.status()

    # ------------------------------------------------------------------ files
    def design_document(self, Gc: EditableController, Fc: EditableController | None,
                        target: Path) -> dict:
        """The design file's tables with ``[controller] G`` / ``[prefilter] F`` set.

        Parameters
        ----------
        Gc, Fc : EditableController
            Controller and prefilter to store (normalized-form tables).
        target : pathlib.Path
            Where the file goes (relative family-file paths are rewritten for it).

        Returns
        -------
        dict
            Parsed-TOML tables.
        """
        d = self.design
        doc = json.loads(json.dumps(d.raw)) if d.raw else None
        if doc is None:
            raise HydroqftError("this design was built in Python (no design file): save "
                                "needs a problem loaded from a TOML file")
        src = Path(d.path).resolve().parent if d.path else Path.cwd()
        for table in ("plant", "disturbance"):
            t = doc.get(table)
            if isinstance(t, dict) and isinstance(t.get("file"), str):
                p = Path(t["file"])
                if not p.is_absolute():
                    p = src / p
                try:
                    t["file"] = os.path.relpath(p, target.resolve().parent)
                except ValueError:
                    t["file"] = str(p)
        doc.setdefault("controller", {})["G"] = normalized_table(Gc)
        if Gc.delay:
            if not d.sampled:
                raise HydroqftError("a continuous design file has no loop delay: set the "
                                    "delay to 0 before saving (or give the design a "
                                    "[loop] sample_rate)")
            doc.setdefault("loop", {})["delay"] = float(d.delay + Gc.delay)
        if Fc is not None:
            doc.setdefault("prefilter", {})["F"] = normalized_table(Fc)
        else:
            doc.get("prefilter", {}).pop("F", None)
        return doc

    def controllers(self, Gc: EditableController, Fc: EditableController | None,
                    source: str = "") -> ControllerSet:
        """The controllers file's content: ``G``/``F`` under this design's mode.

        Parameters
        ----------
        Gc, Fc : EditableController
            Controller and prefilter (``Fc`` ``None``: no prefilter).
        source : str
            Where they come from (the saved design file).

        Returns
        -------
        ControllerSet
            ``sample_rate`` the rig's for a sampled design, None for a continuous one.
        """
        from hydroqft.controllers.file import ControllerPair

        pair = ControllerPair(Gc.tf(), None if Fc is None else Fc.tf())
        rate = self.sample_rate if self.design.sampled else None
        return ControllerSet({self.loop: pair}, sample_rate=rate, source=source)

    def save(self, Gc: EditableController, Fc: EditableController | None,
             path: str | os.PathLike | None = None) -> str:
        """Write the design file with ``G``/``F`` and, next to it, the controllers file
        (:func:`controllers_path`), as one (:func:`~hydroqft._io.atomic_write_group`).

        Parameters
        ----------
        Gc, Fc : EditableController
            Controller and prefilter.
        path : str or path-like, optional
            The design file (default :attr:`save_path`); must end in ``.toml``.

        Returns
        -------
        str
            The design file written (the controllers file is ``controllers_path(it)``).
        """
        target = Path(os.path.expanduser(os.fspath(path or self.save_path)))
        if target.suffix != ".toml":
            raise HydroqftError(f"save path {target} must end in .toml")
        if target.is_dir():
            raise HydroqftError(f"save path {target} is a folder; give a file name")
        ctl_path = controllers_path(target)
        if ctl_path.is_dir():
            raise HydroqftError(f"controllers file {ctl_path} is a folder; save the design "
                                "under another name")
        doc = self.design_document(Gc, Fc, target)
        ctl = self.controllers(Gc, Fc, source=target.name)
        text = toml_text(doc, header=f"{self.design.name}: saved by hydroqft qft shape (G and "
                         "F in [controller] G, [prefilter] F)")
        # the design file and its controllers file as one: both new, or both as before
        atomic_write_group({target: text.encode("utf-8"),
                            ctl_path: json_text(ctl.to_json()).encode("utf-8")})
        self.save_path = str(target)
        return str(target)

    @renamed_keywords(rate_hz="sample_rate")
    def export_c(self, Gc: EditableController, Fc: EditableController | None,
                 folder: str | os.PathLike, sample_rate: float | None = None) -> list[str]:
        """C99 source of the loops (:func:`~hydroqft.controllers.c_export.export_c`), this
        design's loop with ``G``/``F``, the other loop the thesis's, at the rig's rate
        and saturation.

        Parameters
        ----------
        Gc, Fc : EditableController
            Controller and prefilter.
        folder : str or path-like
            Output folder (written atomically).
        sample_rate : float, optional, Hz
            Rate of the Tustin discretization: the rig's ``f_samp`` (default); another
            value is refused (open the shaper on the rig that runs at it).  ``rate_hz`` is
            the deprecated name.

        Returns
        -------
        list of str
            Files written.
        """
        from hydroqft.controllers.c_export import LoopDesign, export_c
        from hydroqft.controllers.library import PAIRS, get

        rate = self.sample_rate
        if sample_rate is not None and not (
                isinstance(sample_rate, int | float) and not isinstance(sample_rate, bool)
                and math.isclose(float(sample_rate), rate, rel_tol=1e-9)):
            raise HydroqftError(f"sample_rate {sample_rate!r}: the rig "
                                f"({self.rig_setup.label}) runs at {rate:g} Hz; export at "
                                "its rate or open the shaper with --config on the rig of "
                                "that rate")
        out = Path(os.path.expanduser(os.fspath(folder)))
        if out.exists() and not out.is_dir():
            raise HydroqftError(f"export folder {out} is a file; give a folder")
        mine = LoopDesign(Gc.tf(), None if Fc is None else Fc.tf())
        other = "force-nonlinear" if self.loop == "position" else "position"
        g, f = PAIRS[other]
        theirs = LoopDesign(get(g), get(f))
        loops = {"position": mine, "force": theirs} if self.loop == "position" else \
            {"position": theirs, "force": mine}
        src = f"qft shape {self.design.name} on {self.rig_setup.label}"
        return [str(p) for p in export_c(out, sample_rate=rate,
                                         u_max=float(self.rig_setup.params.u_max),
                                         source=src, **loops)]

    # ------------------------------------------------------------------ the rig
    def rig(self, Gc: EditableController, Fc: EditableController | None, name: str) -> dict:
        """Simulate a built-in scenario on the session's rig with ``G``/``F``
        (:meth:`ShaperRig.run <hydroqft.shaper.rig.ShaperRig.run>`).

        Parameters
        ----------
        Gc, Fc : EditableController
            Controller and prefilter of this design's loop.
        name : str
            One of :data:`~hydroqft.shaper.rig.SCENARIOS`.

        Returns
        -------
        dict
            Per run: ``t`` (s), ``y`` (N or m), ``ref``, ``u`` (V), the envelope, the
            metrics and the run's parameters; the rig; ``server_ms``.
        """
        return self.rig_setup.run(name, self.rig_tf(Gc), None if Fc is None else Fc.tf())

    def sweep(self, Gc: EditableController, Fc: EditableController | None, name: str,
              samples: int = 20, seed: int = 0) -> dict:
        """A small LHS sweep of the scenario's first run over the session's box
        (:meth:`ShaperRig.sweep <hydroqft.shaper.rig.ShaperRig.sweep>`).

        Parameters
        ----------
        Gc, Fc : EditableController
            Controller and prefilter.
        name : str
            One of :data:`~hydroqft.shaper.rig.SCENARIOS`.
        samples : int
            Samples (at most :data:`~hydroqft.shaper.rig.MAX_SWEEP_SAMPLES`).
        seed : int
            Seed of the Latin hypercube.

        Returns
        -------
        dict
            ``samples``, ``passed``, ``pass_rate``, ``box``, the failed checks'
            counts, ``server_ms``.
        """
        return self.rig_setup.sweep(name, self.rig_tf(Gc), None if Fc is None else Fc.tf(),
                                    samples=samples, seed=seed)


def _margins_json(m: dict) -> dict:
    """:meth:`ShaperSession.margins` with finite numbers (JSON has no inf/NaN)."""
    def clean(x: dict | None) -> dict | None:
        if x is None:
            return None
        return {k: ([_num(v) for v in x[k]] if isinstance(x[k], list)
                    else None if x[k] is None else _num(x[k])) for k in x}
    return {k: clean(v) for k, v in m.items()}

