"""A record that the others contradict is left out of the calibration (issue 24).

The output error of a record in stick-slip is a narrow hole in the parameters, so the
fit of all records can stop where it fits no record to its noise level.  The estimator
then refits without the worst record and keeps the refit when the records it uses fall
in chi-square per sample by more than ``MISFIT_GAIN``.  Checked here on a cheap stand-in
with a known answer: two open-loop logs made at tau = 34 ms and one at 50 ms (a record
the model cannot fit together with the others).
"""

from __future__ import annotations

import dataclasses

from test_calibrate import NOISY, records

from hydroqft.ident import Calibrator
from hydroqft.ident.calibration.estimator import MISFIT_CHI2


def _open(tau: float, seed: int, name: str):
    rec = records(NOISY.with_overrides(tau=tau), seed)[2]
    return dataclasses.replace(rec, name=name)


def test_the_contradicting_record_is_left_out_and_the_others_fit_to_their_noise():
    good = [_open(0.034, 1, "a"), _open(0.034, 2, "b")]
    bad = _open(0.050, 3, "c")
    both = Calibrator(["tau"], params=NOISY, global_points=0).fit(good).result_
    res = Calibrator(["tau"], params=NOISY, global_points=0).fit([*good, bad]).result_
    used = {r.name: r.used for r in res.records}
    chi2 = {r.name: r.chi2_per_sample for r in res.records}
    assert used == {"a": True, "b": True, "c": False}
    assert chi2["c"] > MISFIT_CHI2 and max(chi2["a"], chi2["b"]) <= MISFIT_CHI2
    # the refit is the fit of the two consistent records (same optimizer, same start)
    assert res.estimates["tau"] == both.estimates["tau"]
    lo, hi = res.intervals["tau"]
    assert lo <= 0.034 <= hi and not lo <= 0.050 <= hi
    assert any(n.startswith("record(s) c left out of the fit") for n in res.notes)
    assert res.to_json()["records"]["c"]["used"] is False
    fig = res.plot()
    titles = [ax.get_title() for ax in fig.axes]
    marked = {t.split(":")[0] for t in titles if t.endswith("(left out of the fit)")}
    assert marked == {"c"}


def test_consistent_records_are_all_used():
    recs = [_open(0.034, 1, "a"), _open(0.034, 2, "b"), _open(0.034, 4, "d")]
    res = Calibrator(["tau"], params=NOISY, global_points=0).fit(recs).result_
    assert all(r.used for r in res.records)
    assert max(r.chi2_per_sample for r in res.records) <= MISFIT_CHI2
    assert not any("left out" in n for n in res.notes)
