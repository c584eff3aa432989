"""Linear time-invariant helpers: transfer functions, normalized form, discretization.

:class:`TransferFunction` is a python-control ``TransferFunction``: pass it to
``control.bode``, ``control.feedback``, ``control.step_response`` as it is
(``docs/lti.md``).
"""

from hydroqft.lti.discrete import DiscreteTransferFunction, c2d, tustin
from hydroqft.lti.hold import foh_matrices, zoh_matrices
from hydroqft.lti.sampled import implementation, nyquist_frequency, w_plane, zoh
from hydroqft.lti.transfer import (
    NormalizedForm,
    TransferFunction,
    as_transfer_function,
    is_control_system,
    normalized,
)

__all__ = [
    "DiscreteTransferFunction",
    "NormalizedForm",
    "TransferFunction",
    "as_transfer_function",
    "c2d",
    "foh_matrices",
    "implementation",
    "is_control_system",
    "normalized",
    "nyquist_frequency",
    "tustin",
    "w_plane",
    "zoh",
    "zoh_matrices",
]
