"""Contact confirmation: hydroqft's contact controller switches to force control only
when the measured force is at the threshold ``f_sw`` and the contact has been seen (the
force at or above the release level ``f_sw - hysteresis``) on the samples before it:
``confirm`` samples in a row in all.

Why (measured; docs/contact_certificate.md, "Contact confirmation"): with the full sensor
+ environment model (2.2)-(2.3) the 0.5 kg environment mass bounces off the stiff,
lightly damped sensor (1e8 N/m, 700 N s/m) about ten times in the first 15 ms of an
impact at 0.12-0.14 m/s, with 0.2 ms force spikes of 660-800 N, whichever controllers
run. The thesis's switch (the first sample at the threshold) can land on one spike,
start the force loop there (its prefilter on the spike) and see the next sample in
flight: a rebound in force control. Which sample lands on a spike depends on where the
environment sits and how fast the position loop approaches, not on the force loop: our
force pair behind the thesis's position loop rebounds exactly where the thesis's pair
does, and reset or bumpless transfer does not change it. Over 81 environment positions
(30 +- 2 mm) x 3 position set-points (45, 55, 65 mm) on fig6.2's full model the thesis's
pair rebounds in 32 runs and ours in 27 with the thesis's switch; ours in 4 with two
samples of confirmation and in none with three (:data:`HYDROQFT_CONFIRM`). On the lumped
and third-order-valve runs, where the force rises through the release level first, the
switch comes at most two samples later.

The thesis's pair keeps the thesis's switch (``confirm = 1``), so its runs are the
thesis's experiment unchanged.
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = ["HYDROQFT_CONFIRM", "with_contact_confirmation"]

#: samples in a row in contact (the last at f_sw) before hydroqft's contact controller
#: switches to force control
HYDROQFT_CONFIRM = 3


def with_contact_confirmation(scenario: Any, samples: int = HYDROQFT_CONFIRM) -> Any:
    """The scenario with every run's switch to force control confirmed over at least
    ``samples`` samples in contact (:attr:`SwitchingConfig.confirm
    <hydroqft.sim.closed_loop.SwitchingConfig>`).

    Parameters
    ----------
    scenario : hydroqft.sim.scenario.Scenario
        Any scenario; runs that are not contact tasks are unaffected by the setting.
    samples : int, optional
        Samples in a row with the force at or above ``f_sw - hysteresis``, the last at
        or above ``f_sw`` (default :data:`HYDROQFT_CONFIRM`); a run that already asks for
        more keeps its own.

    Returns
    -------
    Scenario
        A copy; the given one is unchanged.
    """
    runs = []
    for label, setup in scenario.runs:
        sw = setup.switching
        if sw.confirm < samples:
            setup = dataclasses.replace(setup, switching=dataclasses.replace(
                sw, confirm=int(samples)))
        runs.append((label, setup))
    return dataclasses.replace(scenario, runs=tuple(runs))
