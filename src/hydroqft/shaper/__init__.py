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
           "controller_from_tf", "serve", "shape"]


def shape(design, *, port: int = 0, open_browser: bool = False, save_path=None):
    """Open ``design`` in the interactive loop shaper (returns at once; see docs/shaper).

    Parameters
    ----------
    design : DesignProblem, str or path-like
        The design problem, a design file or a shipped name (``"force_nonlinear"``).
    port : int
        TCP port on 127.0.0.1 (0: any free one).
    open_browser : bool
        Open the page in the system's browser.
    save_path : str or path-like, optional
        Where "save" writes the design file (default ``<name>_shaped.toml``).

    Returns
    -------
    ShaperHandle
        ``.url`` (with its token) and ``.stop()``; usable from a notebook.
    """
    return serve(design, port=port, open_browser=open_browser, save_path=save_path)
