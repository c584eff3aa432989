"""Controllers: the thesis's library and (later) design outputs."""

from hydroqft.controllers.library import LIBRARY, PAIRS, get, tracking_bounds

__all__ = ["LIBRARY", "PAIRS", "get", "tracking_bounds"]
