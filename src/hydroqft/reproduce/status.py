"""What every step of ``hydroqft reproduce`` shares: the run's settings
(:class:`RunInfo`), a step's status (:class:`StepStatus`) and the JSON of the
summary files without wall-clock timings (:func:`summary_json_safe`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from hydroqft._io import json_ready

__all__ = ["RunInfo", "StepStatus", "summary_json_safe"]


def summary_json_safe(obj: Any) -> Any:
    """:func:`hydroqft._io.json_ready` without wall-clock timings (``wall_time_s``,
    ``wall_time``), so that the summary files are reproducible.

    Parameters
    ----------
    obj : object
        Any nesting of mappings, sequences, numpy arrays and scalars, dataclasses or
        objects with ``to_json`` (values in SI units, as the steps hold them).

    Returns
    -------
    object
        The same data made of JSON types only (non-finite numbers become ``None``),
        with every ``wall_time_s`` / ``wall_time`` key dropped at any depth.
    """
    return json_ready(obj, drop_keys=("wall_time_s", "wall_time"))


# ------------------------------------------------------------------- run status
@dataclass(frozen=True)
class StepStatus:
    """Status of one step: ``status`` is ``ok``, ``failed`` or ``not run``; ``seconds``
    (s) its wall time; ``skipped`` the optional items it left out (item, reason).

    Attributes
    ----------
    index : int
        Position of the step in the run, from 1.
    name : str
        Short name of the step (``families``, ``qft``, ``scenarios``, ``contact``,
        ``report``).
    title : str
        The step's title, as printed in the log and the report.
    status : str
        ``"ok"``, ``"failed"`` or ``"not run"`` (default).
    error : str or None
        One-line error of a failed step.
    seconds : float or None, s
        Wall time of the step (``None`` when not run).
    skipped : tuple of mapping
        The optional items the step left out, each with its ``reason``.
    traceback : tuple of str or None
        The last lines of a failed step's traceback.
    """

    index: int
    name: str
    title: str
    status: str = "not run"
    error: str | None = None
    seconds: float | None = None
    skipped: tuple[Mapping[str, Any], ...] = ()
    traceback: tuple[str, ...] | None = None

    def to_json(self) -> dict[str, Any]:
        """The status as JSON-ready data (one entry of ``summary.json``'s ``steps``).

        Returns
        -------
        dict
            ``{index, name, title, status, error, seconds (s), skipped}``, plus
            ``traceback`` (list of str) for a failed step.
        """
        out = {"index": self.index, "name": self.name, "title": self.title,
               "status": self.status, "error": self.error, "seconds": self.seconds,
               "skipped": [dict(s) for s in self.skipped]}
        if self.traceback is not None:
            out["traceback"] = list(self.traceback)
        return out


@dataclass(frozen=True)
class RunInfo:
    """Version, mode, configuration (its JSON) and the family / design settings.

    Attributes
    ----------
    version : str
        hydroqft's version.
    quick : bool
        Quick mode (smaller families, fewer iterations and scenarios).
    config : mapping
        :meth:`hydroqft.reproduce.config.ReproduceConfig.to_json` of the config used.
    samples : int
        Parameter sets per equivalent family.
    outputs : int
        Acceptable outputs per parameter set.
    maxiter : int or None
        Loop-shaping iterations (``None``: each design file's own).
    seed : int
        Seed of the family sampling.
    """

    version: str
    quick: bool
    config: Mapping[str, Any]
    samples: int
    outputs: int
    maxiter: int | None
    seed: int

    def to_json(self) -> dict[str, Any]:
        """The settings as JSON-ready data (the head of ``summary.json``).

        Returns
        -------
        dict
            ``{hydroqft_version, quick, config, settings: {samples, outputs, maxiter,
            seed}}``.
        """
        return {"hydroqft_version": self.version, "quick": self.quick,
                "config": dict(self.config),
                "settings": {"samples": self.samples, "outputs": self.outputs,
                             "maxiter": self.maxiter, "seed": self.seed}}


