"""Compile hydroqft's numba kernels into their on-disk cache once, split over the xdist
workers, before the tests run.

On a fresh clone the cache (``__pycache__/*.nbi``, ``cache=True`` kernels) is empty, and
each of the suite's worker processes, and each CLI subprocess that a test starts before
the cache is written, compiles the same kernels itself: about 35 s of CPU per process on
the CI machine, most of it the rig loop. Here each worker compiles one part in a
subprocess (the parts in parallel, one per worker) and then waits until every part is in
the cache; the tests load the kernels from there. A part whose sentinel kernels' cache
index is newer than their source is skipped, so a warm checkout pays only the check.

Run as a script, ``python tests/numba_prewarm.py PART`` compiles one part.
"""

from __future__ import annotations

import ast
import contextlib
import importlib.util
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: per part: the kernels whose cache index says whether the part is compiled (module,
#: function name) and the work that compiles it (CLI argument lists, or the name of a
#: function of this module: "rig" runs the single-run and the batched rig kernels, "design"
#: is a small QFT design, "equivalent" one member of a model-based family)
PARTS: dict[str, tuple[list[tuple[str, str]], list[list[str] | str]]] = {
    # the rig's kernels (the single-run loop and the batched one share the plant model's
    # compiled functions, so one process compiles both) and the inverse model's and
    # Golubev's, against the QFT ones; with the batched kernel in the other part, which
    # runs at the same time, the plant model was compiled twice (15 and 65 s of CPU).
    # Balanced by time on a cold cache, one part alone each (quiet machine): loop 22.5 s,
    # rest 22.0 s (with the family member in rest: 15.0 and 28.1 s). Kernels called in
    # Python, not through the CLI: the same signatures (every compiled function's cache
    # index lists the same ones, checked), without the CLI's imports, output files and
    # sweep tables
    "loop": ([("hydroqft.sim.loop", "run_loop"), ("hydroqft.sim.batch", "run_batch_kernel"),
              ("hydroqft.ident.golubev", "_foh_recurrence")],
             ["rig", "equivalent"]),
    "rest": ([("hydroqft.qft._kernels", "loop_population")],
             ["design"]),
}

#: how long a worker waits for the other workers' parts, s
WAIT_S = 600.0


def _index_path(module: str, function: str) -> Path | None:
    """numba's cache index file of ``module.function`` (``cache=True``, the default cache
    locator: ``__pycache__`` beside the source), found without importing the module."""
    spec = importlib.util.find_spec(module)
    if spec is None or spec.origin is None:
        return None
    source = Path(spec.origin)
    tree = ast.parse(source.read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == function:
            line = min([d.lineno for d in node.decorator_list] + [node.lineno])
            tag = f"py{sys.version_info.major}{sys.version_info.minor}"
            return source.parent / "__pycache__" / f"{source.stem}.{function}-{line}.{tag}.nbi"
    return None


def is_stale(part: str) -> bool:
    """Whether a sentinel kernel of ``part`` has no cache index newer than its source."""
    for module, function in PARTS[part][0]:
        index = _index_path(module, function)
        if index is None or not index.is_file():
            return True
        source = Path(importlib.util.find_spec(module).origin)
        if index.stat().st_mtime < source.stat().st_mtime:
            return True
    return False


def _rig() -> None:
    """Two short runs of the force step, one by the single-run kernel and both by the
    batched one (``hydroqft.sim.loop.run_loop``, ``hydroqft.sim.batch.run_batch_kernel``
    and what they call; the serial batched kernel where numba has one thread)."""
    from dataclasses import replace

    from hydroqft.sim.batch import simulate_batch
    from hydroqft.sim.closed_loop import simulate
    from hydroqft.sim.scenario import load_scenario

    setup = replace(load_scenario("fig4.20").runs[0][1], duration=0.05)
    simulate(setup)
    simulate_batch([setup, setup])


def _small_design() -> None:
    """A four-plant QFT design over four frequencies, one round of few iterations: the
    loop-shaping, bound and prefilter kernels (``hydroqft.qft._kernels``)."""
    import control

    from hydroqft.qft import PlantFamily, RobustStability, Sensitivity, Tracking, tracking_models
    from hydroqft.qft.design import design
    from hydroqft.qft.problem import DesignProblem

    fam = PlantFamily.from_box(lambda a1, a3: control.tf([a1], [1, a3 + 0.02, 0.02 * a3]),
                               {"a1": (2e4, 2e5), "a3": (20, 45)}, sampling="grid", n=2)
    Tu, Tl = tracking_models(5.0, 1.0)
    specs = [RobustStability(M=1.4), Sensitivity(M=1.2), Tracking(Tu=Tu, Tl=Tl)]
    design(DesignProblem.from_parts(fam, specs, [0.1, 1, 10, 50],
                                    {"integrators": 1, "real_zeros": 2, "complex_poles": 1,
                                     "corner_range": (0.1, 1e4)}, maxiter=MAXITER),
           refine_rounds=REFINE_ROUNDS)


def _equivalent() -> None:
    """One model-based force family member (one inverted output, fitted): the inverse
    model's RK4 and Golubev's FOH recurrence (``hydroqft.plant.inverse``,
    ``hydroqft.ident.golubev``)."""
    from hydroqft.ident.equivalent import model_based_family

    model_based_family("force", samples=1, outputs_per_sample=1)


#: the small design's optimiser iterations and refinement rounds
MAXITER = 2
REFINE_ROUNDS = 0

#: the functions a part's job may name
JOBS = {"rig": _rig, "design": _small_design, "equivalent": _equivalent}


def compile_part(part: str) -> None:
    """Run ``part``'s work in this process (its output is discarded)."""
    from hydroqft.cli import main

    with tempfile.TemporaryDirectory() as folder:
        for i, job in enumerate(PARTS[part][1]):
            with contextlib.redirect_stdout(io.StringIO()), \
                    contextlib.redirect_stderr(io.StringIO()):
                if isinstance(job, str):
                    JOBS[job]()
                else:
                    main([*job, "--out", str(Path(folder) / str(i))])


def prewarm_in_worker(worker_id: str, workers: int, flags: Path) -> str:
    """Compile this xdist worker's share of :data:`PARTS` (worker ``gwK`` takes the parts
    ``K, K + workers, ...``) in a subprocess, then wait for the other workers' parts.
    ``flags`` is a folder the workers of this run share (a part's file there: compiled).
    Returns a line for the log."""
    if os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("NUMBA_DISABLE_JIT") == "1":
        return "numba prewarm: skipped (NUMBA_CACHE_DIR or NUMBA_DISABLE_JIT set)"
    k = int(worker_id.removeprefix("gw"))
    names = list(PARTS)
    mine = names[k::workers]
    flags.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    for part in mine:
        if is_stale(part):
            subprocess.run([sys.executable, __file__, part], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, timeout=WAIT_S, check=False)
        (flags / part).touch()
    done = time.monotonic()
    while (not all((flags / p).exists() for p in names)
           and time.monotonic() - start < WAIT_S):
        time.sleep(0.2)
    return (f"numba prewarm {worker_id}: {mine} in {done - start:.1f} s, "
            f"waited {time.monotonic() - done:.1f} s for the others")


if __name__ == "__main__":
    compile_part(sys.argv[1])
