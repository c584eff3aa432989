"""Step 1 of ``hydroqft reproduce``: the LTI-equivalent families from the nonlinear
model (force, position, their disturbance families, the experimental route), their
typed results (:class:`FamilyEntry`, :class:`FamiliesStep`) and files."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hydroqft._io import atomic_write_json, staged_directory
from hydroqft.errors import HydroqftError
from hydroqft.ident.experiment import experiment_conditions
from hydroqft.reproduce.context import Context, PendingFigures, one_line
from hydroqft.reproduce.status import summary_json_safe

if TYPE_CHECKING:
    from hydroqft.ident.equivalent import FamilyResult

__all__ = ["FamiliesStep", "FamilyEntry", "experiment_conditions", "optional_family",
           "run_families"]


@dataclass(frozen=True)
class FamilyEntry:
    """One family of step 1: the fitted :class:`~hydroqft.ident.equivalent.FamilyResult`,
    or ``None`` with the ``reason`` it was skipped; the thesis's coefficient ranges to
    compare with (``{}`` where the thesis has none) and the files written (relative to
    the output folder).

    Attributes
    ----------
    kind : str
        The family kind (``"force"``, ``"position"``, ``"force-disturbance"``, ...).
    family : FamilyResult or None
        The fitted family; ``None`` when skipped.
    thesis_ranges : mapping or None
        The thesis's ``[low, high]`` range of each coefficient (units of
        :data:`hydroqft.reproduce.thesis.ALPHA_UNITS`), by coefficient name.
    reason : str or None
        Why the family was skipped.
    files : tuple of str
        Files written, relative to the output folder.
    """

    kind: str
    family: FamilyResult | None
    thesis_ranges: Mapping[str, Any] | None
    reason: str | None = None
    files: tuple[str, ...] = ()

    @property
    def status(self) -> str:
        return "skipped" if self.family is None else "ok"

    def to_json(self) -> dict[str, Any]:
        """The family as JSON-ready data.

        Returns
        -------
        dict
            :meth:`FamilyResult.to_json` with ``thesis_ranges``, ``status`` (``"ok"``) and
            ``files`` added; for a skipped family ``{status: "skipped", reason,
            thesis_ranges}``.
        """
        if self.family is None:
            return {"status": "skipped", "reason": self.reason,
                    "thesis_ranges": self.thesis_ranges}
        payload = self.family.to_json()
        payload["thesis_ranges"] = self.thesis_ranges
        payload["status"] = "ok"
        payload["files"] = list(self.files)
        return payload


@dataclass(frozen=True)
class FamiliesStep:
    """Step 1: every family kind (built or skipped), by kind.

    Attributes
    ----------
    families : mapping of str to FamilyEntry
        Every family kind, built or skipped, by kind.
    skipped : tuple of mapping
        The optional families left out, each with its ``reason``.
    """

    families: Mapping[str, FamilyEntry]
    skipped: tuple[Mapping[str, Any], ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The step as JSON-ready data.

        Returns
        -------
        dict
            ``{"families": {kind: FamilyEntry.to_json()}}``.
        """
        return {"families": {k: e.to_json() for k, e in self.families.items()}}


def optional_family(kind: str, fn: Callable[[], Any]) -> tuple[Any, str | None]:
    """Run a family builder whose kind may not exist yet; (family, skip reason)."""
    try:
        return fn(), None
    except HydroqftError as exc:
        if "unknown family" in str(exc):
            return None, one_line(exc)
        raise


def _family_file_writer():
    try:
        from hydroqft.ident.family_file import write_family_file
    except ImportError:
        return None
    return write_family_file


def _thesis_ranges(kind: str) -> dict[str, Any]:
    from hydroqft.reproduce.thesis import THESIS_VALUES

    return {row.family_range[1]: row.value for row in THESIS_VALUES
            if row.family_range is not None and row.family_range[0] == kind}


def run_families(ctx: Context) -> FamiliesStep:
    from hydroqft.ident.equivalent import THESIS_RANGES, model_based_family
    from hydroqft.ident.experiment import experimental_family
    from hydroqft.plotting import reproduce as figures

    params = ctx.params
    kinds = [("force", False), ("position", False), ("force-disturbance", True),
             ("position-disturbance", True), ("force-experiment", False),
             ("position-experiment", False)]
    writer = _family_file_writer()
    out: dict[str, FamilyEntry] = {}
    skipped = []
    with staged_directory(ctx.out / "families") as tmp, PendingFigures() as pending:
        for kind, optional in ctx.bar(kinds, "families", "family"):
            t0 = time.perf_counter()
            box = ctx.box(kind)
            if kind.endswith("-experiment"):
                route = kind.split("-")[0]
                fam = experimental_family(experiment_conditions(route, box, params),
                                          seed=ctx.cfg.family_seed, params=params,
                                          kind=route)
                reason = None
            else:
                def build(kind=kind, box=box):
                    return model_based_family(kind, samples=ctx.samples,
                                              outputs_per_sample=ctx.outputs,
                                              seed=ctx.cfg.family_seed, params=params,
                                              box=box)
                if optional:
                    fam, reason = optional_family(kind, build)
                else:
                    fam, reason = build(), None
            if fam is None:
                skipped.append({"item": kind, "reason": reason})
                out[kind] = FamilyEntry(kind, None, _thesis_ranges(kind), reason=reason)
                ctx.log(f"families: {kind} skipped ({reason})")
                continue
            ctx.families[kind] = fam
            entry = FamilyEntry(kind, fam, _thesis_ranges(kind) or {
                k: list(v) for k, v in THESIS_RANGES[fam.kind].items()})
            payload = {k: v for k, v in entry.to_json().items() if k != "files"}
            atomic_write_json(tmp / f"{kind}_family.json",
                              summary_json_safe({**payload, "alphas": fam.alphas.tolist(),
                                                 "fit_percent": fam.fit_percent.tolist(),
                                                 "conditions": fam.conditions}))
            files = [f"families/{kind}_family.json"]
            if writer is not None:
                writer(tmp / f"{kind}_family.toml", fam)
                files.append(f"families/{kind}_family.toml")
            pending.add(tmp / f"{kind}_bode.png", figures.bode_family,
                        fam.transfer_functions, f"{kind} family", kind=kind,
                        thesis_box=entry.thesis_ranges)
            files.append(f"families/{kind}_bode.png")
            out[kind] = dataclasses.replace(entry, files=tuple(files))
            ctx.log(f"families: {kind} ({payload['pairs']} models)", time.perf_counter() - t0)
    return FamiliesStep(out, tuple(skipped))
