"""Linear time-invariant helpers: transfer functions, normalized form, Tustin."""

from hydroqft.lti.discrete import DiscreteTransferFunction, tustin
from hydroqft.lti.transfer import NormalizedForm, TransferFunction, normalized

__all__ = [
    "DiscreteTransferFunction",
    "NormalizedForm",
    "TransferFunction",
    "normalized",
    "tustin",
]
