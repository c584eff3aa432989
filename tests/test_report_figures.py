"""Figures of the reproduce report: scenario overlays with the thesis's companion panels
and one style per controller pair, and the Nichols chart comparing the thesis's L0
with ours (both drawn, bounds labelled by frequency, labels apart, every bound inside
the window)."""

from __future__ import annotations

import types

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from hydroqft.lti import TransferFunction  # noqa: E402
from hydroqft.plotting.nichols import LabelPlacer, nichols_window, plot_nichols_comparison  # noqa: E402,E501
from hydroqft.plotting.reproduce import scenario_overlay  # noqa: E402
from hydroqft.plotting.rig import PAIR_STYLES, pair_style  # noqa: E402
from hydroqft.qft import InputDisturbance, PlantFamily, RobustStability, compute_bounds  # noqa: E402,E501

PSI = 6894.757293168361


def run(scale: float, disturbance: bool = False):
    t = np.linspace(0.0, 1.0, 101)
    sig = {"t": t, "f": 1000 * scale * (1 - np.exp(-5 * t)), "x": 0.01 * scale * t,
           "v": 0.01 * scale * np.ones_like(t), "u": 0.5 * scale * np.exp(-t),
           "p_i": np.full_like(t, 2e6 * scale), "p_o": np.full_like(t, 1e6 * scale),
           "r_f": np.full_like(t, 1000.0), "r_x": np.full_like(t, 0.01),
           "f_ext": (200.0 * (t > 0.5)) if disturbance else np.zeros_like(t)}

    class Res:
        signals = sig

        def __init__(self):
            self.t = t

        def __getitem__(self, k):
            return sig[k]
    return Res()


def scenario(*scales, disturbance=False):
    return types.SimpleNamespace(results=tuple((f"run {i}", run(s, disturbance))
                                               for i, s in enumerate(scales)))


def test_overlay_has_the_thesis_companion_panels_in_pair_styles():
    fig = scenario_overlay("fig", "position", {"thesis G/F": scenario(1.0),
                                               "hydroqft": scenario(2.0)})
    axes = fig.axes
    assert [a.get_ylabel() for a in axes] == ["position [mm]", "velocity [mm/s]",
                                              "control signal [V]", "pressure [psi]"]
    thesis, ours = axes[2].lines[:2]               # control signal of each pair
    assert np.allclose(thesis.get_ydata(), 0.5 * np.exp(-np.linspace(0, 1, 101)))
    assert np.allclose(ours.get_ydata(), 1.0 * np.exp(-np.linspace(0, 1, 101)))
    # colour AND line style tell the pairs apart
    assert thesis.get_color() != ours.get_color()
    assert thesis.get_linestyle() != ours.get_linestyle()
    assert axes[1].lines[0].get_ydata()[0] == pytest.approx(10.0)     # mm/s
    p = [ln.get_ydata()[0] for ln in axes[3].lines]
    assert p == pytest.approx([2e6 / PSI, 1e6 / PSI, 4e6 / PSI, 2e6 / PSI])
    (runs_legend,) = fig.legends                    # below the panels
    assert [t.get_text() for t in runs_legend.get_texts()] == ["thesis G/F", "set-point",
                                                               "hydroqft"]
    for legend in (runs_legend, axes[3].get_legend()):
        assert min(t.get_fontsize() for t in legend.get_texts()) >= 8


def test_pair_styles_are_the_same_in_every_figure():
    a = scenario_overlay("a", "force", {"thesis G/F": scenario(1.0, 2.0),
                                        "hydroqft": scenario(1.0, 2.0)})
    b = scenario_overlay("b", "contact", {"thesis G/F": scenario(1.0),
                                          "hydroqft": scenario(1.0)})
    force_a = [(ln.get_color(), ln.get_linestyle()) for ln in a.axes[0].lines
               if ln.get_label() != "set-point"]
    assert force_a == [("k", "-"), ("tab:blue", "-"), ("tab:red", "--"), ("tab:orange", "--")]
    force_b = [(ln.get_color(), ln.get_linestyle()) for ln in b.axes[0].lines
               if ln.get_label() != "set-point"]
    assert force_b == [("k", "-"), ("tab:red", "--")]
    assert pair_style("hydroqft", 1)["color"] == PAIR_STYLES["hydroqft"]["colors"][1]


def test_disturbance_force_panel_when_there_is_one():
    quiet = scenario_overlay("q", "force", {"thesis G/F": scenario(1.0)})
    assert "disturbance force [N]" not in [a.get_ylabel() for a in quiet.axes]
    loud = scenario_overlay("l", "position", {"thesis G/F": scenario(1.0, disturbance=True)})
    assert loud.axes[-1].get_ylabel() == "disturbance force [N]"
    assert loud.axes[-1].lines[0].get_ydata().max() == pytest.approx(200.0)


def _family():
    tfs = [TransferFunction([k], [1.0, 2 * 0.3 * 5.0, 25.0]) for k in (20.0, 50.0, 120.0)]
    return PlantFamily.from_transfer_functions(tfs, nominal=0)


def test_nichols_chart_draws_both_loops_labelled_bounds_in_the_window():
    fam = _family()
    omega = [0.01, 1.0, 10.0]
    # a tight disturbance spec: the 0.01 rad/s bound lies far above 60 dB
    bounds = compute_bounds(fam, [RobustStability(M=1.4), InputDisturbance(W=1e-4)], omega)
    P0 = TransferFunction([20.0], [1.0, 3.0, 25.0])
    thesis = TransferFunction([2.0, 1.0], [1.0, 0.0]) * P0
    ours = TransferFunction([8.0, 4.0], [0.01, 1.0, 0.0]) * P0
    fig = plot_nichols_comparison(bounds, {"thesis G/F": thesis, "hydroqft": ours})
    ax = fig.axes[0]
    gids = {ln.get_gid() for ln in ax.lines}
    assert {"L0:thesis G/F", "L0:hydroqft"} <= gids
    lines = {ln.get_gid(): ln for ln in ax.lines}
    th, hy = lines["L0:thesis G/F"], lines["L0:hydroqft"]
    assert th.get_color() != hy.get_color() and th.get_linestyle() != hy.get_linestyle()
    # the thesis loop's gain at 1 rad/s, |(2j + 1)/j * 20/(25 - 1 + 3j)|, is on the curve
    marker = lines["L0_marker:thesis G/F:1"]
    g = abs((2j + 1) / 1j * 20 / (24 + 3j))
    assert marker.get_ydata()[0] == pytest.approx(20 * np.log10(g), abs=1e-9)
    # every bound carries its frequency label, and no two labels overprint
    texts = {t.get_gid(): t for t in ax.texts}
    for w in omega:
        assert texts[f"bound_label:{w:g}"].get_text() == f"{w:g}"
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    r = FigureCanvasAgg(fig).get_renderer()
    boxes = [t.get_window_extent(r) for t in ax.texts]      # drawn boxes, not positions
    for i, a in enumerate(boxes):
        assert not any(a.overlaps(b) for b in boxes[i + 1:]), ax.texts[i].get_text()
    # the window holds every finite bound edge, the low-frequency one included
    edges = np.concatenate([bounds.composite.lo.ravel(), bounds.composite.hi.ravel()])
    edges = edges[np.isfinite(edges)]
    assert edges.max() > 60.0
    lo, hi = ax.get_ylim()
    assert lo <= edges.min() and hi >= edges.max()
    bottom, top = nichols_window(bounds, [])
    assert bottom <= edges.min() - 6.0 and top >= edges.max() + 6.0


def test_label_placer_keeps_labels_apart():
    from matplotlib.figure import Figure

    ax = Figure().add_subplot(1, 1, 1)
    placer = LabelPlacer(ax, dx=10.0, dy=2.0)
    assert placer.place([(0.0, 0.0)], "a") == (0.0, 0.0)
    assert placer.place([(5.0, 1.0), (5.0, 2.5)], "b") == (5.0, 2.5)
    assert placer.place([(1.0, 0.5)], "c") is None
    assert [t.get_text() for t in ax.texts] == ["a", "b"]


def test_thesis_figure_chooses_its_companion_plots():
    sc = {"thesis G/F": scenario(1.0), "hydroqft": scenario(1.0)}
    fig = scenario_overlay("5.7", "position", sc, thesis_figure="5.7")
    # Figs. 5.7-5.10: position, velocity, control signal, pump pressure
    assert [a.get_ylabel() for a in fig.axes] == ["position [mm]", "velocity [mm/s]",
                                                  "control signal [V]", "pump pressure [psi]"]
    fig = scenario_overlay("4.20", "force", sc, thesis_figure="4.20")
    # Figs. 4.20-4.22: force, actuator position, control signal
    assert [a.get_ylabel() for a in fig.axes] == ["force [N]", "position [mm]",
                                                  "control signal [V]"]
    dist = {"thesis G/F": scenario(1.0, disturbance=True)}
    fig = scenario_overlay("5.14", "position", dist, thesis_figure="5.14")
    # Figs. 5.14-5.16: position, disturbance force, control signal
    assert [a.get_ylabel() for a in fig.axes] == ["position [mm]", "disturbance force [N]",
                                                  "control signal [V]"]
