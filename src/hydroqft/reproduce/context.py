"""The state a ``hydroqft reproduce`` run hands from step to step (:class:`Context`), and
the settings that more than one step reads (the robustness sweeps' scenarios, boxes and
sample count)."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydroqft.errors import HydroqftError
from hydroqft.progress import progress_bar
from hydroqft.reproduce.config import ReproduceConfig
from hydroqft.reproduce.status import RunInfo, StepStatus

__all__ = ["DEFAULT_BOXES", "LATER_NICE", "ROBUSTNESS", "Context", "PendingFigures",
           "one_line", "robustness_samples"]

#: robustness sweeps on the nonlinear rig: scenario, family kind (its uncertainty box)
ROBUSTNESS = (("fig4.20", "force"), ("fig5.7", "position"))
#: the uncertainty box of each family kind when the config names none
DEFAULT_BOXES = {"force": "4.2", "position": "5.1"}


@dataclass
class Context:
    """What the steps of one run share: where they write, the config and mode, and what
    the earlier steps left for the later ones.

    Attributes
    ----------
    out : pathlib.Path
        The (staging) folder the steps write into.
    cfg : ReproduceConfig
        The run's config.
    quick : bool
        Quick mode.
    progress : bool
        Print a line per step and progress bars (stderr).
    samples, outputs : int
        Parameter sets per family and acceptable outputs per set.
    maxiter : int or None
        Loop-shaping iterations (``None``: each design file's own).
    info : RunInfo or None
        The run's settings.
    steps : list of StepStatus
        One status per step, in order (its length is the step count of the log lines).
    results : dict
        Each finished step's result, by step name.
    step : str
        The running step's name.
    index : int
        The running step's position, from 1.
    families : dict
        Step 1's fitted families, by kind.
    controllers : dict
        Step 2's designed ``{"G": ..., "F": ...}``, by mode.
    runs : dict
        Scenario runs by (scenario, variant), shared by steps 3 and 4.
    controller_set : ControllerSet or None
        The controllers file of ``reproduce --controllers`` (``None``: our designs).
    notes : list of str
        What the run's boxes and scenarios replace of the rig, each line once (printed on
        stderr when it first appears, shown in the report).
    ahead : dict
        Work that depends on nothing the steps compute, started in a second process
        when the run begins (:class:`~hydroqft._safety.Background`), by name; the step
        that needs it takes it out (:func:`hydroqft.reproduce.contact_task.start_ahead`).
    """

    out: Path
    cfg: ReproduceConfig
    quick: bool
    progress: bool
    samples: int
    outputs: int
    maxiter: int | None
    info: RunInfo | None = None
    steps: list[StepStatus] = field(default_factory=list)
    results: dict[str, Any] = field(default_factory=dict)
    step: str = ""
    index: int = 0
    families: dict[str, Any] = field(default_factory=dict)
    controllers: dict[str, dict[str, Any]] = field(default_factory=dict)
    runs: dict[tuple[str, str], Any] = field(default_factory=dict)
    controller_set: Any = None
    notes: list[str] = field(default_factory=list)
    ahead: dict[str, Any] = field(default_factory=dict)
    _params: Any = field(default=None, init=False, repr=False)

    @property
    def params(self) -> Any:
        """The run's actuator (:meth:`ReproduceConfig.params`, computed once)."""
        if self._params is None:
            self._params = self.cfg.params()
        return self._params

    def box(self, kind: str) -> Any:
        """The uncertainty box of ``kind`` (:meth:`ReproduceConfig.box`) or ``None`` for
        the built-in rig without a box."""
        return self.cfg.box(kind, self.params)

    def sweep_box(self, kind: str) -> Any:
        """The box a sweep of ``kind`` samples: :meth:`box`, else the thesis table's
        name (``"4.2"``, ``"5.1"``)."""
        return self.box(kind) or DEFAULT_BOXES[kind.split("-")[0]]

    def note(self, lines) -> None:
        """Record what replaces part of the rig: each new line once, on stderr when
        ``progress``."""
        for line in lines:
            if line not in self.notes:
                self.notes.append(line)
                if self.progress:
                    print(line, file=sys.stderr, flush=True)

    def scenario(self, name: str, *, controllers: Any = None) -> Any:
        """A scenario on the run's rig (``load_scenario(name, base=params)``, with a
        controllers file when given); the values it replaces of a config file's rig go
        to :meth:`note` (the built-in rig's are the thesis's experiments themselves)."""
        from hydroqft.sim.scenario import load_scenario

        sc = load_scenario(name, base=self.params, controllers=controllers)
        if self.cfg.user_rig:
            self.note(sc.overrides)
        return sc

    def log(self, text: str, seconds: float | None = None) -> None:
        """One progress line ``[i/n] text ... seconds`` on stderr (when ``progress``)."""
        if self.progress:
            tail = "" if seconds is None else f" ... {seconds:.1f} s"
            print(f"[{self.index}/{len(self.steps)}] {text}{tail}", file=sys.stderr,
                  flush=True)

    def bar(self, items, desc: str, unit: str):
        """A progress bar over ``items`` labelled with the step's position."""
        return progress_bar(items, desc=f"[{self.index}/{len(self.steps)}] {desc}", unit=unit,
                            enabled=self.progress, leave=False)


#: niceness added to second processes whose result a later stage takes (figures, the
#: certificate, the thesis's verifications): the step's own process keeps its core
LATER_NICE = 10


class PendingFigures:
    """PNG figures drawn in second processes while the step goes on, written when the
    ``with`` block ends (inside the step's staged folder, before it is moved in place).

    Each :meth:`add` forks a :class:`~hydroqft._safety.Background` child that draws the
    figure and returns its PNG bytes (:func:`hydroqft.plotting.reproduce.png_bytes`:
    the same bytes in any process; where no child can be forked it is drawn here when
    the block ends).  Drawing is the larger part of a quick run's single-process time
    (bode/overlay figures about 0.3-0.5 s each); the step's next computation overlaps it
    on the other core.  A block left by an exception kills the children and writes
    nothing.

    Examples
    --------
    >>> with staged_directory(out) as tmp, PendingFigures() as figs:  # doctest: +SKIP
    ...     figs.add(tmp / "bode.png", figures.bode_family, tfs, "force family")
    """

    def __init__(self) -> None:
        self._jobs: list[tuple[Path, Any]] = []

    def add(self, path: Path, draw: Any, *args: Any, **kwargs: Any) -> None:
        """Draw ``draw(*args, **kwargs)`` (a module-level function returning a matplotlib
        figure) into ``path`` as PNG, in a second process meanwhile."""
        from hydroqft._safety import Background

        self._jobs.append((path, Background(_png_of, draw, args, kwargs, nice=LATER_NICE)))

    def __enter__(self) -> PendingFigures:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        from hydroqft._io import atomic_write_bytes

        jobs, self._jobs = self._jobs, []
        try:
            if exc_type is None:
                for path, job in jobs:
                    atomic_write_bytes(path, job.result())
        finally:
            for _, job in jobs:
                job.cancel()


def _png_of(draw: Any, args: tuple, kwargs: dict) -> bytes:
    from hydroqft.plotting.reproduce import png_bytes

    return png_bytes(draw(*args, **kwargs))


def one_line(exc: BaseException) -> str:
    """A failure as one line: a :class:`HydroqftError`'s message, else ``Type: message``."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return text if isinstance(exc, HydroqftError) else f"{type(exc).__name__}: {text}"


def robustness_samples(ctx: Context) -> int:
    """Latin-hypercube samples of each robustness sweep (and of each rig design round)."""
    return 40 if ctx.quick else 400
