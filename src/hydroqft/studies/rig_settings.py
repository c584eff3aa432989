"""The knobs of the rig-closed design loop, as one frozen settings object.

:class:`RigDesignSettings` is what :func:`hydroqft.studies.rig_design.design_on_rig`
takes (the diffrax pattern of a strategy as a small object): how many rounds, how the
rig is swept and searched, what the later rounds design over, how much margin each
failing round adds, how the rig's plants are identified. Its defaults are the loop's
documented defaults; every field is checked when the object is made, with a one-line
:class:`~hydroqft.errors.HydroqftError` naming the field, the value and what it must be.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hydroqft.errors import HydroqftError

if TYPE_CHECKING:
    from hydroqft.sweep.spec import PassSpec

__all__ = ["FAMILIES", "FIT_WINDOW", "MARGIN_STEP_DB", "MAX_EXTRA_MARGIN_DB", "MIN_FIT_PERCENT",
           "SURVEY", "RigDesignSettings"]

#: record length fitted by Golubev's method, s (the transient; as the experimental route)
FIT_WINDOW = 1.5
#: lowest fit accepted for an identified plant, %
MIN_FIT_PERCENT = 50.0
#: margin (dB) added to every spec's required margin after each round failing on the rig
MARGIN_STEP_DB = 0.5
#: most margin (dB) added that way
MAX_EXTRA_MARGIN_DB = 1.5
#: box points surveyed on the rig (identified with the current controller) per failing
#: round when the loop designs over the rig's own family
SURVEY = 24
#: the families the later rounds can design over (see :mod:`hydroqft.studies.rig_design`)
FAMILIES = ("auto", "model", "rig")

#: fields that must be positive integers
_COUNTS = ("rounds", "samples", "max_conditions", "generations", "worst_case_maxiter",
           "workers", "survey")


@dataclass(frozen=True)
class RigDesignSettings:
    """How :func:`~hydroqft.studies.rig_design.design_on_rig` runs its loop.

    Parameters
    ----------
    rounds : int
        Most LTI designs (the first included).
    samples : int
        Latin-hypercube samples of each round's rig sweep.
    seed : int
        Seed of the sweeps (the same samples every round), of the worst-case search;
        the survey uses ``seed + 1``.
    spec : PassSpec, optional
        Pass/fail limits of the sweeps and of the worst case (``None``: the default
        :class:`~hydroqft.sweep.PassSpec()`, 2 % settling <= 1.5 s, overshoot <= 5 %,
        steady-state error and Tu/Tl envelope within 2 %); stored as a ``PassSpec``.
    near : float
        Conditions whose limit ratio is at least this (a fraction of a limit, in
        ``(0, 1]``) are identified too, so that the next design keeps its margin there.
    max_conditions : int
        Most conditions identified per round.
    generations : int
        Differential-evolution generations of each worst-case search.
    worst_case_maxiter : int
        Objective evaluations of the Powell polish after each worst-case search.
    workers : int
        Local processes of the sweeps and worst-case searches.
    design_seed, maxiter : int or None
        Seed and iterations of the loop shaper (``None``: the design's own).
    margin_step_db, max_extra_margin_db : float, dB
        After a round fails on the rig, the next round's design asks every spec for
        ``margin_step_db`` more margin than the last (at most ``max_extra_margin_db`` on
        top of the spec's own). ``0`` keeps the specs' own margins every round.
    family : {"auto", "model", "rig"}
        What the rounds after the first design over: the problem's family plus the
        identified plants (``"model"``), the rig's surveyed and identified plants only
        (``"rig"``), or ``"rig"`` once the first round misses its required margins over
        the model family (``"auto"``).
    survey : int
        Box points identified per failing round for the rig's family.
    fit_window : float, s
        Record length fitted by Golubev's method at each identified condition.
    min_fit_percent : float, %
        Fits below this are skipped (0 to 100).
    refit_prefilter : bool
        Judge each round's ``F`` by the sweep's limits on the sampled loop's steps over
        the round's family (pinned plants left out) and refit it in the time domain when
        they miss (:func:`hydroqft.studies.rig_prefilter.prefilter_for_rig`); default
        ``False``: the LTI design's ``F``, as the thesis designs it (``hydroqft
        commission`` turns it on).

    Raises
    ------
    HydroqftError
        A field out of its range (one line: the field, the value, what it must be).
    """

    rounds: int = 4
    samples: int = 400
    seed: int = 0
    spec: PassSpec | None = None
    near: float = 0.9
    max_conditions: int = 6
    generations: int = 10
    worst_case_maxiter: int = 100
    workers: int = 1
    design_seed: int | None = None
    maxiter: int | None = None
    margin_step_db: float = MARGIN_STEP_DB
    max_extra_margin_db: float = MAX_EXTRA_MARGIN_DB
    family: str = "auto"
    survey: int = SURVEY
    fit_window: float = FIT_WINDOW
    min_fit_percent: float = MIN_FIT_PERCENT
    refit_prefilter: bool = False

    def __post_init__(self) -> None:
        for what in _COUNTS:
            _check_int(what, getattr(self, what), positive=True)
        _check_int("seed", self.seed)
        for what in ("design_seed", "maxiter"):
            if getattr(self, what) is not None:
                _check_int(what, getattr(self, what), positive=what == "maxiter")
        if not (_is_number(self.near) and 0 < self.near <= 1):
            _fail(f"near must be in (0, 1], got {self.near!r}")
        for what in ("margin_step_db", "max_extra_margin_db"):
            v = getattr(self, what)
            if not (_is_number(v) and math.isfinite(v) and v >= 0):
                _fail(f"{what} must be a number of dB >= 0, got {v!r}")
        if self.family not in FAMILIES:
            _fail(f"family must be one of {', '.join(FAMILIES)}, got {self.family!r}")
        if not (_is_number(self.fit_window) and math.isfinite(self.fit_window)
                and self.fit_window > 0):
            _fail(f"fit_window must be a number of seconds > 0, got {self.fit_window!r}")
        if not (_is_number(self.min_fit_percent) and 0 <= self.min_fit_percent <= 100):
            _fail(f"min_fit_percent must be in [0, 100] %, got {self.min_fit_percent!r}")
        if not isinstance(self.refit_prefilter, bool):
            _fail(f"refit_prefilter must be True or False, got {self.refit_prefilter!r}")
        self._check_spec()

    def _check_spec(self) -> None:
        from hydroqft.sweep.spec import PassSpec

        if self.spec is None:
            object.__setattr__(self, "spec", PassSpec())
        elif not isinstance(self.spec, PassSpec):
            _fail(f"spec must be a PassSpec, got {type(self.spec).__name__}")

    @classmethod
    def from_keywords(cls, where: str, **knobs: Any) -> RigDesignSettings:
        """Settings from keyword arguments named as the fields.

        Parameters
        ----------
        where : str
            The caller's name, for the error of an unknown keyword.
        **knobs
            Field values; the others keep their defaults.

        Returns
        -------
        RigDesignSettings

        Raises
        ------
        TypeError
            A keyword that is no field (the nearest field named).
        HydroqftError
            A value out of its range.
        """
        names = [f.name for f in dataclasses.fields(cls)]
        for k in knobs:
            if k not in names:
                near = difflib.get_close_matches(k, names, n=1)
                hint = f"; did you mean {near[0]!r}?" if near else ""
                raise TypeError(f"{where}() got an unexpected keyword argument {k!r}{hint}")
        return cls(**knobs)


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _check_int(what: str, v: Any, positive: bool = False) -> None:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or (positive and v < 1):
        _fail(f"{what} must be {'a positive' if positive else 'an'} integer, got {v!r}")


def _fail(msg: str) -> None:
    raise HydroqftError(f"RigDesignSettings: {msg}")
