"""Typed results of the steps of ``hydroqft reproduce`` (frozen dataclasses).

Each step of :func:`hydroqft.reproduce.reproduce` returns one of
:class:`FamiliesStep` (:mod:`hydroqft.reproduce.families`), :class:`QftStep`
(:mod:`hydroqft.reproduce.designs`), :class:`ScenariosStep`
(:mod:`hydroqft.reproduce.scenarios`) or :class:`ContactStep`
(:mod:`hydroqft.reproduce.contact_task`), each defined beside the step that makes it;
:class:`RunSummary` holds them with the run's settings and step statuses
(:mod:`hydroqft.reproduce.status`). The report (:mod:`hydroqft.reproduce.report`) and
the thesis table (:mod:`hydroqft.reproduce.thesis`) read their attributes;
``summary.json`` is :meth:`RunSummary.to_json`. Metrics of a simulated run stay a
mapping ``metric name -> value`` (SI units), as in
:class:`hydroqft.sim.result.SimulationResult`.

The QFT design and analysis reports are the result objects that
:func:`hydroqft.qft.design.design` (:class:`~hydroqft.qft.design.DesignResult`) and
:func:`~hydroqft.qft.design.analyze` (:class:`~hydroqft.qft.analysis.VerificationResult`)
return.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hydroqft.reproduce.contact_task import CExport, ContactStep
from hydroqft.reproduce.designs import (
    ControllerCoefficients,
    ModeCoefficients,
    QftDesigns,
    QftStep,
)
from hydroqft.reproduce.families import FamiliesStep, FamilyEntry
from hydroqft.reproduce.scenarios import (
    CharacterizationEntry,
    RobustnessEntry,
    RobustnessRun,
    RobustnessStep,
    ScenarioEntry,
    ScenariosStep,
)
from hydroqft.reproduce.status import RunInfo, StepStatus, summary_json_safe
from hydroqft.reproduce.verdict import variant_summary

__all__ = ["CExport", "CharacterizationEntry", "ContactStep", "ControllerCoefficients",
           "FamiliesStep", "FamilyEntry", "ModeCoefficients", "QftDesigns", "QftStep",
           "RobustnessEntry", "RobustnessRun",
           "RobustnessStep", "RunInfo", "RunSummary", "ScenarioEntry", "ScenariosStep",
           "StepStatus", "summary_json_safe"]


@dataclass(frozen=True)
class RunSummary:
    """Everything a reproduce run computed: settings, step statuses and the step results
    (``None`` for a step that did not run or failed).

    Attributes
    ----------
    info : RunInfo
        Version, mode and settings.
    steps : tuple of StepStatus
        The status of every step, in order.
    families : FamiliesStep or None
        Step 1.
    qft : QftStep or None
        Step 2.
    scenarios : ScenariosStep or None
        Step 3.
    contact : ContactStep or None
        Step 4.
    actuator : mapping or None
        A config file's rig: ``{source, parameters: [{symbol, value (SI), thesis (SI),
        unit, from_file}], boxes: {kind: {name, relative_ranges}}, controllers}``;
        ``None`` for the built-in thesis rig.
    notes : tuple of str
        What the run's boxes and scenarios replace of the rig, one line each.
    """

    info: RunInfo
    steps: tuple[StepStatus, ...]
    families: FamiliesStep | None = None
    qft: QftStep | None = None
    scenarios: ScenariosStep | None = None
    contact: ContactStep | None = None
    actuator: Any = None
    notes: tuple[str, ...] = ()

    def step(self, name: str) -> StepStatus:
        """The status of the step called ``name``.

        Parameters
        ----------
        name : str
            The step's short name (``families``, ``qft``, ``scenarios``, ``contact``,
            ``report``).

        Returns
        -------
        StepStatus
            Its status.

        Raises
        ------
        StopIteration
            No step has that name.
        """
        return next(s for s in self.steps if s.name == name)

    def headline(self) -> dict[str, Any]:
        """Per design variant: all specs satisfied, which controller over which family on
        which loop, specs satisfied (k/n), the least informative margin (dB) with its spec
        and frequency (rad/s); Table 6.1 targets met per controller pair.

        Returns
        -------
        dict
            ``{"<mode>.<variant>": {satisfied, controller, family, loop, specs_satisfied,
            margin_db (dB), margin_spec, margin_frequency (rad/s)}, "table6.1.<pair>.
            targets_met": bool}`` for what was computed
            (:func:`hydroqft.reproduce.verdict.variant_summary`).
        """
        h: dict[str, Any] = {}
        if self.qft is not None:
            for mode in ("force", "position"):
                d = self.qft.designs.get(mode)
                if d is None:
                    continue
                for v, rep in d.reports().items():
                    h[f"{mode}.{v}"] = {"satisfied": rep.to_json().get("satisfied"),
                                        **variant_summary(d, v, rep)}
        t61 = None if self.contact is None else self.contact.scenarios.get("table6.1")
        if t61 is not None:
            for v in ("thesis", "ours"):
                if v in t61.targets:
                    h[f"table6.1.{v}.targets_met"] = t61.targets[v]["all_met"]
        return h

    def thesis_vs_hydroqft(self) -> list[dict[str, Any]]:
        """The rows of :data:`hydroqft.reproduce.thesis.THESIS_VALUES` with our values.

        Returns
        -------
        list of dict
            One row per thesis value (:meth:`hydroqft.reproduce.thesis.ThesisValue.row`),
            JSON-ready.
        """
        from hydroqft.reproduce.thesis import compare

        return summary_json_safe(compare(self))

    def to_json(self) -> dict[str, Any]:
        """The content of ``summary.json``.

        Returns
        -------
        dict
            Settings, step statuses, ``actuator`` and ``notes`` (a config file's rig),
            every step's JSON, ``headline`` and ``thesis_vs_hydroqft``, without
            wall-clock timings.
        """
        out: dict[str, Any] = {**self.info.to_json(),
                               "steps": [s.to_json() for s in self.steps]}
        if self.actuator is not None:
            out["actuator"] = self.actuator
        if self.notes:
            out["notes"] = list(self.notes)
        if self.families is not None:
            out.update(self.families.to_json())
        out["headline"] = self.headline()
        out["thesis_vs_hydroqft"] = self.thesis_vs_hydroqft()
        for step in (self.qft, self.scenarios, self.contact):
            if step is not None:
                out.update(step.to_json())
        return summary_json_safe(out)
