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
#: function name) and the work that compiles it (CLI argument lists; "design" is a small
#: QFT design in Python)
PARTS: dict[str, tuple[list[tuple[str, str]], list[list[str] | str]]] = {
    # the rig's kernels (the single-run loop and the batched one share the plant model's
    # compiled functions, so one process compiles both) against the QFT and Golubev ones:
    # about 26 and 30 s of CPU on a cold cache, measured; with the batched kernel in the
    # other part, which runs at the same time, the plant model was compiled twice (15 and
    # 65 s)
    "loop": ([("hydroqft.sim.loop", "run_loop"), ("hydroqft.sim.batch", "run_batch_kernel")],
             [["simulate", "fig4.20", "--no-plot"], ["simulate", "table6.1", "--no-plot"],
              ["simulate", "fig2.4", "--no-plot"],
              ["sweep", "fig5.7", "--samples", "2", "--workers", "1"]]),
    "rest": ([("hydroqft.qft._kernels", "loop_population"),
              ("hydroqft.ident.golubev", "_foh_recurrence")],
             ["design", ["equivalent", "force", "--samples", "2"]]),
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


def _small_design() -> None:
    """A four-plant QFT design over four frequencies: the loop-shaping, bound and
    prefilter kernels (``hydroqft.qft._kernels``)."""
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
                                     "corner_range": (0.1, 1e4)}, maxiter=40))


def compile_part(part: str) -> None:
    """Run ``part``'s work in this process (its output is discarded)."""
    from hydroqft.cli import main

    with tempfile.TemporaryDirectory() as folder:
        for i, job in enumerate(PARTS[part][1]):
            with contextlib.redirect_stdout(io.StringIO()), \
                    contextlib.redirect_stderr(io.StringIO()):
                if job == "design":
                    _small_design()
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
