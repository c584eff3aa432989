"""The loop shaper's "design through the rig" action: :func:`~hydroqft.qft.design_on_rig`
for the session's design problem in a cancellable background thread.

The page starts a job with the rig tab's scenario (``fig4.20`` for a force design,
``fig5.7`` for a position design) and a small budget (default
:data:`DEFAULT_ROUNDS` rounds of :data:`DEFAULT_SAMPLES` sweep samples); the sweep
runs on the session's rig (``--config``: the scenario loaded onto it) over the session's
box (:meth:`ShaperRig.box_for <hydroqft.shaper.rig.ShaperRig.box_for>`: the user's
``--box``, else the thesis table of the loop, :data:`RIG_BOXES`, centred on a user's
rig).  Each finished round is reported
through ``design_on_rig``'s ``callback``, which the page polls as progress; a cancel
takes effect at the next round's end (the callback raises a private exception that
the job catches), so it never waits for more than the round under way.  When the job
is done, its result carries the kept ``G``/``F`` as the editor's element JSON (the
page applies them as one undoable edit), every round's pass rate, worst case and mean
settling time, and ``design_on_rig``'s message.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING, Any

from hydroqft._io import json_ready
from hydroqft.errors import HydroqftError
from hydroqft.shaper.controller import controller_from_tf
from hydroqft.shaper.rig import RIG_BOXES, SCENARIOS

if TYPE_CHECKING:
    from hydroqft.shaper.state import ShaperSession
    from hydroqft.studies.rig_design import RigDesignResult, RigRound
    from hydroqft.sweep import PassSpec

__all__ = ["DEFAULT_ROUNDS", "DEFAULT_SAMPLES", "MAX_ROUNDS", "MAX_SAMPLES", "RIG_BOXES",
           "RIG_ROUTES", "RigDesignJob", "RigDesignRunner", "round_summary"]

#: interactive defaults: designs per job and sweep samples per round
DEFAULT_ROUNDS = 2
DEFAULT_SAMPLES = 40
#: largest budget accepted from the page
MAX_ROUNDS = 6
MAX_SAMPLES = 400
#: POST routes of the action and their accepted fields (``GET /api/rigdesign``: status)
RIG_ROUTES = {"rigdesign": ("scenario", "rounds", "samples", "seed"),
              "rigdesign/cancel": ()}


class _Cancelled(Exception):
    """Raised by the job's round callback once a cancel was asked for."""


def _count(value: Any, what: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise HydroqftError(f"{what} must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def round_summary(r: RigRound) -> dict[str, Any]:
    """What the page shows of one round.

    Parameters
    ----------
    r : RigRound
        A finished round of :func:`~hydroqft.qft.design_on_rig`.

    Returns
    -------
    dict
        ``{round, family_size, lti_ok, samples, pass_rate (0 to 1), passed,
        worst_case_limit_ratio, worst_case_passed, worst_settling_time (s),
        mean_settling_time (s), worst_overshoot_percent (%), identified, seconds (s)}``
        (NaN/inf as ``None``).
    """
    return json_ready({
        "round": r.round, "family_size": r.family_size, "lti_ok": r.lti_ok,
        "samples": r.samples, "pass_rate": r.pass_rate, "passed": r.passed,
        "worst_case_limit_ratio": r.worst_case.value,
        "worst_case_passed": r.worst_case.passed,
        "worst_settling_time": r.worst_settling_time,
        "mean_settling_time": r.mean_settling_time,
        "worst_overshoot_percent": r.worst_overshoot_percent,
        "identified": r.identified, "seconds": round(r.seconds, 2)})


class RigDesignJob:
    """One cancellable :func:`~hydroqft.qft.design_on_rig` run in a worker thread.

    Parameters
    ----------
    session : ShaperSession
        The session (its design problem and loop).
    scenario : str
        A built-in scenario of this design's loop (``"fig4.20"`` or ``"fig5.7"``).
    rounds : int
        Most LTI designs.
    samples : int
        Latin-hypercube samples of each round's rig sweep.
    seed : int
        Seed of the sweeps and worst-case searches.
    spec : PassSpec, optional
        Pass/fail limits (default ``design_on_rig``'s).

    Attributes
    ----------
    state : str
        ``running``, ``done``, ``cancelled`` or ``failed``.
    rounds : list of dict
        :func:`round_summary` of every finished round.
    result : RigDesignResult or None
        The finished run (``None`` until done, or when cancelled or failed).
    """

    def __init__(self, session: ShaperSession, scenario: str, rounds: int, samples: int,
                 seed: int, spec: PassSpec | None = None):
        self.session = session
        self.scenario = scenario
        self.box, self._box = session.rig_setup.box_for(scenario)
        self.rig = session.rig_setup.label
        self.total = rounds
        self.samples = samples
        self.seed = seed
        self.spec = spec
        self.state = "running"
        self.rounds: list[dict[str, Any]] = []
        self.result: RigDesignResult | None = None
        self.error: str | None = None
        self.started = time.monotonic()
        self.finished: float | None = None
        self._cancel = threading.Event()
        self.thread = threading.Thread(target=self._run, name="hydroqft-rigdesign",
                                       daemon=True)
        self.thread.start()

    def cancel(self) -> None:
        """Stop at the end of the round under way (nothing is put into the editor)."""
        self._cancel.set()

    def _on_round(self, r: RigRound) -> None:
        self.rounds.append(round_summary(r))
        if self._cancel.is_set():
            raise _Cancelled

    def _run(self) -> None:
        from hydroqft.studies.rig_design import design_on_rig

        try:
            res = design_on_rig(self.session.design,
                                self.session.rig_setup.scenario(self.scenario), self._box,
                                rounds=self.total, samples=self.samples, seed=self.seed,
                                spec=self.spec, workers=1, callback=self._on_round)
            self.result = res
            self.state = "done"
        except _Cancelled:
            self.state = "cancelled"
        except HydroqftError as exc:
            self.error = (str(exc).strip().splitlines() or ["rig design failed"])[0]
            self.state = "failed"
        except Exception as exc:  # noqa: BLE001 - the page gets one line, never a traceback
            self.error = f"rig design failed: {type(exc).__name__}: {exc}".splitlines()[0]
            self.state = "failed"
        finally:
            self.finished = time.monotonic()

    def status(self) -> dict[str, Any]:
        """Progress and, when done, the result, as JSON.

        Returns
        -------
        dict
            ``{state, done, total, scenario, box, rig, sample_rate_hz (Hz), samples,
            elapsed_s (s), rounds, result, error}``; ``result`` (when done) is ``{G, F
            (editor element JSON or None), passed, chosen_round, message}``.
        """
        out = None
        res = self.result
        if res is not None:
            F = res.prefilter
            out = {"G": controller_from_tf(res.controller).to_json(),
                   "F": None if F is None else controller_from_tf(F).to_json(),
                   "passed": bool(res.passed), "chosen_round": res.rounds[res.chosen].round,
                   "message": res.message}
        end = self.finished if self.finished is not None else time.monotonic()
        return {"state": self.state, "done": len(self.rounds), "total": self.total,
                "scenario": self.scenario, "box": self.box, "rig": self.rig,
                "sample_rate_hz": self.session.sample_rate, "samples": self.samples,
                "elapsed_s": round(end - self.started, 2), "rounds": list(self.rounds),
                "result": out, "error": self.error}


class RigDesignRunner:
    """The session's "design through the rig" jobs (one at a time) behind the API.

    Parameters
    ----------
    session : ShaperSession
        The loop shaper's session.
    """

    def __init__(self, session: ShaperSession):
        self.session = session
        self.job: RigDesignJob | None = None
        self._lock = threading.Lock()

    def status(self) -> dict[str, Any]:
        """The current job's :meth:`RigDesignJob.status` (``{"state": "idle"}`` when none).

        Returns
        -------
        dict
        """
        return {"state": "idle"} if self.job is None else self.job.status()

    def start(self, scenario: Any = None, rounds: Any = DEFAULT_ROUNDS,
              samples: Any = DEFAULT_SAMPLES, seed: Any = 0,
              spec: PassSpec | None = None) -> dict[str, Any]:
        """Check the request and start a :class:`RigDesignJob`.

        Parameters
        ----------
        scenario : str, optional
            A built-in scenario of this design's loop (default ``fig4.20`` for a force
            design, ``fig5.7`` for a position design).
        rounds : int
            Most designs, 1 to :data:`MAX_ROUNDS`.
        samples : int
            Sweep samples per round, 2 to :data:`MAX_SAMPLES`.
        seed : int
            Seed, >= 0.
        spec : PassSpec, optional
            Pass/fail limits (from Python only).

        Returns
        -------
        dict
            The new job's status.

        Raises
        ------
        HydroqftError
            A bad scenario, count or seed, or a job already running.
        """
        loop = self.session.loop
        rig = self.session.rig_setup
        mine = tuple(n for n in SCENARIOS if rig.scenario(n).runs[0][1].control == loop)
        if scenario is None:
            scenario = mine[0]
        if not isinstance(scenario, str) or scenario not in mine:
            raise HydroqftError(f"scenario {scenario!r} cannot design this {loop} loop "
                                f"through the rig; choose {' or '.join(mine)}")
        rounds = _count(rounds, "rounds", 1, MAX_ROUNDS)
        samples = _count(samples, "samples", 2, MAX_SAMPLES)
        seed = _count(seed, "seed", 0, 2**32 - 1)
        with self._lock:
            if self.job is not None and self.job.state == "running":
                raise HydroqftError("a rig design is already running; cancel it first")
            self.job = RigDesignJob(self.session, scenario, rounds, samples, seed, spec)
            return self.job.status()

    def cancel(self) -> dict[str, Any]:
        """Ask the running job to stop at the end of its round.

        Returns
        -------
        dict
            The job's status (``{"state": "idle"}`` when none).
        """
        if self.job is not None:
            self.job.cancel()
        return self.status()

    def post(self, route: str, data: dict) -> dict[str, Any]:
        """Answer a POST of :data:`RIG_ROUTES` (fields already checked by the server).

        Parameters
        ----------
        route : str
            ``"rigdesign"`` (start) or ``"rigdesign/cancel"``.
        data : dict
            The request's JSON body.

        Returns
        -------
        dict
            The job's status.
        """
        if route == "rigdesign/cancel":
            return self.cancel()
        return self.start(data.get("scenario"), data.get("rounds", DEFAULT_ROUNDS),
                          data.get("samples", DEFAULT_SAMPLES), data.get("seed", 0))
