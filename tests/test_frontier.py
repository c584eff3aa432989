"""The performance frontier: the limit holds for any controller, the relaxation found is
the least one design() needs, the CLI's one-line errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hydroqft.cli import main
from hydroqft.errors import HydroqftError
from hydroqft.lti.transfer import TransferFunction
from hydroqft.qft import load_design
from hydroqft.qft.frontier import (
    at_rate,
    frontier,
    parse_rates,
    parse_structure,
    relaxed,
    smallest_relaxation,
)
from hydroqft.qft.frontier_limit import CellSettings, margin_limit
from hydroqft.qft.specs import spec_names
from hydroqft.qft.verify import Verifier

COARSE = CellSettings(cell_db=1.0, cell_deg=3.0, members=6, every=4)
#: the designs' problem: the position file's 108 plants on every 9th (12, the nominal
#: given apart as in the file), 8 of its 11 design frequencies, 20 iterations, the
#: structure 1/2/0/1 at 500 Hz (keeps every margin there; the file's 1/3/1/1 at 200 Hz
#: costs about 5x the design time)
SMALL_RATE, SMALL_STRUCTURE = 500.0, "1/2/0/1"


@pytest.fixture(scope="module")
def position():
    return load_design("position")


def _subset(fam, idx):
    from hydroqft.qft.templates import PlantFamily

    tfs = fam.transfer_functions
    nominal = fam.nominal_plant if fam.nominal_index is None else idx.index(fam.nominal_index)
    return PlantFamily.from_transfer_functions([tfs[i] for i in idx], nominal=nominal)


@pytest.fixture(scope="module")
def small(position):
    """A smaller position problem (the same specs) whose designs take a few seconds."""
    idx = list(range(0, len(position.family.transfer_functions), 9))
    specs = tuple(dataclasses.replace(s, disturbance_plant=_subset(s.disturbance_plant, idx))
                  if getattr(s, "disturbance_plant", None) is not None else s
                  for s in position.specs)
    return dataclasses.replace(position, family=_subset(position.family, idx), specs=specs,
                               omega=position.omega[[0, 2, 3, 5, 7, 8, 9, 10]], maxiter=20,
                               structure=parse_structure(SMALL_STRUCTURE,
                                                         position.structure))


@pytest.fixture(scope="module")
def limit(small):
    return margin_limit(at_rate(small, 200.0), cells=COARSE)


def test_random_controllers_never_beat_the_limit(small, limit):
    """A second method: 300 random controllers of order up to 3 verified on the sampled
    loop; none keeps more margin than the limit allows (the per-frequency part for any
    controller, the integral part for those whose loops are all stable)."""
    d = at_rate(small, 200.0)
    ver = Verifier(d, sample_rate=200.0)
    names = spec_names(d.specs)
    req = {n: s.required_margin_db for n, s in zip(names, d.specs, strict=True)}
    rng = np.random.default_rng(1)
    stable_seen = 0
    for _ in range(300):
        k = 10 ** rng.uniform(1, 4.5)
        z = 10 ** rng.uniform(-0.5, 2.3, size=rng.integers(0, 3))
        p = 10 ** rng.uniform(0.5, 2.4, size=max(z.size - 1, 0) + rng.integers(0, 2))
        num = np.poly(-z) * k * np.prod(1 / z) if z.size else np.array([k])
        den = np.polymul([1.0, 0.0], np.poly(-p) * np.prod(1 / p) if p.size else [1.0])
        r = ver.verify(TransferFunction(num, den))
        m = {c.name: c.informative_margin_db for c in r.checks}
        over = min(m[n] - req[n] for n in names)
        assert over <= limit.pointwise_db + 1e-9
        if r.instability is None:
            stable_seen += 1
            assert over <= limit.uniform_db + 1e-9
            for n in names:
                if all(m[o] >= req[o] for o in names if o != n):
                    assert m[n] <= limit.spec_db[n] + 1e-9
    assert stable_seen > 10


def test_limit_of_a_tracking_spread_is_the_allowed_spread(small, limit):
    """Analytic: the tracking margin is the allowed spread less the loops' spread (>= 0),
    so no controller keeps more than the least allowed spread over the informative
    frequencies, and the cover's bound reaches it within its cells (high gain)."""
    tr = next(s for s in small.specs if s.is_tracking)
    w = np.geomspace(1e-3, 0.999 * math.pi * 200, 400)[::COARSE.every]
    info = tr.informative(w) & tr.active(w)
    allowed = 20 * np.log10(tr.weight(w[info]) / tr.lower_weight(w[info]))
    assert limit.spec_db["tracking"] <= allowed.min() + 1e-9
    assert limit.spec_db["tracking"] >= allowed.min() - 0.05


def test_frontier_designs_stay_below_the_limit(small):
    res = frontier(small, rates=(SMALL_RATE,), structures=["file"], cells=COARSE)
    assert res.violations == []
    (p,) = res.points
    assert p.margins_met and p.structure == SMALL_STRUCTURE
    assert p.over_required_db <= res.limits[0].uniform_db
    df = res.to_pandas()
    assert list(df["structure"]) == [SMALL_STRUCTURE, "any (limit)"]
    assert "FrontierResult(position" in repr(res) and len(repr(res)) < 200
    fig = res.plot()
    assert fig.axes[0].get_xlabel() == "sample rate (Hz)"
    assert f"| {SMALL_RATE:g} | {SMALL_STRUCTURE} |" in res.table()


def test_relaxation_found_is_feasible_and_a_smaller_one_is_not(small, monkeypatch):
    """Stability asked at |T| <= 10^(1/20) = 1.122 (the file asks 1.4) cannot be kept at
    500 Hz by the small problem's design, 1 dB more can; the bisection's answer keeps
    every margin, the bracket's low end does not. The designs the bisection made
    (design() is deterministic, so designing again would repeat them) are verified again
    by analyze() from their controllers alone."""
    import hydroqft.qft.frontier as fr
    from hydroqft.qft import analyze

    made = []
    real = fr.design

    def recording(problem, **kw):
        res = real(problem, **kw)
        made.append((problem, res))
        return res

    monkeypatch.setattr(fr, "design", recording)
    specs = [dataclasses.replace(s, M=10 ** (1 / 20)) if s.kind == "stability" else s
             for s in small.specs]
    hard = dataclasses.replace(small, specs=tuple(specs))
    r = smallest_relaxation(hard, "stability", SMALL_RATE, tol_db=1.0, max_db=4.0,
                            cells=COARSE)
    assert math.isfinite(r.relax_db) and r.relax_db > 0
    assert r.limit_db <= r.relax_db
    assert r.failed_db < r.relax_db and r.relax_db - r.failed_db <= 1.0 + 1e-9
    assert r.designs == len(made)

    def made_at(relax_db):
        target = relaxed(at_rate(hard, SMALL_RATE), "stability", relax_db)
        (res,) = [res for prob, res in made if prob.specs == target.specs]
        return target, res

    for relax_db, met in ((r.relax_db, True), (r.failed_db, False)):
        target, res = made_at(relax_db)
        again = analyze(target, res.controller, res.prefilter)
        assert again.margins_met is met and res.verification.margins_met is met


def test_parsing_errors():
    assert parse_rates("200, 500,1000 Hz") == (200.0, 500.0, 1000.0)
    with pytest.raises(HydroqftError, match="separated by commas"):
        parse_rates("200;500")
    with pytest.raises(HydroqftError, match=r"\(0, 100000\]"):
        parse_rates("-5")
    base = load_design("force_nonlinear").structure
    assert parse_structure("2/1/0/1", base).complex_poles == 1
    with pytest.raises(HydroqftError, match="integrators/real zeros"):
        parse_structure("PID", base)


@pytest.mark.parametrize("argv, message", [
    (["--rates", "fast"], "--rates 'fast'"),
    (["--structures", "1/2/x/0"], "structure '1/2/x/0' unknown"),
    (["--relax", "noise"], "no such spec"),
])
def test_cli_errors_are_one_line(argv, message, capsys):
    assert main(["qft", "frontier", "position", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err


def test_reused_bounds_are_the_computed_ones(small):
    """reuse_bounds: two w-plane problems of other structures (built apart, so no object
    is shared) get one bound set, equal bit for bit to a fresh compute_bounds; a relaxed
    spec gets its own; outside the block nothing is kept."""
    import hydroqft.qft.refine as rf
    from hydroqft.qft.bounds import compute_bounds
    from hydroqft.qft.sampled import w_plane_problem

    a, _ = w_plane_problem(at_rate(small, 200.0))
    b, _ = w_plane_problem(at_rate(small, 200.0, parse_structure("1/4/2/1",
                                                                  small.structure)))
    c, _ = w_plane_problem(relaxed(at_rate(small, 200.0), "sensitivity", 1.0))
    w = a.omega[:3]
    with rf.reuse_bounds():
        ba = rf._bounds(a.family, list(a.specs), w)
        bb = rf._bounds(b.family, list(b.specs), w)
        bc = rf._bounds(c.family, list(c.specs), w)
    assert bb is ba and bc is not ba and rf._MEMO is None
    fresh = compute_bounds(b.family, list(b.specs), w)
    for name, ib in fresh.specs.items():
        assert np.array_equal(ib.lo, ba.specs[name].lo, equal_nan=True)
        assert np.array_equal(ib.count, ba.specs[name].count)
    assert not np.array_equal(fresh.specs["sensitivity"].lo, bc.specs["sensitivity"].lo,
                              equal_nan=True)
    assert rf._bounds(a.family, list(a.specs), w) is not ba


def test_workers_share_the_rates_and_keep_their_order(small, monkeypatch):
    """workers=2: the rates run in two processes (forked, so a cheap stand-in for design()
    set here reaches them) and come back in the rates' order, as a serial run gives."""
    import os
    import sys
    import threading

    import hydroqft.qft.frontier as fr

    if sys.platform != "linux" or threading.active_count() != 1:
        pytest.skip("the stand-in reaches the workers only through fork")

    def fake(d, fs, st, seed):
        return fr.FrontierPoint(fs, fr._label(st), {"sensitivity": -fs / 1e3},
                                {"sensitivity": 0.0}, False, float(os.getpid()))

    monkeypatch.setattr(fr, "_point", fake)
    rates = (1000.0, 200.0, 500.0)
    cells = CellSettings(cell_db=2.0, cell_deg=6.0, members=2, every=16)
    serial = frontier(small, rates, structures=["file", "1/3/1/1"], cells=cells)
    pooled = frontier(small, rates, structures=["file", "1/3/1/1"], cells=cells,
                      workers=2)
    key = [(p.sample_rate, p.structure, p.margins_db) for p in serial.points]
    assert [(p.sample_rate, p.structure, p.margins_db) for p in pooled.points] == key
    assert [m.sample_rate for m in pooled.limits] == list(rates)
    assert pooled.limits == serial.limits
    assert {p.seconds for p in serial.points} == {float(os.getpid())}
    assert len({p.seconds for p in pooled.points} - {float(os.getpid())}) == 2
    with pytest.raises(HydroqftError, match="workers must be an integer >= 1"):
        frontier(small, rates, structures=["file"], workers=0)


def test_several_specs_are_relaxed_together_by_the_same_db(small):
    """--relax a,b multiplies both bounds by 10^(dB/20) and leaves the other specs; a
    repeated, empty or unknown name is refused in one line that names it."""
    from hydroqft.qft.frontier import relax_names

    both = relaxed(small, "sensitivity, input_disturbance", 6.0)
    names = spec_names(small.specs)
    w = np.array([1.0, 30.0, 300.0])
    for old, new, name in zip(small.specs, both.specs, names, strict=True):
        fld = getattr(old, "weight_field", None)
        if name in ("sensitivity", "input_disturbance"):
            a, b = getattr(old, fld), getattr(new, fld)
            ratio = (b.freqresp(w) / a.freqresp(w) if isinstance(a, TransferFunction)
                     else np.asarray(b, dtype=float) / np.asarray(a, dtype=float))
            assert np.allclose(np.abs(ratio), 10 ** (6 / 20), rtol=1e-12)
        else:
            assert new == old
    assert relax_names(["sensitivity"]) == ["sensitivity"]
    for bad, msg in (("sensitivity,sensitivity", "each once"), ("sensitivity,,", "each once"),
                     ("sensitivity,noise", "'noise': no such spec")):
        with pytest.raises(HydroqftError, match=msg):
            relaxed(small, bad, 1.0)


def test_joint_limit_is_where_the_limit_stops_proving_the_margins_out_of_reach(small):
    """The joint relaxation's lower bound: the limit proves the margins out of reach at
    it, and a scan of the limit over the relaxations 1 dB apart proves it at every point
    below it and first stops within the next 2 dB."""
    from hydroqft.qft.frontier import _joint_limit

    specs = [dataclasses.replace(s, M=10 ** (-6 / 20)) if s.kind == "stability" else s
             for s in small.specs]
    hard = at_rate(dataclasses.replace(small, specs=tuple(specs)), 200.0)
    pair = ["stability", "sensitivity"]
    x = _joint_limit(hard, pair, 1.0, 6.0, COARSE)

    def proved(v):
        return margin_limit(relaxed(hard, pair, v), cells=COARSE).uniform_db < 0.0

    assert 0.0 < x < 6.0 and proved(x)
    # the crossing lies in (x, x + 1]: the scan's first point not proved, in (x, x + 2)
    scan = [v for v in np.arange(0.0, x + 2.0) if not proved(v)]
    assert scan and x < scan[0] < x + 2.0


def test_a_relaxed_tracking_band_adds_its_db_to_every_loops_margin(small):
    """--relax tracking widens the band by x dB, half on each side (Tu x and Tl /
    10^(x/40)): the spread margin of any closed loops grows by exactly x at every
    frequency, the band stays centred, and the other specs are left; a weight given per
    design frequency is refused in one line."""
    x = 3.0
    old = next(s for s in small.specs if s.is_tracking)
    new = next(s for s in relaxed(small, "tracking", x).specs if s.is_tracking)
    w = np.geomspace(0.1, 300.0, 40)
    tu, tl = np.abs(old.Tu.freqresp(w)), np.abs(old.Tl.freqresp(w))
    assert np.allclose(np.abs(new.Tu.freqresp(w)) / tu, 10 ** (x / 40), rtol=1e-12)
    assert np.allclose(tl / np.abs(new.Tl.freqresp(w)), 10 ** (x / 40), rtol=1e-12)
    mag = np.random.default_rng(1).uniform(0.5, 1.5, (w.size, 7))
    gain = (new.margin_curve_db(mag, np.abs(new.Tu.freqresp(w)), np.abs(new.Tl.freqresp(w)))
            - old.margin_curve_db(mag, tu, tl))
    assert np.allclose(gain, x, atol=1e-9)
    others = [s for s in relaxed(small, "tracking", x).specs if not s.is_tracking]
    assert others == [s for s in small.specs if not s.is_tracking]
    aligned = tuple(dataclasses.replace(s, M=np.full(small.omega.size, 1.2))
                    if s.kind == "sensitivity" else s for s in small.specs)
    with pytest.raises(HydroqftError, match="'sensitivity': only a tracking band or a"):
        relaxed(dataclasses.replace(small, specs=aligned), "sensitivity", 1.0)


def test_the_relaxation_is_bisected_with_the_first_structure(small, monkeypatch):
    """frontier(..., structures=[S, ...], relax=...) bisects with S, the structure the
    user named first (the file's by default); everything else of the problem is kept."""
    import hydroqft.qft.frontier as fr

    seen = []

    def fake_point(d, fs, st, seed):
        return fr.FrontierPoint(fs, fr._label(st), {"sensitivity": 1.0},
                                {"sensitivity": 0.0}, True, 0.0)

    def fake_relax(problem, spec, rate, **kw):
        seen.append(problem)
        return fr.Relaxation(spec, rate, 0.0, math.nan, 0.0, 0)

    monkeypatch.setattr(fr, "_point", fake_point)
    monkeypatch.setattr(fr, "smallest_relaxation", fake_relax)
    cells = CellSettings(cell_db=2.0, cell_deg=6.0, members=2, every=16)
    for structures, want in ((["1/3/2/0", "file"], "1/3/2/0"), (None, SMALL_STRUCTURE)):
        frontier(small, (500.0,), structures=structures, relax="sensitivity", cells=cells)
        got = seen.pop()
        assert fr._label(got.structure) == want
        assert got.specs == small.specs and got.family is small.family


def test_default_structures_stay_proper_when_a_complex_pair_is_dropped():
    """The poorer structure of 1/2/0/1 drops the pair and a zero (1/1/0/0), not only
    the pair (1/2/0/0 has more zeros than poles: it was refused, so a file of that
    structure could not run the default frontier)."""
    from hydroqft.qft.frontier import _label, default_structures

    base = load_design("position").structure
    got = {s: [_label(x) for x in default_structures(parse_structure(s, base))]
           for s in ("1/2/0/1", "1/3/1/1", "1/2/1/0", "1/4/0/2")}
    assert got == {"1/2/0/1": ["1/2/0/1", "1/1/0/0", "1/3/1/1"],
                   "1/3/1/1": ["1/3/1/1", "1/2/0/1", "1/4/2/1"],
                   "1/2/1/0": ["1/2/1/0", "1/1/0/0", "1/3/2/0"],
                   "1/4/0/2": ["1/4/0/2", "1/3/0/1", "1/5/1/2"]}
