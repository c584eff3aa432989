"""The report's figures as a reviewer reads them, on real figure objects: scenario figures
draw the Tu/Tl envelope the sweep's pass/fail uses (on real rig runs), a constant pump
pressure is said in the title instead of a flat panel, fig4.5/4.7/4.8 say which design
"hydroqft" is, Nichols frequency and M-contour labels never overlap (renderer bounding
boxes), family Bode magnitudes carry units and the thesis's family box (against a brute
force over the box)."""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402

from hydroqft.lti import TransferFunction  # noqa: E402
from hydroqft.plotting.nichols import plot_nichols_comparison  # noqa: E402
from hydroqft.plotting.reproduce import (  # noqa: E402
    bode_family,
    constant_signal,
    family_box_db,
    family_unit,
    scenario_overlay,
    scenario_panels,
)
from hydroqft.qft import PlantFamily, RobustStability, Tracking, compute_bounds  # noqa: E402

PSI = 6894.757293168361


@pytest.fixture(scope="module")
def fig57():
    """Fig. 5.7's real rig run with the thesis's G/F (0.4 s)."""
    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import load_scenario

    return run_scenario(load_scenario("fig5.7"))


def test_scenario_figure_draws_the_sweeps_envelope(fig57):
    """The envelope on the position panel is the run's Tu/Tl envelope in mm, and the
    sweep's metric envelope_above is the run's largest excursion above the drawn line."""
    fig = scenario_overlay("Fig. 5.7", "position", {"thesis G/F": fig57}, thesis_figure="5.7")
    ax = fig.axes[0]
    assert ax.get_ylabel() == "position [mm]"
    lines = {ln.get_gid(): ln for ln in ax.lines}
    env = fig57.envelopes[0]
    np.testing.assert_allclose(lines["envelope:lower"].get_ydata(), 1e3 * env.lower)
    np.testing.assert_allclose(lines["envelope:upper"].get_ydata(), 1e3 * env.upper)
    assert any(c.get_gid() == "envelope" for c in ax.collections)       # the shaded band
    label, res = fig57.results[0]
    above = np.max(1e3 * np.asarray(res["x"]) - lines["envelope:upper"].get_ydata())
    m = fig57.metrics["runs"][label]["envelope_above"]
    assert 1e3 * m == pytest.approx(max(above, 0.0), abs=1e-9)
    assert "Tu/Tl envelope (the sweep's pass/fail band)" in [
        t.get_text() for t in fig.legends[0].get_texts()]
    # no envelope on the other panels, and none where the scenario has none
    assert all(ln.get_gid() is None or not ln.get_gid().startswith("envelope")
               for a in fig.axes[1:] for ln in a.lines)


def test_constant_pump_pressure_is_said_not_drawn():
    """Fig. 4.5's companions are force and pump pressure; there the supply stays the
    constant 1000 psi in every run, so the figure has no flat panel and says the value
    in its title."""
    from hydroqft.sim.runner import run_scenario
    from hydroqft.sim.scenario import load_scenario

    r = run_scenario(load_scenario("fig4.5"))
    p = np.concatenate([np.asarray(res["p_s"], dtype=float) for _, res in r.results])
    assert np.ptp(p) == 0.0 and p[0] / PSI == pytest.approx(1000.0)
    assert constant_signal({"t": r}, "p_s") == pytest.approx(p[0])
    assert scenario_panels("force", {"t": r}, "4.5") == ("force",)
    fig = scenario_overlay("Fig. 4.5", "force", {"thesis G/F": r}, thesis_figure="4.5")
    assert [a.get_ylabel() for a in fig.axes] == ["force [N]"]
    assert "pump pressure constant 1000 psi" in fig.axes[0].get_title()


def test_varying_pump_pressure_keeps_its_panel(fig57):
    """Fig. 5.7's supply dips while the piston moves (about 20 psi): the panel stays."""
    p = np.asarray(fig57.results[0][1]["p_s"], dtype=float) / PSI
    assert 5.0 < np.ptp(p) < 100.0
    assert constant_signal({"t": fig57}, "p_s") is None
    fig = scenario_overlay("Fig. 5.7", "position", {"thesis G/F": fig57}, thesis_figure="5.7")
    assert fig.axes[-1].get_ylabel() == "pump pressure [psi]"
    np.testing.assert_allclose(fig.axes[-1].lines[0].get_ydata(), p)
    assert "constant" not in fig.axes[0].get_title()


def test_linear_design_figures_say_which_design_hydroqft_is():
    """The note is true of the scenario files: exactly the figures it names run the
    thesis's linear-model force design; the note goes under the title."""
    from hydroqft.reproduce.scenarios import LINEAR_DESIGN_FIGURES, LINEAR_DESIGN_NOTE

    folder = resources.files("hydroqft.sim").joinpath("data", "scenarios")
    linear = sorted(tomllib.loads(f.read_text())["figure"] for f in folder.iterdir()
                    if f.name.endswith(".toml")
                    and tomllib.loads(f.read_text()).get("controller") == "force-linear")
    assert linear == sorted(LINEAR_DESIGN_FIGURES) == ["4.5", "4.7", "4.8"]
    assert "linear-model design (4.24)/(4.25)" in LINEAR_DESIGN_NOTE
    assert "nonlinear-model family" in LINEAR_DESIGN_NOTE
    import types

    t = np.linspace(0, 1, 11)

    class R:
        signals = {"t": t, "f": t, "u": t}

        def __getitem__(self, k):
            return self.signals[k]
    R.t = t
    sc = types.SimpleNamespace(results=(("a", R()),), envelopes=(None,))
    fig = scenario_overlay("Fig. 4.5", "force", {"thesis G/F": sc}, thesis_figure="4.5",
                           note=LINEAR_DESIGN_NOTE)
    assert fig.axes[0].get_title().split("\n") == ["Fig. 4.5", LINEAR_DESIGN_NOTE]


def _boxes(fig, texts):
    fig.canvas = FigureCanvasAgg(fig) if not hasattr(fig.canvas, "get_renderer") \
        else fig.canvas
    r = fig.canvas.get_renderer()
    return [t.get_window_extent(r) for t in texts]


def test_nichols_labels_never_overlap():
    """Nine close bound frequencies (the 10-100 rad/s crowd) and the M contours: every
    label's drawn box is disjoint from every other's and inside the axes; every bound
    still carries its label."""
    tfs = [TransferFunction([k], [1.0, 2 * z * 5.0, 25.0])
           for k in (20.0, 50.0, 120.0) for z in (0.2, 0.5)]
    fam = PlantFamily.from_transfer_functions(tfs, nominal=0)
    omega = [0.5, 2.0, 10.0, 15.0, 20.0, 30.0, 50.0, 70.0, 100.0]
    from hydroqft.controllers.library import tracking_bounds

    tu, tl = tracking_bounds()
    bounds = compute_bounds(fam, [RobustStability(M=1.4), Tracking(tu, tl)], omega)
    G = TransferFunction([2.0, 10.0], [1.0, 0.0])
    fig = plot_nichols_comparison(bounds, {"thesis G/F": G * tfs[0],
                                           "hydroqft": 3 * G * tfs[0]})
    ax = fig.axes[0]
    texts = [t for t in ax.texts if t.get_gid()]
    gids = {t.get_gid() for t in texts}
    assert {f"bound_label:{w:g}" for w in omega} <= gids
    assert any(g.startswith("m_label:") for g in gids)
    boxes = _boxes(fig, texts)
    inside = ax.get_window_extent(fig.canvas.get_renderer())
    for i, a in enumerate(boxes):
        assert inside.x0 <= a.x0 and a.x1 <= inside.x1 and inside.y0 <= a.y0 <= a.y1 <= \
            inside.y1, texts[i].get_text()
        for j in range(i + 1, len(boxes)):
            assert not a.overlaps(boxes[j]), (texts[i].get_text(), texts[j].get_text())


def _brute(kind, ranges, w, n=41):
    """Magnitudes (dB) of a grid over the box, ends and 0 included: (n**3, len(w))."""
    def axis(r):
        lo, hi = (r, r) if np.isscalar(r) else r
        g = np.linspace(lo, hi, n)
        return np.unique(np.concatenate([g, [0.0] if lo < 0 < hi else []]))
    a1, a2, a3 = (axis(ranges[f"alpha_{i}"]) for i in (1, 2, 3))
    s = 1j * w
    A1, A2, A3 = np.meshgrid(a1, a2, a3, indexing="ij")
    A1, A2, A3 = (x.ravel()[:, None] for x in (A1, A2, A3))
    h = (A1 / (s ** 2 + A2 * s + A3) if "disturbance" in kind
         else A1 / ((s + A2) * (s + A3)))
    return 20 * np.log10(np.abs(h))


@pytest.mark.parametrize("kind, ranges", [
    ("force", {"alpha_1": [17000.0, 259000.0], "alpha_2": [-0.0025, 0.048],
               "alpha_3": [17.3, 45.6]}),
    ("position-disturbance", {"alpha_1": 0.1, "alpha_2": [30.0, 50.0],
                              "alpha_3": [5700.0, 17200.0]}),
])
def test_family_box_is_the_envelope_of_the_box(kind, ranges):
    """family_box_db against a brute-force grid over the thesis's box (resonance and a
    pole range through 0 included): every grid member inside, the envelope reached."""
    w = np.geomspace(1e-2, 1e3, 120)
    lo, hi = family_box_db(kind, ranges, w)
    mag = _brute(kind, ranges, w)
    assert np.all(mag >= lo - 1e-9) and np.all(mag <= hi + 1e-9)
    # the grid reaches it (the inner extreme, at a3 = w^2 or a2 = 0, only to its spacing)
    assert np.max(np.abs(mag.min(axis=0) - lo)) < 0.3
    assert np.max(np.abs(mag.max(axis=0) - hi)) < 0.3


def test_family_bode_has_units_and_the_thesis_box():
    assert [family_unit(k) for k in ("force", "position", "force-experiment",
                                     "force-disturbance", "position-disturbance")] == \
        ["N/V", "m/V", "N/V", "N/N", "m/N"]
    ranges = {"alpha_1": [0.77, 4.1], "alpha_2": [-0.0076, 0.027], "alpha_3": [16.7, 44.3]}
    tfs = [TransferFunction([3.0], [1.0, 30.0 + a, 30.0 * a]) for a in (0.0, 0.01)]
    fig = bode_family(tfs, "position family", kind="position", thesis_box=ranges)
    mag, ph = fig.axes
    assert mag.get_ylabel() == "magnitude [dB re 1 m/V]"
    assert ph.get_ylabel() == "phase [deg]"
    lines = {ln.get_gid(): ln for ln in mag.lines}
    w = lines["box:lower"].get_xdata()
    lo, hi = family_box_db("position", ranges, w)
    np.testing.assert_allclose(lines["box:lower"].get_ydata(), lo)
    np.testing.assert_allclose(lines["box:upper"].get_ydata(), hi)
    # members drawn under the box; their magnitude at 1 rad/s, |3 / ((j + 30 + a)(j ...))|
    k = int(np.argmin(np.abs(w - 1.0)))
    m0 = lines["member:0"].get_ydata()[k]
    assert m0 == pytest.approx(20 * np.log10(abs(3.0 / ((1j * w[k] + 30.0) * (1j * w[k])))))
    assert "thesis's family box" in mag.get_legend().get_texts()[0].get_text()
    # without a box: units still, no box
    plain = bode_family(tfs, "f", kind="force-disturbance")
    assert plain.axes[0].get_ylabel() == "magnitude [dB re 1 N/N]"
    assert not any((ln.get_gid() or "").startswith("box") for ln in plain.axes[0].lines)


def test_nichols_legend_and_title_read_cleanly():
    """A loop labelled "L0, thesis G" keeps that label (no "L0, L0, ..."); a long title
    is wrapped inside the figure's width."""
    tfs = [TransferFunction([k], [1.0, 3.0, 25.0]) for k in (20.0, 60.0)]
    fam = PlantFamily.from_transfer_functions(tfs, nominal=0)
    bounds = compute_bounds(fam, [RobustStability(M=1.4)], [1.0, 10.0])
    title = "Position loop over our family: QFT bounds and L0 = G P0 (nominal plant), " \
            "the thesis's G and hydroqft's kept G (w-plane of the sampled loop)"
    fig = plot_nichols_comparison(bounds, {"L0, thesis G": tfs[0], "L0, hydroqft G": tfs[1]},
                                  title=title)
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()][-2:] == [
        "L0, thesis G", "L0, hydroqft G"]
    (box,) = _boxes(fig, [ax.title])
    assert 0 <= box.x0 and box.x1 <= fig.bbox.width
    assert ax.title.get_text().replace("\n", " ") == title


@pytest.mark.parametrize("n", [3, 9, 11, 16])
def test_bound_colours_are_distinct_hues(n):
    """Up to 16 design frequencies, every bound a different colour, neighbours far apart
    in RGB (not viridis's near-identical greens), none the hydroqft loop's red."""
    from matplotlib.colors import to_rgb

    from hydroqft.plotting._nichols_parts import design_colors

    c = [np.array(to_rgb(x)) for x in design_colors(n)]
    assert len({tuple(x) for x in c}) == n
    assert min(np.linalg.norm(c[i] - c[i + 1]) for i in range(n - 1)) > 0.3
    red = np.array(to_rgb("tab:red"))
    assert min(np.linalg.norm(x - red) for x in c) > 0.2
