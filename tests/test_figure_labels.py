"""Figures name the controllers that ran: ``reproduce --controllers FILE`` labels the
file's pair by the file (drawn in our pair's style), not "hydroqft"."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib.colors as mcolors

from hydroqft.controllers.file import ControllerPair, ControllerSet
from hydroqft.controllers.library import get
from hydroqft.plotting.reproduce import scenario_overlay
from hydroqft.plotting.rig import pair_style
from hydroqft.reproduce.scenarios import ours_label
from hydroqft.sim.runner import run_scenario
from hydroqft.sim.scenario import load_scenario


def test_ours_label_names_the_file():
    assert ours_label(SimpleNamespace(controller_set=None)) == "hydroqft"
    pair = ControllerPair(get("G_5.20"), get("F_5.21"))
    c = ControllerSet({"position": pair}, path="some/dir/my_pair.json", source="qft design")
    assert ours_label(SimpleNamespace(controller_set=c)) == "controllers my_pair.json"
    c = ControllerSet({"position": pair}, source="qft design position")
    assert ours_label(SimpleNamespace(controller_set=c)) == "controllers (qft design position)"


def test_overlay_draws_a_styled_label_in_our_style():
    sc = load_scenario("fig5.7")
    res = run_scenario(sc)
    fig = scenario_overlay(sc.title, "position", {"thesis G/F": res,
                                                  "controllers my_pair.json": res},
                           styles={"controllers my_pair.json": "hydroqft"})
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    ours = lines["controllers my_pair.json"]
    want = pair_style("hydroqft", 0)
    assert mcolors.same_color(ours.get_color(), want["color"])
    assert ours.get_linestyle() == want["ls"]
    # without the mapping the label is unknown to PAIR_STYLES: dotted grey
    fig = scenario_overlay(sc.title, "position", {"controllers my_pair.json": res})
    line = next(ln for ln in fig.axes[0].get_lines()
                if ln.get_label() == "controllers my_pair.json")
    assert line.get_linestyle() == ":"
