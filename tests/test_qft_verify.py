"""The one verifier (:class:`hydroqft.qft.verify.Verifier`) against two references.

* A recording: :func:`hydroqft.qft.analysis.verify`, :func:`hydroqft.qft.sampled.verify_sampled`
  and :func:`hydroqft.qft.design.analyze` on the textbook problem (qftex2) and the thesis's
  designs, written by the functions as they were before they became thin uses of the
  verifier (``tests/data/qft_verify_reference.json``: every float as its hex, every array
  as the SHA-256 of its bytes), so the numbers must stay identical to the last bit.
  Regenerate only after a deliberate change of the numbers, and say why in the commit:
  ``python tests/test_qft_verify.py --write``.
* Brute force: the textbook family's closed loops evaluated plant by plant in plain numpy.

The cache: a verifier computes the family's responses once over many ``verify`` calls
(counted) and gives what a fresh verifier gives.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from hydroqft.controllers.library import get
from hydroqft.lti import TransferFunction
from hydroqft.qft.analysis import verify
from hydroqft.qft.design import analyze, load_design
from hydroqft.qft.sampled import verify_sampled
from hydroqft.qft.specs import RobustStability, Sensitivity, Tracking
from hydroqft.qft.templates import PlantFamily

REFERENCE = Path(__file__).parent / "data" / "qft_verify_reference.json"

# the textbook problem (QFT Toolbox for MATLAB, Example 2), as tests/test_qft_textbook.py
TU = TransferFunction([0.6584, 0.6584 * 30.0], [1.0, 4.0, 19.752])
TL = TransferFunction([120.0], [1.0, 17.0, 82.0, 120.0])
G_PUBLISHED = TransferFunction([3.0787e6, 3.5365e8, 3.8529e8],
                               [1.0, 1.5288e3, 1.0636e6, 4.2810e7])
F_PUBLISHED = TransferFunction([1.0], [1.0 / 16.0, 1.4 / 4.0, 1.0])
THESIS = {"force_nonlinear": ("G_4.54", "F_4.55"), "position": ("G_5.20", "F_5.21")}


def _plant(k, a):
    return TransferFunction([k * a], [1.0, a, 0.0])


def _textbook_family(n=9):
    return PlantFamily.from_box(_plant, {"k": (1.0, 10.0), "a": (1.0, 10.0)}, n=n,
                                nominal={"k": 1.0, "a": 1.0})


def _textbook_specs(extra=()):
    return [RobustStability(M=1.2, required_margin_db=0.0),
            Tracking(Tu=TU, Tl=TL, w_hi=15.0, required_margin_db=0.0), *extra]


def _third_order_family():
    """``k / (s (s+1) (s+2))``: unstable with ``G = 1`` for ``k > 6`` (the last 32)."""
    gains = np.concatenate([np.linspace(0.5, 4.0, 68), np.linspace(12.0, 40.0, 32)])
    return [TransferFunction([k], [1.0, 3.0, 2.0, 0.0]) for k in gains]


# ------------------------------------------------------------------ digests
def _sha(a) -> str | None:
    if a is None:
        return None
    a = np.ascontiguousarray(np.asarray(a))
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode()
                          + a.tobytes()).hexdigest()[:24]


def _hex(x) -> str | None:
    return None if x is None else float(x).hex()


def _check_digest(c) -> dict:
    return {"name": c.name, "kind": c.kind, "satisfied": bool(c.satisfied),
            "margin_met": bool(c.margin_met), "reason": c.reason,
            "worst_margin_db": _hex(c.worst_margin_db),
            "worst_frequency": _hex(c.worst_frequency), "worst_plant": c.worst_plant,
            "worst_side": c.worst_side, "informative_margin_db": _hex(c.informative_margin_db),
            "binding_frequency": _hex(c.binding_frequency),
            "required_margin_db": _hex(c.required_margin_db),
            "omega": _sha(c.omega), "magnitude": _sha(c.magnitude), "upper": _sha(c.upper),
            "lower": _sha(c.lower), "margin_db": _sha(c.margin_db),
            "frequency_margin_db": _sha(c.frequency_margin_db),
            "informative": _sha(c.informative)}


def _report_digest(r) -> dict | None:
    if r is None:
        return None
    return {"stable": bool(r.stable), "max_real_part": _hex(r.max_real_part),
            "poles": _sha(np.asarray(r.poles, dtype=complex)),
            "rhp_cancellations": [[_hex(z.real), _hex(z.imag)] for z in r.rhp_cancellations]}


def digest(res) -> dict:
    """Every number of a verification result, bit for bit."""
    out = {"type": type(res).__name__, "design": res.design, "source": res.source,
           "checks": [_check_digest(c) for c in res.checks],
           "nominal": _report_digest(res.nominal),
           "stability": None if res.stability is None else
           [_report_digest(r) for r in res.stability.reports],
           "json": json.dumps(res.to_json(), sort_keys=True, default=repr)}
    if hasattr(res, "intersample_db"):
        out["loop"] = {"intersample_db": _hex(res.intersample_db),
                       "intersample_frequency": _hex(res.intersample_frequency),
                       "band": _hex(res.band), "notes": list(res.notes),
                       "in_band": bool(res.in_band),
                       "controller_d": [_sha(res.controller_d.b), _sha(res.controller_d.a)]}
    if hasattr(res, "sampled"):
        out["sampled"] = None if res.sampled is None else digest(res.sampled)
        out["sampled_error"] = res.sampled_error
    return out


def cases() -> dict:
    """The verifications recorded in the reference (name -> callable)."""
    grid = np.geomspace(1e-2, 1e3, 250)
    data_fam = PlantFamily.from_frequency_data(grid, _textbook_family().templates(grid).T)
    d_nl = load_design("force_nonlinear")
    d_pos = load_design("position")
    g_wild = TransferFunction(get("G_4.54").num_coeffs * 300.0, get("G_4.54").den_coeffs)
    wn = np.pi * 200.0
    return {
        "textbook": lambda: verify(_textbook_family(), G_PUBLISHED, F_PUBLISHED,
                                   _textbook_specs()),
        "textbook_grid": lambda: verify(_textbook_family(), G_PUBLISHED, F_PUBLISHED,
                                        _textbook_specs(), omega=grid),
        "textbook_no_F_empty_spec": lambda: verify(
            _textbook_family(5), G_PUBLISHED, None,
            _textbook_specs([Sensitivity(M=2.0, w_lo=1e4)])),
        "textbook_data_family": lambda: verify(data_fam, G_PUBLISHED, F_PUBLISHED,
                                               _textbook_specs(), omega=grid),
        "third_order_unstable": lambda: verify(
            _third_order_family(), TransferFunction([1.0], [1.0]), None,
            [RobustStability(M=3.0), Sensitivity(M=10.0)], omega=np.geomspace(1e-2, 1e2, 300)),
        "force_nonlinear_continuous": lambda: verify(d_nl.family, *map(get, THESIS[
            "force_nonlinear"]), d_nl.specs),
        "force_nonlinear_analyze": lambda: analyze(d_nl),
        "position_analyze": lambda: analyze(d_pos),
        "force_nonlinear_sampled_wild": lambda: verify_sampled(d_nl, g_wild, None),
        "force_nonlinear_sampled_grid": lambda: verify_sampled(
            d_nl, *map(get, THESIS["force_nonlinear"]),
            omega=np.geomspace(0.05, wn, 120), source="given"),
        "position_sampled_detuned": lambda: verify_sampled(
            d_pos, 0.6 * get("G_5.20"), get("F_5.21"), source="thesis"),
    }


def platform_probe() -> str:
    """A digest of the floating-point kernels the numbers go through (numpy's log10, exp,
    complex division and an eigenvalue call): where it differs from the recording's, the
    platform rounds otherwise and only a tolerance can compare."""
    w = np.geomspace(1e-3, 1e3, 257)
    z = np.exp(1j * w) / (1.0 + 0.5j * w)
    A = np.vander(np.linspace(-1.0, 2.0, 6))
    return _sha(np.concatenate([np.log10(w), np.abs(z), np.linalg.eigvals(A).real]))


def _close(got, want, where: str) -> None:
    """``got`` against ``want`` to 1e-9 (relative) in every float, hashes skipped."""
    if isinstance(want, dict):
        for key in want:
            _close(got[key], want[key], f"{where}.{key}")
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for k, (a, b) in enumerate(zip(got, want, strict=True)):
            _close(a, b, f"{where}[{k}]")
    elif isinstance(want, str) and want.startswith(("0x", "-0x")):
        assert float.fromhex(got) == pytest.approx(float.fromhex(want), rel=1e-9, abs=1e-12), \
            where
    elif not (isinstance(want, str) and len(want) == 24) and not where.endswith(".json"):
        assert got == want, where


@pytest.fixture(scope="module")
def reference() -> dict:
    return json.loads(REFERENCE.read_text())


@pytest.mark.parametrize("name", list(cases()))
def test_verification_is_the_recorded_one(name, reference):
    """verify / verify_sampled / analyze give the recorded numbers: to the last bit on a
    platform that rounds as the recording's did, else to 1e-9."""
    got = digest(cases()[name]())
    want = reference["cases"][name]
    assert got.keys() == want.keys()
    if reference["platform_probe"] != platform_probe():
        _close(got, want, name)
        return
    for key in got:
        assert got[key] == want[key], (name, key)


def test_textbook_margins_match_brute_force():
    """The worst margins and stability of the textbook family, plant by plant in numpy."""
    fam = _textbook_family()
    w = np.geomspace(1e-2, 1e3, 250)
    res = verify(fam, G_PUBLISHED, F_PUBLISHED, _textbook_specs(), omega=w)
    s = 1j * w
    g = np.polyval(G_PUBLISHED.num_coeffs, s) / np.polyval(G_PUBLISHED.den_coeffs, s)
    f = np.polyval(F_PUBLISHED.num_coeffs, s) / np.polyval(F_PUBLISHED.den_coeffs, s)
    tu = np.abs(np.polyval(TU.num_coeffs, s) / np.polyval(TU.den_coeffs, s))
    tl = np.abs(np.polyval(TL.num_coeffs, s) / np.polyval(TL.den_coeffs, s))
    trk = w <= 15.0
    m_stab, m_trk, max_re = np.inf, np.inf, -np.inf
    for P in fam.transfer_functions:
        L = np.polyval(P.num_coeffs, s) / np.polyval(P.den_coeffs, s) * g
        T = np.abs(L / (1.0 + L))
        m_stab = min(m_stab, float(np.min(20 * np.log10(1.2 / T))))
        ft = (np.abs(f) * T)[trk]
        m_trk = min(m_trk, float(np.min(20 * np.log10(np.minimum(tu[trk] / ft,
                                                                  ft / tl[trk])))))
        char = np.polyadd(np.polymul(P.den_coeffs, G_PUBLISHED.den_coeffs),
                          np.polymul(P.num_coeffs, G_PUBLISHED.num_coeffs))
        max_re = max(max_re, float(np.max(np.roots(char).real)))
    assert res["stability"].worst_margin_db == pytest.approx(m_stab, abs=1e-9)
    assert res["tracking"].worst_margin_db == pytest.approx(m_trk, abs=1e-9)
    assert res.stability.max_real_part == pytest.approx(max_re, rel=1e-9)
    assert res.stability.stable and max_re < 0


# ------------------------------------------------------------------ the cache
class _Counter:
    """Counts the calls of a method on the objects in ``watched`` (by identity)."""

    def __init__(self, monkeypatch, cls, method: str):
        self.watched: set[int] = set()
        self.calls = 0
        orig = getattr(cls, method)

        def counted(obj, *args, **kwargs):
            if id(obj) in self.watched:
                self.calls += 1
            return orig(obj, *args, **kwargs)

        monkeypatch.setattr(cls, method, counted)


def _controllers(name: str) -> list:
    g, f = map(get, THESIS[name])
    return [(g, f), (TransferFunction(g.num_coeffs * 0.7, g.den_coeffs), f),
            (TransferFunction(g.num_coeffs * 300.0, g.den_coeffs), None)]


@pytest.mark.parametrize("name", list(THESIS))
def test_continuous_cache_is_computed_once_and_reused(name, monkeypatch):
    """The family's (and the disturbance family's) responses are computed when the
    verifier is built, once per distinct spec grid, never by ``verify``; every call gives
    what a fresh verifier and :func:`verify` give, bit for bit."""
    from hydroqft.qft.verify import Verifier

    d = load_design(name)
    templates = _Counter(monkeypatch, PlantFamily, "templates")
    p2 = [s.disturbance_plants() for s in d.specs if isinstance(s.disturbance_plants(),
                                                                  PlantFamily)]
    assert p2, "the thesis designs have a disturbance family"
    templates.watched = {id(d.family), *map(id, p2)}
    v = Verifier(d.family, d.specs)
    built = templates.calls
    n_grids = len({np.asarray(c.omega).tobytes()
                   for c in v.verify(*_controllers(name)[0]).checks})
    assert 2 <= built <= n_grids + len(p2) * len(d.specs)
    for G, F in _controllers(name):
        before = templates.calls
        ours = v.verify(G, F)
        assert templates.calls == before         # nothing recomputed
        fresh = Verifier(d.family, d.specs).verify(G, F)
        assert digest(ours) == digest(fresh) == digest(verify(d.family, G, F, d.specs))
    assert templates.calls > built               # the fresh ones computed their own


@pytest.mark.parametrize("name", list(THESIS))
def test_sampled_cache_is_computed_once_and_reused(name, monkeypatch):
    """The ZOH members are discretized once and their responses computed once per spec
    grid when the verifier is built; ``verify`` only implements ``G``/``F``."""
    from hydroqft.lti import DiscreteTransferFunction
    from hydroqft.qft.verify import Verifier

    # the module (the package's attribute ``verify`` is the function of that name)
    verify_module = importlib.import_module("hydroqft.qft.verify")

    d = load_design(name)
    calls = {"discretize": 0}
    orig = verify_module.discretize

    def counted(*args, **kwargs):
        calls["discretize"] += 1
        return orig(*args, **kwargs)

    monkeypatch.setattr(verify_module, "discretize", counted)
    v = Verifier(d, sample_rate=d.sample_rate)
    n_distinct = len({id(P) for P in d.family.transfer_functions} | {id(d.nominal)})
    assert calls["discretize"] == n_distinct < len(d.family) + 1
    responses = _Counter(monkeypatch, DiscreteTransferFunction, "freqresp")
    responses.watched = {id(P) for P in v.members.unique}
    for G, F in _controllers(name):
        before = calls["discretize"]
        ours = v.verify(G, F, source="given")
        assert calls["discretize"] == before and responses.calls == 0
        assert digest(ours) == digest(verify_sampled(d, G, F, source="given"))
    assert digest(v.verify(*_controllers(name)[1])) == digest(
        Verifier(d, sample_rate=d.sample_rate).verify(*_controllers(name)[1]))


def test_batched_polynomials_and_roots_are_numpys():
    """convolve_rows is numpy.convolve row by row and companion_roots numpy.roots, to the
    bit, for every size pairing (longer rows, longer factor, a tie either way round)."""
    from hydroqft.qft.verify import companion_roots, convolve_rows

    rng = np.random.default_rng(7)
    for n in range(1, 8):
        for q in range(1, 8):
            X, g = rng.normal(size=(40, n)) * 10.0 ** rng.uniform(-3, 3, (40, 1)), \
                rng.normal(size=q) * 1e2
            for rows_first in (True, False):
                got = convolve_rows(X, g, rows_first)
                want = np.stack([np.convolve(x, g) if rows_first else np.convolve(g, x)
                                 for x in X])
                assert got.tobytes() == want.tobytes(), (n, q, rows_first)
            if n > 1:
                roots, stacked = companion_roots(X)
                assert stacked.shape == (40, n - 1)
                for x, r in zip(X, roots, strict=True):
                    ref = np.roots(x)
                    assert r.dtype == ref.dtype and r.tobytes() == ref.tobytes()


def test_family_stability_is_the_per_plant_one():
    """The verifier's batched stability of the 648-plant force_linear family (distinct
    members, one eigenvalue call per shape) is family_stability's, bit for bit, for a
    stable and a partly unstable controller."""
    from hydroqft.qft.analysis import family_stability
    from hydroqft.qft.verify import Verifier

    d = load_design("force_linear")
    v = Verifier(d.family, d.specs)
    g = get("G_4.24")
    for G in (g, TransferFunction(g.num_coeffs * 40.0, g.den_coeffs)):
        ours, ref = v.stability(G), family_stability(d.family, G)
        assert [_report_digest(r) for r in ours.reports] == \
            [_report_digest(r) for r in ref.reports]
        assert [r.poles.dtype for r in ours.reports] == [r.poles.dtype for r in ref.reports]
    assert not family_stability(d.family, G).stable      # the detuned loop: some unstable


def test_verifier_of_a_family_needs_specs_and_a_valid_grid():
    from hydroqft.errors import HydroqftError
    from hydroqft.qft.verify import Verifier

    with pytest.raises(HydroqftError, match="no specifications"):
        Verifier(_textbook_family(3), [])
    with pytest.raises(HydroqftError, match="omega must be"):
        Verifier(_textbook_family(3), _textbook_specs(), omega=[1.0, -2.0])
    with pytest.raises(HydroqftError, match="Nyquist"):
        Verifier(_textbook_family(3), _textbook_specs(), omega=[1.0, 1e4], sample_rate=200.0)
    with pytest.raises(HydroqftError, match="delay"):
        Verifier(_textbook_family(3), _textbook_specs(), delay=0.001)
    # a sampled loop of measured responses: refused when verified, after G is checked
    grid = np.geomspace(1e-2, 1e2, 50)
    data = PlantFamily.from_frequency_data(grid, _textbook_family(3).templates(grid).T)
    v = Verifier(data, _textbook_specs(), sample_rate=200.0)
    with pytest.raises(HydroqftError, match="Nyquist"):
        v.verify(TransferFunction([1.0], [1.0 / 700.0, 1.0]))
    with pytest.raises(HydroqftError, match="transfer functions"):
        v.verify(TransferFunction([1.0], [1.0, 1.0]))


def write_reference() -> None:
    out = {"platform_probe": platform_probe(),
           "cases": {name: digest(fn()) for name, fn in cases().items()}}
    REFERENCE.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print(f"wrote {REFERENCE} ({len(out['cases'])} cases)")


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        write_reference()
    else:
        raise SystemExit("usage: python tests/test_qft_verify.py --write")
