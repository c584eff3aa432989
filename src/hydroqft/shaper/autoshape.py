"""The loop shaper's "auto-shape" action: :func:`~hydroqft.qft.loopshaping.shape_loop` for
the session's bounds in a cancellable background thread (:class:`AutoShapeJob`)."""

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

__all__ = ["AutoShapeJob"]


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
    chunks : int
        Number of chunks.
    iterations : int
        Differential-evolution iterations per chunk.
    """

    def __init__(self, session: ShaperSession, structure: ControllerStructure,
                 x0: np.ndarray | None, chunks: int = 4, iterations: int = 30):
        self.session = session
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
            self.result = {"controller": c.to_json(), "feasible": bool(best.feasible),
                           "worst_bound_margin_db": json_ready(float(best.worst_margin_db)),
                           "message": best.message}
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
