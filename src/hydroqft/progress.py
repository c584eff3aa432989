"""Progress of long work (sweeps, scenario runs, reproduce steps) on stderr.

On a terminal :func:`progress_bar` is a tqdm bar.  Elsewhere (CI logs, notebooks,
``2> log``) a bar would be redrawn as thousands of carriage returns or not at all,
so it prints plain lines instead: one when the work starts, then at most one every
:data:`LINE_INTERVAL_S` seconds with done/total, the elapsed time and an ETA, and a last
one when it ends::

    sweep fig4.20: 0/1000 runs (0.0 %), 0 s elapsed
    sweep fig4.20: 120/1000 runs (12.0 %), 10 s elapsed, ETA 1.2 min
    ...
    sweep fig4.20: 1000/1000 runs (100.0 %), 83 s elapsed
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from typing import IO, Any

__all__ = ["LINE_INTERVAL_S", "LineProgress", "progress_bar"]

#: seconds between two progress lines when stderr is not a terminal
LINE_INTERVAL_S = 10.0


class LineProgress:
    """A progress counter that prints one line every ``interval`` seconds.

    Parameters
    ----------
    iterable : iterable, optional
        Items to iterate over (each counts one); or call :meth:`update`.
    total : int, optional
        Number of items (default ``len(iterable)`` when it has one).
    desc : str
        What is being done, the start of every line.
    unit : str
        Name of one item, e.g. ``"run"``.
    initial : int
        Items already done (a resumed sweep); they do not count towards the ETA.
    stream : file-like, optional
        Where the lines go (default ``sys.stderr``).
    interval : float, s
        Least time between two lines.
    clock : callable, optional
        Monotonic clock in seconds (tests pass a fake one).
    """

    def __init__(self, iterable: Iterable | None = None, *, total: int | None = None,
                 desc: str = "", unit: str = "it", initial: int = 0,
                 stream: IO[str] | None = None, interval: float = LINE_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.iterable = iterable
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        self.total, self.desc, self.unit = total, desc, unit
        self.n = self.initial = int(initial)
        self.stream = stream if stream is not None else sys.stderr
        self.interval, self.clock = float(interval), clock
        self.start = self.last = clock()
        self.lines = 0
        self.shown = -1
        self.closed = False
        if math.isfinite(self.interval):
            self._print(self.start)

    def __iter__(self) -> Iterator[Any]:
        assert self.iterable is not None, "LineProgress has no iterable; call update()"
        try:
            for item in self.iterable:
                yield item
                self.update(1)
        finally:
            self.close()

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def update(self, n: int = 1) -> None:
        """Count ``n`` more items done; print a line when the interval has passed.

        Parameters
        ----------
        n : int
            Items just finished.
        """
        self.n += int(n)
        now = self.clock()
        if now - self.last >= self.interval:
            self.last = now
            self._print(now)

    def close(self) -> None:
        """End the work: a last line, when lines were printed and it is not yet shown."""
        if self.lines and not self.closed and self.shown != self.n:
            self._print(self.clock())
        self.closed = True

    def line(self, now: float) -> str:
        """The progress line at clock time ``now``.

        Parameters
        ----------
        now : float, s
            A reading of the clock.

        Returns
        -------
        str
            ``"desc: done/total units (percent), elapsed, ETA"`` (no ETA before the first
            fresh item or at the end; no total: done and elapsed only).
        """
        elapsed = now - self.start
        unit = self.unit if self.n == 1 and self.total is None else _plural(self.unit)
        if self.total:
            text = (f"{self.desc}: {self.n}/{self.total} {unit} "
                    f"({100.0 * self.n / self.total:.1f} %), {_duration(elapsed)} elapsed")
            fresh = self.n - self.initial
            if 0 < fresh and self.n < self.total:
                text += f", ETA {_duration(elapsed / fresh * (self.total - self.n))}"
            return text
        return f"{self.desc}: {self.n} {unit}, {_duration(elapsed)} elapsed"

    def _print(self, now: float) -> None:
        print(self.line(now), file=self.stream, flush=True)
        self.lines += 1
        self.shown = self.n


def _plural(unit: str) -> str:
    """``run`` -> ``runs``, ``family`` -> ``families``."""
    if unit.endswith("y") and unit[-2:-1] not in "aeiou":
        return unit[:-1] + "ies"
    return unit + "s"


def progress_bar(iterable: Iterable | None = None, *, total: int | None = None,
                 desc: str = "", unit: str = "it", initial: int = 0, enabled: bool = True,
                 stream: IO[str] | None = None, **tqdm_kwargs: Any) -> Any:
    """A tqdm bar on a terminal, :class:`LineProgress` lines elsewhere, nothing if disabled.

    Parameters
    ----------
    iterable : iterable, optional
        Items to iterate over; or call ``update(n)`` on the result.
    total : int, optional
        Number of items.
    desc : str
        What is being done.
    unit : str
        Name of one item.
    initial : int
        Items already done.
    enabled : bool
        False: a silent counter (same interface).
    stream : file-like, optional
        Default ``sys.stderr``; a tqdm bar is used only when it is a terminal.
    **tqdm_kwargs : Any
        Passed to tqdm on a terminal (``leave``, ``smoothing``, ...).

    Returns
    -------
    tqdm.tqdm or LineProgress
        Iterable (when ``iterable`` is given), with ``update(n)`` and ``close()``.
    """
    stream = stream if stream is not None else sys.stderr
    if not enabled:
        return LineProgress(iterable, total=total, desc=desc, unit=unit, initial=initial,
                            stream=stream, interval=float("inf"))
    if getattr(stream, "isatty", lambda: False)():
        from tqdm import tqdm

        # no monitor thread: a process with a second thread cannot fork safely, and the
        # sweep's workers and hydroqft._safety.Background fork only in one without
        tqdm.monitor_interval = 0
        return tqdm(iterable, total=total, desc=desc, unit=unit, initial=initial, file=stream,
                    **tqdm_kwargs)
    return LineProgress(iterable, total=total, desc=desc, unit=unit, initial=initial,
                        stream=stream)


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"
