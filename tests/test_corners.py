"""hydroqft.qft.corners: every pole and zero with its frequency and damping, against the
roots computed independently (numpy.roots of the coefficients), and the flags on a limit."""

from __future__ import annotations

import numpy as np
import pytest

from hydroqft.controllers.library import get
from hydroqft.lti import TransferFunction
from hydroqft.qft.corners import (
    AT_LIMIT_RTOL,
    corner_lines,
    corner_report,
    corners,
    search_limits,
)
from hydroqft.qft.design import load_design


def _roots(c):
    return np.roots(np.trim_zeros(np.asarray(c, float), "f"))


def test_every_root_with_its_frequency_and_damping():
    # 2 (s/3 + 1)(s^2/40^2 + 2 0.3 s/40 + 1) / [s (s/314.159 + 1)]
    wn, z = 40.0, 0.3
    num = 2.0 * np.polymul([1 / 3, 1], [1 / wn**2, 2 * z / wn, 1])
    den = np.polymul([1, 0], [1 / (100 * np.pi), 1])
    tf = TransferFunction(num, den)
    gain, poles, zeros = corners(tf, {"edge": 100 * np.pi})
    assert gain == pytest.approx(2.0, rel=1e-9)
    ref_z, ref_p = _roots(num), _roots(den)
    # one entry per real root and per complex pair, frequency |s|, damping -Re(s)/|s|
    assert [c.pair for c in zeros] == [False, True]
    assert [c.frequency for c in zeros] == pytest.approx(sorted({round(abs(r), 9)
                                                                 for r in ref_z}))
    pair = zeros[1]
    r = ref_z[np.argmax(np.abs(ref_z.imag))]
    assert pair.damping == pytest.approx(-r.real / abs(r), rel=1e-9) == pytest.approx(z)
    assert poles[0].frequency == 0.0 and "integrator" in poles[0].text()
    assert poles[1].frequency == pytest.approx(abs(ref_p[ref_p != 0][0]))
    assert poles[1].flags and "AT edge" in poles[1].flags[0]        # on the limit
    assert not zeros[0].flags and not zeros[1].flags
    # just outside the tolerance: not flagged
    far = TransferFunction([1], [1 / (100 * np.pi * (1 + 3 * AT_LIMIT_RTOL)), 1])
    assert not corners(far, {"edge": 100 * np.pi})[1][0].flags


def test_search_limits_of_a_sampled_design_and_the_flag_in_the_lines():
    d = load_design("force_nonlinear")            # sampled at the rig's 200 Hz
    lim = search_limits(d)
    assert lim["Nyquist frequency pi f_samp"] == pytest.approx(np.pi * 200.0)
    band = lim["realizable band (corner_fraction x Nyquist frequency)"]
    assert band == pytest.approx(d.structure.corner_fraction * np.pi * 200.0)
    assert lim["corner-range floor"] == d.structure.corner_range[0]
    G = TransferFunction(np.polymul([1 / 5.7, 1], [1 / 36.0, 1]) * 0.03,
                         np.polymul([1, 0], [1 / band, 1]))
    lines = corner_lines("hydroqft G", G, lim, "V/N")
    assert lines[0] == "  hydroqft G: gain 0.03 V/N (normalized form)"
    flagged = [x for x in lines if "AT realizable band" in x]
    assert len(flagged) == 1 and flagged[0].strip().startswith("pole 314.159 rad/s")
    # the thesis's (4.54): no corner on a limit, a double pole at 185 rad/s
    _, poles, _ = corners(get("G_4.54"), lim)
    assert [c.frequency for c in poles] == pytest.approx([0.0, 185.0, 185.0], rel=1e-6)
    assert not any(c.flags for c in poles)


def test_qft_design_lines_name_thesis_and_ours():
    from types import SimpleNamespace

    d = load_design("position")
    band = search_limits(d)["realizable band (corner_fraction x Nyquist frequency)"]
    ours = SimpleNamespace(controller=TransferFunction([1.0], np.polymul([1, 0],
                                                                          [1 / band, 1])),
                           prefilter=None)
    thesis = SimpleNamespace(controller=get("G_5.20"), prefilter=get("F_5.21"))
    lines = corner_report(d, SimpleNamespace(hydroqft=ours, thesis=thesis))
    names = [x.split(":")[0].strip() for x in lines if not x.startswith("    ")][1:]
    assert names == ["thesis G", "thesis F", "hydroqft G", "hydroqft F"]
    assert lines[-1] == "  hydroqft F: none"
    pair = [x for x in lines if "pair" in x]
    assert pair == ["    pole 60 rad/s, pair, damping 0.450"]     # (5.20): wn 60, zeta 0.45
    assert sum("AT realizable band" in x for x in lines) == 1
