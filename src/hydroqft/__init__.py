"""hydroqft: robust (QFT) control of electro-hydraulic actuators.

A nonlinear servovalve-cylinder-environment model (Niksefat 2002, Ch. 2), a
compiled sampled-data virtual test rig with the thesis's experiments as
scenarios, identification, and the QFT design engine.

The most used entry points are available here and imported on first use
(``import hydroqft`` stays light and never imports matplotlib)::

    import hydroqft as hq
    result = hq.run_scenario(hq.load_scenario("fig4.20"))
"""

import sys


def _guard_command_start() -> None:
    """In the ``hydroqft`` command only, make a Ctrl-C during its start one line and exit 130.

    The command's own interrupt handling (:func:`hydroqft.cli.main`) takes over once its
    modules are imported; until then a Ctrl-C would print the traceback of whatever import
    was running. Nothing is written before that point, so the line is true. A library
    import (a notebook, a script, the tests) keeps Python's own ``KeyboardInterrupt``.
    """
    # the C module, not ``signal``: importing ``signal`` (enum) takes milliseconds, and a
    # Ctrl-C during it would print the traceback this guard is there to prevent
    import _signal
    import os  # already imported by Python's start

    argv = getattr(sys, "orig_argv", sys.argv)
    command = os.path.basename(sys.argv[0]) == "hydroqft" or any(
        flag == "-m" and module in ("hydroqft", "hydroqft.cli")
        for flag, module in zip(argv, argv[1:], strict=False))
    if not command or _signal.getsignal(_signal.SIGINT) is not _signal.default_int_handler:
        return
    _signal.signal(_signal.SIGINT, _start_guard)


def _start_guard(signum, frame):    # noqa: ARG001 (signal handler signature)
    import os

    os.write(2, b"hydroqft: interrupted; nothing half-written\n")
    os._exit(130)


#: marks the handler, so that :func:`hydroqft.cli.main` hands SIGINT back to Python before
#: the subcommand runs (its clean-up and "kept ..." notes need a KeyboardInterrupt)
_start_guard.hydroqft_start_guard = True

_guard_command_start()

from importlib import import_module  # noqa: E402
from typing import Any  # noqa: E402

from hydroqft._version import __version__  # noqa: E402
from hydroqft.errors import HydroqftError, ParameterError, ScenarioError  # noqa: E402

# Everything else is imported on first use: the command line starts with this module, and
# the shorter it runs before the CLI's interrupt handling, the smaller the window in which
# a Ctrl-C could print a traceback.
_LAZY = {
    "ActuatorParameters": "hydroqft.params.actuator",
    "RigSetup": "hydroqft.sim.closed_loop",
    "Controllers": "hydroqft.sim.closed_loop",
    "SwitchingConfig": "hydroqft.sim.closed_loop",
    "simulate": "hydroqft.sim.closed_loop",
    "simulate_reference": "hydroqft.sim.reference",
    "Segment": "hydroqft.sim.profiles",
    "Profile": "hydroqft.signals",
    "load_scenario": "hydroqft.sim.scenario",
    "builtin_names": "hydroqft.sim.scenario",
    "run_scenario": "hydroqft.sim.runner",
    "TransferFunction": "hydroqft.lti",
    "normalized": "hydroqft.lti",
    "tustin": "hydroqft.lti",
    "implementation": "hydroqft.lti",
    "GolubevEstimator": "hydroqft.ident",
    "load_box": "hydroqft.params.uncertainty",
}

__all__ = ["ActuatorParameters", "HydroqftError", "ParameterError", "ScenarioError",
           "__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'hydroqft' has no attribute '{name}'")
