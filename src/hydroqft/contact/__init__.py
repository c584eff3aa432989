"""Contact-task analysis (Chapter 6): the linear loops of both modes and the switch.

The switching controller (6.1)-(6.2) runs two linear sampled-data loops, position
control in free space and force control in contact, and switches between them at
the force threshold ``f_sw``.  One module per concern:

* :mod:`~hydroqft.contact.poles`: closed-loop poles of each mode's sampled
  loop over a plant family (:func:`mode_poles`, :func:`contact_mode_poles`,
  :func:`thesis_mode_poles`);
* :mod:`~hydroqft.contact.switching`: experiments on the virtual rig, reset
  vs bumpless switching on Table 6.1 (:func:`compare_switching`) and chattering at
  the threshold (:func:`chattering_demo`);
* :mod:`~hydroqft.contact.confirmation`: hydroqft's contact confirmation (force at or
  above ``f_sw`` on two samples before the switch: :func:`with_contact_confirmation`);
* :mod:`~hydroqft.contact.metrics`: per-run metrics, the control jump at
  each switch and Table 6.1's targets with their tolerances
  (:data:`FORCE_TOLERANCE`, :data:`POSITION_TOLERANCE`).

The public names of all four are importable from this package.
"""

from hydroqft.contact.confirmation import HYDROQFT_CONFIRM, with_contact_confirmation
from hydroqft.contact.metrics import (
    FORCE_TOLERANCE,
    POSITION_TOLERANCE,
    SWITCH_WINDOW,
    force_segments,
    position_segments,
    switch_jumps,
)
from hydroqft.contact.poles import (
    ContactModePoles,
    ModePoles,
    PlantPoles,
    closed_loop_matrix,
    closed_loop_polynomial,
    contact_mode_poles,
    mode_poles,
    thesis_mode_poles,
)
from hydroqft.contact.switching import (
    ChatteringDemo,
    SwitchingComparison,
    SwitchingVariant,
    chattering_demo,
    compare_switching,
)

__all__ = [
    "FORCE_TOLERANCE",
    "HYDROQFT_CONFIRM",
    "POSITION_TOLERANCE",
    "SWITCH_WINDOW",
    "ChatteringDemo",
    "ContactModePoles",
    "ModePoles",
    "PlantPoles",
    "SwitchingComparison",
    "SwitchingVariant",
    "chattering_demo",
    "closed_loop_matrix",
    "closed_loop_polynomial",
    "compare_switching",
    "contact_mode_poles",
    "force_segments",
    "mode_poles",
    "position_segments",
    "switch_jumps",
    "thesis_mode_poles",
    "with_contact_confirmation",
]
