"""Issue 13, "unbounded work": the cost of a run is estimated before it starts and a
run above the budget is refused; long work prints progress lines off a terminal."""

from __future__ import annotations

import io
import tracemalloc
from dataclasses import replace

import numpy as np
import pytest

from hydroqft.cli import main
from hydroqft.plant.layout import N_STATES
from hydroqft.progress import LineProgress, progress_bar
from hydroqft.sim import loop
from hydroqft.sim.closed_loop import prepare, run_cost, simulate
from hydroqft.sim.cost import MAX_RECORD_BYTES, MAX_RK4_STEPS, BudgetError
from hydroqft.sim.runner import run_scenario
from hydroqft.sim.scenario import load_scenario


def _setup(name: str = "fig4.20", run: int = 0, **changes):
    setup = load_scenario(name).runs[run][1]
    return replace(setup, **changes) if changes else setup


def test_documented_budget():
    assert MAX_RK4_STEPS == 2e8
    assert MAX_RECORD_BYTES == 2 * 2**30


@pytest.mark.parametrize("name, run", [("fig4.20", 0), ("fig4.20", 1), ("fig2.4", 0),
                                       ("fig5.7", 0), ("fig6.2", 1)])
def test_estimate_bounds_the_counted_steps(name, run):
    setup = _setup(name, run)
    cost = run_cost(setup)
    res = simulate(setup)
    counted = int(np.sum(res["substeps"]))          # steps the kernel actually took
    assert cost.samples == res.t.size
    assert counted <= cost.rk4_steps <= 6 * counted
    assert cost.substeps >= int(np.max(res["substeps"]))
    assert cost.state_evaluations == 4 * cost.rk4_steps * N_STATES


def test_estimate_is_exact_with_fixed_substeps():
    setup = _setup(substeps=7)
    cost = run_cost(setup)
    res = simulate(setup)
    assert cost.substeps == 7
    assert cost.rk4_steps == int(np.sum(res["substeps"])) == 7 * res.t.size


def test_memory_estimate_counts_the_arrays_a_run_allocates():
    setup = _setup()
    run = prepare(setup)
    record = setup.n_samples * loop.N_OUT * 8
    independent = 2 * record + run.noise.nbytes + run.u_open.nbytes   # record + its copy
    assert run_cost(setup).record_bytes == independent


def test_long_run_is_refused_before_anything_is_allocated():
    setup = _setup(duration=1e6)
    tracemalloc.start()
    try:
        with pytest.raises(BudgetError) as info:
            simulate(setup)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50e6
    msg = str(info.value)
    assert "200,000,001 samples x 28 RK4 substeps = 5.6e+09 RK4 steps" in msg
    assert "above the budget of 2e+08 RK4 steps" in msg and "--max-steps" in msg


def test_memory_budget():
    setup = _setup()
    need = run_cost(setup).record_bytes
    with pytest.raises(BudgetError, match="above the budget of 100 KiB"):
        simulate(setup, max_memory=100 * 1024)
    assert simulate(setup, max_memory=need).t.size == setup.n_samples


def test_budget_can_be_raised_explicitly():
    scenario = load_scenario("fig4.20")
    steps = max(run_cost(s).rk4_steps for _, s in scenario.runs)
    with pytest.raises(BudgetError):
        run_scenario(scenario, max_steps=steps - 1)
    assert len(run_scenario(scenario, max_steps=steps).results) == 2


def test_stiff_parameters_cost_more():
    nominal = run_cost(_setup()).rk4_steps
    stiff = _setup()
    stiff = replace(stiff, params=stiff.params.with_overrides(beta="1e10 Pa"))
    assert run_cost(stiff).rk4_steps > 5 * nominal


def test_cli_budget(tmp_path, capsys):
    assert main(["simulate", "fig4.20", "--max-steps", "1e4", "--no-plot",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "above the budget of 1e+04 RK4 steps" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()
    assert main(["simulate", "fig4.20", "--max-memory", "100KiB", "--no-plot",
                 "--out", str(tmp_path / "o")]) == 2
    assert "above the budget of 100 KiB" in capsys.readouterr().err
    assert main(["simulate", "fig4.20", "--max-steps", "1e9", "--max-memory", "1GiB",
                 "--no-plot", "--json", "--out", str(tmp_path / "o")]) == 0


# ---------------------------------------------------------------------------- progress
class _Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_line_progress_every_interval_with_eta():
    clock, out = _Clock(), io.StringIO()
    bar = LineProgress(total=40, desc="sweep fig4.20", unit="run", stream=out, clock=clock)
    for _ in range(40):
        clock.now += 1.0                 # one run per second
        bar.update(1)
    bar.close()
    bar.close()
    assert out.getvalue().splitlines() == [
        "sweep fig4.20: 0/40 runs (0.0 %), 0 s elapsed",
        "sweep fig4.20: 10/40 runs (25.0 %), 10 s elapsed, ETA 30 s",
        "sweep fig4.20: 20/40 runs (50.0 %), 20 s elapsed, ETA 20 s",
        "sweep fig4.20: 30/40 runs (75.0 %), 30 s elapsed, ETA 10 s",
        "sweep fig4.20: 40/40 runs (100.0 %), 40 s elapsed",
    ]


def test_line_progress_resumed_and_short_work():
    clock, out = _Clock(), io.StringIO()
    bar = LineProgress(total=100, desc="d", unit="run", initial=50, stream=out, clock=clock)
    clock.now = 12.0
    bar.update(10)                       # 10 fresh runs in 12 s -> 40 left take 48 s
    assert out.getvalue().splitlines()[1:] == ["d: 60/100 runs (60.0 %), 12 s elapsed, "
                                               "ETA 48 s"]
    short = io.StringIO()                # work under 10 s: a start and an end line
    items = list(LineProgress(range(5), desc="q", stream=short, clock=_Clock()))
    assert items == [0, 1, 2, 3, 4]
    assert short.getvalue().splitlines() == ["q: 0/5 its (0.0 %), 0 s elapsed",
                                             "q: 5/5 its (100.0 %), 0 s elapsed"]


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_picks_tqdm_on_a_terminal_only():
    from tqdm import tqdm

    assert isinstance(progress_bar(range(3), stream=io.StringIO()), LineProgress)
    bar = progress_bar(range(3), stream=_Tty(), leave=False)
    assert isinstance(bar, tqdm)
    bar.close()
    off = progress_bar(range(3), stream=io.StringIO(), enabled=False)
    off.clock = lambda: 1e9
    assert list(off) == [0, 1, 2] and off.stream.getvalue() == ""


def test_line_progress_units_read_as_english():
    out = io.StringIO()
    bar = LineProgress(total=6, desc="design position", unit="round", stream=out,
                       clock=_Clock())
    bar.update(1)
    bar.close()
    assert out.getvalue().splitlines() == [
        "design position: 0/6 rounds (0.0 %), 0 s elapsed",
        "design position: 1/6 rounds (16.7 %), 0 s elapsed, ETA 0 s"]
    fam = io.StringIO()
    LineProgress(range(2), desc="families", unit="family", stream=fam, clock=_Clock()).close()
    assert fam.getvalue().splitlines()[0] == "families: 0/2 families (0.0 %), 0 s elapsed"


def test_qft_design_reports_its_rounds_off_a_terminal(capsys, monkeypatch):
    """The rounds' progress lines, and the same result without them.  The rounds run on
    the continuous problem of 8 of the position plants at the file's frequencies (a small
    search: the rounds' count is what is read); a sampled design's progress goes to the
    same rounds (design_sampled hands it to refine, checked at the end)."""
    import dataclasses

    from hydroqft.qft import sampled
    from hydroqft.qft.design import design, load_design, with_family
    from hydroqft.qft.refine import RefinementSettings

    base = load_design("position")
    small = with_family(base, base.family.transfer_functions[:8])
    cont = dataclasses.replace(small, sample_rate=None, dense_ratio=0.0)
    s = RefinementSettings(maxiter=20, refine_rounds=1, prefilter_fallback=(),
                           prefilter_band_points=100)
    result = design(cont, progress=True, settings=s)
    lines = capsys.readouterr().err.strip().splitlines()
    n = len(result.optimizer.rounds)
    assert n == 2
    assert lines[0].startswith(f"design {small.name}: 0/2 rounds (0.0 %)")
    assert lines[-1].startswith(f"design {small.name}: {n}/2 round")
    quiet = design(cont, settings=s)
    assert capsys.readouterr().err == ""
    assert quiet.to_json() == result.to_json()          # progress changes nothing
    seen = []

    class Stop(Exception):
        pass

    def refine(problem, settings, *, progress=False):
        seen.append((problem.sample_rate, progress, settings.refine_rounds))
        raise Stop

    monkeypatch.setattr(sampled, "refine", refine)
    for flag in (True, False):
        with pytest.raises(Stop):
            design(small, progress=flag, settings=s)
    assert seen == [(None, True, 1), (None, False, 1)]   # the w-plane problem's rounds
