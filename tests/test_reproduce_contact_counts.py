"""The contact task's counts say whose runs they count: rebounds and Filippov uniqueness
over the thesis-controller runs (the thesis's claim) and, beside them, over the runs with
hydroqft's controllers; the CSV row carries both (issue 26: a rebound of our pair on
fig6.2's full sensor model was in no summary count)."""

from __future__ import annotations

import csv


def test_rebounds_are_counted_for_both_pairs(quick_reproduce):
    _, out, summary = quick_reproduce
    contact = summary["contact"]
    for variant, key, flag in (("thesis", "total_rebounds", "filippov_all"),
                               ("ours", "total_rebounds_ours", "filippov_all_ours")):
        runs = [run for name in ("fig6.2", "fig6.3", "table6.1")
                for run in contact[name][f"{variant}_runs"].values()]
        assert len(runs) == 5
        assert contact[key] == sum(int(r.get("rebounds") or 0) for r in runs)
        assert contact[flag] == all(e["filippov_unique"] for r in runs
                                    for e in r.get("contact_events", []))
    with open(out / "thesis_vs_hydroqft.csv", newline="") as fh:
        rows = {r["key"]: r for r in csv.DictReader(fh)}
    row = rows["contact.total_rebounds"]
    assert int(row["hydroqft"]) == contact["total_rebounds"]
    assert int(row["hydroqft_designed"]) == contact["total_rebounds_ours"]
    assert row["alt_key"] == "contact.total_rebounds_ours"
