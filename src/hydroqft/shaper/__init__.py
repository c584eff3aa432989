"""Interactive QFT loop shaping in the browser (``hydroqft qft shape FILE``).

A local web app (Python's ``http.server`` plus plain JavaScript and SVG, nothing
loaded from outside) that draws the bounds, ``L0`` and the closed loops of a design
problem, lets you edit ``G`` and ``F``, verifies every edit with the same
:func:`hydroqft.qft.analysis.verify` as ``qft analyze``, runs the automatic shaper,
the nonlinear rig and a small sweep, and saves the design file.  See
``docs/shaper.md``.
"""

from hydroqft.shaper.controller import EditableController, controller_from_json, controller_from_tf
from hydroqft.shaper.server import ShaperHandle, serve
from hydroqft.shaper.state import ShaperSession

__all__ = ["EditableController", "ShaperHandle", "ShaperSession", "controller_from_json",
           "controller_from_tf", "serve"]
