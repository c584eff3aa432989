"""The budget layer: every count, size, duration, rate and delay a user gives has a
documented limit, checked before any allocation or compute.

One table, :data:`LIMITS`, names each limit once: the quantity, its bounds, its unit, and
the flag or file key that raises it (or ``None`` where the limit is a hard one).  The
checks turn a value outside its limit into one line (a :class:`LimitError`, a
:class:`~hydroqft.errors.HydroqftError`) that names the value, the limit and that flag:

* :func:`check_count` for integer counts (samples, rounds, workers, starts, frequencies);
* :func:`check_number` for real quantities (delays, rates, durations, step budgets);
* :func:`estimate_bytes` and :func:`check_memory` for the memory a request implies
  (``runs x samples x states``, ``plants x frequencies x phases``), against the
  caller's budget and the memory this process can get (:func:`available_memory`: the
  machine's free memory, or a lower ``ulimit -v``);
* :func:`check_work` for the time a request implies (a count of elementary operations
  against a budget in the same unit).

``docs/robustness.md`` lists the table; ``tests/test_budget.py`` checks both agree.
The module sits on the :mod:`hydroqft._safety` floor and imports only the ground floor,
so every engine and front end can call it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

from hydroqft.errors import HydroqftError

__all__ = ["BYTES_PER_FLOAT", "DEFAULT_MEMORY_BUDGET", "LIMITS", "Limit", "LimitError",
           "available_memory", "check_count", "check_memory", "check_number", "check_seed",
           "check_work", "estimate_bytes", "format_bytes", "limit", "markdown_table"]

#: bytes of one float64 value
BYTES_PER_FLOAT = 8
#: default memory budget of one request's arrays, bytes (2 GiB; ``--max-memory`` raises it)
DEFAULT_MEMORY_BUDGET = 2 * 2**30


class LimitError(HydroqftError):
    """A value a user gave, or the work it implies, is outside its documented limit."""


@dataclass(frozen=True)
class Limit:
    """One documented limit.

    Attributes
    ----------
    name : str
        What is limited, as the message names it (``"--samples"``, ``"[loop] delay"``).
    low, high : float
        Allowed range, both ends included (``math.inf``: unbounded).
    unit : str
        Unit of the value (``""`` for a count).
    raised_by : str or None
        The flag or key that raises the limit, or None for a hard limit.
    reason : str
        Why the limit is where it is (one line, for the docs).
    """

    name: str
    low: float
    high: float
    unit: str = ""
    raised_by: str | None = None
    reason: str = ""


def _L(name: str, low: float, high: float, unit: str = "", raised_by: str | None = None,
       reason: str = "") -> tuple[str, Limit]:
    return name, Limit(name, low, high, unit, raised_by, reason)


#: every documented limit, by name (see ``docs/robustness.md``)
LIMITS: dict[str, Limit] = dict([
    _L("sweep --samples", 1, 10_000_000, reason="the samplers' largest enumeration"),
    _L("sweep --workers", 1, 1024, reason="local processes"),
    _L("worst-case --seed-samples", 0, 1_000_000, reason="a seeding sweep"),
    _L("worst-case --workers", 1, 1024, reason="local processes"),
    _L("worst-case --maxiter", 1, 100_000, reason="optimizer iterations"),
    _L("worst-case --starts", 1, 1000, reason="local searches, each up to --maxiter runs"),
    _L("worst-case --generations", 1, 10_000, reason="differential-evolution generations"),
    _L("equivalent --outputs", 1, 100, reason="acceptable outputs per parameter set"),
    _L("equivalent --samples", 1, 100_000, reason="each sample is a rig run and a fit"),
    _L("qft design --rounds", 1, 50, reason="designs of the rig loop"),
    _L("qft design --samples", 2, 1_000_000, reason="rig runs of one round's sweep"),
    _L("qft design --workers", 1, 1024, reason="local processes"),
    _L("qft shape --port", 0, 65535, reason="TCP port numbers"),
    _L("seed", 0, 2**32 - 1, reason="numpy seeds are non-negative; 32 bits are plenty"),
    _L("simulate --max-steps", 1, 1e11, raised_by=None,
       reason="hours of the compiled loop on one core (about 1e7 steps/s)"),
    _L("--max-memory", 1, math.inf, "B", reason="at most the memory this process can get"),
    _L("sweep --max-time", 1, 30 * 86400, "s", reason="estimated core-seconds of a sweep"),
    _L("[loop] delay", 0.0, 1.0, "s", reason="a computation delay of more than a second is "
       "not a sampled loop"),
    _L("[loop] sample_rate", 0.0, 100e3, "Hz", reason="a servo loop above 100 kHz is out of "
       "the model's range (valve, sensors)"),
    _L("[design] frequencies", 1, 1000, reason="bounds are computed per frequency"),
    _L("[design] extra_frequencies", 0, 1000, reason="bounds are computed per frequency"),
    _L("[plant] plants", 1, 10_000, reason="a template holds one transfer function per "
       "plant"),
    _L("design bound evaluations", 1, 1e9, raised_by=None,
       reason="plants x frequencies x phases x specs, 1000 times the thesis's designs"),
    _L("duration", 0.0, 1e7, "s", reason="about 4 months of rig time (the run's steps and "
       "memory are budgeted too); at least 10 controller periods"),
    _L("min_dwell", 0.0, 3600.0, "s", reason="a dwell is a time, not negative"),
    _L("identify samples", 1, 10_000_000, raised_by=None,
       reason="the regression holds one row of num + den + 1 repeated integrals per sample, "
       "and the long-record fallback refits it per window length"),
    _L("calibrate record samples", 10, 1_000_000, raised_by=None,
       reason="every residual evaluation simulates every sample (a million samples: "
       "seconds per evaluation, minutes to hours per fit); cut a long log into records"),
    _L("shaper request body", 0, 1 << 20, "B", reason="a design is a few kB of JSON"),
    _L("shaper JSON depth", 0, 64, reason="a design nests a few levels"),
])


def markdown_table() -> str:
    """:data:`LIMITS` as the Markdown table of ``docs/reliability.md`` (one row each)."""
    rows = ["| limit | range | unit | raised by | why |", "| --- | --- | --- | --- | --- |"]
    rows += [f"| `{name}` | {_n(lim.low)} to {_n(lim.high)} | {lim.unit or '-'} | "
             f"{lim.raised_by or '-'} | {lim.reason} |" for name, lim in LIMITS.items()]
    return "\n".join(rows) + "\n"


def limit(name: str) -> Limit:
    """The documented :class:`Limit` called `name` (a key of :data:`LIMITS`)."""
    return LIMITS[name]


def format_bytes(n: float) -> str:
    """``n`` bytes as a short text with a binary unit (``"7.45 GiB"``)."""
    n = float(n)
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if abs(n) >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def _raise_hint(flag: str | None) -> str:
    return f"; {flag} raises it" if flag else ""


def _n(x: float) -> str:
    """A bound as text: an integer without exponent (``10000000``), else ``%g``."""
    return str(int(x)) if math.isfinite(x) and x == int(x) and abs(x) < 1e15 else f"{x:g}"


def _fmt(value: Any, unit: str) -> str:
    if isinstance(value, float) and unit:
        return f"{value:g} {unit}"
    if isinstance(value, float):
        return f"{value:g}"
    return f"{value!r}{' ' + unit if unit else ''}" if isinstance(value, str) else \
        f"{value}{' ' + unit if unit else ''}"


def check_count(name: str, value: Any, high: float | None = None, flag: str | None = None, *,
                low: float | None = None) -> int:
    """`value` as an ``int`` in ``[low, high]``, or a one-line :class:`LimitError`.

    Parameters
    ----------
    name : str
        The quantity in the message (``"--samples"``), or a key of :data:`LIMITS` whose
        bounds and flag are used where `high`, `low` and `flag` are not given.
    value : int
        The count (a float with an integer value, e.g. ``1e6``, is accepted; a bool not).
    high : float, optional
        Largest allowed count.
    flag : str, optional
        The flag that raises `high`, named in the message.
    low : float, optional
        Smallest allowed count (default 1, or the table's).

    Returns
    -------
    int
        The count.

    Raises
    ------
    LimitError
        Not an integer, or outside ``[low, high]``.
    """
    known = LIMITS.get(name)
    low = (known.low if known else 1) if low is None else low
    high = (known.high if known else math.inf) if high is None else high
    flag = (known.raised_by if known else None) if flag is None else flag
    label = name[name.index("--"):] if "--" in name else name
    is_int = isinstance(value, int) and not isinstance(value, bool)
    if not is_int and isinstance(value, float) and math.isfinite(value) \
            and value == int(value):
        value, is_int = int(value), True
    if not is_int:
        raise LimitError(f"{label} {value!r}: give a whole number in [{_n(low)}, {_n(high)}]")
    if value < low:
        raise LimitError(f"{label} {value} must be >= {_n(low)}")
    if value > high:
        raise LimitError(f"{label} {value} is over the limit of {_n(high)}{_raise_hint(flag)}")
    return int(value)


def check_seed(value: Any, name: str = "--seed") -> int:
    """A seed: an integer in ``[0, 2**32 - 1]`` (:data:`LIMITS` ``"seed"``)."""
    s = LIMITS["seed"]
    return check_count(name, value, s.high, low=s.low)


def check_number(name: str, value: Any, low: float | None = None, high: float | None = None,
                 unit: str | None = None, flag: str | None = None, *,
                 low_open: bool = False) -> float:
    """`value` as a finite float in ``[low, high]`` (``(low, high]`` with `low_open`).

    Parameters
    ----------
    name : str
        The quantity in the message, or a key of :data:`LIMITS` (its bounds, unit and flag
        fill what is not given).
    value : float
        The value, SI.
    low, high : float, optional
        Bounds, SI.
    unit : str, optional
        Unit in the message.
    flag : str, optional
        The flag that raises `high`.
    low_open : bool, default False
        The lower bound itself is refused.

    Returns
    -------
    float

    Raises
    ------
    LimitError
        Not a finite number, or outside the range.
    """
    known = LIMITS.get(name)
    low = (known.low if known else -math.inf) if low is None else low
    high = (known.high if known else math.inf) if high is None else high
    unit = (known.unit if known else "") if unit is None else unit
    flag = (known.raised_by if known else None) if flag is None else flag
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise LimitError(f"{name} {value!r}: give a number{' in ' + unit if unit else ''}") \
            from None
    if not math.isfinite(x):
        raise LimitError(f"{name} {_fmt(x, unit)}: give a finite number")
    if x < low or (low_open and x == low):
        raise LimitError(f"{name} {_fmt(x, unit)} must be {'>' if low_open else '>='} "
                         f"{_fmt(float(low), unit)}")
    if x > high:
        raise LimitError(f"{name} {_fmt(x, unit)} is over the limit of "
                         f"{_fmt(float(high), unit)}{_raise_hint(flag)}")
    return x


def estimate_bytes(*dims: float, itemsize: int = BYTES_PER_FLOAT, copies: float = 1) -> float:
    """Bytes of an array of shape `dims` (``runs x samples x states``, ...), `copies` times.

    Computed in floating point, so a request of 1e12 x 1e12 is a number, not an overflow.

    Parameters
    ----------
    *dims : float
        The sizes of the axes.
    itemsize : int, default 8
        Bytes per element.
    copies : float, default 1
        How many arrays of that shape the request holds at once.

    Returns
    -------
    float, bytes
    """
    total = float(itemsize) * float(copies)
    for d in dims:
        total *= max(float(d), 0.0)
    return total


def _meminfo_available() -> float | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _address_space_left() -> float | None:
    try:
        import resource
    except ImportError:  # pragma: no cover - Windows
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY or soft < 0:
        return None
    used = None
    try:
        with open("/proc/self/statm") as f:
            used = float(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        used = 0.0
    return max(float(soft) - used, 0.0)


def available_memory() -> float:
    """Bytes this process can still allocate: the machine's available memory, or the
    address space a ``ulimit -v`` leaves, whichever is smaller (``inf`` when unknown).

    Returns
    -------
    float, bytes
    """
    found = [v for v in (_meminfo_available(), _address_space_left()) if v is not None]
    return min(found) if found else math.inf


def check_memory(what: str, nbytes: float, budget: float | None = DEFAULT_MEMORY_BUDGET,
                 flag: str | None = "--max-memory") -> None:
    """Refuse a request whose arrays would take more than `budget` bytes, or more than
    this process can get (:func:`available_memory`), before it allocates them.

    Parameters
    ----------
    what : str
        The request in the message (``"sweep of 1e9 samples"``).
    nbytes : float
        Its estimate (:func:`estimate_bytes`).
    budget : float or None, bytes
        The caller's budget (None: only the machine's limit).
    flag : str or None
        The flag that raises `budget`.

    Raises
    ------
    LimitError
        One line with the estimate, the limit and the flag.
    """
    if budget is not None and nbytes > budget:
        raise LimitError(f"{what} needs about {format_bytes(nbytes)}, over the memory budget "
                         f"of {format_bytes(budget)}{_raise_hint(flag)}, or ask for less")
    free = available_memory()
    if nbytes > free:
        raise LimitError(f"{what} needs about {format_bytes(nbytes)}, more than the "
                         f"{format_bytes(free)} this process can get; ask for less")


def check_work(what: str, amount: float, budget: float, unit: str,
               flag: str | None = None, *, fix: str = "ask for less") -> None:
    """Refuse a request whose estimated work (`amount` of `unit`) is over `budget`.

    Parameters
    ----------
    what : str
        The request in the message.
    amount : float
        Its estimate (RK4 steps, bound evaluations, core-seconds, ...).
    budget : float
        The limit, same unit.
    unit : str
        The unit, in the message.
    flag : str or None
        The flag that raises `budget`.
    fix : str, default "ask for less"
        What else the user can do, in the message.

    Raises
    ------
    LimitError
    """
    if not math.isfinite(amount) or amount > budget:
        raise LimitError(f"{what} is about {amount:.3g} {unit}, over the limit of "
                         f"{budget:.3g} {unit}{_raise_hint(flag)}{', or ' if flag else '; '}"
                         f"{fix}")
