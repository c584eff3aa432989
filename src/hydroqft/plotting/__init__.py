"""Figures in the style of the thesis (matplotlib object API only, safe under ``Agg``).

This is the only part of hydroqft that imports matplotlib; ``import hydroqft``
does not import this package.
"""

from hydroqft.plotting.rig import plot_run, plot_scenario, plot_steady_velocity, save_figure

__all__ = ["plot_run", "plot_scenario", "plot_steady_velocity", "save_figure"]
