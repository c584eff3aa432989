"""Interactive QFT loop shaping in the browser (``hydroqft qft shape FILE``).

A local web app (Python's ``http.server`` plus plain JavaScript and SVG, nothing
loaded from outside) that draws the bounds, ``L0`` and the closed loops of a design
problem, lets you edit ``G`` and ``F``, verifies every edit with the same
:func:`hydroqft.qft.analysis.verify` as ``qft analyze``, runs the automatic shaper,
the nonlinear rig and a small sweep on the user's rig (``--config``) over its box, and
saves the design file and a controllers file.  See
``docs/shaper.md``.
"""

from hydroqft.shaper.controller import EditableController, controller_from_json, controller_from_tf
from hydroqft.shaper.server import ShaperHandle, serve
from hydroqft.shaper.state import ShaperSession

__all__ = ["EditableController", "ShaperHandle", "ShaperSession", "controller_from_json",
           "controller_from_tf", "serve", "shape"]


def shape(design, *, rig=None, box=None, port: int = 0, open_browser: bool = False,
          save_path=None):
    """Open ``design`` in the interactive loop shaper (returns at once; see docs/shaper).

    Parameters
    ----------
    design : DesignProblem, str or path-like
        The design problem, a design file or a shipped name (``"force_nonlinear"``),
        loaded at the rig's rate.
    rig : ActuatorParameters, str or path-like, optional
        The actuator the rig runs, sweeps, rig design and C export use (parameters, a
        parameter TOML file or a built-in rig name); its ``f_samp`` is the loop's rate.
        Default: the built-in default actuator.
    box : UncertaintyBox, str, path-like or mapping, optional
        The box of the sweeps and the rig design (default: the thesis table of the loop;
        on a user's rig its relative ranges about the rig's values).
    port : int
        TCP port on 127.0.0.1 (0: any free one).
    open_browser : bool
        Open the page in the system's browser.
    save_path : str or path-like, optional
        Where "save" writes the design file (default ``<name>_shaped.toml``); the
        controllers file goes next to it (``<name>_shaped_controllers.json``).

    Returns
    -------
    ShaperHandle
        ``.url`` (with its token) and ``.stop()``; usable from a notebook.
    """
    return serve(design, rig=rig, box=box, port=port, open_browser=open_browser,
                 save_path=save_path)
