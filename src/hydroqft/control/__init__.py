"""Controllers: the thesis's library and (later) design outputs."""

from .library import LIBRARY, PAIRS, get, tracking_bounds

__all__ = ["LIBRARY", "PAIRS", "get", "tracking_bounds"]
