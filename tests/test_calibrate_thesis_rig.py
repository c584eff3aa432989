"""The built-in ``thesis-calibrated`` rig and its report section.

The shipped cache (``thesis_calibrated_fit.json``, which the reproduce report shows) must
agree with the shipped rig file and with independent computations: the linear
coefficients from :func:`hydroqft.plant.linearized.coefficients` of each rig, and the
bulk modulus Table 4.1's C implies from C = (V_i + V_o) / (2 beta).
"""

from __future__ import annotations

import json
from importlib import resources

import pytest

from hydroqft import ActuatorParameters
from hydroqft.plant.linearized import coefficients
from hydroqft.reproduce.report import _calibrated_rig


@pytest.fixture(scope="module")
def cache() -> dict:
    return json.loads(resources.files("hydroqft.params").joinpath(
        "data", "thesis_calibrated_fit.json").read_text())


def test_cache_matches_the_shipped_rigs(cache):
    cal = ActuatorParameters.from_toml("thesis-calibrated")
    phys = ActuatorParameters.default()
    for rig, key in ((phys, "default"), (cal, "calibrated")):
        c = coefficients(rig)
        for name in ("C", "K_p", "K_s"):
            assert cache[key][name] == pytest.approx(c[name], rel=1e-9, abs=1e-30), name
    for sym, entry in cache["parameters"].items():
        assert cal.to_symbol_dict()[sym] == pytest.approx(entry["calibrated"], rel=1e-12)
        assert phys.to_symbol_dict()[sym] == pytest.approx(entry["default"], rel=1e-12)
    # only the four fitted parameters differ from the physical default
    diff = {k for k, v in cal.to_symbol_dict().items() if v != phys.to_symbol_dict()[k]}
    assert diff == set(cache["parameters"])


def test_implied_bulk_modulus_of_table_4_1(cache):
    phys = ActuatorParameters.default()
    beta = (phys.volume_blind + phys.volume_rod) / (2.0 * 1.5e-11)     # C = V / (2 beta)
    entry = next(e for e in cache["implied"]
                 if e["symbol"] == "beta" and e["implied_by"].startswith("Table 4.1 C"))
    assert entry["value"] == pytest.approx(beta, rel=1e-9)
    assert beta == pytest.approx(8.57e6, rel=1e-3) and entry["plausible"] is False


def test_report_section_shows_both_rigs(cache):
    html = _calibrated_rig()
    assert "thesis-calibrated" in html and "physical default" in html
    assert f"{cache['calibrated']['C']:.4g}" in html and "1.5e-11" in html
    assert f"{cache['parameters']['beta']['calibrated']:.4g}" in html
    assert html.count("implausible") >= 2 and "plausible" in html


def test_cached_families_compare_with_the_thesis(cache):
    from hydroqft.ident.equivalent import KINDS, THESIS_RANGES

    fam = cache["families"]
    for kind in KINDS:
        assert {k: tuple(v) for k, v in fam["thesis"][kind].items()} == THESIS_RANGES[kind]
        for rig in ("default", "calibrated"):
            for c, (lo, hi) in fam[rig][kind].items():
                assert lo <= hi, (rig, kind, c)
    # the softer calibrated oil column lowers the hydraulic alpha_3 of the disturbance
    # families toward the thesis's
    for kind in ("force-disturbance", "position-disturbance"):
        assert fam["calibrated"][kind]["alpha_3"][1] < fam["default"][kind]["alpha_3"][0]
    html = _calibrated_rig()
    assert "Equivalent families on each rig" in html
