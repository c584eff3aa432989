"""What a run will cost, estimated before it starts, and the budget it must fit.

A run of ``duration`` seconds at the controller rate ``f_samp`` has
``n = round(duration f_samp) + 1`` samples.  In each sample period the compiled
loop takes as many RK4 steps as :func:`hydroqft.sim.integrators.local_substeps`
asks for from the fastest local modes (hydraulic stiffness, valve, contact,
laminar orifice, end stops), or the fixed ``substeps`` of the run.  The estimate
evaluates that same rule at the initial state, with the spool able to open fully
(``u = u_max``, the largest laminar-orifice mode the period can reach), so

    rk4_steps = n * substeps_per_sample,

an upper estimate for runs that start at rest away from the end stops (the step
count of a stiff run is set by the parameters, which do not change during it).
Each RK4 step costs four evaluations of the derivatives of all ``N_STATES``
states.  The memory is that of the arrays a run allocates: the record (``N_OUT``
channels per sample) and its read-only copy in the result, the sensor noise (5
channels) and the open-loop input, ``8 n (2 N_OUT + 6)`` bytes.

:func:`check_budget` refuses a run above :data:`MAX_RK4_STEPS` steps or
:data:`MAX_RECORD_BYTES` bytes with one line that gives both numbers and the limit;
``hydroqft simulate --max-steps N --max-memory 8GiB`` (or
``simulate(setup, max_steps=..., max_memory=...)``) raises the limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.plant.layout import N_STATES
from hydroqft.sim import loop
from hydroqft.sim.integrators import STABILITY_LIMIT, local_substeps

__all__ = ["MAX_RECORD_BYTES", "MAX_RK4_STEPS", "BudgetError", "RunCost", "check_budget",
           "estimate_cost"]

#: default budget of one run in RK4 steps (about 5 minutes of the compiled loop on one core)
MAX_RK4_STEPS = 200_000_000
#: default budget of one run's arrays (records, copies, noise), bytes (2 GiB)
MAX_RECORD_BYTES = 2 * 2**30


class BudgetError(HydroqftError):
    """A run would exceed its budget of integration steps or memory."""


@dataclass(frozen=True)
class RunCost:
    """The estimated cost of one run (:func:`estimate_cost`).

    Attributes
    ----------
    samples : int
        Controller samples, ``t = 0`` and ``t = duration`` included.
    substeps : int
        RK4 steps per sample period (the run's fixed value or the estimate at the start).
    rk4_steps : int
        ``samples * substeps``.
    state_evaluations : int
        State-derivative components computed: ``4 * rk4_steps * N_STATES``.
    record_bytes : int, bytes
        Memory of the arrays the run allocates.
    """

    samples: int
    substeps: int
    rk4_steps: int
    state_evaluations: int
    record_bytes: int

    def describe(self) -> str:
        """The estimate as text, for messages.

        Returns
        -------
        str
            Samples, substeps, RK4 steps and memory in one line.
        """
        return (f"{self.samples:,} samples x {self.substeps:,} RK4 substeps = "
                f"{self.rk4_steps:.3g} RK4 steps, {_bytes(self.record_bytes)} of records")


def estimate_cost(y0: np.ndarray, p: np.ndarray, *, n_samples: int, period: float,
                  accuracy: float, substeps: int | None, u_max: float) -> RunCost:
    """The cost of a run before it starts (see the module docstring).

    Parameters
    ----------
    y0 : ndarray, shape (N_STATES,)
        Initial state, SI.
    p : ndarray, shape (N_PARAMS,)
        Packed parameters (:func:`hydroqft.plant.layout.pack_parameters`).
    n_samples : int
        Controller samples of the run.
    period : float, s
        Controller period.
    accuracy : float, -
        omega*h target of the step choice.
    substeps : int or None
        Fixed RK4 steps per period, or None for the automatic choice.
    u_max : float, V
        Valve input saturation (the largest spool opening the period can reach).

    Returns
    -------
    RunCost
        Samples, substeps per sample, RK4 steps, derivative evaluations, bytes.
    """
    if substeps:
        n_sub = int(substeps)
    else:
        n_sub = int(local_substeps(np.asarray(y0, dtype=float), float(u_max),
                                   np.asarray(p, dtype=float), float(period), float(accuracy),
                                   STABILITY_LIMIT))
    steps = int(n_samples) * n_sub
    memory = 8 * int(n_samples) * (2 * loop.N_OUT + 6)
    return RunCost(int(n_samples), n_sub, steps, 4 * steps * N_STATES, memory)


def check_budget(cost: RunCost, name: str, *, max_steps: float = MAX_RK4_STEPS,
                 max_memory: float = MAX_RECORD_BYTES) -> None:
    """Refuse a run whose estimated cost exceeds the budget.

    Parameters
    ----------
    cost : RunCost
        From :func:`estimate_cost`.
    name : str
        The run, for the message.
    max_steps : float, optional
        Budget in RK4 steps (default :data:`MAX_RK4_STEPS`).
    max_memory : float, optional, bytes
        Budget of the run's arrays (default :data:`MAX_RECORD_BYTES`).

    Raises
    ------
    BudgetError
        One line with the estimate, the limit, and how to lower the cost or raise the limit.
    """
    if cost.rk4_steps > max_steps:
        raise BudgetError(f"{name}: the run would take {cost.describe()}, above the budget of "
                          f"{max_steps:.3g} RK4 steps; check the parameters (a stiff beta, a "
                          "small tau or volume), shorten the duration, or raise the budget "
                          "with --max-steps")
    if cost.record_bytes > max_memory:
        raise BudgetError(f"{name}: the run would take {cost.describe()}, above the budget of "
                          f"{_bytes(max_memory)}; shorten the duration or lower f_samp, or "
                          "raise the budget with --max-memory")


def _bytes(n: float) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"
