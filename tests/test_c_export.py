"""C export round trip: the generated C99 reproduces the simulator's control sequence."""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest

from hydroqft.controllers import get
from hydroqft.controllers.c_export import LoopDesign, export_c
from hydroqft.sim import loop
from hydroqft.sim.closed_loop import prepare
from hydroqft.sim.runner import run_scenario
from hydroqft.sim.scenario import load_scenario

CC = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "hqft_controllers.h"
/* stdin: lines "t has_x x_ref has_f f_ref x_meas f_meas"; stdout: u per line */
int main(int argc, char **argv)
{
    hqft_contact c;
    hqft_loop force;
    double t, xr, fr, xm, fm;
    int hx, hf, first = 1;
    int mode = argc > 1 ? atoi(argv[1]) : 0;   /* 0 contact, 2 force loop only */
    hqft_contact_init(&c);
    while (scanf("%lf %d %lf %d %lf %lf %lf", &t, &hx, &xr, &hf, &fr, &xm, &fm) == 7) {
        double u;
        if (mode == 2) {
            if (first) { hqft_force_init(&force, (hqft_real)fm); first = 0; }
            u = hqft_loop_step(&force, (hqft_real)fr, (hqft_real)fm, 0);
        } else {
            u = hqft_contact_step(&c, (hqft_real)t, hx, (hqft_real)xr, hf, (hqft_real)fr,
                                  (hqft_real)xm, (hqft_real)fm);
        }
        printf("%.17g\n", (double)u);
    }
    return 0;
}
"""


def _build(tmp_path, real="double", **switching):
    src = tmp_path / "gen"
    export_c(src, position=LoopDesign(get("G_5.20"), get("F_5.21")),
             force=LoopDesign(get("G_4.54"), get("F_4.55")), **switching)
    (src / "driver.c").write_text(DRIVER)
    exe = tmp_path / f"driver_{real}"
    subprocess.run([CC, "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Werror",
                    "-pedantic", f"-DHQFT_REAL={real}", str(src / "driver.c"),
                    str(src / "hqft_controllers.c"), "-o", str(exe), "-lm"], check=True)
    return exe


def _feed(exe, rows, *args):
    text = "\n".join(" ".join(repr(v) if isinstance(v, float) else str(v) for v in r)
                     for r in rows)
    out = subprocess.run([str(exe), *args], input=text, capture_output=True, text=True,
                         check=True).stdout
    return np.array([float(v) for v in out.split()])


def _rows(run):
    """Driver input recorded from a run: time, schedule set-points, measurements."""
    prep = prepare(run.setup)
    rows = []
    for k, t in enumerate(run.t):
        j = int(np.searchsorted(prep.seg_t, t + 1e-12, side="right") - 1)
        sx, sf = prep.seg_x[j], prep.seg_f[j]
        rows.append((float(t), int(not math.isnan(sx)), 0.0 if math.isnan(sx) else float(sx),
                     int(not math.isnan(sf)), 0.0 if math.isnan(sf) else float(sf),
                     float(run["x_meas"][k]), float(run["f_meas"][k])))
    return rows


def _recorded_rows(name):
    run = run_scenario(load_scenario(name)).results[0][1]
    return run, _rows(run)


def test_contact_controller_reproduces_the_simulator(tmp_path):
    """Table 6.1: the C controller fed the recorded measurements gives the simulator's u
    (two switches included) to a relative error of 1e-12."""
    run, rows = _recorded_rows("table6.1")
    u_c = _feed(_build(tmp_path), rows)
    u_py = run["u"]
    assert run.switches == 2
    scale = np.maximum(np.abs(u_py), 1e-3)
    assert np.max(np.abs(u_c - u_py) / scale) <= 1e-12


def test_bumpless_contact_controller_matches(tmp_path):
    from dataclasses import replace

    from hydroqft.sim.closed_loop import SwitchingConfig, simulate

    scen = load_scenario("table6.1")
    setup = replace(scen.runs[0][1], switching=SwitchingConfig(bumpless=True))
    run = simulate(setup)
    u_c = _feed(_build(tmp_path, bumpless=True), _rows(run))
    assert np.max(np.abs(u_c - run["u"]) / np.maximum(np.abs(run["u"]), 1e-3)) <= 1e-12


def test_force_loop_on_a_random_error_sequence(tmp_path):
    """Random references and measurements through the force loop: C vs the kernel's
    filter recursion, double and single precision."""
    rng = np.random.default_rng(4)
    n = 2000
    ref = 1000.0 + 200.0 * rng.standard_normal(n)
    meas = 900.0 + 300.0 * rng.standard_normal(n)
    rows = [(0.0, 0, 0.0, 1, float(r), 0.0, float(m)) for r, m in zip(ref, meas, strict=True)]
    # python reference: the kernel's own DF2T routine
    from hydroqft import ActuatorParameters
    from hydroqft.sim.closed_loop import Controllers, RigSetup
    from hydroqft.sim.profiles import Segment

    setup = RigSetup(ActuatorParameters.default(), 1.0, control="force",
                     schedule=(Segment(0.0, force=1.0),),
                     controllers=Controllers(force=get("G_4.54"),
                                             force_prefilter=get("F_4.55")))
    prep = prepare(setup)
    zc = np.zeros((4, prep.cb.shape[1]))
    g, f = loop.G_FORCE, loop.F_FORCE
    dc = loop.filter_dc_gain(prep.cb[f], prep.ca[f], prep.cn[f])
    loop.filter_set_steady(prep.cb[f], prep.ca[f], prep.cn[f], zc[f], meas[0] / dc, meas[0])
    u_py = np.empty(n)
    for k in range(n):
        rf = loop.filter_step(prep.cb[f], prep.ca[f], prep.cn[f], zc[f], ref[k])
        u = loop.filter_step(prep.cb[g], prep.ca[g], prep.cn[g], zc[g], rf - meas[k])
        u_py[k] = min(max(u, -3.0), 3.0)
    u_c = _feed(_build(tmp_path), rows, "2")
    assert np.max(np.abs(u_c - u_py) / np.maximum(np.abs(u_py), 1e-3)) <= 1e-12
    # single precision: the integrator's pole at z = 1 accumulates rounding; bounded here
    u_f = _feed(_build(tmp_path, real="float"), rows, "2")
    assert np.max(np.abs(u_f - u_py)) < 5e-3          # volts, over 2000 samples


def test_export_is_atomic_and_validates(tmp_path):
    from hydroqft.errors import HydroqftError
    from hydroqft.lti import TransferFunction

    with pytest.raises(HydroqftError, match="improper"):
        export_c(tmp_path / "x", position=LoopDesign(TransferFunction([1, 0, 0], [1, 1])),
                 force=LoopDesign(get("G_4.54")))
    assert not (tmp_path / "x").exists()
    with pytest.raises(HydroqftError, match="sample rate"):
        export_c(tmp_path / "y", position=LoopDesign(get("G_5.20")),
                 force=LoopDesign(get("G_4.54")), sample_rate=0.0)
    assert not (tmp_path / "y").exists()


def test_cli_export_c_writes_compilable_code(tmp_path):
    from hydroqft.cli import main

    assert main(["export-c", "--out", str(tmp_path / "c"), "--rate", "500 Hz",
                 "--bumpless"]) == 0
    src = tmp_path / "c"
    text = (src / "hqft_controllers.h").read_text()
    assert "Sample rate: 500 Hz" in text
    assert "c->bumpless = 1" in (src / "hqft_controllers.c").read_text()
    exe = tmp_path / "ex"
    subprocess.run([CC, "-std=c99", "-Wall", "-Werror", "-pedantic", str(src / "example.c"),
                    str(src / "hqft_controllers.c"), "-o", str(exe)], check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    assert out.count("u=") == 6
    assert main(["export-c", "--out", str(tmp_path / "bad"), "--rate", "0 Hz"]) == 2
    assert not (tmp_path / "bad").exists()


STEP = """\
name = "step"
duration = "0.5 s"
control = "position"
controller = "position"
[model]
contact = "none"
[[schedule]]
start = "0 s"
position = "5 mm"
"""


def _designed_file(tmp_path, rate=200.0):
    """A controllers file with a G/F pair that is no library pair."""
    from hydroqft.controllers.file import ControllerPair, ControllerSet
    from hydroqft.lti import TransferFunction

    G = TransferFunction([0.8 * v for v in get("G_5.20").num_coeffs], get("G_5.20").den_coeffs)
    F = TransferFunction([1.0], [1 / 30.0, 1.0])
    return ControllerSet({"position": ControllerPair(G, F),
                          "force": ControllerPair(get("G_4.54"), get("F_4.55"))},
                         sample_rate=rate, source="test design").write(tmp_path / "c.json"), G, F


def test_cli_export_c_controllers_file_records_g_f_and_matches_the_rig_on_a_step(tmp_path):
    """export-c --controllers: the header names each G/F (normalized form and s-domain
    coefficients), the rate and the file; compiled, its contact controller gives the
    rig's u on a 0.5 s position step with the same file, to 1e-12."""
    from hydroqft.cli import main

    path, G, F = _designed_file(tmp_path)
    assert main(["export-c", "--out", str(tmp_path / "gen"), "--controllers", str(path)]) == 0
    header = (tmp_path / "gen" / "hqft_controllers.h").read_text()
    assert "Sample rate: 200 Hz" in header and "realized by Tustin at 200 Hz" in header
    assert f"Source: controllers file {path} (test design)" in header
    assert f"G(s) = {G}" in header and f"F(s) = {F}" in header
    assert f"G(s) = {get('G_4.54')}" in header
    for tf in (G, F):
        assert "num = {" + ", ".join(repr(float(v)) for v in tf.num_coeffs) + "}" in header
        assert "den = {" + ", ".join(repr(float(v)) for v in tf.den_coeffs) + "}" in header
    scen = tmp_path / "step.toml"
    scen.write_text(STEP)
    run = run_scenario(load_scenario(scen, controllers=path), progress=False).results[0][1]
    (tmp_path / "gen" / "driver.c").write_text(DRIVER)
    exe = tmp_path / "drv"
    subprocess.run([CC, "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Werror",
                    "-pedantic", str(tmp_path / "gen" / "driver.c"),
                    str(tmp_path / "gen" / "hqft_controllers.c"), "-o", str(exe), "-lm"],
                   check=True)
    u_c = _feed(exe, _rows(run))
    u_py = run["u"]
    assert np.max(np.abs(u_py)) > 0.05             # the step moves the valve
    assert np.max(np.abs(u_c - u_py) / np.maximum(np.abs(u_py), 1e-3)) <= 1e-12
    # the library pair gives another u: the file's G is what the C runs
    lib = run_scenario(load_scenario(scen), progress=False).results[0][1]
    assert np.max(np.abs(lib["u"] - u_c)) > 1e-3


def test_cli_export_c_refuses_a_file_for_another_rate(tmp_path, capsys):
    from hydroqft.cli import main

    path, _, _ = _designed_file(tmp_path, rate=200.0)
    rig = tmp_path / "rig.toml"
    rig.write_text('[parameters]\nf_samp = "500 Hz"\n')
    for extra in (["--config", str(rig)], ["--rate", "500 Hz"]):
        assert main(["export-c", "--out", str(tmp_path / "c"), "--controllers", str(path),
                     *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "200 Hz" in err[0] and "500 Hz" in err[0], err
    assert main(["export-c", "--out", str(tmp_path / "c"), "--config", str(rig), "--rate",
                 "200 Hz"]) == 2
    assert "differs from the rig's f_samp 500 Hz" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()
    # the rig's rate is the export's: a 500 Hz rig and a 500 Hz file
    path5, _, _ = _designed_file(tmp_path, rate=500.0)
    assert main(["export-c", "--out", str(tmp_path / "c"), "--controllers", str(path5),
                 "--config", str(rig)]) == 0
    assert "Sample rate: 500 Hz" in (tmp_path / "c" / "hqft_controllers.h").read_text()


def test_old_sample_rate_keywords_still_work_with_a_warning(tmp_path):
    from hydroqft.controllers.c_export import discrete_coefficients

    G = get("G_5.20")
    with pytest.warns(DeprecationWarning, match="sample_rate"):
        b, a = discrete_coefficients(G, fs=500.0)
    b2, a2 = discrete_coefficients(G, sample_rate=500.0)
    assert np.array_equal(b, b2) and np.array_equal(a, a2)
    loops = {"position": LoopDesign(G), "force": LoopDesign(get("G_4.54"))}
    with pytest.warns(DeprecationWarning, match="sample_rate"):
        export_c(tmp_path / "old", sampling_rate=500.0, **loops)
    export_c(tmp_path / "new", sample_rate=500.0, **loops)
    for name in ("hqft_controllers.h", "hqft_controllers.c"):
        assert (tmp_path / "old" / name).read_text() == (tmp_path / "new" / name).read_text()
    assert "Sample rate: 500 Hz" in (tmp_path / "new" / "hqft_controllers.h").read_text()
