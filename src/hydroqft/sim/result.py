"""Frozen results of a virtual-rig run: signals by name (with pandas export and plots) and
the tracking envelope drawn around a set-point step."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from hydroqft._display import html_table, qty, short_repr
from hydroqft.sim import loop

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from hydroqft.sim.closed_loop import RigSetup

#: unit of every recorded channel, SI
UNITS = {"t": "s", "x": "m", "v": "m/s", "p_i": "Pa", "p_o": "Pa", "p_s": "Pa", "x_sp": "m",
         "f": "N", "x_meas": "m", "f_meas": "N", "p_i_meas": "Pa", "p_o_meas": "Pa",
         "p_s_meas": "Pa", "u_cmd": "V", "u": "V", "mode": "-", "r_x": "m", "r_f": "N",
         "r_filtered": "m or N", "stuck": "-", "x_e": "m", "f_ext": "N", "substeps": "-"}


@dataclass(frozen=True, eq=False)
class TrackingEnvelope:
    """The QFT tracking bounds around one run's set-point step, sampled on the run's grid.

    ``lower`` and ``upper`` are the step responses of T_l and T_u scaled to the step
    (the offset and amplitude of the set-point change; for a negative step the two
    swap roles so that ``lower <= upper``), from
    :func:`hydroqft.sim.metrics.tracking_envelope`.

    Attributes
    ----------
    t : ndarray, s
        Sample times (those of the run).
    lower, upper : ndarray, N or m
        The bounds, in the SI unit of the tracked quantity (N for force and contact
        runs, m for position runs).
    """

    t: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        for name in ("t", "lower", "upper"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Signals of one run, sampled at the controller rate.

    ``mode`` is the active loop, a :class:`hydroqft.controllers.modes.Mode` value (1 in
    position control, 2 in force control, -1 in open loop);
    ``r_filtered`` is the prefiltered reference of the active loop; ``f`` is the
    true contact force and ``f_meas`` what the quantized, noisy sensor read.
    ``result["x"]`` gives one signal; the unit of each is in :data:`UNITS`.

    Parameters
    ----------
    setup : RigSetup
        The run that produced the signals.
    signals : dict of str to ndarray
        One read-only array per channel of :data:`hydroqft.sim.loop.CHANNELS`,
        in the SI unit of :data:`UNITS`.
    wall_time : float, s
        Wall-clock time of the integration.
    switches : int, optional
        Number of controller switches (contact mode).
    """

    setup: RigSetup
    signals: dict[str, np.ndarray]
    wall_time: float
    switches: int = 0

    @classmethod
    def from_array(cls, setup: RigSetup, out: np.ndarray, **kw: Any) -> SimulationResult:
        """Build a result from the kernel's output array.

        Parameters
        ----------
        setup : RigSetup
            The run.
        out : ndarray, shape (n_samples, N_OUT)
            One column per channel of :data:`hydroqft.sim.loop.CHANNELS`, SI.
        **kw : Any
            ``wall_time`` (s) and ``switches``, passed to the constructor.

        Returns
        -------
        SimulationResult
            With read-only copies of the columns.
        """
        signals = {name: out[:, i].copy() for i, name in enumerate(loop.CHANNELS)}
        for arr in signals.values():
            arr.setflags(write=False)
        return cls(setup, signals, **kw)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal '{name}'; available: {', '.join(self.signals)}") from None

    @property
    def t(self) -> np.ndarray:
        """Sample times, s."""
        return self.signals["t"]

    @property
    def rhs_evaluations(self) -> int:
        """Right-hand-side evaluations of the run (4 per RK4 step)."""
        return int(4 * self.signals["substeps"].sum())

    def to_pandas(self) -> pd.DataFrame:
        """All signals as a DataFrame, column names with their SI unit.

        Returns
        -------
        pandas.DataFrame
            One column per signal, named ``"x [m]"``, ``"f [N]"``, ...
        """
        import pandas as pd

        return pd.DataFrame({f"{k} [{UNITS[k]}]": v for k, v in self.signals.items()})

    def plot(self, ax: Any = None, **kwargs: Any) -> Any:
        """Plot in the style of the thesis figures (see :mod:`hydroqft.plotting.rig`).

        Parameters
        ----------
        ax : sequence of matplotlib.axes.Axes, optional
            One axes per panel (4, or 3 for an open-loop run) to draw into (default: a
            new figure).
        **kwargs : Any
            Passed to :func:`hydroqft.plotting.rig.plot_run` (``envelope``, ``title``,
            ``figure``).

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        from hydroqft.plotting.rig import plot_run

        return plot_run(self, ax=ax, **kwargs)

    def __repr__(self) -> str:
        s, t = self.setup, self.signals["t"]
        u = self.signals["u"]
        items = [("samples", int(t.size)), ("x_final", qty(_last(self.signals, "x"), "m")),
                 ("f_final", qty(_last(self.signals, "f"), "N")),
                 ("peak_u", qty(float(np.max(np.abs(u))) if u.size else math.nan, "V")),
                 ("switches", self.switches), ("wall_time", qty(self.wall_time, "s"))]
        return short_repr(type(self).__name__, f"run {s.name!r}, {s.control} control, "
                          f"{s.duration:g} s", items)

    def _repr_html_(self) -> str:
        return html_table(self)


def _last(signals: dict[str, np.ndarray], name: str) -> float:
    """The last sample of a signal (NaN when empty)."""
    a = signals[name]
    return float(a[-1]) if a.size else math.nan
