"""QFT design files (TOML): load a design problem, analyse a given design or run one.

A design file states the plant family, the specifications, the design
frequencies, the controller and prefilter structures and, optionally, the
thesis's own controller and prefilter; its format and its reader
(:func:`load_design`) live in :mod:`hydroqft.qft.design_file`.

:func:`analyze` verifies a controller/prefilter pair (default the thesis's)
over the family with :func:`hydroqft.qft.analysis.verify`; :func:`design`
computes the bounds, shapes the loop (:func:`~hydroqft.qft.loopshaping.shape_loop`),
fits the prefilter and then verifies the result the same way.  Both return
the same JSON-ready keys; the verdict is always the verification's.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import VerificationResult, nominal_stability, verify
from hydroqft.qft.bounds import BoundSet, compute_bounds, template_density
from hydroqft.qft.design_file import (
    DATA_DIR,
    available_designs,
    check_design_frequencies,
    load_design,
    pair_plants,
)
from hydroqft.qft.loopshaping import (
    ControllerStructure,
    DirectChecks,
    LoopShapingResult,
    shape_loop,
)
from hydroqft.qft.prefilter import (
    NO_BAND,
    STRUCTURES,
    PrefilterFit,
    fit_prefilter,
    prefilter_band,
)
from hydroqft.qft.specs import (
    Spec,
    tracking_spec,
)
from hydroqft.qft.templates import PlantFamily

__all__ = ["DATA_DIR", "Design", "DesignResult", "DesignRound", "Infeasibility",
           "OptimizerInfo", "analyze", "as_run",
           "as_design", "available_designs", "design", "load_design", "with_family"]


@dataclass(frozen=True, eq=False)
class Design:
    """A loaded design problem (see the module docstring for the file format).

    Build one with :func:`load_design` or :meth:`from_parts`.

    Parameters
    ----------
    name : str
        Name of the problem.
    description : str
        One-line description.
    family : PlantFamily
        The plant family (transfer functions, e.g. N/V or m/V).
    nominal : TransferFunction
        The nominal plant ``P0``.
    specs : tuple of Spec
        The specifications.
    omega : numpy.ndarray, rad/s
        Design frequencies.
    extra_omega : numpy.ndarray, rad/s
        Bound frequencies used by :func:`design` only.
    structure : ControllerStructure
        Form of the controller ``G``.
    prefilter_structure : str
        Form of the prefilter ``F`` (a key of ``STRUCTURES``).
    thesis_G, thesis_F : str or None
        Names in :mod:`hydroqft.controllers.library` of the thesis's controller and
        prefilter.
    tracking : Spec or None
        The tracking spec among ``specs``.
    seed : int
        Seed of the loop shaper's global search.
    maxiter : int
        Iterations of the loop shaper's global search.
    dense_ratio : float
        Ratio of the geometric grid :func:`design` also bounds (0: off).
    bounds_w_lo : tuple of float or None, rad/s
        Per spec, the lowest frequency at which :func:`design` bounds it
        (``None``: the spec's own ``w_lo``).
    disturbance_tfs : tuple of TransferFunction
        The disturbance paths ``P2`` of input-disturbance specs (e.g. N/N or m/N).
    path : str or None
        The design file read.
    raw : dict
        The file's parsed tables.
    G, F : TransferFunction or None
        The design's own controller and prefilter (``[controller] G``,
        ``[prefilter] F``, e.g. saved by ``hydroqft qft shape``); :func:`analyze`
        verifies them by default, before the thesis pair.
    sample_rate : float or None, Hz
        Rate of the sampled loop the controller runs in (``[loop] sample_rate``; a
        design file's default is the rig's ``f_samp``, 200 Hz); ``None``: a continuous
        design.  A sampled design is made and verified on the sampled loop
        (:mod:`hydroqft.qft.sampled`).
    delay : float, s
        Computation delay from the sample to the held output (``[loop] delay``; default
        0, as on the rig, which applies ``u[k]`` at the sample instant ``k T``).
    """

    name: str
    description: str
    family: PlantFamily
    nominal: TransferFunction
    specs: tuple
    omega: np.ndarray
    extra_omega: np.ndarray
    structure: ControllerStructure
    prefilter_structure: str
    thesis_G: str | None = None
    thesis_F: str | None = None
    tracking: Spec | None = None
    seed: int = 0
    maxiter: int = 150
    dense_ratio: float = 1.1
    bounds_w_lo: tuple = ()
    disturbance_tfs: tuple = ()
    path: str | None = None
    raw: dict = field(default_factory=dict, repr=False)
    G: TransferFunction | None = None
    F: TransferFunction | None = None
    sample_rate: float | None = None
    delay: float = 0.0

    @property
    def sampled(self) -> bool:
        """True for a sampled-data design (a sample rate is set)."""
        return self.sample_rate is not None

    @classmethod
    def from_parts(cls, family, specs, frequencies, structure, *, nominal=None,
                   prefilter_structure: str = "2 real poles", extra_frequencies=(),
                   name: str = "design", description: str = "", seed: int = 0,
                   maxiter: int = 150, dense_ratio: float = 1.1,
                   sample_rate: float | str | None = None, delay: float = 0.0) -> Design:
        """A design problem from Python objects (the notebook route; same meaning as the
        TOML keys): ``family`` a :class:`PlantFamily` of transfer functions (or a list of
        hydroqft / python-control transfer functions), ``specs`` spec objects,
        ``frequencies`` the design frequencies, ``structure`` a
        :class:`ControllerStructure` or a mapping such as ``{"integrators": 1,
        "real_zeros": 2, "complex_poles": 1}``; ``nominal`` defaults to the family's.

        Parameters
        ----------
        family : PlantFamily or sequence of TransferFunction
            The plants (transfer functions, e.g. N/V).
        specs : sequence of Spec
            The specifications (at least one).
        frequencies : array_like, rad/s
            The design frequencies.
        structure : ControllerStructure or mapping
            Form of the controller ``G``.
        nominal : TransferFunction, optional
            The nominal plant (default: the family's).
        prefilter_structure : str
            Form of the prefilter (a key of ``STRUCTURES``).
        extra_frequencies : sequence of float, rad/s
            Bound frequencies used by :func:`design` only.
        name, description : str
            Name and description of the problem.
        seed, maxiter : int
            Seed and iterations of the loop shaper's global search.
        dense_ratio : float
            0 (off) or the ratio, in (1, 10], of the geometric grid
            :func:`design` also bounds.
        sample_rate : float, "rig" or None, Hz
            Rate of the sampled loop (``"rig"``: the rig parameters' ``f_samp``);
            ``None`` or 0 (default here): a continuous design.
        delay : float, s
            Computation delay of the sampled loop (>= 0).

        Returns
        -------
        Design
            The validated problem.
        """
        from hydroqft.lti.transfer import as_transfer_function

        if not isinstance(family, PlantFamily):
            family = PlantFamily.from_transfer_functions(list(family))
        if family.transfer_functions is None:
            raise HydroqftError("Design.from_parts needs a family of transfer functions "
                                "(the nominal-stability check needs P0 as a rational TF)")
        nominal = (family.nominal_plant if nominal is None
                   else as_transfer_function(nominal, "nominal"))
        specs = tuple(specs)
        if not specs:
            raise HydroqftError("no specifications given; pass at least one spec")
        check_design_frequencies(frequencies, "frequencies")
        check_design_frequencies(list(extra_frequencies), "extra_frequencies")
        omega = _freqs(frequencies, "frequencies")
        dense_ratio = _check_problem(specs, omega, prefilter_structure, dense_ratio)
        st = (structure if isinstance(structure, ControllerStructure)
              else ControllerStructure.from_mapping(structure))
        from hydroqft.qft.sampled import check_loop

        fs, tau = check_loop(sample_rate, delay)
        return cls(name=name, description=description, family=family, nominal=nominal,
                   sample_rate=fs, delay=tau, specs=specs, omega=omega,
                   extra_omega=_freqs(list(extra_frequencies), "extra_frequencies"),
                   structure=st, prefilter_structure=prefilter_structure,
                   tracking=tracking_spec(specs), seed=int(seed), maxiter=int(maxiter),
                   dense_ratio=dense_ratio, bounds_w_lo=(None,) * len(specs))


# --------------------------------------------------------------------------- parsing
def _library_tf(name: str) -> TransferFunction:
    from hydroqft.controllers.library import get

    try:
        return get(name)
    except Exception as exc:  # ScenarioError -> HydroqftError with the design context
        raise HydroqftError(str(exc)) from None


def _check_problem(specs, omega: np.ndarray, prefilter_structure: str, dense_ratio,
                   where: str = "") -> float:
    """Checks shared by design files and :meth:`Design.from_parts`; returns dense_ratio."""
    if omega.size == 0:
        raise HydroqftError(f"{where}no design frequencies; give at least one")
    for w in omega:
        if not any(sp.w_lo <= w <= sp.w_hi for sp in specs):
            raise HydroqftError(f"{where}design frequency {w:g} rad/s is outside the "
                                "frequency range of every spec; remove it or widen a spec's "
                                "w_lo/w_hi")
    if prefilter_structure not in STRUCTURES:
        raise HydroqftError(f"{where}prefilter structure {prefilter_structure!r} unknown; use "
                            f"one of {list(STRUCTURES)}")
    if (isinstance(dense_ratio, bool) or not isinstance(dense_ratio, (int, float))
            or not (dense_ratio == 0 or 1.0 < dense_ratio <= 10.0)):
        raise HydroqftError(f"{where}dense_ratio must be 0 (off) or a number in (1, 10]")
    return float(dense_ratio)


def _freqs(v, what: str) -> np.ndarray:
    w = np.asarray(v if v is not None else [], dtype=float)
    if w.ndim != 1 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise HydroqftError(f"{what} must be a list of frequencies > 0 (rad/s)")
    return np.unique(w)


def _median_member(tfs: list[TransferFunction], omega: np.ndarray) -> int:
    """Index of the plant closest (log magnitude and phase) to the family's median response."""
    r = np.array([t.freqresp(omega) for t in tfs])
    feat = np.concatenate([20.0 * np.log10(np.abs(r)), np.unwrap(np.angle(r), axis=1)
                           * (20.0 / np.pi)], axis=1)
    return int(np.argmin(np.sum((feat - np.median(feat, axis=0)) ** 2, axis=1)))


def with_family(design: Design | str | os.PathLike, plants, *, nominal=None,
                disturbance=None, name: str | None = None) -> Design:
    """The design problem of ``design`` over another plant family (same specs, frequencies,
    structures).

    ``plants``: transfer functions (for example ``FamilyResult.transfer_functions``)
    or a :class:`PlantFamily` of them; ``nominal``: a transfer function, an index into
    ``plants`` or ``None`` (the member closest to the family's median frequency response at
    the design frequencies).  ``disturbance``: the ``P2`` family of input-disturbance specs
    (default: the design file's); as in :func:`load_design`, every plant is paired with
    every disturbance plant.

    Parameters
    ----------
    design : Design, str or path-like
        A design problem or a design file.
    plants : sequence of TransferFunction or PlantFamily
        The new plant family (e.g. N/V).
    nominal : TransferFunction or int, optional
        The nominal plant, or an index into ``plants``.
    disturbance : sequence of TransferFunction, optional
        The disturbance paths ``P2`` (e.g. N/N or m/N).
    name : str, optional
        Name of the new problem (default: the old one's).

    Returns
    -------
    Design
        The problem with the new family, nominal and disturbance paths.
    """
    from hydroqft.lti.transfer import as_transfer_function, is_control_system

    d = as_design(design)
    if isinstance(plants, PlantFamily):
        plants = plants.transfer_functions or []
    plants = [as_transfer_function(t, f"with_family: plant {k}")
              for k, t in enumerate(list(plants))]
    if not plants:
        raise HydroqftError("with_family: plants must be a non-empty list of transfer "
                            "functions")
    if is_control_system(nominal):
        nominal = as_transfer_function(nominal, "with_family: nominal")
    if disturbance is not None:
        disturbance = [as_transfer_function(t, f"with_family: disturbance plant {k}")
                       for k, t in enumerate(list(disturbance))]
    if nominal is None:
        nominal = plants[_median_member(plants, d.omega)]
    elif not isinstance(nominal, TransferFunction):
        if isinstance(nominal, bool) or not isinstance(nominal, (int, np.integer)) \
                or not -len(plants) <= int(nominal) < len(plants):
            raise HydroqftError("with_family: nominal must be a TransferFunction or an index "
                                "into plants")
        nominal = plants[int(nominal)]
    dist = list(d.disturbance_tfs if disturbance is None else disturbance)
    if disturbance is not None and (not dist or not all(isinstance(t, TransferFunction)
                                                        for t in dist)):
        raise HydroqftError("with_family: disturbance must be a non-empty list of "
                            "TransferFunction")
    p2 = None
    if dist:
        plants, p2 = pair_plants(plants, dist)
    specs = tuple(s.with_disturbance_plants(p2) for s in d.specs)
    family = PlantFamily.from_transfer_functions(plants, nominal=nominal)
    return dataclasses.replace(d, name=name or d.name, family=family, nominal=nominal,
                               specs=specs, tracking=tracking_spec(specs),
                               disturbance_tfs=tuple(dist))


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class DesignRound:
    """One round of :func:`design`'s refinement.

    Parameters
    ----------
    round : int
        Round number (0 first).
    bound_frequencies, direct_frequencies : int
        How many bound frequencies and exact closed-loop check frequencies it used.
    prefilter_fixed : bool
        The loop was shaped against a fixed prefilter (exact ``|F T_k|`` checks).
    tracking_slack_db : float, dB
        Spread the tracking bounds left unused.
    loop_feasible : bool
        The shaped loop met its bounds and checks and was nominally stable.
    violated : tuple of str
        Specs the dense-grid verification found violated.
    n_plants : int
        Plants of the template the round designed on (:func:`design` refines it when a
        twice denser template finds a violation).
    short_of_margin : tuple of str
        Specs met but short of their required margin.
    bounds_tightened : bool
        The bounds were tightened by the specs' required margins (False once no loop met
        the tightened bounds and :func:`design` fell back to the specs as given).
    """

    round: int
    bound_frequencies: int
    direct_frequencies: int
    prefilter_fixed: bool
    tracking_slack_db: float
    loop_feasible: bool
    violated: tuple[str, ...]
    n_plants: int = 0
    short_of_margin: tuple[str, ...] = ()
    bounds_tightened: bool = True

    def to_json(self) -> dict:
        """The round as JSON-ready data.

        Returns
        -------
        dict
            The same keys as the fields (``violated`` as a list).
        """
        return {"round": self.round, "bound_frequencies": self.bound_frequencies,
                "direct_frequencies": self.direct_frequencies,
                "prefilter_fixed": self.prefilter_fixed,
                "tracking_slack_db": self.tracking_slack_db,
                "loop_feasible": self.loop_feasible, "violated": list(self.violated),
                "n_plants": self.n_plants, "short_of_margin": list(self.short_of_margin),
                "bounds_tightened": self.bounds_tightened}


@dataclass(frozen=True, eq=False)
class OptimizerInfo:
    """The optimisers' own view of a :func:`design` run (the verdict is the verification's).

    Parameters
    ----------
    loop : LoopShapingResult
        The loop shaper's result for the returned controller.
    prefilter_fit : PrefilterFit or None
        The prefilter fit (``None`` without a tracking spec).
    rounds : tuple of DesignRound
        Every refinement round.
    """

    loop: LoopShapingResult
    prefilter_fit: PrefilterFit | None
    rounds: tuple[DesignRound, ...]

    def to_json(self) -> dict:
        """The optimisers' results as JSON-ready data.

        Returns
        -------
        dict
            ``{loop, prefilter_fit, rounds}``: :meth:`LoopShapingResult.to_json`,
            :meth:`PrefilterFit.to_json` (or ``None``) and one
            :meth:`DesignRound.to_json` per round.
        """
        return {"loop": self.loop.to_json(),
                "prefilter_fit": None if self.prefilter_fit is None
                else self.prefilter_fit.to_json(),
                "rounds": [r.to_json() for r in self.rounds]}


@dataclass(frozen=True)
class Infeasibility:
    """Why :func:`design` returned a design that does not verify, and where.

    ``reason`` is one of :data:`EMPTY_BOUND` (no ``|L0|`` at any phase satisfies the
    composite bound at ``binding_frequency``), :data:`LOOP_NOT_FOUND` (the bounds are not
    empty, but no controller of the structure met them and kept the nominal loop stable),
    :data:`NO_PREFILTER_BAND` (the loop meets its bounds, but the closed loops spread more
    than ``|Tu|/|Tl|`` at ``binding_frequency``: no ``F`` exists),
    :data:`STRUCTURE_TOO_SMALL` (a band exists everywhere, but no prefilter of the
    structures tried follows it) or :data:`VERIFICATION` (loop and prefilter fit, but the
    dense-grid verification finds a violation, e.g. between bound frequencies).

    Parameters
    ----------
    reason : str
        One of the constants above.
    binding_frequency : float, rad/s
        Where the problem binds.
    detail : str
        One line in words.
    """

    reason: str
    binding_frequency: float
    detail: str

    def to_json(self) -> dict:
        """The reason as JSON-ready data.

        Returns
        -------
        dict
            ``{reason, binding_frequency (rad/s), detail}``.
        """
        w = float(self.binding_frequency)
        return {"reason": self.reason, "binding_frequency": w if np.isfinite(w) else None,
                "detail": self.detail}


#: :attr:`Infeasibility.reason` values
EMPTY_BOUND = "empty_bound"
LOOP_NOT_FOUND = "loop_not_found"
NO_PREFILTER_BAND = "no_prefilter_band"
STRUCTURE_TOO_SMALL = "structure_too_small"
VERIFICATION = "verification"


def _infeasibility(shaped: LoopShapingResult, bounds: BoundSet, fit: PrefilterFit | None,
                   res: VerificationResult) -> Infeasibility | None:
    """The typed reason a design does not verify (``None`` when it does)."""
    if res.ok:
        return None
    if not shaped.feasible:
        count = bounds.composite.count
        empty = [float(bounds.omega[f]) for f in range(bounds.omega.size)
                 if np.all(count[f] == 0)]
        if empty:
            return Infeasibility(EMPTY_BOUND, empty[0], f"no |L0| satisfies the composite "
                                 f"bound at {empty[0]:g} rad/s")
        return Infeasibility(LOOP_NOT_FOUND, shaped.binding_frequency, shaped.message)
    if fit is not None and not fit.feasible:
        reason = NO_PREFILTER_BAND if fit.reason == NO_BAND else STRUCTURE_TOO_SMALL
        what = ("the closed loops spread more than |Tu|/|Tl|: no F exists"
                if reason == NO_PREFILTER_BAND else
                f"no prefilter of the structures tried fits the band (best: {fit.structure}, "
                f"{fit.worst_margin_db:.3g} dB)")
        return Infeasibility(reason, fit.binding_frequency,
                             f"{what} at {fit.binding_frequency:g} rad/s")
    worst = min(res.checks, key=lambda c: c.worst_margin_db, default=None)
    if worst is None or worst.satisfied:
        return Infeasibility(VERIFICATION, float("nan"), "every spec is met on the dense grid, "
                             "but a closed loop of the family is unstable")
    w = float(worst.worst_frequency)
    return Infeasibility(VERIFICATION, w, f"{worst.name} violated by "
                         f"{-worst.worst_margin_db:.3g} dB at {w:g} rad/s on the dense grid")


#: frequencies (rad/s) of the ``L0`` curve drawn on the Nichols chart (plus the design's)
NICHOLS_OMEGA = np.geomspace(1e-3, 1e3, 1000)


def loop_curve(problem: Design, G: TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    """``L0 = P0 G`` on :data:`NICHOLS_OMEGA` and the design frequencies, for figures.

    Parameters
    ----------
    problem : Design
        The design problem (``P0`` and the design frequencies).
    G : TransferFunction
        The controller.

    Returns
    -------
    omega : numpy.ndarray, rad/s
    L0 : numpy.ndarray, complex
    """
    w = np.unique(np.concatenate([NICHOLS_OMEGA, problem.omega]))
    return w, (problem.nominal * G).freqresp(w)


@dataclass(frozen=True, eq=False)
class DesignResult:
    """Result of :func:`design`.

    Parameters
    ----------
    problem : Design
        The design problem.
    verification : VerificationResult
        Dense-grid verification of the designed ``G``/``F`` (the verdict).
    bounds : BoundSet
        The bounds the returned loop was shaped against (all bound frequencies of the
        round that produced it, tracking bounds with that round's slack).
    optimizer : OptimizerInfo
        Loop shaper, prefilter fit and refinement rounds.
    infeasibility : Infeasibility or None
        Why the design does not verify (``None`` when it does).
    adequacy : dict or None
        How dense the template had to be (see :func:`design`): ``refinable``,
        ``designed_on`` and ``verified_on`` (``{n_plants, n_per_axis}``), ``refinements``
        and ``adequate`` (the design meets its specs on the denser template too).
    """

    problem: Design
    verification: VerificationResult
    bounds: BoundSet
    optimizer: OptimizerInfo
    infeasibility: Infeasibility | None = None
    adequacy: dict | None = None

    @property
    def controller(self) -> TransferFunction:
        """The designed controller ``G``."""
        return self.verification.controller

    @property
    def prefilter(self) -> TransferFunction | None:
        """The designed prefilter ``F`` (``None`` without a tracking spec)."""
        return self.verification.prefilter

    @property
    def nominal_stable(self) -> bool:
        """Nominal closed loop ``1 + P0 G`` stable, without RHP cancellations."""
        return bool(self.verification.nominal_stable)

    @property
    def satisfied(self) -> bool:
        """Every spec met on the dense verification grid."""
        return self.verification.satisfied

    @property
    def ok(self) -> bool:
        """Every spec met and every closed loop of the family stable."""
        return self.verification.ok

    @property
    def verdict(self) -> bool:
        """All specs met (:attr:`VerificationResult.verdict`)."""
        return self.verification.verdict

    @property
    def margin_shortfall(self) -> list[dict]:
        """Specs met on the dense grid but short of their required margin, and by how much.

        Empty when every required margin is kept (or a spec is violated outright: then
        :attr:`infeasibility` says why).  A sampled design's come from the sampled loop.

        Returns
        -------
        list of dict
            ``{spec, margin_db, required_margin_db, short_db, binding_frequency}`` (dB, dB,
            dB, dB, rad/s) per spec short of its margin.
        """
        return [{"spec": c.name, "margin_db": float(c.informative_margin_db),
                 "required_margin_db": float(c.required_margin_db),
                 "short_db": float(c.required_margin_db - c.informative_margin_db),
                 "binding_frequency": float(c.binding_frequency)}
                for c in self.verification.checks if c.satisfied and not c.required_met]

    def to_json(self) -> dict:
        """The design as JSON-ready data (``hydroqft qft design --json``).

        Returns
        -------
        dict
            :meth:`VerificationResult.to_json` plus ``optimizer``
            (:meth:`OptimizerInfo.to_json`), ``template`` (how dense the template is,
            :func:`~hydroqft.qft.bounds.template_density`, with ``adequacy``: how dense
            it had to be), ``infeasibility`` (:meth:`Infeasibility.to_json`, ``None``
            when the design verifies) and ``margin_shortfall``
            (:attr:`margin_shortfall`).
        """
        return {**self.verification.to_json(), "optimizer": self.optimizer.to_json(),
                "template": {**template_density(self.problem.family, self.bounds),
                             "adequacy": self.adequacy},
                "infeasibility": None if self.infeasibility is None
                else self.infeasibility.to_json(),
                "margin_shortfall": self.margin_shortfall}

    def nichols(self, ax=None, *, title: str | None = None):
        """Nichols chart of the composite bounds at the design frequencies and ``L0 = P0 G``.

        Parameters
        ----------
        ax : matplotlib.axes.Axes or None
            Axes to draw into (default: a new figure's).
        title : str or None
            Axes title (default: the design's name).

        Returns
        -------
        matplotlib.axes.Axes
        """
        from hydroqft.plotting.qft import draw_nichols

        d = self.problem
        w, L0 = loop_curve(d, self.controller)
        return draw_nichols(self.bounds.at(d.omega), L0, omega_L0=w, design_omega=d.omega,
                            ax=ax, title=title or f"{d.name}: bounds and L0",
                            note=f"G = {self.controller}")

    def plot(self):
        """Nichols chart next to the verification margins over frequency.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from hydroqft.plotting.qft import design_figure

        fig, (ax_n, ax_m) = design_figure()
        self.nichols(ax=ax_n)
        self.verification.plot(ax=ax_m)
        return fig


# --------------------------------------------------------------------------- running
def _verification(d: Design, G: TransferFunction, F: TransferFunction | None,
                  source: str, family: PlantFamily | None = None) -> VerificationResult:
    res = verify(d.family if family is None else family, G, F, d.specs)
    return dataclasses.replace(res, nominal=nominal_stability(d.nominal, G), design=d.name,
                               source=source)


def as_design(problem: Design | str | os.PathLike) -> Design:
    """A :class:`Design` as it is, or the design file loaded by :func:`load_design`.

    Parameters
    ----------
    problem : Design, str or path-like
        A design problem, a design file path or a shipped design's name.

    Returns
    -------
    Design
    """
    return problem if isinstance(problem, Design) else load_design(problem)


def analyze(design: Design | str | os.PathLike, G: TransferFunction | None = None,
            F: TransferFunction | None = None) -> VerificationResult:
    """Verify ``G``/``F`` (default the design file's own pair, else the thesis's) over the family.

    Parameters
    ----------
    design : Design, str or path-like
        The design problem (see :func:`as_design`).
    G, F : TransferFunction or None
        Controller and prefilter; default the design file's own pair
        (``[controller] G``, ``[prefilter] F``), else its thesis pair.

    Returns
    -------
    VerificationResult
        With ``design``, ``source`` (``"file"``, ``"thesis"`` or ``"given"``), ``controller``,
        ``prefilter`` and ``nominal`` set; :meth:`VerificationResult.to_json` gives
        ``{design, source, controller, prefilter, nominal_stable, family_stable,
        satisfied, ok, specs}``; for a sampled design (:attr:`Design.sampled`) also
        ``sampled``: the same checks of the implemented discrete loop
        (:func:`hydroqft.qft.sampled.verify_sampled`, a
        :class:`~hydroqft.qft.sampled.AnalysisResult`).
    """
    from hydroqft.lti.transfer import as_transfer_function

    d = as_design(design)
    source = "given"
    G = None if G is None else as_transfer_function(G, "G")
    F = None if F is None else as_transfer_function(F, "F")
    if G is None and d.G is not None:
        G, source = d.G, "file"
        F = d.F if F is None else F
    if G is None:
        if d.thesis_G is None:
            raise HydroqftError(f"design {d.name!r} names no thesis controller; pass G")
        G = _library_tf(d.thesis_G)
        source = "thesis"
    if F is None and d.thesis_F is not None and source == "thesis":
        F = _library_tf(d.thesis_F)
    res = _verification(d, G, F, source)
    if d.sampled:
        from hydroqft.qft.sampled import with_sampled

        res = with_sampled(res, d)
    return res


def as_run(res: VerificationResult) -> VerificationResult:
    """An :func:`analyze` result as the rig runs the pair: the sampled loop's verification
    (:attr:`~hydroqft.qft.sampled.AnalysisResult.sampled`, Tustin ``G``/``F``, ZOH plant)
    for a sampled design, else the result itself.

    Parameters
    ----------
    res : VerificationResult
        What :func:`analyze` returned.

    Returns
    -------
    VerificationResult
    """
    sampled = getattr(res, "sampled", None)
    return res if sampled is None else sampled


#: prefilter structures tried after the design file's own, simplest first
_PREFILTER_FALLBACK = ("2 real poles", "1 zero 2 poles", "3 real poles", "1 zero 3 poles",
                       "complex poles", "1 pole complex poles")
#: step (dB) by which design() narrows the tracking band when no prefilter fits
TRACKING_SLACK_STEP_DB = 0.25
#: tracking spread design() leaves unused from the start (``Tracking.slack_db``, bounds
#: only; at most half the allowed spread): room for the prefilter between grid points
TRACKING_SAFETY_DB = 0.05


#: dB: a polished loop costlier than the best one so far by more than this is searched
#: for again globally (seeded with it) after :func:`design` adds checks
RESEARCH_DB = 0.1
#: dB: a spec's worst margin that drops by more than this from the template to the twice
#: denser one shows the template too sparse (:func:`design` then continues on the denser)
TEMPLATE_GAP_DB = 0.02
#: most plants of the denser template :func:`design` verifies its result on
MAX_ADEQUACY_PLANTS = 5000
#: most template refinements (``n -> 2n - 1`` per axis) :func:`design` makes
MAX_TEMPLATE_REFINEMENTS = 3


def _tightened(specs, slack_db: float):
    """Tracking specs whose bounds ask for ``slack_db`` less spread (see ``Tracking``)."""
    if slack_db <= 0:
        return list(specs)
    return [s.with_tracking_slack(slack_db) for s in specs]


def _local_minima(w: np.ndarray, m: np.ndarray, below: float = 0.0,
                  limit: int = 4) -> list[float]:
    """Up to ``limit`` frequencies of the deepest local minima of ``m`` below ``below``."""
    idx = [i for i in range(m.size) if m[i] < below
           and (i == 0 or m[i] <= m[i - 1]) and (i == m.size - 1 or m[i] <= m[i + 1])]
    idx.sort(key=lambda i: m[i])
    return [float(w[i]) for i in idx[:limit]]


def _denser(family: PlantFamily) -> PlantFamily | None:
    """The twice denser template of a grid family (``None``: none, or too many plants)."""
    counts = family.grid_counts
    if counts is None or int(np.prod([2 * k - 1 if k > 1 else 1 for k in counts.values()])
                             ) > MAX_ADEQUACY_PLANTS:
        return None
    return family.refined()


def _gap(sparse: VerificationResult, dense: VerificationResult) -> float:
    """dB: most a spec's worst margin drops from a template to its denser one, over the
    specs short of their required margin on the denser one (0 when none is)."""
    gaps = [a.worst_margin_db - b.worst_margin_db
            for a, b in zip(sparse.checks, dense.checks, strict=True)
            if b.worst_margin_db < b.required_margin_db and np.isfinite(a.worst_margin_db)
            and np.isfinite(b.worst_margin_db)]
    return max(gaps, default=0.0)


def _target(v: VerificationResult, tightened: bool) -> bool:
    """What a round aims at: every required margin with tightened bounds, else the specs."""
    return bool(v.margins_met if tightened else v.ok)


def _shortfalls(v: VerificationResult, checks=None) -> np.ndarray:
    """rad/s: the deepest local minima of each met spec's margin below its required one
    (over the frequencies where the margin is informative)."""
    add: list[float] = []
    for c in v.checks if checks is None else checks:
        if not c.margin_met or c.required_met:
            continue
        m = c.worst_plant_margin_db if c.frequency_margin_db is None else c.frequency_margin_db
        inf = np.ones(c.omega.size, bool) if c.informative is None else c.informative
        add.extend(_local_minima(c.omega[inf], m[inf], c.required_margin_db))
    return np.asarray(add, dtype=float)


def _short_band(v: VerificationResult) -> np.ndarray:
    """rad/s: every other verification frequency where a spec met short of its required
    margin is informative, the deepest shortfalls included (exact checks for them)."""
    short = [c for c in v.checks if c.margin_met and not c.required_met]
    w = [c.omega if c.informative is None else c.omega[c.informative] for c in short]
    if not w:
        return np.empty(0)
    grid = np.unique(np.concatenate(w))
    return np.unique(np.concatenate([grid[::2], _shortfalls(v, short)]))


def _density(family: PlantFamily | None) -> dict | None:
    return None if family is None else {"n_plants": len(family),
                                        "n_per_axis": family.grid_counts}


def _fit_prefilter(d: Design, G: TransferFunction, w_band: np.ndarray,
                   family: PlantFamily):
    w_band = w_band[d.tracking.active(w_band)]      # the band exists where tracking applies
    band = prefilter_band(family, G, d.tracking.Tu, d.tracking.Tl, w_band)
    order = [d.prefilter_structure] + [s for s in _PREFILTER_FALLBACK
                                       if s != d.prefilter_structure]
    corners = None
    if d.structure.upper_frequency is not None:
        # a sampled controller's band holds the prefilter's corners too (it runs at fs)
        corners = (float(w_band.min()) / 10.0,
                   min(float(w_band.max()) * 10.0, d.structure.corner_limits(d.omega)[1]))
    best = None
    for st in order:
        fit = fit_prefilter(band, structure=st, corner_range=corners)
        if fit.feasible:
            return band, fit
        if best is None or fit.worst_margin_db > best.worst_margin_db:
            best = fit
    return band, best


def design(design: Design | str | os.PathLike, *, seed: int | None = None,
           maxiter: int | None = None, refine_rounds: int = 5,
           progress: bool = False) -> DesignResult:
    """Bounds -> loop shaping -> prefilter fit -> :func:`verify`, refined until verified.

    Every spec's bounds are tightened by its required margin
    (:meth:`~hydroqft.qft.specs.Spec.tightened`: ``|f| <= W 10^(-margin/20)``; tracking
    asks for that much less spread); when no loop of the structure meets the tightened
    bounds, the design falls back to the specs as given (``DesignRound.bounds_tightened``
    False) and verification reports the margins it keeps.  Bounds are exact only at their
    frequencies, so a
    loop can still violate a spec between them (near a lightly damped disturbance
    resonance, say).  After each round the result is verified on the dense grid; the
    deepest violations of each failed spec (and the deepest shortfalls of a spec met
    short of its required margin) are added to the bound frequencies as exact checks and
    the loop is re-shaped from the previous optimum, by a polish and by a global search
    seeded with it, keeping the cheaper controller that meets the bounds (at most
    ``refine_rounds`` times).  When the tracking band is wide enough but no prefilter of
    the file's structure fits it, the other structures of :data:`_PREFILTER_FALLBACK`
    are tried; if none fits, the best prefilter found is fixed and the loop is re-shaped
    with exact ``|F T_k|`` checks at the violated frequencies (it adapts its closed-loop
    shape to that ``F``); from the third round on the tracking band is also narrowed by
    :data:`TRACKING_SLACK_STEP_DB` per round, which gives the prefilter room.

    Template adequacy: a design is only as safe as its template is dense.  When the
    family is a grid over a box (:meth:`PlantFamily.from_box`), every round whose loop
    meets its bounds (or its specs) is verified again on the twice denser template
    (:meth:`PlantFamily.refined`, at most :data:`MAX_ADEQUACY_PLANTS` plants); where that
    finds a violation or a margin short of the required one that the template does not,
    or a spec's worst margin lower by more than :data:`TEMPLATE_GAP_DB`, the design
    continues on the denser template (bounds, exact checks and verification; at most
    :data:`MAX_TEMPLATE_REFINEMENTS` times), and the verdict is the denser template's.
    :attr:`DesignResult.adequacy` says how dense the template had to be.

    The verdict (:attr:`DesignResult.verification`) comes from the dense-grid
    verification only; :attr:`DesignResult.optimizer` holds the shaper's and prefilter
    fit's own view and the rounds; :attr:`DesignResult.infeasibility` the typed reason
    when it does not verify.  A sampled design (:attr:`Design.sampled`) is made in the w-plane and
    verified on the sampled loop (:func:`hydroqft.qft.sampled.design_sampled`).

    Parameters
    ----------
    design : Design, str or path-like
        The design problem (see :func:`as_design`).
    seed, maxiter : int or None
        Optimiser seed and iterations (default the design's).
    refine_rounds : int
        Most refinement rounds after the first (template refinements come on top).
    progress : bool
        Report the rounds on stderr (:func:`hydroqft.progress.progress_bar`: a bar on a
        terminal, a line at most every 10 s elsewhere).

    Returns
    -------
    DesignResult
        ``to_json()`` gives the keys of :func:`analyze`'s result plus ``optimizer``.
    """
    from hydroqft.progress import progress_bar
    from hydroqft.qft.analysis import default_verification_grid

    d = as_design(design)
    if d.sampled:
        from hydroqft.qft.sampled import design_sampled

        return design_sampled(d, seed=seed, maxiter=maxiter, refine_rounds=refine_rounds,
                              progress=progress)
    seed = d.seed if seed is None else seed
    maxiter = d.maxiter if maxiter is None else maxiter
    w_dense = np.empty(0)
    if d.dense_ratio > 0:
        wmax = float(d.omega.max())
        n = int(np.ceil(np.log(1000.0) / np.log(d.dense_ratio))) + 1
        w_dense = np.geomspace(wmax / 100.0, 10.0 * wmax, n)
    w_bounds = np.unique(np.concatenate([d.omega, d.extra_omega, w_dense]))
    given = [s if lo is None else dataclasses.replace(s, w_lo=max(s.w_lo, lo))
             for s, lo in zip(d.specs, d.bounds_w_lo, strict=True)]
    specs0 = [s.tightened() for s in given]
    tightened = any(s.required_margin_db > 0 for s in given)
    w_band = default_verification_grid(800)
    slack = max(TRACKING_SAFETY_DB, 0.0 if d.tracking is None
                else d.tracking.required_margin_db)
    tight = _tightened(specs0, slack)   # the specs whose exact checks keep the margins
    margin_polish = False           # this round polishes a loop against the required margins
    fam = d.family
    denser = _denser(fam)
    refinements = 0
    x0 = None
    rounds = []
    w_direct = np.empty(0)
    F_direct = None
    bounds = None
    best = None

    def quality(res):
        hard = min((c.worst_margin_db for c in res.checks), default=np.inf)
        soft = min((c.informative_margin_db - c.required_margin_db for c in res.checks),
                   default=np.inf)
        return (bool(res.ok), bool(res.margins_met), float(soft if res.ok else hard))

    total = (refine_rounds + 1 + (MAX_TEMPLATE_REFINEMENTS if denser is not None else 0)
             + int(tightened))
    bar = progress_bar(total=refine_rounds + 1, desc=f"design {d.name}", unit="round",
                       enabled=progress, leave=False)     # one more per extra round
    used = 0                        # refinement rounds spent on frequencies and slack
    for rnd in range(total):
        specs_r = _tightened(specs0, slack)
        if bounds is None or rounds[-1].tracking_slack_db != slack:
            bounds = compute_bounds(fam, specs_r, w_bounds)
        direct = None
        if w_direct.size:
            direct = DirectChecks(fam, tight if margin_polish else specs_r, w_direct,
                                  F=F_direct)
        kw = dict(seed=seed, maxiter=maxiter, direct=direct,
                  upper_frequency=d.structure.upper(d.omega))
        # tightened bounds one global search cannot meet: fall back rather than restart
        shaped = shape_loop(bounds, d.nominal, d.structure, x0=x0, polish_only=x0 is not None,
                            restarts=0 if tightened and x0 is None else 2, **kw)
        if x0 is not None and not margin_polish and (
                not shaped.feasible or shaped.hf_gain_db > best[1].hf_gain_db + RESEARCH_DB):
            # the polished optimum misses the bounds once checks were added, or costs more
            # than the last one: a global search seeded with it, and the cheaper controller
            # meeting the bounds
            again = shape_loop(bounds, d.nominal, d.structure, x0=x0, **kw)
            if (again.feasible, -again.cost) > (shaped.feasible, -shaped.cost):
                shaped = again
        G, F, fit, band = shaped.G, None, None, None
        if d.tracking is not None:
            band, fit = _fit_prefilter(d, G, w_band, fam)
            F = fit.F
        res = _verification(d, G, F, "design", fam)
        on_denser = None
        if denser is not None and (res.ok or shaped.feasible):
            on_denser = _verification(d, G, F, "design", denser)
        verdict = res if on_denser is None else on_denser
        rounds.append(DesignRound(rnd, int(w_bounds.size), int(w_direct.size),
                                  F_direct is not None, slack, bool(shaped.feasible),
                                  tuple(verdict.violated), len(fam),
                                  tuple(verdict.short_of_margin), tightened))
        bar.update(1)
        if best is None or quality(verdict) > best[0]:
            best = (quality(verdict), shaped, verdict, fit, bounds, fam,
                    fam if on_denser is None else denser)
        if _target(verdict, tightened):
            break
        if on_denser is not None and (
                (_target(res, tightened) and not _target(on_denser, tightened))
                or (res.ok and not on_denser.ok) or _gap(res, on_denser) > TEMPLATE_GAP_DB):
            # met on its template, not on the twice denser one, or that one finds a margin
            # the template does not see: the template is too sparse
            if refinements == MAX_TEMPLATE_REFINEMENTS:
                break
            fam, denser, bounds = denser, _denser(denser), None
            refinements += 1
            bar.total += 1
            x0 = shaped.x
            continue
        if not shaped.feasible and F_direct is None and tightened:
            # no loop meets the bounds tightened by the required margins everywhere (the
            # bounds are interpolated between phases, off by a few hundredths of a dB, and
            # err either way): bounds from the specs as given, the required margins kept as
            # exact checks where this loop falls short of them
            specs0, tightened, slack, bounds, x0 = given, False, TRACKING_SAFETY_DB, None, None
            if verdict.ok:          # a polish of this loop against them
                w_direct = np.unique(np.concatenate([w_direct, _short_band(verdict)]))
                x0, margin_polish = shaped.x, True
            bar.total += 1
            continue
        margin_polish = False
        if used == refine_rounds:
            break
        used += 1
        if not shaped.feasible:
            if F_direct is None:
                break       # the bounds themselves cannot be met: more frequencies won't help
            # the loop cannot follow that fixed prefilter: back to spread checks + slack
            F_direct = None
            slack += TRACKING_SLACK_STEP_DB
            x0 = best[1].x
            continue
        add: list[float] = []
        for spec, c in zip(d.specs, verdict.checks, strict=True):
            if c.required_met or (c.satisfied and not tightened):
                continue
            if c.margin_met:            # met, short of its required margin
                add.extend(_shortfalls(verdict, [c]))
            elif spec.is_tracking and band is not None:
                bad = band.infeasible_frequencies
                if bad.size:        # the loop lets the closed loops spread too much there
                    add.extend(float(w) for w in bad[np.argsort(band.width_db[~band.feasible])]
                               [:4])
                else:               # no prefilter of the structures fits the band's shape:
                    F_direct = F    # let the loop adapt its shape to the best F found
                    add.extend(_local_minima(c.omega, c.worst_plant_margin_db))
                    if used >= 3:
                        slack += TRACKING_SLACK_STEP_DB
            else:
                add.extend(_local_minima(c.omega, c.worst_plant_margin_db))
        new = np.setdiff1d(np.asarray(add, dtype=float), w_direct)
        if new.size == 0 and rounds[-1].tracking_slack_db == slack:
            break
        w_direct = np.unique(np.concatenate([w_direct, new]))
        x0 = shaped.x
    bar.close()
    _, shaped, res, fit, bounds, fam, vfam = best
    adequacy = {"refinable": d.family.grid_counts is not None,
                "designed_on": _density(fam), "verified_on": _density(vfam),
                "refinements": refinements,
                "adequate": bool(vfam is not fam and res.ok)}
    return DesignResult(problem=d, verification=res, bounds=bounds,
                        optimizer=OptimizerInfo(loop=shaped, prefilter_fit=fit,
                                                rounds=tuple(rounds)),
                        infeasibility=_infeasibility(shaped, bounds, fit, res),
                        adequacy=adequacy)
