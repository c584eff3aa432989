"""Nichols chart that compares open loops: QFT bounds with frequency labels, several
``L0`` (the thesis's and ours) in the controller-pair styles of
:data:`hydroqft.plotting.rig.PAIR_STYLES`, closed-loop ``|T|`` contours whose labels do
not overprint, and a window that holds every bound (also the low-frequency ones).

Matplotlib object API only; draws what it is given and computes only the curves it
draws (frequency responses, contour lines).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from hydroqft.plotting._nichols_parts import bound_edges, design_colors, draw_bounds, nichols_xy
from hydroqft.plotting.qft import DEFAULT_M_CONTOURS_DB, m_contour
from hydroqft.plotting.rig import pair_style

__all__ = ["LabelPlacer", "nichols_window", "plot_nichols_comparison"]


class LabelPlacer:
    """Places text labels on an axes so that no two come closer than a minimum distance.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where the labels go.
    dx : float, deg
        Minimum horizontal distance (phase) between two labels.
    dy : float, dB
        Minimum vertical distance (gain) between two labels.
    extents : bool
        Also keep the labels' drawn boxes apart: a candidate is taken only when the
        text's bounding box (the renderer's, padded by ``pad_px``) overlaps no placed
        label's and lies inside the axes. Call it after the figure's layout is final
        (the boxes are in display pixels).
    pad_px : float, px
        Padding around each box.
    """

    def __init__(self, ax: Axes, dx: float = 22.0, dy: float = 3.0, *,
                 extents: bool = False, pad_px: float = 2.0) -> None:
        self.ax = ax
        self.dx = dx
        self.dy = dy
        self.placed: list[tuple[float, float]] = []
        self.extents = extents
        self.pad_px = pad_px
        self.boxes: list[Any] = []
        self._renderer: Any = None

    def _box_free(self, text: Any) -> Any:
        """The padded display box of ``text`` when it overlaps no placed box and lies
        inside the axes, else None."""
        if self._renderer is None:
            canvas = self.ax.figure.canvas
            if not hasattr(canvas, "get_renderer"):
                from matplotlib.backends.backend_agg import FigureCanvasAgg

                canvas = FigureCanvasAgg(self.ax.figure)
            self._renderer = canvas.get_renderer()
        box = text.get_window_extent(self._renderer).padded(self.pad_px)
        inside = self.ax.get_window_extent(self._renderer)
        if not (inside.x0 <= box.x0 and box.x1 <= inside.x1 and inside.y0 <= box.y0
                and box.y1 <= inside.y1):
            return None
        return None if any(box.overlaps(b) for b in self.boxes) else box

    def free(self, x: float, y: float) -> bool:
        """Whether a label at ``(x, y)`` keeps its distance from every placed label.

        Parameters
        ----------
        x : float, deg
            Phase of the label.
        y : float, dB
            Gain of the label.

        Returns
        -------
        bool
            True when it is at least ``dx`` or ``dy`` away from every placed label.
        """
        return all(abs(x - a) >= self.dx or abs(y - b) >= self.dy for a, b in self.placed)

    def place(self, candidates: Sequence[tuple[float, float]], text: str,
              **kwargs: Any) -> tuple[float, float] | None:
        """Put ``text`` at the first free candidate point; returns it (None: no room).

        Parameters
        ----------
        candidates : sequence of (float, float)
            ``(phase in deg, gain in dB)`` points to try, in order; non-finite ones are
            skipped.
        text : str
            The label.
        **kwargs
            Passed to :meth:`matplotlib.axes.Axes.text`.

        Returns
        -------
        tuple of float or None
            The ``(phase, gain)`` used (deg, dB), or ``None`` when no candidate is free.
        """
        for x, y in candidates:
            if np.isfinite(x) and np.isfinite(y) and self.free(x, y):
                t = self.ax.text(x, y, text, **kwargs)
                if self.extents:
                    box = self._box_free(t)
                    if box is None:
                        t.remove()
                        continue
                    self.boxes.append(box)
                self.placed.append((float(x), float(y)))
                return float(x), float(y)
        return None


def _sampled_loops(loops: Mapping[str, Any], wl: np.ndarray,
                   w_design: np.ndarray) -> tuple[list[tuple[str, np.ndarray, np.ndarray]],
                                                  list[float]]:
    """(label, phase, gain) of each loop on ``wl`` and every loop's gains (dB) at the
    design frequencies (they set the window with the bounds)."""
    drawn, at_design = [], []
    for label, L in loops.items():
        if L is None:
            continue
        x, y = nichols_xy(L.freqresp(wl))
        drawn.append((label, x, y))
        idx = np.searchsorted(wl, w_design)
        at_design.extend(y[idx].tolist())
    return drawn, at_design


_Label = tuple[list[tuple[float, float]], str, dict[str, Any]]


def _placed_m_contours(ax: Axes, labels: list[_Label], m_contours: Sequence[float],
                       ylim: tuple[float, float]) -> None:
    """The ``|T|`` contours; their labels (the thesis's M = 1.4 first) appended to
    ``labels`` as (candidates, text, text kwargs), placed once the layout is final."""
    order = sorted(m_contours or (), key=lambda m: abs(float(m) - 20 * np.log10(1.4)))
    for m in order:
        x, y = m_contour(float(m))
        if not x.size:
            continue
        ax.plot(x, y, color="0.72", lw=0.7, ls="--", gid=f"m_contour:{float(m):g}")
        if m > 0:     # closed curve: the top, then points along it
            k = int(np.nanargmax(y))
            cand = [(x[k], y[k] + 0.6)] + [(x[j], y[j]) for j in range(0, x.size, 40)]
        else:         # open curve: right of the critical point, then along it
            cand = [(x[j], y[j]) for j in np.argsort(np.abs(x + 100.0))[::25]]
        cand = [(a, b) for a, b in cand if ylim[0] < b < ylim[1] and -355 < a < -5]
        text = f"{float(m):.3g} dB" + (" (M = 1.4)" if abs(m - 20 * np.log10(1.4)) < 1e-9
                                       else "")
        labels.append((cand, text, {"fontsize": 7, "color": "0.4", "ha": "center",
                                    "va": "bottom", "gid": f"m_label:{float(m):g}"}))


def _labelled_bounds(ax: Axes, labels: list[_Label], bounds: Any, colors: list[Any]) -> None:
    """The bounds; each one's frequency label (at its highest free point, then lower
    ones) appended to ``labels``."""
    ph = np.asarray(bounds.phases, dtype=float)
    drawn = draw_bounds(ax, bounds, colors, lw=1.3,
                        label=lambda w: f"bound {float(w):g} rad/s")
    for w, (col, edges) in zip(bounds.omega, drawn, strict=True):
        if not edges:
            continue
        top = np.fmax.reduce(np.vstack(edges), axis=0)   # NaN only where no edge
        order = [j for j in np.argsort(-np.nan_to_num(top, nan=-1e9)) if np.isfinite(top[j])]
        # on the bound's top, highest first; then stacked above it (a crowd of bounds)
        cand = [(ph[j], top[j] + 1.0 + step) for step in (0.0, 4.0, 8.0, 12.0, 16.0)
                for j in (order if step == 0.0 else order[::6])]
        labels.append((cand, f"{float(w):g}", {
            "fontsize": 8, "color": col, "ha": "center", "va": "bottom",
            "fontweight": "bold", "gid": f"bound_label:{float(w):g}"}))


def _styled_loops(ax: Axes, drawn: list[tuple[str, np.ndarray, np.ndarray]], wl: np.ndarray,
                  w_design: np.ndarray, colors: list[Any]) -> None:
    """Each loop in its pair style, the design frequencies marked on it."""
    for n, (label, x, y) in enumerate(drawn):
        key = _pair_key(label)
        st = pair_style(key) if key is not None else pair_style(label, n)
        name = label if label.startswith("L0") else f"L0, {label}"
        ax.plot(x, y, **{**st, "lw": 1.8}, label=name, gid=f"L0:{label}")
        idx = np.searchsorted(wl, w_design)
        for j, i in enumerate(idx):
            ax.plot(x[i], y[i], marker="o" if n == 0 else "s", ms=5, color=colors[j],
                    mec=st["color"], ls="none", gid=f"L0_marker:{label}:{w_design[j]:g}")


def _pair_key(label: str) -> str | None:
    """The controller-pair style of a loop's label: ``"thesis G/F"`` for the thesis's
    (``"L0, thesis G"`` too), ``"hydroqft"`` for ours (``"L0, hydroqft G"``), else None."""
    if label in ("thesis G/F", "hydroqft"):
        return label
    if label.startswith("L0, "):
        who = label[4:].split()[0]
        return {"thesis": "thesis G/F", "hydroqft": "hydroqft"}.get(who)
    return None


def _finish(fig: Figure, ax: Axes, ylim: tuple[float, float], title: str | None) -> None:
    """Limits, ticks, labels, grid, legend (right of the chart), title, layout."""
    ax.set_xlim(-360.0, 0.0)
    ax.set_ylim(*ylim)
    ax.set_xticks(np.arange(-360, 1, 45))
    ax.tick_params(labelsize=8)
    ax.set_xlabel("open-loop phase [deg]", fontsize=9)
    ax.set_ylabel("open-loop gain [dB]", fontsize=9)
    ax.grid(True, lw=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    if title:        # wrapped: a long title must not run off the figure
        import textwrap

        ax.set_title(textwrap.fill(title, 90), fontsize=10)
    fig.tight_layout()


def nichols_window(bounds: Any, points_db: Sequence[float] = (), pad_db: float = 6.0,
                   limits: tuple[float, float] = (-100.0, 160.0)) -> tuple[float, float]:
    """Gain range (dB) that holds every finite bound edge and ``points_db``.

    Parameters
    ----------
    bounds : BoundSet or None
        Its composite bound's finite interval edges are included.
    points_db : sequence of float, dB
        Further gains to include (e.g. the loops at the design frequencies).
    pad_db : float, dB
        Margin above and below.
    limits : (float, float), dB
        The window never extends past these.

    Returns
    -------
    (float, float)
        ``(bottom, top)`` in dB.
    """
    vals = [float(p) for p in points_db if np.isfinite(p)]
    if bounds is not None:
        for f in range(len(bounds.omega)):
            for e in bound_edges(bounds, f):
                vals.extend(e[np.isfinite(e)].tolist())
    if not vals:
        return -60.0, 60.0
    lo = max(limits[0], min(vals) - pad_db)
    hi = min(limits[1], max(vals) + pad_db)
    return 10.0 * np.floor(lo / 10.0), 10.0 * np.ceil(hi / 10.0)


def plot_nichols_comparison(bounds: Any, loops: Mapping[str, Any], *,
                            design_omega: Any = None,
                            m_contours: Sequence[float] = DEFAULT_M_CONTOURS_DB,
                            omega_loop: Any = None, title: str | None = None,
                            figure: Figure | None = None) -> Figure:
    """Nichols chart with QFT bounds and several open loops ``L0 = G P0``.

    Parameters
    ----------
    bounds : BoundSet or None
        Composite bounds, one colour per design frequency, each labelled with its
        frequency (rad/s) at its highest point.
    loops : mapping of str to TransferFunction
        Label -> open loop; ``"thesis G/F"`` / ``"L0, thesis G"`` and ``"hydroqft"`` /
        ``"L0, hydroqft G"`` get the controller-pair styles, others a neutral one.
        ``None`` values are skipped.
    design_omega : array_like, rad/s, optional
        Frequencies marked on each loop (default: the bounds'), in the bound's colour.
    m_contours : sequence of float, dB
        Closed-loop ``|L/(1+L)|`` contours.
    omega_loop : array_like, rad/s, optional
        Frequency grid of the loops (default 1e-3 to 1e4 rad/s, 1500 points).
    title : str, optional
    figure : matplotlib.figure.Figure, optional
        Figure to draw into; by default a new one.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = figure if figure is not None else Figure(figsize=(9.0, 6.0))
    ax = fig.add_subplot(1, 1, 1)
    if design_omega is None and bounds is not None:
        design_omega = np.asarray(bounds.omega, dtype=float)
    w_design = (np.array([]) if design_omega is None
                else np.atleast_1d(np.asarray(design_omega, dtype=float)))
    colors = design_colors(w_design.size)
    wl = np.geomspace(1e-3, 1e4, 1500) if omega_loop is None else np.asarray(omega_loop)
    wl = np.unique(np.concatenate([wl, w_design]))
    drawn, at_design = _sampled_loops(loops, wl, w_design)
    ylim = nichols_window(bounds, at_design)
    labels: list[_Label] = []
    _placed_m_contours(ax, labels, m_contours, ylim)
    if bounds is not None:
        _labelled_bounds(ax, labels, bounds, colors)
    _styled_loops(ax, drawn, wl, w_design, colors)
    _finish(fig, ax, ylim, title)
    # after the layout: the labels' drawn boxes (3 px padding) disjoint, inside the axes
    placer = LabelPlacer(ax, dx=0.0, dy=0.0, extents=True, pad_px=3.0)
    for cand, text, kw in labels:
        placer.place(cand, text, **kw)
    return fig
