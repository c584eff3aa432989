"""The result of a QFT design: the verdict, the optimisers' view, the reason it failed.

:class:`DesignResult` is what :func:`~hydroqft.qft.design.design` returns: the
dense-grid verification (the verdict), the bounds the loop was shaped against, the
optimisers' own view (:class:`OptimizerInfo`: loop shaper, prefilter fit and every
:class:`DesignRound` of the refinement), the typed reason a design does not verify
(:class:`Infeasibility`) and how dense the template had to be.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydroqft._display import html_table, panel_axes, short_repr
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.analysis import VerificationResult
from hydroqft.qft.bounds import BoundSet, template_density
from hydroqft.qft.checks import margin_items, verdict_head
from hydroqft.qft.loopshaping import LoopShapingResult
from hydroqft.qft.prefilter import NO_BAND, PrefilterFit
from hydroqft.qft.problem import DesignProblem

__all__ = ["EMPTY_BOUND", "LOOP_NOT_FOUND", "NICHOLS_OMEGA", "NO_PREFILTER_BAND",
           "STRUCTURE_TOO_SMALL", "VERIFICATION", "DesignResult", "DesignRound",
           "Infeasibility", "OptimizerInfo", "loop_curve"]


@dataclass(frozen=True)
class DesignRound:
    """One round of :func:`~hydroqft.qft.design.design`'s refinement.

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
        Plants of the template the round designed on
        (:func:`~hydroqft.qft.design.design` refines it when a twice denser template
        finds a violation).
    short_of_margin : tuple of str
        Specs met but short of their required margin.
    bounds_tightened : bool
        The bounds were tightened by the specs' required margins (False once no loop met
        the tightened bounds and :func:`~hydroqft.qft.design.design` fell back to the
        specs as given).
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
    """The optimisers' own view of a :func:`~hydroqft.qft.design.design` run (the verdict is
    the verification's).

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
    """Why :func:`~hydroqft.qft.design.design` returned a design that does not verify, and where.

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

    @classmethod
    def of(cls, shaped: LoopShapingResult, bounds: BoundSet, fit: PrefilterFit | None,
           res: VerificationResult) -> Infeasibility | None:
        """The typed reason a design does not verify (``None`` when it does).

        Parameters
        ----------
        shaped : LoopShapingResult
            The loop shaper's result for the returned controller.
        bounds : BoundSet
            The bounds it was shaped against.
        fit : PrefilterFit or None
            The prefilter fit (``None`` without a tracking spec).
        res : VerificationResult
            The dense-grid verification (the verdict).

        Returns
        -------
        Infeasibility or None
        """
        if res.ok:
            return None
        if not shaped.feasible:
            count = bounds.composite.count
            empty = [float(bounds.omega[f]) for f in range(bounds.omega.size)
                     if np.all(count[f] == 0)]
            if empty:
                return cls(EMPTY_BOUND, empty[0], f"no |L0| satisfies the composite "
                           f"bound at {empty[0]:g} rad/s")
            return cls(LOOP_NOT_FOUND, shaped.binding_frequency, shaped.message)
        if fit is not None and not fit.feasible:
            reason = NO_PREFILTER_BAND if fit.reason == NO_BAND else STRUCTURE_TOO_SMALL
            what = ("the closed loops spread more than |Tu|/|Tl|: no F exists"
                    if reason == NO_PREFILTER_BAND else
                    f"no prefilter of the structures tried fits the band (best: "
                    f"{fit.structure}, {fit.worst_margin_db:.3g} dB)")
            return cls(reason, fit.binding_frequency,
                       f"{what} at {fit.binding_frequency:g} rad/s")
        worst = min(res.checks, key=lambda c: c.worst_margin_db, default=None)
        if worst is None or worst.satisfied:
            return cls(VERIFICATION, float("nan"), "every spec is met on the dense grid, "
                       "but a closed loop of the family is unstable")
        w = float(worst.worst_frequency)
        return cls(VERIFICATION, w, f"{worst.name} violated by "
                   f"{-worst.worst_margin_db:.3g} dB at {w:g} rad/s on the dense grid")


#: :attr:`Infeasibility.reason` values
EMPTY_BOUND = "empty_bound"
LOOP_NOT_FOUND = "loop_not_found"
NO_PREFILTER_BAND = "no_prefilter_band"
STRUCTURE_TOO_SMALL = "structure_too_small"
VERIFICATION = "verification"


#: frequencies (rad/s) of the ``L0`` curve drawn on the Nichols chart (plus the design's)
NICHOLS_OMEGA = np.geomspace(1e-3, 1e3, 1000)


def loop_curve(problem: DesignProblem, G: TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    """``L0 = P0 G`` on :data:`NICHOLS_OMEGA` and the design frequencies, for figures.

    Parameters
    ----------
    problem : DesignProblem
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
    """Result of :func:`~hydroqft.qft.design.design`.

    Parameters
    ----------
    problem : DesignProblem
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
        How dense the template had to be (see :func:`~hydroqft.qft.design.design`): ``refinable``,
        ``designed_on`` and ``verified_on`` (``{n_plants, n_per_axis}``), ``refinements``
        and ``adequate`` (the design meets its specs on the denser template too).
    """

    problem: DesignProblem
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
        matplotlib.figure.Figure
            The figure of ``ax`` (or the new one).
        """
        from hydroqft.plotting.qft import draw_nichols

        d = self.problem
        w, L0 = loop_curve(d, self.controller)
        return draw_nichols(self.bounds.at(d.omega), L0, omega_L0=w, design_omega=d.omega,
                            ax=ax, title=title or f"{d.name}: bounds and L0",
                            note=f"G = {self.controller}").figure

    def plot(self, ax=None):
        """Nichols chart next to the verification margins over frequency.

        Parameters
        ----------
        ax : (matplotlib.axes.Axes, matplotlib.axes.Axes) or None
            The Nichols and the margins axes to draw into (default: a new figure).

        Returns
        -------
        matplotlib.figure.Figure
        """
        if ax is None:
            from hydroqft.plotting.qft import design_figure

            fig, ax = design_figure()
        ax_n, ax_m = panel_axes(ax, 2, "Nichols chart, margins over frequency")
        self.nichols(ax=ax_n)
        return self.verification.plot(ax=ax_m)

    def to_pandas(self):
        """The margins of every spec over frequency, one row per spec and frequency.

        Returns
        -------
        pandas.DataFrame
            Column ``spec`` then :meth:`~hydroqft.qft.analysis.SpecCheck.to_pandas`'s:
            ``omega`` (rad/s), ``worst_plant_margin_db`` (dB), ``frequency_margin_db``
            (dB), ``informative`` (and, for tracking, ``allowed_spread_db``,
            ``spread_db``, dB); the per-spec digest is ``verification.to_pandas()``.
        """
        import pandas as pd

        frames = [c.to_pandas().assign(spec=c.name) for c in self.verification.checks]
        df = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame({"spec": []})
        return df[["spec", *[k for k in df.columns if k != "spec"]]]

    def __repr__(self) -> str:
        d = self.problem
        items = [("plants", len(d.family)), *margin_items(self.verification)]
        if self.infeasibility is not None:
            items.append(("infeasibility", self.infeasibility.detail))
        return short_repr(type(self).__name__, verdict_head(self.verification, d.name), items)

    def _repr_html_(self) -> str:
        return html_table(self, self.verification.to_pandas())
