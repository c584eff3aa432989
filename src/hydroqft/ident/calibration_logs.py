"""Moved to :mod:`hydroqft.ident.calibration.logs` (0.3); this path is removed in 0.4."""

from hydroqft._deprecated import redirect

__getattr__, __dir__ = redirect(__name__, "hydroqft.ident.calibration.logs")
