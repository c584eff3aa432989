"""Linear time-invariant helpers: transfer functions, normalized form, discretization.

One discretization entry point, :func:`discretize` (``method="tustin" | "zoh" | "foh" |
"matched"``); one DF2T realization of the discrete filters, :mod:`hydroqft.lti.realization`
(imported on use: it compiles numba kernels).

:class:`TransferFunction` is a python-control ``TransferFunction``: pass it to
``control.bode``, ``control.feedback``, ``control.step_response`` as it is
(``docs/lti.md``).
"""

from hydroqft.lti.discrete import DiscreteTransferFunction
from hydroqft.lti.discretization import c2d, discretize, tustin, tustin_matrices, zoh
from hydroqft.lti.hold import foh_matrices, zoh_matrices
from hydroqft.lti.sampled import implementation, nyquist_frequency, w_plane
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
    "discretize",
    "foh_matrices",
    "implementation",
    "is_control_system",
    "normalized",
    "nyquist_frequency",
    "tustin",
    "tustin_matrices",
    "w_plane",
    "zoh",
    "zoh_matrices",
]
