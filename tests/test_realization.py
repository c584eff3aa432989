"""One DF2T realization, four users: the rig's compiled kernel, the certificate's
state-space matrices, the contact-event replay, and the exported C code.  The steady
and bumpless states are fixed points of the step."""

from __future__ import annotations

import math
import shutil
import subprocess

import numpy as np
import pytest

from hydroqft import ActuatorParameters
from hydroqft.contact.certificate import events, modes
from hydroqft.controllers import get
from hydroqft.lti import TransferFunction, discretize, implementation, normalized, realization
from hydroqft.sim import loop
from hydroqft.sim.closed_loop import Controllers, RigSetup, prepare, simulate
from hydroqft.sim.profiles import Segment

FS = 200.0
CC = shutil.which("cc")


def third_order() -> TransferFunction:
    """A 3rd-order controller with an integrator (a pole at z = 1 after Tustin)."""
    return normalized(0.8, integrators=1, zeros=(4.0,), poles=(60.0, 150.0))


CONTROLLERS = {"G_4.54": lambda: get("G_4.54"), "third_order": third_order}


@pytest.fixture(scope="module", params=sorted(CONTROLLERS))
def case(request):
    G = CONTROLLERS[request.param]()
    d = discretize(G, FS)
    rng = np.random.default_rng(7)
    e = np.concatenate([np.full(50, 300.0), 200.0 * rng.standard_normal(1500)])
    return request.param, G, d, e


def _rig_kernel(G, e):
    """The force controller slot exactly as the rig prepares and steps it."""
    setup = RigSetup(ActuatorParameters.default(), 1.0, control="force",
                     schedule=(Segment(0.0, force=1.0),), controllers=Controllers(force=G))
    prep = prepare(setup)
    g = loop.G_FORCE
    zc = np.zeros((4, prep.cb.shape[1]))
    y = np.array([loop.filter_step(prep.cb[g], prep.ca[g], prep.cn[g], zc[g], float(ek))
                  for ek in e])
    return prep.cb[g], prep.ca[g], int(prep.cn[g]), y, zc[g, :prep.cn[g]].copy()


def test_one_set_of_kernels():
    """The rig, the certificate and the replay hold the realization's own objects."""
    assert loop.filter_step is realization.filter_step
    assert loop.filter_set_steady is realization.filter_set_steady
    assert events.filter_step is realization.filter_step
    assert modes.df2t_matrices is realization.df2t_matrices
    assert modes.df2t_steady_state is realization.df2t_steady_state


def test_rig_kernel_and_python_filter_bit_identical(case):
    name, G, d, e = case
    b, a, n, y_rig, z_rig = _rig_kernel(G, e)
    # discretize() gives the coefficients the rig runs (implementation), bit for bit
    assert n == d.order
    np.testing.assert_array_equal(b[: n + 1], d.b)
    np.testing.assert_array_equal(a[: n + 1], d.a)
    np.testing.assert_array_equal(implementation(G, FS).b, d.b)
    y, zf = d.simulate(e, return_state=True)
    np.testing.assert_array_equal(y, y_rig)
    np.testing.assert_array_equal(zf, z_rig)
    # the recursion written out in Python floats, in the documented order
    z = np.zeros(n)
    y_ref = np.empty(e.size)
    for k, ek in enumerate(e):
        yk = d.b[0] * ek + z[0]
        for i in range(n - 1):
            z[i] = d.b[i + 1] * ek - d.a[i + 1] * yk + z[i + 1]
        z[n - 1] = d.b[n] * ek - d.a[n] * yk
        y_ref[k] = yk
    np.testing.assert_array_equal(y_ref, y_rig)


def test_certificate_matrices_iterate_to_the_kernel(case):
    """z[k+1] = A z + B e, y = C z + D e: the same filter, other sums, so equal to
    rounding: the difference is a few ulps of the state's size (the integrator carries
    its rounding forward, nothing amplifies it)."""
    name, G, d, e = case
    A, B, C, D = modes.df2t_matrices(d.b, d.a)
    z = np.zeros(d.order)
    y_ss = np.empty(e.size)
    zmax = 0.0
    for k, ek in enumerate(e):
        y_ss[k] = C @ z + D * ek
        z = A @ z + B * ek
        zmax = max(zmax, float(np.max(np.abs(z))))
    y, zf = d.simulate(e, return_state=True)
    scale = max(zmax, float(np.max(np.abs(y))))
    np.testing.assert_allclose(y_ss, y, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(z, zf, rtol=0, atol=1e-12 * scale)
    # and the matrices are the transfer function: C (zI - A)^-1 B + D = H(z)
    for zz in (1.3, -0.7 + 0.4j, np.exp(1j * 0.3)):
        h = C @ np.linalg.solve(zz * np.eye(d.order) - A, B) + D
        assert abs(h - d.evaluate(zz)) <= 1e-10 * abs(d.evaluate(zz))


def test_event_replay_reproduces_the_rig_force_loop():
    """The contact-event replay (filter_step from the switch state, as
    transition_events does) against the rig's Table 6.1 run: the force loop G_4.54 /
    F_4.55 from its first switch to the next."""
    ctrl = Controllers(position=get("G_5.20"), position_prefilter=get("F_5.21"),
                       force=get("G_4.54"), force_prefilter=get("F_4.55"))
    setup = RigSetup(ActuatorParameters.default().with_overrides(x_star=0.03, k_e=35e3), 16.0,
                     control="contact", controllers=ctrl,
                     schedule=(Segment(0, 0.02), Segment(4, 0.04, 500.0),
                               Segment(8, None, 1000.0), Segment(12, 0.02, 0.0)))
    res = simulate(setup)
    mode = res["mode"]
    starts = np.nonzero((mode[1:] == 2) & (mode[:-1] == 1))[0] + 1
    assert starts.size >= 1
    k0 = int(starts[0])
    rest = np.nonzero(mode[k0:] != 2)[0]
    k1 = k0 + int(rest[0]) if rest.size else mode.size
    assert k1 - k0 > 500
    g = implementation(get("G_4.54"), FS)
    f = implementation(get("F_4.55"), FS)
    fm, rf = res["f_meas"], res["r_f"]
    dc = realization.filter_dc_gain(f.b, f.a, f.order)
    # the rig's own entry state (reset switch) ...
    w = realization.df2t_steady_state(f.b, f.a, fm[k0] / dc, fm[k0])
    z = np.zeros(g.order)
    # ... and the certificate's linear map of it (prefilter_state * measurement)
    w_lin = realization.df2t_steady_state(f.b, f.a, 1.0 / dc, 1.0) * fm[k0]
    z_lin = np.zeros(g.order)
    err_lin = 0.0
    for j in range(k0, k1):
        ref = rf[j] if math.isfinite(rf[j]) else fm[j]
        r_f = events.filter_step(f.b, f.a, f.order, w, ref)
        u = events.filter_step(g.b, g.a, g.order, z, r_f - fm[j])
        assert r_f == res["r_filtered"][j] and u == res["u_cmd"][j], j
        r_l = events.filter_step(f.b, f.a, f.order, w_lin, ref)
        u_l = events.filter_step(g.b, g.a, g.order, z_lin, r_l - fm[j])
        err_lin = max(err_lin, abs(u_l - u))
    # the linear map rounds differently once; the loop forgets it (V of 3 V range)
    assert err_lin < 1e-9


C_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
typedef double hqft_real;
#define HQFT_MAX_ORDER 8
%(types)s
%(source)s
/* stdin: n, b[0..n], a[0..n], then inputs; stdout: each output as a hex float */
int main(void)
{
    static hqft_real b[HQFT_MAX_ORDER + 1], a[HQFT_MAX_ORDER + 1];
    hqft_filter f;
    double e;
    int i, n;
    if (scanf("%%d", &n) != 1 || n > HQFT_MAX_ORDER) return 1;
    for (i = 0; i <= n; ++i) if (scanf("%%lf", &b[i]) != 1) return 1;
    for (i = 0; i <= n; ++i) if (scanf("%%lf", &a[i]) != 1) return 1;
    f.n = n; f.b = b; f.a = a;
    for (i = 0; i < HQFT_MAX_ORDER; ++i) f.z[i] = 0;
    if (has_integrator(&f) != %(integrating)d || filter_dc(&f) != filter_dc(&f)) return 2;
    while (scanf("%%lf", &e) == 1) printf("%%a\n", hqft_filter_step(&f, e));
    return 0;
}
"""


@pytest.mark.skipif(CC is None, reason="no system C compiler (cc) on PATH")
def test_c_source_bit_identical_to_the_kernel(case, tmp_path):
    name, G, d, e = case
    _, _, _, y_rig, _ = _rig_kernel(G, e)
    integrating = int(realization.filter_has_integrator(d.a, d.order))
    src = tmp_path / "filter.c"
    src.write_text(C_MAIN % {"types": realization.C_TYPES, "source": realization.C_SOURCE,
                             "integrating": integrating})
    exe = tmp_path / "filter"
    subprocess.run([CC, "-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Werror",
                    "-Wno-unused-function", "-pedantic", str(src), "-o", str(exe)],
                   check=True)
    text = "\n".join([str(d.order), *map(repr, map(float, d.b)), *map(repr, map(float, d.a)),
                      *map(repr, map(float, e))])
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True,
                         check=True).stdout.split()
    y_c = np.array([float.fromhex(v) for v in out])
    np.testing.assert_array_equal(y_c, y_rig)


def _holds(d, z, e0, steps=400):
    """(outputs, final state) of the kernel from z with constant input e0."""
    y, zf = d.simulate(np.full(steps, e0), zi=z, return_state=True)
    return y, zf


@pytest.mark.parametrize("y0", [0.37, -2.25, 1e3 / 7])
def test_bumpless_and_steady_states_are_fixed_points(case, y0):
    name, G, d, e = case
    assert realization.filter_has_integrator(d.a, d.order)
    # the searched state (DiscreteTransferFunction.bumpless_state): an exact fixed point
    z = d.bumpless_state(y0)
    y, zf = _holds(d, z, 0.0)
    assert np.all(y == y[0]) and abs(y[0] - y0) <= 1e-12 * abs(y0)
    np.testing.assert_array_equal(zf, z)
    one = z.copy()
    assert realization.filter_step(d.b, d.a, d.order, one, 0.0) == y[0]
    np.testing.assert_array_equal(one, z)
    # the rig's map (no search): a fixed point to rounding, the held output within ulps
    zr = realization.df2t_bumpless_state(d.b, d.a, y0)
    np.testing.assert_allclose(zr, z, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(z))))
    yr, _ = _holds(d, zr, 0.0)
    assert np.max(np.abs(yr - y0)) <= 1e-12 * abs(y0)
    # a steady state with input: the prefilter F_4.55 (no integrator) at its DC value
    f = discretize(get("F_4.55"), FS)
    e0 = y0 / f.dcgain()
    zs = f.steady_state(e0, y0)
    ys, zsf = _holds(f, zs, e0)
    assert np.all(ys == ys[0]) and abs(ys[0] - y0) <= 1e-12 * abs(y0)
    np.testing.assert_array_equal(zsf, zs)
