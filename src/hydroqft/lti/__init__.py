"""Linear time-invariant helpers: transfer functions, normalized form, Tustin."""

from hydroqft.lti.transfer import (
    DiscreteTransferFunction,
    NormalizedForm,
    TransferFunction,
    normalized,
    tustin,
)

__all__ = [
    "DiscreteTransferFunction",
    "NormalizedForm",
    "TransferFunction",
    "normalized",
    "tustin",
]
