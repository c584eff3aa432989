"""``hydroqft reproduce``: the thesis's method end to end on one actuator, with a report.

:func:`reproduce` builds the LTI-equivalent families from the nonlinear model,
designs and verifies the QFT controllers, runs the thesis's scenarios and the
contact task with the thesis's controllers and ours, and writes one
self-contained HTML report with the data behind it (see :mod:`.pipeline`, the
typed step results in :mod:`.steps`, the config schema in :mod:`.config`, and
docs/reproduce.md).
"""

from hydroqft.reproduce.config import ReproduceConfig, load_config
from hydroqft.reproduce.pipeline import STEPS, ReproduceResult, reproduce
from hydroqft.reproduce.steps import RunSummary

__all__ = ["STEPS", "ReproduceConfig", "ReproduceResult", "RunSummary", "load_config",
           "reproduce"]
