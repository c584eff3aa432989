"""Robustness at scale: parameter sweeps, pass/fail statistics and worst-case search.

>>> from hydroqft.sweep import run_sweep, summarize, worst_case   # doctest: +SKIP
>>> result = run_sweep("fig4.20", "4.2", 1000, "lhs", seed=1, workers=2, out_dir="sweep")
>>> result.summary()["pass_rate"]
>>> table = result.to_pandas()
>>> wc = worst_case("fig4.20", "4.2", "settling_time", start=table)
>>> load_scenario("fig4.20", overrides=wc.as_overrides())
"""

from hydroqft.sweep.main import sweep_main
from hydroqft.sweep.runner import SweepResult, run_samples, run_sweep, sample_metrics, summarize
from hydroqft.sweep.samplers import METHODS, sample_box, sweep_box
from hydroqft.sweep.spec import PassSpec
from hydroqft.sweep.worst import LIMIT_RATIO, SEARCH_METHODS, WorstCase, limit_ratios, worst_case

__all__ = ["LIMIT_RATIO", "METHODS", "SEARCH_METHODS", "PassSpec", "SweepResult", "WorstCase",
           "limit_ratios", "run_samples", "run_sweep", "sample_box", "sample_metrics",
           "summarize", "sweep_box", "sweep_main", "worst_case"]
