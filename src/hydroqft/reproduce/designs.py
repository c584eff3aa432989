"""Step 2 of ``hydroqft reproduce``: the QFT designs of the force and position loops
over our families (closed through the rig), the thesis's G/F beside them, and their
typed results (:class:`QftDesigns`, :class:`QftStep`, the coefficients)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hydroqft._io import atomic_write_bytes, atomic_write_csv, atomic_write_json, staged_directory
from hydroqft._safety import Background, interrupt_in
from hydroqft.errors import HydroqftError
from hydroqft.reproduce.context import (
    LATER_NICE,
    ROBUSTNESS,
    Context,
    one_line,
    robustness_samples,
)
from hydroqft.reproduce.status import summary_json_safe
from hydroqft.studies.families import spread_members

if TYPE_CHECKING:
    from hydroqft.lti import TransferFunction

__all__ = ["EXTRA_DESIGN_FAMILIES", "MODES", "QFT_VARIANTS", "RIG_ROUNDS",
           "ControllerCoefficients", "ModeCoefficients", "QftDesigns", "QftStep",
           "coefficients", "run_qft"]

#: (name, design file, family kind, disturbance family kind)
MODES = (("force", "force_nonlinear", "force", "force-disturbance"),
         ("position", "position", "position", "position-disturbance"))
#: families designed over together with a mode's model-based family: the experimental
#: route's members were identified from closed-loop runs on the rig with its dead-band and
#: friction, which the model-based route (as the thesis's) leaves out
EXTRA_DESIGN_FAMILIES = {"force": ("force-experiment",), "position": ("position-experiment",)}


@dataclass(frozen=True)
class ControllerCoefficients:
    """A controller or prefilter in the thesis's normalized form: gain, integrators,
    real zeros and poles (rad/s), complex pole pairs, the printed form, and ``wn``
    (rad/s) / ``zeta`` of its two non-origin poles when it has exactly two.

    Attributes
    ----------
    gain : float
        Gain of the normalized form (in the units of the controller or prefilter).
    integrators : int
        Number of poles at the origin.
    zeros, poles : tuple of float, rad/s
        Corner frequencies of the real zeros and poles (negative: right half plane).
    complex_poles : tuple of tuple of float
        Each complex pole pair as ``(wn in rad/s, zeta dimensionless)``.
    normalized : str
        The printed normalized form.
    wn : float or None, rad/s
        Natural frequency of the two non-origin poles, when there are exactly two.
    zeta : float or None
        Their damping ratio.
    """

    gain: float
    integrators: int
    zeros: tuple[float, ...]
    poles: tuple[float, ...]
    complex_poles: tuple[tuple[float, ...], ...]
    normalized: str
    wn: float | None = None
    zeta: float | None = None

    def to_json(self) -> dict[str, Any]:
        """The coefficients as JSON-ready data.

        Returns
        -------
        dict
            ``{gain, integrators, zeros (rad/s), poles (rad/s), complex_poles,
            normalized, wn (rad/s), zeta}``; ``wn``/``zeta`` ``None`` without two
            non-origin poles (e.g. a sampled design with one real pole).
        """
        return {"gain": self.gain, "integrators": self.integrators,
                "zeros": list(self.zeros), "poles": list(self.poles),
                "complex_poles": [list(c) for c in self.complex_poles],
                "normalized": self.normalized, "wn": self.wn, "zeta": self.zeta}


def _coef_json(c: ControllerCoefficients | None) -> dict[str, Any] | None:
    return None if c is None else c.to_json()


@dataclass(frozen=True)
class ModeCoefficients:
    """Our designed G and F next to the thesis's (named ``thesis_names``).

    Attributes
    ----------
    G, F : ControllerCoefficients or None
        Our designed controller and prefilter (``None`` when not designed).
    thesis_G, thesis_F : ControllerCoefficients or None
        The thesis's controller and prefilter of the same mode.
    thesis_names : tuple of str
        The names of the thesis's G and F (the design file's ``thesis_G`` /
        ``thesis_F``).
    """

    G: ControllerCoefficients | None
    F: ControllerCoefficients | None
    thesis_G: ControllerCoefficients | None
    thesis_F: ControllerCoefficients | None
    thesis_names: tuple[str, str]

    def to_json(self) -> dict[str, Any]:
        """The coefficients as JSON-ready data.

        Returns
        -------
        dict
            ``{G, F, thesis_G, thesis_F, thesis_names}``, each controller as
            :meth:`ControllerCoefficients.to_json` or ``None``.
        """
        return {"G": _coef_json(self.G), "F": _coef_json(self.F),
                "thesis_G": _coef_json(self.thesis_G), "thesis_F": _coef_json(self.thesis_F),
                "thesis_names": list(self.thesis_names)}


#: the report variants of a mode, in order, and the keys of the design summary kept
QFT_VARIANTS = ("ours", "ours_as_designed", "thesis_on_our_family",
                "thesis_on_thesis_family", "ours_on_thesis_family")
_BRIEF = ("source", "nominal_stable", "family_stable", "satisfied", "ok", "specs",
          "controller", "prefilter")


@dataclass(frozen=True)
class QftDesigns:
    """The QFT reports of one design file: our design over our family (``ours``), the
    thesis's G/F over our family and over the thesis's, our kept G/F over the thesis's
    family; ``None`` where not computed. ``family`` names the families
    designed over (None for a file checked on its own family only); ``nichols`` the
    Nichols chart (None when it could not be drawn).

    Attributes
    ----------
    design_file : str
        The design file (built-in name or path).
    thesis_on_thesis_family : VerificationResult
        The thesis's G/F verified over the thesis's family.
    family : str or None
        The family kinds designed over, joined by ``+`` (e.g. ``"force"``).
    disturbance_family : str or None
        The disturbance family kind used, or why the design file's own was kept.
    ours : DesignResult, VerificationResult or None
        Our design over our family: the design result itself when the rig loop kept its
        first round, else the kept G/F verified over our family with the design file's
        own margins (the sampled loop's verification for a sampled design).
    ours_as_designed : DesignResult or None
        The rig loop's kept round when it is not the first: its design over the family
        it was made on (grown by identified plants, or the rig's own) with the margins
        it asked for.
    thesis_on_our_family : VerificationResult or None
        The thesis's G/F verified over our family.
    ours_on_thesis_family : VerificationResult, DesignResult or None
        The kept G/F of ``ours`` verified over the thesis's family (the loop the rig
        runs); for a design file checked on its own family only (``force_linear``), a
        design over it (full mode only).
    nichols : str or None
        The Nichols chart, relative to the output folder.
    rig : RigDesignResult or None
        The design loop through the nonlinear rig that gave ``ours``: every round
        (:func:`hydroqft.studies.rig_design.design_on_rig`).
    limit : MarginLimit or None
        When ``ours`` misses a required margin (full run only): the limit of what any
        controller keeps over our family at the rig's rate
        (:func:`hydroqft.qft.frontier_limit.margin_limit`, docs/qft.md "Frontier").
    thesis_limit : MarginLimit or None
        With ``limit``, when the kept G/F also misses a margin over the thesis's family:
        the same limit over the thesis's family.
    """

    design_file: str
    thesis_on_thesis_family: Any
    family: str | None = None
    disturbance_family: str | None = None
    ours: Any = None
    ours_as_designed: Any = None
    thesis_on_our_family: Any = None
    ours_on_thesis_family: Any = None
    nichols: str | None = None
    rig: Any = None
    limit: Any = None
    thesis_limit: Any = None

    def reports(self) -> dict[str, Any]:
        """The computed reports by variant (:data:`QFT_VARIANTS` order).

        Returns
        -------
        dict
            ``{variant: report}`` for the variants that are not ``None``.
        """
        return {v: getattr(self, v) for v in QFT_VARIANTS if getattr(self, v) is not None}

    def to_json(self) -> dict[str, Any]:
        """The designs as JSON-ready data.

        Returns
        -------
        dict
            ``{design_file, family, disturbance_family, <variant>..., nichols, rig}``
            (``rig``: :meth:`RigDesignResult.to_json
            <hydroqft.studies.rig_design.RigDesignResult.to_json>`, when run); each
            variant keeps the report's ``source``, ``nominal_stable``,
            ``family_stable``, ``satisfied``, ``ok``, ``specs``, ``controller`` and
            ``prefilter`` (margins in dB, frequencies in rad/s).
        """
        out: dict[str, Any] = {"design_file": self.design_file}
        if self.family is not None:
            out["family"] = self.family
            out["disturbance_family"] = self.disturbance_family
        for v, rep in self.reports().items():
            js = rep.to_json()
            out[v] = {k: js.get(k) for k in _BRIEF}
        if self.family is not None:
            out["nichols"] = self.nichols
        if self.rig is not None:
            out["rig"] = self.rig.to_json()
        for key in ("limit", "thesis_limit"):
            lim = getattr(self, key)
            if lim is not None:
                out[key] = {"sample_rate_hz": lim.sample_rate,
                            "least_margin_over_required_db": lim.uniform_db,
                            "pointwise_db": lim.pointwise_db, "integral_db": lim.integral_db,
                            "spread_db": lim.spread_db, "spec_db": dict(lim.spec_db),
                            "notes": list(lim.notes)}
        return out


@dataclass(frozen=True)
class QftStep:
    """Step 2: the reports by design (``force``, ``position``, ``force_linear``), the
    coefficients of each mode's G/F against the thesis's, and our controllers
    (mode -> {"G": ..., "F": ...}).

    Attributes
    ----------
    designs : mapping of str to QftDesigns
        The reports by design.
    coefficients : mapping of str to ModeCoefficients
        Our G/F against the thesis's, by mode.
    controllers : mapping of str to mapping of str to TransferFunction or None
        Our controller ``G`` and prefilter ``F`` by mode (``None`` where not
        designed).
    skipped : tuple of mapping
        The optional designs left out, each with its ``reason``.
    controllers_file : str or None
        The controllers file used in place of our designs (``reproduce --controllers``);
        ``None``: the controllers are hydroqft's designs.
    """

    designs: Mapping[str, QftDesigns]
    coefficients: Mapping[str, ModeCoefficients]
    controllers: Mapping[str, Mapping[str, TransferFunction | None]]
    skipped: tuple[Mapping[str, Any], ...] = ()
    controllers_file: str | None = None

    def controllers_json(self) -> dict[str, Any]:
        """Our controllers as JSON-ready data.

        Returns
        -------
        dict
            ``{mode: {"G": tf_json, "F": tf_json}}``, each transfer function as its
            ``to_json()`` (coefficients in descending powers of s) or ``None``.
        """
        return {m: {k: (None if v is None else v.to_json()) for k, v in c.items()}
                for m, c in self.controllers.items()}

    def to_json(self) -> dict[str, Any]:
        """The step as JSON-ready data.

        Returns
        -------
        dict
            ``{qft: {design: QftDesigns.to_json()}, coefficients, controllers}``, and
            ``controllers_file`` when the controllers came from one.
        """
        out = {"qft": {m: d.to_json() for m, d in self.designs.items()},
               "coefficients": {m: c.to_json() for m, c in self.coefficients.items()},
               "controllers": self.controllers_json()}
        if self.controllers_file is not None:
            out["controllers_file"] = self.controllers_file
        return out


def coefficients(tf) -> ControllerCoefficients | None:
    """Thesis normalized form of a controller or prefilter, plus the (wn, zeta) of its
    two non-origin poles when it has exactly two (the form of (4.54), (5.20))."""
    if tf is None:
        return None
    nf = tf.to_normalized()
    wn = zeta = None
    p = np.asarray(tf.poles())
    p = p[np.abs(p) > 1e-9 * max(1.0, float(np.max(np.abs(p))) if p.size else 1.0)]
    if p.size == 2:
        c = np.real(np.poly(p))
        wn = float(np.sqrt(c[2]))
        zeta = float(c[1] / (2.0 * wn))
    return ControllerCoefficients(
        gain=float(nf.gain), integrators=int(nf.integrators),
        zeros=tuple(sorted(float(z) for z in nf.zeros)),
        poles=tuple(sorted(float(p) for p in nf.poles)),
        complex_poles=tuple(tuple(map(float, c)) for c in nf.complex_poles),
        normalized=str(nf), wn=wn, zeta=zeta)


def _nichols_png(result, thesis_G) -> bytes:
    from hydroqft.plotting import reproduce as figures
    from hydroqft.plotting.nichols import plot_nichols_comparison

    # a sampled design's bounds are its w-plane problem's: L0 = G(jnu) P0_w(jnu) there (the
    # Tustin controllers' response at the warped frequency nu)
    d = getattr(result, "w_problem", None) or result.problem
    bounds, where = result.bounds.at(d.omega), ""
    if d is not result.problem:     # labelled with the true frequencies, drawn at nu
        from hydroqft.qft.sampled import dewarp

        bounds = dataclasses.replace(bounds, omega=dewarp(bounds.omega,
                                                          result.problem.sample_rate))
        where = " (w-plane of the sampled loop)"
    name = result.problem.name.split("@")[0]
    human = {"force_nonlinear": "Force loop", "position": "Position loop"}.get(name, name)
    fig = plot_nichols_comparison(
        bounds, {"L0, thesis G": thesis_G * d.nominal,
                 "L0, hydroqft G": result.controller * d.nominal},
        design_omega=d.omega,
        title=f"{human} over our family: QFT bounds and L0 = G P0 (nominal plant), the "
              f"thesis's G and hydroqft's kept G{where}")
    return figures.png_bytes(fig)


def _write_reports(tmp: Path, prefix: str, designs: QftDesigns) -> None:
    for variant, rep in designs.reports().items():
        atomic_write_json(tmp / f"{prefix}_{variant}.json",
                          summary_json_safe(rep.to_json()))


def run_qft(ctx: Context) -> QftStep:
    from hydroqft.qft.design import available_designs

    if ctx.controller_set is not None:
        return _file_controllers(ctx)
    designs: dict[str, QftDesigns] = {}
    coeffs: dict[str, ModeCoefficients] = {}
    skipped = []
    seed = ctx.cfg.qft_seed
    # the full run's design over the thesis's linear family depends on nothing below:
    # it runs in a second process meanwhile (the same result, docs/reproduce.md)
    linear = (Background(_linear_design, seed)
              if not ctx.quick and "force_linear" in available_designs() else None)
    try:
        return _run_qft(ctx, designs, coeffs, skipped, seed, linear)
    finally:
        if linear is not None:
            linear.cancel()


def _linear_design(seed: int) -> Any:
    """design() of the shipped force_linear problem (the thesis's Table 4.1 family)."""
    from hydroqft.qft.design import design, load_design

    return design(load_design("force_linear"), seed=seed)


def _run_qft(ctx: Context, designs: dict, coeffs: dict, skipped: list, seed: int,
             linear: Background | None) -> QftStep:
    from hydroqft.controllers.library import get

    with staged_directory(ctx.out / "qft") as tmp:
        problems = {mode: _problems(ctx, file, kind, dkind, mode)
                    for mode, file, kind, dkind in MODES}
        # the thesis's G/F over both families depend on no design: a second process
        # verifies them meanwhile (the same results)
        thesis_job = Background(_thesis_analyses, problems, nice=LATER_NICE)
        try:
            rigs = _rig_designs(ctx, problems)
            thesis = thesis_job.result()
        finally:
            thesis_job.cancel()
        nichols = {mode: Background(_nichols_png, rigs[mode][0].design,
                                    get(problems[mode][0].thesis_G), nice=LATER_NICE)
                   for mode in problems}
        try:
            return _qft_entries(ctx, tmp, designs, coeffs, skipped, problems, rigs, thesis,
                                nichols, linear)
        finally:
            for job in nichols.values():
                job.cancel()


def _thesis_analyses(problems: dict[str, tuple]) -> dict[str, Any]:
    """The thesis's G/F verified over each mode's family and the thesis's, by mode, and
    the shipped force_linear problem's (None when not shipped)."""
    from hydroqft.qft.design import analyze, as_run, available_designs, load_design

    out: dict[str, Any] = {mode: (as_run(analyze(d)), as_run(analyze(base)))
                           for mode, (base, d, _, _) in problems.items()}
    out["force_linear"] = (as_run(analyze(load_design("force_linear")))
                           if "force_linear" in available_designs() else None)
    return out


def _qft_entries(ctx: Context, tmp: Path, designs: dict, coeffs: dict, skipped: list,
                 problems: dict, rigs: dict, thesis: dict, nichols: dict,
                 linear: Background | None) -> QftStep:
    from hydroqft.controllers.library import get
    from hydroqft.qft.design import analyze, as_run

    thesis_limits: dict[str, Background] = {}
    for mode, file, kind, dkind in MODES:
        t0 = time.perf_counter()
        base, d, extra, dist = problems[mode]
        rig, rig_s = rigs[mode]
        kept = rig.design
        # a later round designed over another family (grown, or the rig's own) and
        # asked more margin: "ours" is then its G/F checked over our family with the
        # file's own margins, the round's own verification "ours_as_designed"
        first = rig.rounds[rig.chosen].round == 1
        ours = kept if first else as_run(analyze(d, kept.controller, kept.prefilter))
        on_thesis = as_run(analyze(base, kept.controller, kept.prefilter))
        if _limit_needed(ctx, d, ours) and _limit_needed(ctx, base, on_thesis):
            # over the thesis's family too, in a second process while ours is computed
            thesis_limits[mode] = Background(_limit, ctx, base, on_thesis, "the thesis's")
        entry = QftDesigns(
            design_file=file, family="+".join([kind, *extra]),
            disturbance_family=dkind if dist is not None else
            f"{file} file's (no {dkind} family)",
            ours=ours, ours_as_designed=None if first else kept,
            thesis_on_our_family=thesis[mode][0], thesis_on_thesis_family=thesis[mode][1],
            ours_on_thesis_family=on_thesis, rig=rig, limit=_limit(ctx, d, ours))
        G, F = ours.controller, ours.prefilter
        ctx.controllers[mode] = {"G": G, "F": F}
        thesis_G, thesis_F = get(base.thesis_G), get(base.thesis_F)
        coeffs[mode] = ModeCoefficients(coefficients(G), coefficients(F),
                                        coefficients(thesis_G), coefficients(thesis_F),
                                        (base.thesis_G, base.thesis_F))
        _write_reports(tmp, mode, entry)
        atomic_write_json(tmp / f"{mode}_rig.json", summary_json_safe(rig.to_json()))
        atomic_write_csv(tmp / f"{mode}_rig_rounds.csv", rig.to_pandas())
        try:
            atomic_write_bytes(tmp / f"{mode}_nichols.png", nichols[mode].result())
            entry = dataclasses.replace(entry, nichols=f"qft/{mode}_nichols.png")
        except Exception as exc:  # a figure is not worth failing the step for
            interrupt = interrupt_in(exc)
            if interrupt is not None:
                raise interrupt from None
            skipped.append({"item": f"{mode} Nichols chart", "reason": one_line(exc)})
        designs[mode] = entry
        ctx.log(f"QFT designs: {mode} (satisfied: {ours.satisfied}; rig: "
                f"{'passed' if rig.passed else 'not passed'} in {len(rig.rounds)} "
                "round(s))", rig_s + time.perf_counter() - t0)
    try:
        for mode, job in thesis_limits.items():
            t0 = time.perf_counter()
            designs[mode] = dataclasses.replace(designs[mode], thesis_limit=job.result())
            _write_reports(tmp, mode, designs[mode])
            ctx.log(f"QFT limit over the thesis's family: {mode} (computed meanwhile in "
                    "a second process; the wait)" if job.forked else
                    f"QFT limit over the thesis's family: {mode}",
                    time.perf_counter() - t0)
    finally:
        for job in thesis_limits.values():
            job.cancel()
    if thesis["force_linear"] is not None:
        t0 = time.perf_counter()
        entry = QftDesigns(design_file="force_linear",
                           thesis_on_thesis_family=thesis["force_linear"],
                           ours_on_thesis_family=None if linear is None else
                           linear.result())
        _write_reports(tmp, "force_linear", entry)
        designs["force_linear"] = entry
        ctx.log("QFT designs: force_linear" + (" (designed in a second process "
                "meanwhile; the wait)" if linear is not None and linear.forked else ""),
                time.perf_counter() - t0)
    else:
        skipped.append({"item": "force_linear", "reason": "design file force_linear is "
                        "not shipped in hydroqft/qft/data"})
    step = QftStep(designs, coeffs, {m: dict(c) for m, c in ctx.controllers.items()},
                   tuple(skipped))
    atomic_write_json(tmp / "controllers.json", step.controllers_json())
    return step


#: the mode whose design through the rig runs in a second process (full, quick): the
#: shorter one on the default rig (benchmarks/reproduce_profile*.md), since the second
#: process simulates on one thread while this one has the cores
BACKGROUND_MODE = {False: "position", True: "force"}


def _rig_designs(ctx: Context, problems: dict[str, tuple]) -> dict[str, tuple[Any, float]]:
    """Every mode's design through the rig with its seconds: one of them
    (:data:`BACKGROUND_MODE`) in a second process meanwhile
    (:class:`~hydroqft._safety.Background`: the same result), the others here."""
    other = BACKGROUND_MODE[ctx.quick]
    job = Background(_timed_design_on_rig, ctx, other, problems[other][1])
    try:
        out = {mode: _timed_design_on_rig(ctx, mode, problems[mode][1])
               for mode in problems if mode != other}
        out[other] = job.result()
    finally:
        job.cancel()
    return {mode: out[mode] for mode in problems}


def _timed_design_on_rig(ctx: Context, mode: str, problem: Any) -> tuple[Any, float]:
    t0 = time.perf_counter()
    return _design_on_rig(ctx, mode, problem), time.perf_counter() - t0


def _problems(ctx: Context, file: str, kind: str, dkind: str, mode: str
              ) -> tuple[Any, Any, list[str], Any]:
    """The design file on the run's rig, the same problem over our families, the extra
    family kinds joined in and the disturbance family (or None)."""
    from hydroqft.qft.design import load_design, with_family

    base = load_design(file, rig=ctx.params)     # the loop runs at the rig's rate
    fam = ctx.families.get(kind)
    if fam is None:
        raise HydroqftError(f"no {kind} family from step 1")
    dist = ctx.families.get(dkind)
    extra = [k for k in EXTRA_DESIGN_FAMILIES.get(mode, ()) if k in ctx.families]
    plants = list(fam.transfer_functions)
    for k in extra:
        plants += ctx.families[k].transfer_functions
    d = with_family(base, plants,
                    disturbance=None if dist is None else spread_members(dist),
                    name=f"{file}@hydroqft-family")
    return base, d, extra, dist


def _file_controllers(ctx: Context) -> QftStep:
    """Step 2 with ``reproduce --controllers FILE``: no design; the file's G/F of each
    mode it holds, verified over our families beside the thesis's G/F (the mode's design
    file's specs, at the rig's rate), and written to ``qft/controllers.json``."""
    from hydroqft.controllers.library import get
    from hydroqft.qft.design import analyze, as_run

    ctl = ctx.controller_set
    designs: dict[str, QftDesigns] = {}
    coeffs: dict[str, ModeCoefficients] = {}
    with staged_directory(ctx.out / "qft") as tmp:
        for mode, file, kind, dkind in MODES:
            t0 = time.perf_counter()
            base, d, extra, dist = _problems(ctx, file, kind, dkind, mode)
            pair = ctl.pairs.get(mode)
            G, F = (None, None) if pair is None else (pair.G, pair.F)
            entry = QftDesigns(
                design_file=file, family="+".join([kind, *extra]),
                disturbance_family=dkind if dist is not None else
                f"{file} file's (no {dkind} family)",
                ours=None if G is None else as_run(analyze(d, G, F)),
                thesis_on_our_family=as_run(analyze(d)),
                thesis_on_thesis_family=as_run(analyze(base)),
                ours_on_thesis_family=None if G is None else as_run(analyze(base, G, F)))
            if G is not None:
                ctx.controllers[mode] = {"G": G, "F": F}
            coeffs[mode] = ModeCoefficients(coefficients(G), coefficients(F),
                                            coefficients(get(base.thesis_G)),
                                            coefficients(get(base.thesis_F)),
                                            (base.thesis_G, base.thesis_F))
            _write_reports(tmp, mode, entry)
            designs[mode] = entry
            ctx.log(f"QFT designs: {mode}: " + (
                f"no design, the controllers of {ctl.source} (satisfied over our family: "
                f"{entry.ours.satisfied})" if G is not None else
                f"no design, {ctl.source} has no {mode} controller"),
                time.perf_counter() - t0)
        step = QftStep(designs, coeffs, {m: dict(c) for m, c in ctx.controllers.items()},
                       controllers_file=ctl.source)
        atomic_write_json(tmp / "controllers.json", step.controllers_json())
    return step


#: the design loop through the rig: most designs per mode (full, quick)
RIG_ROUNDS = {False: 4, True: 3}


def _limit_needed(ctx: Context, problem: Any, ours: Any) -> bool:
    """Whether :func:`_limit` computes: a full run, a sampled loop, and ``ours`` (a
    design or its verification) misses a required margin."""
    from hydroqft.qft.design import as_run

    checked = as_run(ours.verification if hasattr(ours, "verification") else ours)
    return not (ctx.quick or problem.sample_rate is None
                or getattr(checked, "margins_met", True))


def _limit(ctx: Context, problem: Any, ours: Any, family: str = "our") -> Any:
    """What any controller keeps over ``problem``'s family (ours, or the thesis's) at
    the rig's rate, when ours misses a required margin there (:func:`_limit_needed`;
    None otherwise)."""
    from hydroqft.qft.frontier_limit import margin_limit

    if not _limit_needed(ctx, problem, ours):
        return None
    t0 = time.perf_counter()
    lim = margin_limit(problem)
    ctx.log(f"QFT limit of any controller over {family} family at {problem.sample_rate:g} "
            f"Hz: least margin over required <= {lim.uniform_db:+.2f} dB",
            time.perf_counter() - t0)
    return lim


def _design_on_rig(ctx: Context, mode: str, problem: Any) -> Any:
    """Our design of ``mode`` closed through the nonlinear rig: the robustness sweep's
    scenario, box, samples and seed (:func:`hydroqft.studies.rig_design.design_on_rig`)."""
    import os

    from hydroqft.studies.rig_design import design_on_rig

    name, kind = next((n, k) for n, k in ROBUSTNESS if k == mode)
    sc = ctx.scenario(name)
    return design_on_rig(problem, sc, ctx.sweep_box(kind), rounds=RIG_ROUNDS[ctx.quick],
                         samples=robustness_samples(ctx), seed=ctx.cfg.family_seed,
                         workers=min(2, os.cpu_count() or 1), design_seed=ctx.cfg.qft_seed,
                         maxiter=ctx.maxiter)
