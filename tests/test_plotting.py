"""Figures of virtual-rig runs, built from small fake results (no simulation)."""

from __future__ import annotations

import subprocess
import sys
import types

import numpy as np
import pytest
from matplotlib.figure import Figure

import hydroqft
from hydroqft.plotting import plot_run, plot_steady_velocity, save_figure
from hydroqft.sim.loop import CHANNELS
from hydroqft.sim.result import SimulationResult

PARAMS = hydroqft.ActuatorParameters.default()


def fake_result(control: str, n: int = 200) -> SimulationResult:
    t = np.arange(n) * 1e-3
    step = (t >= 0.05).astype(float)
    signals = {name: np.zeros(n) for name in CHANNELS}
    signals.update(
        t=t, x=0.01 * step, v=0.02 * np.exp(-t), p_i=6.9e6 * (0.5 + 0.1 * step),
        p_o=6.9e6 * 0.5 * np.ones(n), p_s=np.full(n, 6.9e6), f=200.0 * step,
        f_meas=200.0 * step + 0.5, x_meas=0.01 * step, u=np.sin(40 * t), u_cmd=np.sin(40 * t),
        r_x=np.where(t >= 0.02, 0.01, np.nan), r_f=np.where(t >= 0.1, 200.0, np.nan),
    )
    mode = {"force": 2.0, "position": 1.0, "open_loop": -1.0}.get(control)
    signals["mode"] = np.full(n, mode) if mode is not None else np.where(t >= 0.1, 2.0, 1.0)
    setup = types.SimpleNamespace(control=control, name="fake", schedule=(), params=PARAMS)
    return SimulationResult(setup, signals, wall_time=0.0)


def ylabels(fig: Figure) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes]


ENVELOPE = {"t": np.linspace(0.0, 0.2, 20), "lower": np.linspace(0, 180, 20),
            "upper": np.linspace(0, 220, 20)}


@pytest.mark.parametrize("control, expected", [
    ("force", ["force [N]", "control signal [V]", "position [mm]", "pressure [psi]"]),
    ("position", ["position [mm]", "velocity [mm/s]", "control signal [V]", "pressure [psi]"]),
    ("contact", ["force [N]", "position [mm]", "velocity [mm/s]", "control signal [V]"]),
    ("open_loop", ["velocity [mm/s]", "position [mm]", "control signal [V]"]),
])
def test_panels_by_mode(control, expected):
    fig = plot_run(fake_result(control))
    assert isinstance(fig, Figure)
    assert len(fig.axes) == len(expected)
    assert ylabels(fig) == expected
    assert fig.axes[-1].get_xlabel() == "time [s]"


def test_result_plot_method_and_title():
    fig = fake_result("force").plot(title="Fig. 4.20")
    assert fig._suptitle.get_text() == "Fig. 4.20"


def test_display_units():
    fig = plot_run(fake_result("position"))
    x_line = fig.axes[0].lines[0]
    assert np.max(x_line.get_ydata()) == pytest.approx(10.0)  # 0.01 m -> 10 mm
    p_line = fig.axes[3].lines[2]  # p_s
    assert p_line.get_ydata()[0] == pytest.approx(6.9e6 / 6894.757, rel=1e-6)


def test_envelope_dotted_and_u_max_dashed():
    fig = plot_run(fake_result("force"), envelope=ENVELOPE)
    dotted = [ln for ln in fig.axes[0].lines if ln.get_linestyle() == ":"]
    assert len(dotted) == 2
    assert np.allclose(dotted[1].get_ydata(), ENVELOPE["upper"])
    limits = sorted(ln.get_ydata()[0] for ln in fig.axes[1].lines if ln.get_linestyle() == "--")
    assert limits == pytest.approx([-PARAMS.u_max, PARAMS.u_max])


def test_position_envelope_in_mm():
    env = {"t": [0.0, 0.1], "lower": [0.0, 0.009], "upper": [0.0, 0.011]}
    fig = plot_run(fake_result("position"), envelope=env)
    dotted = [ln for ln in fig.axes[0].lines if ln.get_linestyle() == ":"]
    assert dotted[1].get_ydata()[-1] == pytest.approx(11.0)


def test_bad_envelope_and_mode():
    with pytest.raises(ValueError, match="envelope"):
        plot_run(fake_result("force"), envelope={"t": [0, 1], "lower": [0]})
    with pytest.raises(ValueError, match="open-loop"):
        plot_run(fake_result("open_loop"), envelope=ENVELOPE)
    bad = fake_result("force")
    object.__setattr__(bad, "setup", types.SimpleNamespace(control="magic", name="x",
                                                           schedule=(), params=PARAMS))
    with pytest.raises(ValueError, match="control mode"):
        plot_run(bad)


def test_contact_shading_and_environment_line():
    fig = plot_run(fake_result("contact"))
    ax_x, ax_u = fig.axes[1], fig.axes[3]
    x_star = [ln for ln in ax_x.lines if ln.get_label() == "environment $x^*$"]
    assert len(x_star) == 1
    assert x_star[0].get_ydata()[0] == pytest.approx(PARAMS.environment_position * 1e3)
    spans = [p for p in ax_u.patches if p.get_label() == "force control"]
    assert len(spans) == 1
    x0 = spans[0].get_x()
    assert x0 == pytest.approx(0.1)
    assert x0 + spans[0].get_width() == pytest.approx(0.2)  # held to the end of the last sample


def test_reuse_figure():
    fig = Figure()
    fig.add_subplot()
    out = plot_run(fake_result("open_loop"), figure=fig)
    assert out is fig
    assert len(fig.axes) == 3


def test_steady_velocity():
    u = np.linspace(-10, 10, 11)
    fig = plot_steady_velocity(u, 0.01 * u, fitted=(u[::-1], 0.011 * u[::-1]))
    (ax,) = fig.axes
    assert ax.get_ylabel() == "steady velocity [mm/s]"
    assert ax.get_xlabel() == "input [V]"
    assert np.max(ax.lines[0].get_ydata()) == pytest.approx(100.0)
    assert np.all(np.diff(ax.lines[1].get_xdata()) > 0)
    with pytest.raises(ValueError):
        plot_steady_velocity([1, 2], [1])


def test_save_png_and_svg(tmp_path):
    fig = plot_run(fake_result("force"))
    png = save_figure(fig, tmp_path / "sub" / "run.png")
    assert png.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    svg = save_figure(fig, tmp_path / "run.SVG")
    assert "<svg" in svg.read_text(encoding="utf-8")
    with pytest.raises(ValueError, match="suffix|cannot save"):
        save_figure(fig, tmp_path / "run.jpg")
    assert not (tmp_path / "run.jpg").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.SVG", "sub"]  # no temp files


def test_import_hydroqft_does_not_import_matplotlib():
    code = "import sys, hydroqft; sys.exit(1 if 'matplotlib' in sys.modules else 0)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr or "import hydroqft imported matplotlib"


def test_plot_run_into_caller_axes():
    from hydroqft.errors import HydroqftError

    fig = Figure()
    axes = fig.subplots(4, 1)
    out = plot_run(fake_result("force"), envelope=ENVELOPE, title="mine", ax=axes)
    assert out is fig
    assert ylabels(fig) == ["force [N]", "control signal [V]", "position [mm]",
                            "pressure [psi]"]
    assert axes[0].get_title() == "mine" and fig._suptitle is None
    with pytest.raises(HydroqftError, match="4 panel"):
        plot_run(fake_result("force"), ax=axes[:3])
    with pytest.raises(HydroqftError, match="either figure= or ax="):
        plot_run(fake_result("force"), ax=axes, figure=fig)
    with pytest.raises(HydroqftError, match="Axes"):
        plot_run(fake_result("force"), ax=[1, 2, 3, 4])


def test_steady_velocity_into_caller_axes():
    fig = Figure()
    ax = fig.add_subplot()
    u = np.linspace(-1, 1, 5)
    assert plot_steady_velocity(u, 0.01 * u, title="Fig. 2.4", ax=ax) is fig
    assert ax.get_title() == "Fig. 2.4"
    assert np.max(ax.lines[0].get_ydata()) == pytest.approx(10.0)


def test_envelope_object():
    from hydroqft.sim.result import TrackingEnvelope

    env = TrackingEnvelope(ENVELOPE["t"], ENVELOPE["lower"], ENVELOPE["upper"])
    fig = plot_run(fake_result("force"), envelope=env)
    dotted = [ln for ln in fig.axes[0].lines if ln.get_linestyle() == ":"]
    assert np.allclose(dotted[0].get_ydata(), ENVELOPE["lower"])


def test_reproduce_figures_into_caller_axes():
    from hydroqft.lti import TransferFunction
    from hydroqft.plotting.reproduce import bode_family, scenario_overlay

    fig = Figure()
    axes = fig.subplots(2, 1)
    w = np.array([1.0, 10.0, 100.0])
    out = bode_family([TransferFunction([10.0], [1.0, 1.0])], "P", w, ax=axes)
    assert out is fig
    # |10/(jw+1)| in dB, the phase in degrees
    mag = 20 * np.log10(10.0 / np.sqrt(w**2 + 1))
    assert np.allclose(axes[0].lines[0].get_ydata(), mag)
    assert np.allclose(axes[1].lines[0].get_ydata(), -np.degrees(np.arctan(w)))
    run = fake_result("force")
    variants = {"thesis": types.SimpleNamespace(results=(("a", run),))}
    fig2 = Figure()
    panels = list(np.atleast_1d(fig2.subplots(4, 1)))
    assert scenario_overlay("t", "force", variants, ax=panels) is fig2
    ax = panels[0]
    assert ax.get_ylabel() == "force [N]"
    assert np.allclose(ax.lines[0].get_ydata(), run["f"])
    # the thesis's companion panels: control signal, position, pressures (psi)
    assert [a.get_ylabel() for a in panels[1:]] == ["control signal [V]", "position [mm]",
                                                    "pressure [psi]"]
    assert np.allclose(panels[1].lines[0].get_ydata(), run["u"])
    assert np.allclose(panels[3].lines[0].get_ydata(), run["p_i"] / 6894.757293168361)
