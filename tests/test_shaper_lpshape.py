"""The loop shaper's lpshape pieces without a browser: the delay's rational models, the
margins against python-control, the starting controller, and the delay in save and on
the rig."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest

from hydroqft.controllers.library import get
from hydroqft.errors import HydroqftError
from hydroqft.lti.sampled import implementation
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft.design import analyze
from hydroqft.qft.design_file import DATA_DIR
from hydroqft.shaper import ShaperSession, controller_from_json, controller_from_tf
from hydroqft.shaper.delay import PADE_TOL_DEG, pade, pade_model, sample_delay
from hydroqft.shaper.margins import loop_margins


@pytest.fixture(scope="module")
def session():
    return ShaperSession("force_nonlinear")


def test_pade_phase_against_minus_omega_t():
    w = np.geomspace(1e-2, 1e3, 300)
    for T in (0.001, 0.005, 0.02):
        m = pade_model(T, 1000.0)
        err = np.abs(np.angle(m.tf().freqresp(w) * np.exp(1j * w * T), deg=True))
        assert np.allclose(np.abs(m.tf().freqresp(w)), 1.0)          # all-pass
        ok = w <= m.accurate_to
        assert np.all(err[ok] <= PADE_TOL_DEG + 1e-9)
        if m.order > 1 and m.accurate_to >= 1000.0:                  # the lowest order
            lower = np.abs(np.angle(pade(T, m.order - 1).freqresp(w) * np.exp(1j * w * T),
                                    deg=True))
            assert lower.max() > PADE_TOL_DEG
    # first order by hand: (1 - sT/2)/(1 + sT/2)
    p1 = pade(0.01, 1)
    assert np.allclose(p1.num_coeffs, [-0.005, 1.0]) and np.allclose(p1.den_coeffs, [0.005, 1])


def test_rig_delay_is_whole_samples_z_minus_n():
    for T, n_want in ((0.005, 1), (0.012, 2), (0.002, 0)):
        n, sec = sample_delay(T, 200.0)
        assert n == n_want
        d = implementation(sec, 200.0)
        w = np.geomspace(0.1, 600, 50)
        assert np.allclose(d.freqresp(w), np.exp(-1j * w * n / 200.0), atol=1e-12)


@pytest.mark.parametrize("T", [0.0, 0.004])
def test_loop_margins_are_control_margin(T):
    G = get("G_4.54")                               # any loop: G_4.54 times a plant
    L = TransferFunction([2.0e4], [1.0, 30.0, 400.0, 0.0]) * G * 40.0
    m = loop_margins(lambda w: L.freqresp(w) * np.exp(-1j * w * T), 1e-4, 1e4)
    gm, pm, _, wpc, wgc = control.stability_margins(control.tf(L.num_coeffs,
                                                               L.den_coeffs))[:5]
    assert math.isclose(m["gain_crossover"], wgc, rel_tol=1e-9)
    # a delay leaves |L| and so w_c as they are, and takes w_c T off the phase margin
    assert math.isclose(m["phase_margin_deg"], pm - math.degrees(wgc * T), abs_tol=1e-7)
    if T == 0:
        assert math.isclose(m["gain_margin_db"], 20 * math.log10(gm), abs_tol=1e-8)
        assert math.isclose(m["phase_crossover"], wpc, rel_tol=1e-9)


def test_controller_delay_json():
    c = controller_from_json({"gain": 2.0, "integrators": 1, "elements": [], "delay": 0.01})
    assert c.delay == 0.01 and c.to_json()["delay"] == 0.01
    w = np.array([3.0, 30.0])
    assert np.allclose(c.freqresp(w), 2.0 / (1j * w) * np.exp(-0.01j * w))
    for bad in (-0.001, 2.0, "1"):
        with pytest.raises(HydroqftError, match="delay"):
            controller_from_json({"gain": 1.0, "delay": bad})
    with pytest.raises(HydroqftError, match="unknown key 'delay'"):
        controller_from_json({"gain": 1.0, "delay": 0.01}, allow_delay=False)


def test_delay_in_save_rig_and_autoshape(session, tmp_path):
    G = controller_from_tf(get("G_4.54")).to_json()
    Gc = controller_from_json({**G, "delay": 0.005})
    F = controller_from_tf(get("F_4.55"))
    path = Path(session.save(Gc, F, tmp_path / "d.toml"))
    doc = tomllib.loads(path.read_text())
    assert doc["loop"]["delay"] == pytest.approx(0.005)
    res = analyze(str(path))                           # the saved loop's sampled check ...
    page = session.evaluate(Gc, F)["verification"]["sampled"]["specs"]
    for c, js in zip(res.sampled.checks, page, strict=True):
        assert abs(c.worst_margin_db - js["worst_margin_db"]) <= 1e-9   # ... is the page's
    # the rig runs G z^-1 at 200 Hz
    Gd, Gd1 = implementation(Gc.tf(), 200.0), implementation(session.rig_tf(Gc), 200.0)
    w = np.geomspace(0.1, 600, 40)
    assert np.allclose(Gd1.freqresp(w), Gd.freqresp(w) * np.exp(-1j * w / 200.0), rtol=1e-9)
    with pytest.raises(HydroqftError, match="delay"):
        session.start_autoshape(Gc)


def test_start_without_a_controller_keeps_every_loop_stable(tmp_path):
    for name in ("position", "force_nonlinear"):
        text = re.sub(r'\nthesis = "[GF]_[0-9.]+"', "", (Path(DATA_DIR) / f"{name}.toml")
                      .read_text())
        p = tmp_path / f"{name}.toml"
        p.write_text(text)
        s = ShaperSession(p)
        assert s.open_payload()["thesis"] is None
        G = s.initial_G
        for P in s.design.family.transfer_functions:
            char = np.polyadd(np.polymul(P.den_coeffs, G.den_coeffs),
                              np.polymul(P.num_coeffs, G.num_coeffs))
            assert np.max(np.roots(char).real) < 0, name
        assert "closed loops stable" in s.start_note
