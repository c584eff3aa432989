"""QFT closed-loop specifications (Niksefat 2002, eqs. 3.2-3.5) and their protocol.

Each spec applies on ``w_lo <= omega <= w_hi``.  A weight is a positive
number, an array aligned with the design frequencies, or a
:class:`TransferFunction` (its magnitude ``|W(j omega)|`` is used).

Every specification is one class deriving from :class:`Spec`, which states in one
place what the spec means; bounds (:func:`~hydroqft.qft.bounds.compute_bounds`),
verification (:func:`~hydroqft.qft.analysis.verify`), loop shaping
(:class:`~hydroqft.qft.loopshaping.DirectChecks`) and
:func:`~hydroqft.qft.design.design` only call these methods:

* :meth:`Spec.closed_loop`: the closed-loop function ``f`` of the loop responses
  (:class:`LoopResponse`: ``P``, ``G``, ``F``, ``H`` and the spec's own
  disturbance path), plant by plant;
* :meth:`Spec.weight` (and :meth:`Spec.lower_weight` for a band): the bound on
  ``|f|`` at ``omega``;
* :meth:`Spec.bound`: the allowed ``|L0|`` intervals on the Nichols grid
  (:class:`BoundGrid`), computed by the compiled kernels of :mod:`hydroqft.qft._kernels`;
* :meth:`Spec.margin_db`: the verification margin (dB, negative = violated) of
  ``|f|`` against the weights;
* :meth:`Spec.shaping_check`: the exact per-frequency margin the loop shaper
  enforces at a few frequencies.

A spec of the form ``|f(L)| <= W`` that reduces to a quadratic inequality in
``g = |L0|`` derives from :class:`QuadraticSpec` and only gives
:meth:`QuadraticSpec.quadratic_coefficients`, :meth:`Spec.closed_loop` and its weight.
"""

from hydroqft.qft.specs.protocol import (
    DEFAULT_REQUIRED_MARGIN_DB,
    TRACKING_INFORMATIVE_DB,
    BoundGrid,
    Intervals,
    LoopResponse,
    QuadraticSpec,
    ShapingCheck,
    Spec,
    spec_names,
    tracking_spec,
)
from hydroqft.qft.specs.tracking import Tracking
from hydroqft.qft.specs.weighted import (
    ControlEffort,
    InputDisturbance,
    RobustStability,
    Sensitivity,
    SensorNoise,
)
from hydroqft.qft.specs.weights import weight_magnitude

__all__ = ["DEFAULT_REQUIRED_MARGIN_DB", "TRACKING_INFORMATIVE_DB", "BoundGrid",
           "ControlEffort", "InputDisturbance", "Intervals", "LoopResponse", "QuadraticSpec",
           "RobustStability", "SensorNoise", "Sensitivity", "ShapingCheck", "Spec",
           "Tracking", "spec_names", "tracking_spec", "weight_magnitude"]
