"""The active loop of a sampled-data run: the values of the ``mode`` channel.

The switching controller of the contact task (6.1)-(6.2) runs position control in
free space and force control in contact; a position or force run keeps one loop
throughout and an open-loop run has none.  The same integers are recorded by the
compiled simulator (:mod:`hydroqft.sim.loop`, channel ``mode``) and written into
the exported C code (``HQFT_MODE_POSITION``, ``HQFT_MODE_FORCE``), so they must not
change.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Mode"]


class Mode(IntEnum):
    """Which loop drives the valve at a sample.

    Attributes
    ----------
    OPEN_LOOP : int
        No loop: the valve input is a given sequence (-1).
    POSITION : int
        Position control, free space (1).
    FORCE : int
        Force control, in contact (2).
    """

    OPEN_LOOP = -1
    POSITION = 1
    FORCE = 2
