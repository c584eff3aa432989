"""QFT design: run a design, analyse a given pair, the problem over another family.

:func:`design` computes the bounds, shapes the loop
(:func:`~hydroqft.qft.loopshaping.shape_loop`), fits the prefilter and verifies the
result, refined round by round (:mod:`hydroqft.qft.refine`, one
:class:`~hydroqft.qft.refine.RefinementSettings`); :func:`analyze` verifies a
controller/prefilter pair (default the file's own, else the thesis's) over the family
with :func:`hydroqft.qft.analysis.verify`.  Both return the same JSON-ready keys; the
verdict is always the verification's.  The problem is a
:class:`~hydroqft.qft.problem.DesignProblem`, read from a design file by
:func:`~hydroqft.qft.design_file.load_design`; the result a
:class:`~hydroqft.qft.result.DesignResult`.  Every name this module exported before
the split is still importable from it.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from typing import Any

from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import VerificationResult
from hydroqft.qft.design_file import DATA_DIR as DATA_DIR
from hydroqft.qft.design_file import as_design as as_design
from hydroqft.qft.design_file import available_designs as available_designs
from hydroqft.qft.design_file import load_design as load_design
from hydroqft.qft.problem import DesignProblem
from hydroqft.qft.refine import RefinementSettings, refine
from hydroqft.qft.result import EMPTY_BOUND as EMPTY_BOUND
from hydroqft.qft.result import LOOP_NOT_FOUND as LOOP_NOT_FOUND
from hydroqft.qft.result import NICHOLS_OMEGA as NICHOLS_OMEGA
from hydroqft.qft.result import NO_PREFILTER_BAND as NO_PREFILTER_BAND
from hydroqft.qft.result import STRUCTURE_TOO_SMALL as STRUCTURE_TOO_SMALL
from hydroqft.qft.result import VERIFICATION as VERIFICATION
from hydroqft.qft.result import DesignResult
from hydroqft.qft.result import DesignRound as DesignRound
from hydroqft.qft.result import Infeasibility as Infeasibility
from hydroqft.qft.result import OptimizerInfo as OptimizerInfo
from hydroqft.qft.result import loop_curve as loop_curve
from hydroqft.qft.sampled import design_sampled

# the names that moved to problem/result/design_file are re-exported above (X as X) and
# documented where they live; "Design" is the deprecated name of DesignProblem (module
# __getattr__ below)
__all__ = ["analyze", "as_run", "design", "with_family"]


# --------------------------------------------------------------------------- running
def _library_tf(name: str) -> TransferFunction:
    from hydroqft.controllers.library import get

    try:
        return get(name)
    except Exception as exc:  # ScenarioError -> HydroqftError with the design context
        raise HydroqftError(str(exc)) from None


def analyze(design: DesignProblem | str | os.PathLike, G: TransferFunction | None = None,
            F: TransferFunction | None = None) -> VerificationResult:
    """Verify ``G``/``F`` (default the design file's own pair, else the thesis's) over the family.

    Parameters
    ----------
    design : DesignProblem, str or path-like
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
        satisfied, ok, specs}``; for a sampled design (:attr:`DesignProblem.sampled`) also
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
    res = d.verify(G, F, source=source)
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

    Raises
    ------
    HydroqftError
        A sampled design whose pair cannot be verified on the sampled loop (a pole at or
        above the Nyquist frequency, which the rig refuses too): never the continuous
        result in its place.
    """
    sampled = getattr(res, "sampled", None)
    error = getattr(res, "sampled_error", None)
    if sampled is None and error is not None:
        raise HydroqftError(f"design {res.design!r} runs sampled, and its sampled loop "
                            f"cannot be verified: {error}")
    return res if sampled is None else sampled


def with_family(design: DesignProblem | str | os.PathLike, plants, *, nominal=None,
                disturbance=None, name: str | None = None) -> DesignProblem:
    """The design problem of ``design`` over another plant family (same specs, frequencies,
    structures): :meth:`DesignProblem.with_family` of :func:`as_design` ``(design)``.

    Parameters
    ----------
    design : DesignProblem, str or path-like
        A design problem or a design file.
    plants : sequence of TransferFunction or PlantFamily
        The new plant family (e.g. N/V).
    nominal : TransferFunction or int, optional
        The nominal plant, or an index into ``plants`` (default: the member closest to
        the family's median frequency response at the design frequencies).
    disturbance : sequence of TransferFunction, optional
        The disturbance paths ``P2`` (e.g. N/N or m/N; default: the problem's).
    name : str, optional
        Name of the new problem (default: the old one's).

    Returns
    -------
    DesignProblem
        The problem with the new family, nominal and disturbance paths.
    """
    return as_design(design).with_family(plants, nominal=nominal, disturbance=disturbance,
                                         name=name)


def design(design: DesignProblem | str | os.PathLike, *, seed: int | None = None,
           maxiter: int | None = None, refine_rounds: int | None = None,
           progress: bool = False, settings: RefinementSettings | None = None
           ) -> DesignResult:
    """Bounds -> loop shaping -> prefilter fit -> :func:`verify`, refined until verified.

    Every spec's bounds are tightened by its required margin
    (:meth:`~hydroqft.qft.specs.Spec.tightened`: ``|f| <= W 10^(-margin/20)``; tracking
    asks for that much less spread); when no loop of the structure meets the tightened
    bounds, the design falls back to the specs as given (``DesignRound.bounds_tightened``
    False) and verification reports the margins it keeps.  Bounds are exact only at their
    frequencies, so a loop can still violate a spec between them (near a lightly damped
    disturbance resonance, say).  After each round the result is verified on the dense
    grid; the deepest violations of each failed spec (and the deepest shortfalls of a spec
    met short of its required margin) are added to the bound frequencies as exact checks
    and the loop is re-shaped from the previous optimum, by a polish and by a global
    search seeded with it, keeping the cheaper controller that meets the bounds (at most
    ``refine_rounds`` times).  When the tracking band is wide enough but no prefilter of
    the file's structure fits it, the other structures of
    :attr:`RefinementSettings.prefilter_fallback` are tried; if none fits, the best
    prefilter found is fixed and the loop is re-shaped with exact ``|F T_k|`` checks at
    the violated frequencies (it adapts its closed-loop shape to that ``F``); from the
    third round on the tracking band is also narrowed by
    :attr:`RefinementSettings.tracking_slack_step_db` per round, which gives the
    prefilter room.

    Template adequacy: a design is only as safe as its template is dense.  When the
    family is a grid over a box (:meth:`PlantFamily.from_box`), every round whose loop
    meets its bounds (or its specs) is verified again on the twice denser template
    (:meth:`PlantFamily.refined`, at most :attr:`RefinementSettings.max_adequacy_plants`
    plants); where that finds a violation or a margin short of the required one that the
    template does not, or a spec's worst margin lower by more than
    :attr:`RefinementSettings.template_gap_db`, the design continues on the denser
    template (bounds, exact checks and verification; at most
    :attr:`RefinementSettings.max_template_refinements` times), and the verdict is the
    denser template's.  A grid family of more plants than
    :attr:`RefinementSettings.max_adequacy_plants` is designed on about half its points
    per axis (:meth:`PlantFamily.coarsened`) and every round verified on the family
    itself, by the same rules (the verdict is the family's).
    :attr:`DesignResult.adequacy` says how dense the template had to be.

    The verdict (:attr:`DesignResult.verification`) comes from the dense-grid
    verification only; :attr:`DesignResult.optimizer` holds the shaper's and prefilter
    fit's own view and the rounds; :attr:`DesignResult.infeasibility` the typed reason
    when it does not verify.  A sampled design (:attr:`DesignProblem.sampled`) is made in
    the w-plane and verified on the sampled loop
    (:func:`hydroqft.qft.sampled.design_sampled`).  The rounds follow one
    :class:`~hydroqft.qft.refine.RefinementSettings` (:func:`hydroqft.qft.refine.refine`).

    Parameters
    ----------
    design : DesignProblem, str or path-like
        The design problem (see :func:`as_design`).
    seed, maxiter : int or None
        Optimiser seed and iterations (default the settings', else the design's).
    refine_rounds : int or None
        Most refinement rounds after the first (template refinements come on top;
        default the settings', 5).
    progress : bool
        Report the rounds on stderr (:func:`hydroqft.progress.progress_bar`: a bar on a
        terminal, a line at most every 10 s elsewhere).
    settings : RefinementSettings, optional
        How the rounds proceed (default :class:`RefinementSettings` ()); ``seed``,
        ``maxiter`` and ``refine_rounds`` given here replace its fields.

    Returns
    -------
    DesignResult
        ``to_json()`` gives the keys of :func:`analyze`'s result plus ``optimizer``.
    """
    d = as_design(design)
    given = {k: v for k, v in (("seed", seed), ("maxiter", maxiter),
                               ("refine_rounds", refine_rounds)) if v is not None}
    s = RefinementSettings() if settings is None else settings
    if given:
        s = dataclasses.replace(s, **given)
    if d.sampled:
        return design_sampled(d, settings=s, progress=progress)
    return refine(d, s, progress=progress)


#: the refinement's module constants before 0.3, now :class:`RefinementSettings` fields
_MOVED_CONSTANTS = {"TRACKING_SLACK_STEP_DB": "tracking_slack_step_db",
                    "TRACKING_SAFETY_DB": "tracking_safety_db", "RESEARCH_DB": "research_db",
                    "TEMPLATE_GAP_DB": "template_gap_db",
                    "MAX_ADEQUACY_PLANTS": "max_adequacy_plants",
                    "MAX_TEMPLATE_REFINEMENTS": "max_template_refinements",
                    "_PREFILTER_FALLBACK": "prefilter_fallback"}


def __getattr__(name: str) -> Any:
    if name == "Design":
        warnings.warn("hydroqft.qft.design.Design is now DesignProblem "
                      "(hydroqft.qft.problem); the old name goes in hydroqft 0.4",
                      DeprecationWarning, stacklevel=2)
        return DesignProblem
    if name in _MOVED_CONSTANTS:
        field = _MOVED_CONSTANTS[name]
        warnings.warn(f"hydroqft.qft.design.{name} is now the default of "
                      f"RefinementSettings.{field} (hydroqft.qft.refine); the old name goes "
                      "in hydroqft 0.4", DeprecationWarning, stacklevel=2)
        return getattr(RefinementSettings(), field)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
