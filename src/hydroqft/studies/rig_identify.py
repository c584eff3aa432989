"""The rig side of the rig-closed design loop (:mod:`hydroqft.studies.rig_design`): a
scenario with a designed ``G``/``F`` in place of its own, its first run at a parameter
point, and the equivalent plants identified from such closed-loop runs (Golubev's fit of
the thesis's form, the experimental route at chosen conditions).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from hydroqft.errors import HydroqftError
from hydroqft.studies.rig_settings import FIT_WINDOW, MIN_FIT_PERCENT

if TYPE_CHECKING:
    from hydroqft.lti.transfer import TransferFunction

__all__ = ["MEASURED", "identify_plants", "loop_mode", "record_first_run", "with_controllers"]

#: measured output of the loop of each control mode (what the rig's sensor gives)
MEASURED = {"force": "f_meas", "position": "x_meas"}


def loop_mode(scenario: Any) -> str:
    """``"force"`` or ``"position"``: the control mode of ``scenario``'s first run.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    str

    Raises
    ------
    HydroqftError
        Another control mode.
    """
    control = scenario.runs[0][1].control
    if control not in MEASURED:
        raise HydroqftError(f"scenario {scenario.name!r} runs {control!r} control; the rig "
                            "design loop needs a force or position scenario")
    return control


def with_controllers(scenario: Any, G: TransferFunction,
                     F: TransferFunction | None) -> Any:
    """The scenario with ``G``/``F`` in place of the controller of its control mode.

    Parameters
    ----------
    scenario : str, Path or Scenario
        A force or position scenario.
    G : TransferFunction
        Controller (V/N for force, V/m for position).
    F : TransferFunction or None
        Prefilter (unit DC gain; ``None``: none).

    Returns
    -------
    Scenario
        Every run with the mode's controller and prefilter replaced.
    """
    from hydroqft.sweep.runner import resolve_scenario

    sc = resolve_scenario(scenario)
    mode = loop_mode(sc)
    runs = []
    for label, setup in sc.runs:
        c = dataclasses.replace(setup.controllers, **{mode: G, f"{mode}_prefilter": F})
        runs.append((label, dataclasses.replace(setup, controllers=c)))
    return dataclasses.replace(sc, runs=tuple(runs))


def record_first_run(scenario: Any, values: Mapping[str, float]) -> Any:
    """The simulation of the scenario's first run at ``values`` (as a sweep sample).

    Parameters
    ----------
    scenario : Scenario
    values : mapping of str to float
        ``{symbol: SI value}`` (the supply drop ramps p_s down over the run).

    Returns
    -------
    SimulationResult
    """
    from hydroqft.sim.closed_loop import simulate
    from hydroqft.sim.profiles import Profile
    from hydroqft.sweep.samplers import SUPPLY_DROP

    _, setup = scenario.runs[0]
    values = {k: float(v) for k, v in values.items()}
    drop = values.pop(SUPPLY_DROP, None)
    params = setup.params.with_overrides(**values)
    setup = dataclasses.replace(setup, params=params)
    if drop is not None:
        p0 = params.supply_pressure
        setup = dataclasses.replace(setup, supply="profile", supply_profile=Profile(
            [0.0, setup.duration], [p0, p0 * (1 - drop)]))
    return simulate(setup)


def identify_plants(scenario: Any, conditions: list[Mapping[str, float]], *,
                    fit_window: float = FIT_WINDOW,
                    min_fit_percent: float = MIN_FIT_PERCENT) -> tuple[Any, tuple[str, ...]]:
    """Equivalent plants of the rig at parameter points, from closed-loop runs.

    At each condition the scenario's first run (with the scenario's controllers) is
    simulated; Golubev's method fits ``a1/((s+a2)(s+a3))`` from the valve voltage
    ``u`` to the measured output (``f_meas`` in N or ``x_meas`` in m, less its
    initial value) over the first ``fit_window`` seconds.

    Parameters
    ----------
    scenario : Scenario
        A force or position scenario with the controllers of the closed loop.
    conditions : list of mapping of str to float
        Parameter points ``{symbol: SI value}``.
    fit_window : float, s
        Record length fitted.
    min_fit_percent : float, %
        Fits below this are skipped.

    Returns
    -------
    family : FamilyResult or None
        The fitted plants (kind ``"force-experiment"`` or ``"position-experiment"``,
        N/V or m/V), their conditions; ``None`` when none could be fitted.
    skipped : tuple of str
        Per skipped condition, why.
    """
    from hydroqft.ident.equivalent import FamilyResult
    from hydroqft.ident.golubev import GolubevEstimator
    from hydroqft.sweep.runner import resolve_scenario

    sc = resolve_scenario(scenario)
    mode = loop_mode(sc)
    est = GolubevEstimator(0, 2, form="alpha", window=None)   # the thesis's fit: from rest
    alphas, fits, conds, skipped = [], [], [], []
    for k, cond in enumerate(conditions):
        res = record_first_run(sc, cond)
        keep = res.t <= fit_window + 1e-9
        y = np.asarray(res[MEASURED[mode]], dtype=float)
        try:
            est.fit(res.t[keep], np.asarray(res["u"])[keep], (y - y[0])[keep])
        except HydroqftError as exc:
            skipped.append(f"condition {k + 1}: {exc}")
            continue
        a = np.asarray(est.alphas_, dtype=float)
        fp = float(est.fit_percent_)
        if not (np.all(np.isfinite(a)) and a[0] > 0 and a[2] > 0):
            skipped.append(f"condition {k + 1}: fit not of the form (alphas {a.tolist()})")
            continue
        if not fp >= min_fit_percent:
            skipped.append(f"condition {k + 1}: fit {fp:.1f} % < {min_fit_percent:g} %")
            continue
        alphas.append(a)
        fits.append(fp)
        conds.append(dict(cond))
    if not alphas:
        return None, tuple(skipped)
    return FamilyResult(f"{mode}-experiment", np.array(alphas), np.array(fits), conds), \
        tuple(skipped)
