"""The loop shaper's "auto-shape" action: :func:`~hydroqft.qft.loopshaping.shape_loop` for
the session's bounds in a cancellable background thread (:class:`AutoShapeJob`).

The search meets *bounds* at the design frequencies; what the page then shows is the
verification of the loop over the family on the dense grid, the sampled loop included
(the session's verifier, that of ``qft analyze``).  The job's message is that
verification (:func:`verdict_line`), not the search's bound margin: a loop that meets the
bounds but fails a spec between them, or on the sampled loop, is reported as failing.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

import numpy as np

from hydroqft._io import json_ready
from hydroqft.errors import HydroqftError
from hydroqft.qft.loopshaping import ControllerStructure, shape_loop
from hydroqft.shaper.controller import controller_from_tf

if TYPE_CHECKING:
    from hydroqft.shaper.state import ShaperSession

__all__ = ["AutoShapeJob", "verdict_line"]


def _failures(res) -> list[str]:
    return [f"{c.name} {c.worst_margin_db:+.2f} dB at {c.worst_frequency:.4g} rad/s"
            for c in res.checks if not c.satisfied]


def verdict_line(res) -> tuple[bool, str]:
    """The verification the page shows, as (passes, one line).

    Parameters
    ----------
    res : VerificationResult or AnalysisResult
        The session verifier's result (``sampled`` too for a sampled design).

    Returns
    -------
    tuple of (bool, str)
        Whether every spec holds on the continuous loop and (for a sampled design) on the
        sampled loop, and the line: the worst margin when it passes, else every failing
        spec with its margin and frequency, and any unstable closed loop.
    """
    parts = _failures(res)
    if res.instability:
        parts.append(res.instability.split(":")[0])
    sv = getattr(res, "sampled", None)
    err = getattr(res, "sampled_error", None)
    if sv is not None:
        bad = _failures(sv) + ([sv.instability.split(":")[0]] if sv.instability else [])
        parts += [f"sampled loop: {b}" for b in bad]
    elif err:
        parts.append(f"sampled loop: not implementable ({err.splitlines()[0]})")
    if parts:
        return False, "FAILS the page's verification: " + "; ".join(parts)
    checks = list(res.checks) + (list(sv.checks) if sv is not None else [])
    worst = min(checks, key=lambda c: c.worst_margin_db)
    where = "sampled loop " if sv is not None and worst in sv.checks else ""
    return True, (f"meets every spec{' on both loops' if sv is not None else ''} (worst "
                  f"margin {where}{worst.name} {worst.worst_margin_db:+.2f} dB at "
                  f"{worst.worst_frequency:.4g} rad/s)")


class AutoShapeJob:
    """One cancellable run of :func:`~hydroqft.qft.loopshaping.shape_loop` in a worker thread.

    The search runs in chunks of differential-evolution iterations, each restarted from
    the best point so far (``x0``), so that a cancel takes effect between chunks and
    the page can show the progress.

    Parameters
    ----------
    session : ShaperSession
        The session (bounds, nominal plant).
    structure : ControllerStructure
        The controller form to tune.
    x0 : numpy.ndarray or None
        Starting parameters (the current controller when it has that form).
    prefilter : TransferFunction or None
        The page's prefilter, with which the result is verified (``None``: ``F = 1``).
    chunks : int
        Number of chunks.
    iterations : int
        Differential-evolution iterations per chunk.
    """

    def __init__(self, session: ShaperSession, structure: ControllerStructure,
                 x0: np.ndarray | None, chunks: int = 4, iterations: int = 30,
                 prefilter=None):
        self.session = session
        self.prefilter = prefilter
        self.structure = structure
        self.x0 = x0
        self.chunks = int(chunks)
        self.iterations = int(iterations)
        self.done = 0
        self.state = "running"
        self.error: str | None = None
        self.result: dict | None = None
        self.started = time.monotonic()
        self._cancel = threading.Event()
        self.thread = threading.Thread(target=self._run, name="hydroqft-autoshape", daemon=True)
        self.thread.start()

    def cancel(self) -> None:
        """Stop after the running chunk (the best controller so far is kept)."""
        self._cancel.set()

    def _run(self) -> None:
        s = self.session
        d = s.design
        try:
            best = None
            x0 = self.x0
            for k in range(self.chunks):
                if self._cancel.is_set():
                    break
                res = shape_loop(s.bounds, d.nominal, self.structure, seed=d.seed + k,
                                 maxiter=self.iterations, x0=x0, restarts=0,
                                 upper_frequency=self.structure.upper(d.omega))
                if best is None or (res.feasible, -res.cost) > (best.feasible, -best.cost):
                    best = res
                x0 = best.x
                self.done = k + 1
            if best is None:
                self.state = "cancelled"
                return
            c = controller_from_tf(best.G)
            passes, line = verdict_line(s.verifier.verify(c.tf(), self.prefilter))
            self.result = {"controller": c.to_json(), "feasible": bool(best.feasible),
                           "worst_bound_margin_db": json_ready(float(best.worst_margin_db)),
                           "passes": passes, "search": best.message, "message": line}
            self.state = "cancelled" if self._cancel.is_set() else "done"
        except HydroqftError as exc:
            self.error, self.state = str(exc).splitlines()[0], "failed"
        except Exception as exc:  # noqa: BLE001 - the page gets one line, never a traceback
            self.error = f"auto-shape failed: {type(exc).__name__}: {exc}".splitlines()[0]
            self.state = "failed"

    def status(self) -> dict:
        """Progress as JSON.

        Returns
        -------
        dict
            ``{state, done, total, elapsed_s, result, error}``; ``state`` is
            ``running``, ``done``, ``cancelled`` or ``failed``.
        """
        return {"state": self.state, "done": self.done, "total": self.chunks,
                "elapsed_s": round(time.monotonic() - self.started, 2),
                "result": self.result, "error": self.error}
