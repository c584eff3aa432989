"""The LTI-equivalent families of a rig over a box, and the design problems over them:
what ``hydroqft commission`` designs over (and ``reproduce``'s design step shares).

A design file's own family is the thesis rig's (its ``[family]`` table); for another
actuator the plants must be that actuator's.  :func:`design_families` builds, from the
nonlinear model of the given rig over the given box, the model-based route's force and
position families (the inverse model, Ch. 4.2 / 5), their disturbance families, and the
experimental route's (closed-loop runs on the rig with its dead-band and friction,
Golubev's fit) at the box's corners; :func:`problem_over` puts a design file's specs
over them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

__all__ = ["FAMILY_KINDS", "design_families", "problem_over", "spread_members"]

#: per mode: (model family, experimental family, disturbance family)
FAMILY_KINDS = {"force": ("force", "force-experiment", "force-disturbance"),
                "position": ("position", "position-experiment", "position-disturbance")}


def spread_members(fam: Any, n: int = 4) -> list:
    """Up to ``n`` family members spanning its ranges (extremes of each coefficient).

    Parameters
    ----------
    fam : FamilyResult
        A fitted family (``alphas`` one row per member).
    n : int
        Most members returned.

    Returns
    -------
    list of TransferFunction
    """
    a = fam.alphas
    idx: list[int] = []
    for j in range(a.shape[1]):
        for k in (int(np.argmin(a[:, j])), int(np.argmax(a[:, j]))):
            if k not in idx:
                idx.append(k)
    tfs = fam.transfer_functions
    return [tfs[i] for i in idx[:n]]


def design_families(mode: str, params: Any, box: Any, *, samples: int = 25,
                    outputs: int = 4, seed: int = 0,
                    note: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The families of ``mode`` for ``params`` over ``box``.

    Parameters
    ----------
    mode : {"force", "position"}
        The loop.
    params : ActuatorParameters
        The rig (a calibrated one, for commissioning).
    box : UncertaintyBox
        The box the model-based route samples and whose corners the experimental route
        runs at (:func:`hydroqft.ident.experiment.experiment_conditions`).
    samples, outputs : int
        Parameter sets per model-based family and acceptable outputs per set.
    seed : int
        Seed of the draws.
    note : callable, optional
        Called with one line per family built.

    Returns
    -------
    dict
        ``{kind: FamilyResult}`` for the kinds of :data:`FAMILY_KINDS` that could be
        built; an experimental route with no usable condition is left out (and noted).
    """
    from hydroqft.errors import HydroqftError
    from hydroqft.ident.equivalent import model_based_family
    from hydroqft.ident.experiment import experiment_conditions, experimental_family

    say = note or (lambda _line: None)
    model, experiment, disturbance = FAMILY_KINDS[mode]
    out: dict[str, Any] = {}
    for kind in (model, disturbance):
        out[kind] = model_based_family(kind, samples=samples, outputs_per_sample=outputs,
                                       seed=seed, params=params, box=box)
        say(f"{kind}: {len(out[kind].transfer_functions)} plants")
    try:
        fam = experimental_family(experiment_conditions(mode, box, params), seed=seed,
                                  params=params, kind=mode)
    except HydroqftError as exc:
        say(f"{experiment}: left out ({exc})")
    else:
        if fam.transfer_functions:
            out[experiment] = fam
            say(f"{experiment}: {len(fam.transfer_functions)} plants")
        else:
            say(f"{experiment}: left out (no condition gave a usable fit)")
    return out


def problem_over(problem: Any, mode: str, families: Mapping[str, Any],
                 name: str | None = None) -> Any:
    """``problem``'s specs over the families of :func:`design_families`: the model and
    experimental plants, and the disturbance family's spread members (the file's own
    disturbance plants when there is no such family).

    Parameters
    ----------
    problem : DesignProblem
        The design file, loaded at the rig's rate.
    mode : {"force", "position"}
        The loop.
    families : mapping
        ``{kind: FamilyResult}``.
    name : str, optional
        The new problem's name (default ``<problem>@rig-family``).

    Returns
    -------
    DesignProblem
    """
    from hydroqft.qft.design import with_family

    model, experiment, disturbance = FAMILY_KINDS[mode]
    plants = list(families[model].transfer_functions)
    if experiment in families:
        plants += families[experiment].transfer_functions
    dist = families.get(disturbance)
    return with_family(problem, plants,
                       disturbance=None if dist is None else spread_members(dist),
                       name=name or f"{problem.name}@rig-family")
