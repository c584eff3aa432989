"""The report says what any controller can keep when our design misses a margin."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

from hydroqft.qft.frontier_limit import MarginLimit
from hydroqft.reproduce.designs import QftDesigns, _limit
from hydroqft.reproduce.report import _limit_note


def _entry(uniform: float) -> QftDesigns:
    lim = MarginLimit(sample_rate=200.0, uniform_db=uniform, uniform_frequency=math.nan,
                      pointwise_db=0.52, integral_db=0.75, spec_db={"sensitivity": 1.5},
                      spread_db=uniform)
    return QftDesigns(design_file="force_nonlinear", thesis_on_thesis_family=None,
                      limit=lim)


def test_the_limit_is_in_the_json_and_the_report():
    e = _entry(-0.5)
    js = json.loads(json.dumps(e.to_json()))
    assert js["limit"]["least_margin_over_required_db"] == -0.5
    assert js["limit"]["sample_rate_hz"] == 200.0 and js["limit"]["spread_db"] == -0.5
    html = _limit_note(e)
    assert "&le; <b>-0.50 dB</b>" in html and "<b>no controller</b>" in html
    assert "gain-spread integral -0.50 dB" in html and "--rates 200,1000,5000" in html
    assert "gain-spread integral no bound" in _limit_note(_entry(math.inf))
    assert "not ruled out" in _limit_note(_entry(0.3))
    assert "no controller" not in _limit_note(_entry(0.3))
    # the shipped relaxed force file is named, with the commands that run it; a file with
    # no relaxed version gets no such sentence
    assert "<code>force_nonlinear_relaxed</code>" in html
    assert "commission LOGS --force force_nonlinear_relaxed" in html
    other = QftDesigns(design_file="position", thesis_on_thesis_family=None, limit=e.limit)
    assert "_relaxed" not in _limit_note(other)


def test_the_thesis_familys_limit_follows_ours_in_the_json_and_the_report():
    """Not ruled out over our family, proved over the thesis's: both verdicts, each with
    its own number, in the note and in summary.json."""
    both = QftDesigns(design_file="force_nonlinear", thesis_on_thesis_family=None,
                      limit=_entry(0.52).limit, thesis_limit=_entry(-0.5).limit)
    html = _limit_note(both)
    ours, thesis = html.split("Over the thesis's family")
    assert "&le; <b>+0.52 dB</b>" in ours and "not ruled out" in ours
    assert "(force_nonlinear's own)" in thesis and "&le; <b>-0.50 dB</b>" in thesis
    assert "<b>no controller</b>" in thesis and "<b>no controller</b>" not in ours
    js = json.loads(json.dumps(both.to_json()))
    assert js["limit"]["least_margin_over_required_db"] == 0.52
    assert js["thesis_limit"]["least_margin_over_required_db"] == -0.5
    assert "thesis_limit" not in _entry(0.3).to_json()


def test_the_limit_is_computed_only_where_it_can_say_something():
    met = SimpleNamespace(margins_met=True)
    missed = SimpleNamespace(margins_met=False)
    sampled = SimpleNamespace(sample_rate=200.0)
    quick = SimpleNamespace(quick=True)
    full = SimpleNamespace(quick=False)
    assert _limit(quick, sampled, missed) is None                    # --quick: skipped
    assert _limit(full, sampled, met) is None                        # ours keeps them
    assert _limit(full, SimpleNamespace(sample_rate=None), missed) is None   # continuous
